#!/usr/bin/python3
"""SI Fig S4: the Sloane cluster problems for n = 3..12 (dimension 2(n-1) = 4..22), both
objectives (sum of distances to the COM, second moment), from random blueprints, 20 seeds:
evaluations to relative error 1e-2 and 1e-10 and the success probability (1e-10), without
restarts (one run) and with IPOP and BIPOP restarts within a budget. Writes
docs/figures/opt/s4.json and s4.png.
    /usr/bin/python3 scripts/bench/opt/clusters.py [--seeds 20] [--budget 2000000] [--n 3-12]
The polish alone from random blueprints (no CMA-ES), for the hard cases (relax_starts.json):
    /usr/bin/python3 scripts/bench/opt/clusters.py --relax-baseline
The larger-budget BIPOP runs for the hard cases (a BIPOP run does not depend on its budget,
so this extends the same runs), overlaid on s4.png when present:
    /usr/bin/python3 scripts/bench/opt/clusters.py --n 8-12 --strategies bipop --budget 10000000 --out s4_extended.json
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

OBJECTIVES = ["sum-dist", "second-moment"]
STRATEGIES = ["none", "ipop", "bipop"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--budget", type=int, default=2000000)
    ap.add_argument("--n", default="3-12", help="range of sphere counts, e.g. 3-12")
    ap.add_argument("--strategies", default=",".join(STRATEGIES))
    ap.add_argument("--lambda-factor", type=float, default=2.0,
                    help="population growth per restart; 1 = independent restarts at the default lambda")
    ap.add_argument("--objectives", default=",".join(OBJECTIVES))
    ap.add_argument("--polish", default="relax", help="relax (bench clusters' default) or none")
    ap.add_argument("--polish-hops", type=int, default=10)
    ap.add_argument("--out", default="s4.json")
    args = ap.parse_args()
    lo, hi = (int(v) for v in args.n.split("-"))
    c.ensure_built()
    rows = []
    for obj in args.objectives.split(","):
        for n in range(lo, hi + 1):
            for strategy in args.strategies.split(","):
                r = c.granevo_json(["bench", "clusters", "--objective", obj, "--n", n, "--seeds", args.seeds,
                                    "--restarts", strategy, "--budget", args.budget, "--lambda-factor",
                                    args.lambda_factor, "--polish", args.polish, "--polish-hops", args.polish_hops])
                r.pop("best_angles", None)
                rows.append(r)
                print(f"{obj} n={n} {strategy}: success {r['success_probability']:.2f}, median evaluations "
                      f"{r['median_evaluations']} (1e-2: {r['median_evaluations_to_1e-2']})", file=sys.stderr, flush=True)
                c.save(args.out, {"seeds": args.seeds, "budget": args.budget, "lambda_factor": args.lambda_factor,
                                  "polish": args.polish, "polish_hops": args.polish_hops, "rows": rows})
    plot(rows, args.out.replace(".json", ".png"))


def plot(rows, name="s4.png"):
    plt = c.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    colors = {"none": "#d62728", "ipop": "#1f77b4", "bipop": "#2ca02c"}
    for row_ax, obj in zip(axes, OBJECTIVES):
        for strategy in STRATEGIES:
            sub = sorted((r for r in rows if r["objective"] == obj and r["restarts"] == strategy), key=lambda r: r["n"])
            if not sub:
                continue
            dims = [r["dimension"] for r in sub]
            label = "no restarts" if strategy == "none" else strategy.upper()
            loose = [r["median_evaluations_to_1e-2"] for r in sub]
            tight = [r["median_evaluations"] for r in sub]
            row_ax[0].plot([d for d, v in zip(dims, tight) if v], [v for v in tight if v], "o-", color=colors[strategy],
                           label=label + ": to 1e-10")
            row_ax[0].plot([d for d, v in zip(dims, loose) if v], [v for v in loose if v], "s--", color=colors[strategy],
                           alpha=0.6, label=label + ": to 1e-2")
            row_ax[1].plot(dims, [r["success_probability"] for r in sub], "o-", color=colors[strategy], label=label)
        row_ax[0].set_yscale("log")
        row_ax[0].set_ylabel("function calls (median over successful seeds)")
        row_ax[0].set_title(f"{obj}: calls to relative error 1e-2 / 1e-10")
        row_ax[1].set_ylim(-0.05, 1.05)
        row_ax[1].set_ylabel("success probability (relative error <= 1e-10)")
        row_ax[1].set_title(f"{obj}: success probability")
        for ax in row_ax:
            ax.set_xlabel("dimension 2(n - 1)")
            ax.grid(alpha=0.3)
            ax.set_xticks(range(4, 24, 2))
        row_ax[0].legend(fontsize=7)
        row_ax[1].legend(fontsize=8)
    extended = os.path.join(c.RESULTS, "s4_extended.json")
    if name == "s4.png" and os.path.exists(extended):
        ext = c.load("s4_extended.json")
        for row_ax, obj in zip(axes, OBJECTIVES):
            sub = sorted((r for r in ext["rows"] if r["objective"] == obj), key=lambda r: r["n"])
            if sub:
                row_ax[1].plot([r["dimension"] for r in sub], [r["success_probability"] for r in sub], "^:",
                               color="#2ca02c", label=f"BIPOP, budget {ext['budget']:.0e}")
                row_ax[1].legend(fontsize=8)
    polished = os.path.join(c.RESULTS, "s4_polish.json")
    if name == "s4.png" and os.path.exists(polished):
        pol = c.load("s4_polish.json")
        for row_ax, obj in zip(axes, OBJECTIVES):
            for strategy, style in (("bipop", "D-"), ("none", "x-")):
                sub = sorted((r for r in pol["rows"] if r["objective"] == obj and r["restarts"] == strategy),
                             key=lambda r: r["n"])
                if not sub:
                    continue
                label = ("BIPOP" if strategy == "bipop" else "one run") + f" + polish, budget {pol['budget']:.0e}"
                row_ax[1].plot([r["dimension"] for r in sub], [r["success_probability"] for r in sub], style,
                               color="k" if strategy == "bipop" else "0.5", label=label, lw=2 if strategy == "bipop" else 1)
                row_ax[0].plot([r["dimension"] for r in sub if r["median_evaluations"]],
                               [r["median_evaluations"] for r in sub if r["median_evaluations"]], style,
                               color="k" if strategy == "bipop" else "0.5", label=label + ": to 1e-10")
            row_ax[1].legend(fontsize=7)
            row_ax[0].legend(fontsize=6)
    budget = rows[0]["budget"] if rows else 0
    title = (f"SI Fig S4 reproduced: random blueprints, {rows[0]['seeds'] if rows else 0} seeds, "
             f"budget {budget:.0e} evaluations per seed with restarts")
    if name == "s4.png" and os.path.exists(polished):
        title += " (CMA-ES alone); with the Cartesian polish (black, grey) the default budget 1e6"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    c.save_figure(fig, name)


def table(rows):
    """The markdown tables of docs/optimizer.md: success probability and median calls per n,
    with the larger-budget BIPOP column from s4_extended.json when present."""
    ext_path = os.path.join(c.RESULTS, "s4_extended.json")
    ext = c.load("s4_extended.json") if os.path.exists(ext_path) else None
    ext_label = f"BIPOP {ext['budget']:.0e}" if ext else None
    budget = rows[0]["budget"] if rows else 0
    for obj in OBJECTIVES:
        print(f"\n{obj}:\n")
        head = f"| n | dim | success: no restarts | IPOP {budget:.0e} | BIPOP {budget:.0e} |"
        if ext:
            head += f" {ext_label} |"
        print(head + " calls to 1e-2 (none / IPOP / BIPOP) | calls to 1e-10 (none / IPOP / BIPOP) |")
        print("|---|---|---|---|---|" + ("---|" if ext else "") + "---|---|")
        for n in sorted({r["n"] for r in rows if r["objective"] == obj}):
            get = {r["restarts"]: r for r in rows if r["objective"] == obj and r["n"] == n}
            fmt = lambda v: "-" if v is None else f"{v:.0f}"  # noqa: E731
            succ = " | ".join(f"{get[s]['success_probability']:.2f}" if s in get else "-" for s in STRATEGIES)
            if ext:
                e = next((r for r in ext["rows"] if r["objective"] == obj and r["n"] == n), None)
                succ += " | " + (f"{e['success_probability']:.2f} (median {fmt(e['median_evaluations'])})" if e else "")
            loose = " / ".join(fmt(get[s]["median_evaluations_to_1e-2"]) if s in get else "-" for s in STRATEGIES)
            tight = " / ".join(fmt(get[s]["median_evaluations"]) if s in get else "-" for s in STRATEGIES)
            print(f"| {n} | {2 * (n - 1)} | {succ} | {loose} | {tight} |")


def relax_baseline(starts=100):
    """The polish alone from random blueprints (no CMA-ES), for the hard cases: success per
    start with and without the basin hopping. Writes docs/figures/opt/relax_starts.json."""
    c.ensure_built()
    rows = []
    for obj, n in (("sum-dist", 8), ("sum-dist", 9), ("sum-dist", 10), ("sum-dist", 11), ("second-moment", 10)):
        for hops in (0, 10):
            r = c.granevo_json(["bench", "relax", "--objective", obj, "--n", n, "--starts", starts, "--hops", hops])
            r.pop("runs", None)
            rows.append(r)
            print(f"{obj} n={n} hops {hops}: {r['success_per_start']:.2f} per start, "
                  f"{r['evaluations_per_start']:.0f} evaluations per start", file=sys.stderr, flush=True)
    c.save("relax_starts.json", {"starts": starts, "rows": rows})


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--relax-baseline":
        relax_baseline()
    elif len(sys.argv) > 1 and sys.argv[1] == "--table":
        table(c.load(sys.argv[2] if len(sys.argv) > 2 else "s4.json")["rows"])
    elif len(sys.argv) > 1 and sys.argv[1] == "--plot-only":
        name = sys.argv[2] if len(sys.argv) > 2 else "s4.json"
        plot(c.load(name)["rows"], name.replace(".json", ".png"))
    else:
        main()
