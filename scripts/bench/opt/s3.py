#!/usr/bin/python3
"""SI Fig S3: the tetrahedron (n = 4, minimise the sum of distances to the COM) from random
blueprints: best relative error vs function calls for full CMA-ES, the paper's rank-mu-only
CMA-ES, simulated annealing and random search; median and quartiles over 20 seeds. Writes
docs/figures/opt/s3.json and s3.png.
    /usr/bin/python3 scripts/bench/opt/s3.py [--seeds 20] [--budget 3000]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

ALGORITHMS = [("cmaes", "CMA-ES (full)", "#1f77b4"), ("rank-mu", "CMA-ES rank-mu only (paper)", "#2ca02c"),
              ("annealing", "simulated annealing", "#d62728"), ("random", "random search", "#7f7f7f")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=3000)
    args = ap.parse_args()
    c.ensure_built()
    traces = {}
    for alg, _, _ in ALGORITHMS:
        traces[alg] = c.granevo_json(["bench", "trace", "--objective", "sum-dist", "--n", 4, "--algorithm", alg,
                                      "--seeds", args.seeds, "--budget", args.budget, "--points", 300])
    summary = {}
    for alg, _, _ in ALGORITHMS:
        t = traces[alg]
        at = {}
        for calls in (100, 500, 1000, 2000, args.budget):
            k = min(range(len(t["calls"])), key=lambda i: abs(t["calls"][i] - calls))
            at[str(t["calls"][k])] = {"median": t["median"][k], "q25": t["q25"][k], "q75": t["q75"][k]}
        final = t["per_seed"]
        summary[alg] = {"at_calls": at,
                        "fraction_below_1e-10": {str(t["calls"][k]): sum(1 for row in final if row[k] <= 1e-10) / len(final)
                                                 for k in range(len(t["calls"])) if t["calls"][k] in (500, 1000, 2000, 3000)},
                        "fraction_below_1e-6_at_end": sum(1 for row in final if row[-1] <= 1e-6) / len(final)}
        t.pop("per_seed")
        print(alg, summary[alg], file=sys.stderr)
    c.save("s3.json", {"seeds": args.seeds, "budget": args.budget, "summary": summary, "traces": traces})
    plot(traces)


def plot(traces):
    plt = c.pyplot()
    floor = 1e-16
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for alg, label, color in ALGORITHMS:
        t = traces[alg]
        clip = lambda v: [max(x, floor) for x in v]  # noqa: E731
        ax.plot(t["calls"], clip(t["median"]), color=color, label=label)
        ax.fill_between(t["calls"], clip(t["q25"]), clip(t["q75"]), color=color, alpha=0.2, linewidth=0)
    ax.set_yscale("log")
    ax.set_xlabel("function calls")
    ax.set_ylabel("relative error of the best solution")
    some = next(iter(traces.values()))
    ax.set_title(f"SI Fig S3: tetrahedron (n = 4, sum of distances), median and quartiles of {some['seeds']} seeds",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    c.save_figure(fig, "s3.png")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--plot-only":
        plot(c.load("s3.json")["traces"])
    else:
        main()
