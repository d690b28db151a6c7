#!/usr/bin/python3
"""SI Fig S5: (a) the 20-sphere rod: maximise the sum of distances to the COM (38 dimensions,
known optimum -100 as a minimisation); (b) the 5-sphere ring: minimise the standard deviation
of the distances to the COM plus the distances from the plane z = 0 (optimum 0). Both from
random blueprints with the paper's rank-mu-only CMA-ES and with full CMA-ES; convergence
curves (median and quartiles over seeds), the fraction of seeds that reach the optimum, and the
best seed's final shapes as VTK, STL and JSON in docs/figures/opt/s5/. Writes docs/figures/opt/s5.json and s5.png.
    /usr/bin/python3 scripts/bench/opt/s5.py [--seeds 10]
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

CASES = [("max-sum-dist", 20, 60000), ("ring", 5, 60000)]
# (algorithm, restarts, label, colour); the ring also with BIPOP restarts: single runs end in
# local minima in some seeds.
ALGORITHMS = [("rank-mu", "none", "rank-mu only (paper)", "#2ca02c"), ("cmaes", "none", "full CMA-ES", "#1f77b4")]
RING_EXTRA = [("cmaes", "bipop", "full CMA-ES + BIPOP", "#9467bd")]


def algorithms(objective):
    return ALGORITHMS + (RING_EXTRA if objective == "ring" else [])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    c.ensure_built()
    shapes = os.path.join(c.RESULTS, "s5")
    out = {"seeds": args.seeds, "cases": []}
    for objective, n, budget in CASES:
        for alg, restarts, _, _ in algorithms(objective):
            t = c.granevo_json(["bench", "trace", "--objective", objective, "--n", n, "--algorithm", alg, "--restarts",
                                restarts, "--seeds", args.seeds, "--budget", budget, "--points", 300]
                               + (["--export-dir", shapes] if restarts == "none" else []))
            t["fraction_below_1e-10"] = sum(1 for f in t["final"] if f["error"] <= 1e-10) / len(t["final"])
            t["generations_to_1e-10"] = sorted(
                next((k / t["lambda"] for k, e in zip(t["calls"], row) if e <= 1e-10), float("inf")) for row in t["per_seed"])
            t["generations_to_1e-10"] = [g if g != float("inf") else None for g in t["generations_to_1e-10"]]
            t.pop("per_seed", None)
            out["cases"].append(t)
            print(objective, alg, restarts, "final median error", t["median"][-1], "solved", t["fraction_below_1e-10"],
                  file=sys.stderr)
    c.save("s5.json", out)
    plot(out)


def plot(out):
    plt = c.pyplot()
    fig = plt.figure(figsize=(12, 8))
    for col, (objective, n, _) in enumerate(CASES):
        ax = fig.add_subplot(2, 2, col + 1)
        for alg, restarts, label, color in algorithms(objective):
            t = next(x for x in out["cases"]
                     if x["objective"] == objective and x["algorithm"] == alg and x["restarts"] == restarts)
            lam = t["lambda"]
            gens = [k / lam for k in t["calls"]]
            clip = lambda v: [max(x, 1e-16) for x in v]  # noqa: E731
            solved = t["fraction_below_1e-10"]
            ax.plot(gens, clip(t["median"]), color=color, label=f"{label}, lambda {lam}: {solved:.0%} of seeds solved")
            ax.fill_between(gens, clip(t["q25"]), clip(t["q75"]), color=color, alpha=0.2, linewidth=0)
        ax.set_yscale("log")
        ax.set_xlabel("generations (function calls / lambda)")
        ax.set_ylabel("relative error to the rod" if objective == "max-sum-dist" else "objective (optimum 0)")
        ax.set_title(("(a) 20-sphere rod, max sum of distances, 38-D" if objective == "max-sum-dist"
                      else "(b) 5-sphere ring, std of distances + |z|, 8-D")
                     + f", {out['seeds']} seeds", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    for col, (objective, n, _) in enumerate(CASES):
        ax = fig.add_subplot(2, 2, col + 3, projection="3d")
        path = os.path.join(c.RESULTS, "s5", f"{objective}_n{n}_rank-mu_best.json")
        with open(path) as f:
            d = json.load(f)
        xs, ys, zs = zip(*d["centers"])
        ax.scatter(xs, ys, zs, s=2000 / max(n, 5) if objective == "ring" else 60, depthshade=False)
        span = max(max(v) - min(v) for v in (xs, ys, zs)) / 2 + 0.5
        mids = [(max(v) + min(v)) / 2 for v in (xs, ys, zs)]
        ax.set_xlim(mids[0] - span, mids[0] + span)
        ax.set_ylim(mids[1] - span, mids[1] + span)
        ax.set_zlim(mids[2] - span, mids[2] + span)
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(f"best final shape (rank-mu), canonical pose: value {d['value']:.3g}, {d['contacts']} contacts",
                     fontsize=9)
    fig.tight_layout()
    c.save_figure(fig, "s5.png")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--plot-only":
        plot(c.load("s5.json"))
    else:
        main()
