#!/usr/bin/python3
"""The trimer fitness landscape of the SI (Fig. 1c / S1): Young's modulus against bond angle,
from the triangle (60 deg) to the rod (180 deg), at tangential stiffness k_t = k_cal, k_cal/4,
k_cal/20 and 0 (k_cal = k_n / 5), with standard errors over replicate packings (common random
numbers: the same seeds at every angle). Plotted against the paper's axis theta = angle / 2.

    /usr/bin/python3 scripts/bench/dem/landscape.py [--seeds 6] [--particles 200]
        [--out scripts/bench/dem/results/landscape.json] [--png docs/images/trimer_landscape.png]

Runs one evaluation at a time under nice, cached in build/bench-cache/landscape/.
"""
import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import ROOT, estimators, provenance, load_cache, log, stats, triaxial  # noqa: E402

ANGLES_DEG = [60, 75, 90, 105, 120, 135, 150, 165, 180]
KT = {"k_cal": 0.2, "k_cal/4": 0.05, "k_cal/20": 0.01, "0": 0.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--final-strain", type=float, default=0.01)
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "landscape.json"))
    ap.add_argument("--png", default=os.path.join(ROOT, "docs", "images", "trimer_landscape.png"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "landscape")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    cache = load_cache(cache_path)
    seeds = list(range(1, a.seeds + 1))
    report = {"provenance": provenance(), "benchmark": "trimer landscape (SI Fig. 1c / S1)", "particles": a.particles, "seeds": seeds,
              "final_strain": a.final_strain, "series": {}}
    total_core = 0.0
    for label, ratio in KT.items():
        series = []
        for deg in ANGLES_DEG:
            shape = "tri" if deg == 60 else ("rod3" if deg == 180 else f"trimer:{deg}")
            settings = {"contact.tangential_stiffness_ratio": ratio, "loading.final_strain": a.final_strain,
                        "analysis.hyperbolic_max_strain": a.final_strain}
            if ratio == 0.0:
                # No tangential spring must mean no tangential force: with k_t = 0 LIGGGHTS'
                # tangential damping escapes the Coulomb cap and acts as a viscous friction
                # (it made the frictionless lateral plates carry 10 % of the axial load).
                settings["contact.model_keywords"] = "absolute_damping on tangential_damping off"
            config = {"shape": shape, "particles": a.particles, "set": settings}
            values, phis, per_estimator = [], [], {}
            for seed in seeds:
                r = triaxial(config, seed, work, cache, cache_path)
                total_core += r.get("core_seconds") or 0.0
                if r.get("status") == "ok":
                    values.append(r["youngs_modulus_Pa"])
                    phis.append(r["packing_fraction"])
                    for name, v in estimators(r).items():
                        per_estimator.setdefault(name, []).append(v)
                else:
                    log(f"k_t {label} {deg} deg seed {seed}: failed: {r.get('message')}")
            s = stats(values)
            series.append({"bond_angle_deg": deg, "theta_rad": math.radians(deg) / 2, "mean_Pa": s["mean"],
                           "stderr_Pa": s["stderr"], "cv": s["cv"], "n": s["n"], "values_Pa": values,
                           "packing_fraction": stats(phis)["mean"],
                           "estimators": {k: {"mean_Pa": stats(v)["mean"], "stderr_Pa": stats(v)["stderr"]}
                                          for k, v in per_estimator.items()}})
            log(f"k_t {label:8s} {deg:3d} deg: E = {s['mean'] / 1e6:.2f} +- {(s['stderr'] or 0) / 1e6:.2f} MPa "
                f"(phi {stats(phis)['mean']:.3f})")
        report["series"][label] = {"tangential_stiffness_ratio": ratio, "points": series}
    report["core_seconds_total"] = total_core
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, s in report["series"].items():
        pts = [p for p in s["points"] if p["mean_Pa"] is not None]
        ax.errorbar([p["theta_rad"] for p in pts], [p["mean_Pa"] / 1e6 for p in pts],
                    yerr=[(p["stderr_Pa"] or 0) / 1e6 for p in pts], marker="o", ms=4, capsize=3,
                    label=f"$k_t$ = {label}")
    ax.set_xlabel(r"$\theta$ = bond angle / 2 (rad)   [0.52 triangle ... 1.57 rod]")
    ax.set_ylabel("Young's modulus (MPa)")
    ax.set_title(f"trimer landscape, {a.particles} clumps, {len(seeds)} packings each (mean +- s.e.)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, 0.86), ncol=2, fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(a.png), exist_ok=True)
    fig.savefig(a.png, dpi=120)
    print(f"wrote {a.out} and {a.png}; {total_core / 3600:.2f} core-hours")
    for label, s in report["series"].items():
        print(f"k_t = {label:8s}: " + "  ".join(
            f"{p['bond_angle_deg']}:{(p['mean_Pa'] or 0) / 1e6:.1f}+-{(p['stderr_Pa'] or 0) / 1e6:.1f}" for p in s["points"]))


if __name__ == "__main__":
    main()
