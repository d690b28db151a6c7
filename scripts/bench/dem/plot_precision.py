#!/usr/bin/python3
"""Plots the precision study (scripts/bench/dem/results/precision.json): core-seconds for a
3 % standard error of the mean modulus against packing size, per estimator, for the triangle
trimer and the rod; and the small-strain stress-strain curves of the headline runs.

    /usr/bin/python3 scripts/bench/dem/plot_precision.py [--json ...] [--out docs/images/precision_per_cost.png]
"""
import argparse
import csv
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
ESTIMATORS = [("slope-0-0.1%", "slope 0-0.1 % (default)"), ("slope-0-0.05%", "slope 0-0.05 %"),
              ("initial-slope", "slope 0-0.25 %"), ("secant-0.25%", "secant 0.25 %"), ("hyperbolic", "hyperbolic E0")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "precision.json"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "images", "precision_per_cost.png"))
    ap.add_argument("--curves", default=os.path.join(ROOT, "docs", "images", "small_strain_curves.png"))
    a = ap.parse_args()
    r = json.load(open(a.json))
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, shape, title in zip(axs, ["tri", "rod3"], ["triangle trimer", "straight rod"]):
        rows = sorted([v for v in r["sizes"].values() if v["shape"] == shape], key=lambda v: v["particles"])
        for key, label in ESTIMATORS:
            pts = [(v["particles"], v["estimators"][key]["core_seconds_for_3pct"]) for v in rows if key in v["estimators"]]
            if pts:
                ax.plot(*zip(*pts), marker="o", label=label, lw=2 if key == "slope-0-0.1%" else 1)
        ax.axhline(60, color="k", ls="--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("clumps per packing")
        ax.set_title(f"{title}: 8 packings per size")
        ax.grid(alpha=0.3, which="both")
    axs[0].set_ylabel("core-seconds for a 3 % standard error")
    axs[0].legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    fig.savefig(a.out, dpi=120)

    # Small-strain curves of the headline runs (the shipped fitness protocol, 300 clumps).
    cache = os.path.join(ROOT, "build", "bench-cache", "precision", "runs.jsonl")
    if os.path.exists(cache):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        colors = {"tri": "tab:red", "rod3": "tab:blue"}
        seen = set()
        for line in open(cache):
            rec = json.loads(line)
            k, res = json.loads(rec["key"]), rec["result"]
            c = k["c"]
            if not c.get("fitness") or c["particles"] != 300 or res.get("status") != "ok":
                continue
            path = os.path.join(res["run_dir"], "stress_strain.csv")
            if not os.path.exists(path):
                continue
            eps, sig = [], []
            for row in csv.DictReader(open(path)):
                eps.append(100 * float(row["axial_strain"]))
                sig.append(float(row["axial_stress_Pa"]) / 1e3)
            label = {"tri": "triangle trimer", "rod3": "straight rod"}[c["shape"]] if c["shape"] not in seen else None
            seen.add(c["shape"])
            ax.plot(eps, [s - sig[0] for s in sig], color=colors[c["shape"]], lw=0.8, alpha=0.8, label=label)
        ax.axvspan(0, 0.1, color="0.9", zorder=0)
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel("axial stress - confining stress (kPa)")
        ax.set_title("300 clumps, 8 packings each (grey: the 0-0.1 % modulus window)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.curves, dpi=120)
    print(f"wrote {a.out} and {a.curves}")


if __name__ == "__main__":
    main()
