#!/usr/bin/python3
"""Uncertainty handling on noisy spheres (10-D, 20000 evaluations, 11 seeds): the true value
at the final mean for plain CMA-ES and for UH-CMA-ES with the lambda and the sigma treatment,
additive and multiplicative noise. Writes docs/figures/opt/noise.json.
    /usr/bin/python3 scripts/bench/opt/noise.py
"""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

CASES = [("additive", 0.01), ("additive", 1.0), ("multiplicative", 0.3), ("multiplicative", 1.0),
         ("multiplicative", 2.0)]


def main():
    c.ensure_built()
    rows = []
    for noise, level in CASES:
        row = {"noise": noise, "level": level}
        for t in ("none", "lambda", "sigma"):
            r = c.granevo_json(["bench", "noise", "--noise", noise, "--level", level, "--treatment", t])
            row[t] = r
        plain = [x["true_f_of_mean"] for x in row["none"]["runs"]]
        lam = [x["true_f_of_mean"] for x in row["lambda"]["runs"]]
        row["lambda_wins"] = sum(1 for p, q in zip(plain, lam) if q < p)
        rows.append(row)
        print(f"{noise} {level}: plain {row['none']['median_true_f_of_mean']:.3g}, lambda "
              f"{row['lambda']['median_true_f_of_mean']:.3g} (better in {row['lambda_wins']}/11 seeds), sigma "
              f"{row['sigma']['median_true_f_of_mean']:.3g}", file=sys.stderr)
    c.save("noise.json", {"rows": rows})


if __name__ == "__main__":
    main()
