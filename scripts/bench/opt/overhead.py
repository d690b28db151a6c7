#!/usr/bin/python3
"""Optimiser overhead: microseconds per CMA-ES ask+tell (evaluations excluded) at dimension 38
(a 20-sphere blueprint) and lambda 14, for every variant, plus a dimension sweep at the default
lambda. Writes docs/figures/opt/overhead.json.
    /usr/bin/python3 scripts/bench/opt/overhead.py
"""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402


def main():
    c.ensure_built()
    rows = []
    for variant in ("full", "active", "rank-mu"):
        rows.append(c.granevo_json(["bench", "overhead", "--dim", 38, "--lambda", 14, "--variant", variant,
                                    "--generations", 20000]))
    sweep = []
    for dim in (4, 10, 22, 38, 80):
        import math
        lam = 4 + int(math.floor(3 * math.log(dim)))
        sweep.append(c.granevo_json(["bench", "overhead", "--dim", dim, "--lambda", lam, "--generations",
                                     max(2000, 200000 // (dim * dim))]))
    for r in rows + sweep:
        print(f"dim {r['dim']:3d} lambda {r['lambda']:3d} {r['variant']:8s}: {r['us_per_ask_tell']:8.2f} us per ask+tell "
              f"(fastest block; median block {r['us_per_ask_tell_median']:.2f}; {r['us_per_candidate']:.2f} us per "
              f"candidate)", file=sys.stderr)
    import platform
    load = os.getloadavg()[0]
    c.save("overhead.json", {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                             "load_average_1min": load, "at_38_14": rows, "sweep": sweep})


if __name__ == "__main__":
    main()
