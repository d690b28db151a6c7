#!/usr/bin/python3
"""Standard functions (sphere, ellipsoid with condition 1e6, Rosenbrock) at N = 10 and 20:
evaluations to f <= 1e-10 from x0 uniform in [0,1]^N, sigma0 0.3, default lambda, 11 seeds,
for granevo's full, active and rank-mu CMA-ES and pagmo2's cmaes on the same starts, next to
the reference medians of ../shared/docs/anchors.md. Writes docs/figures/opt/functions.json
and functions.png.
    /usr/bin/python3 scripts/bench/opt/functions.py [--seeds 11]
"""
import argparse
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

# anchors.md: median evaluations to 1e-10 (purecma, libcmaes default, libcmaes active).
REFERENCE = {
    (10, "sphere"): (1670, 1600, 1480),
    (10, "ellipsoid"): (6180, 5920, 4550),
    (10, "rosenbrock"): (5865, 5570, 5230),
    (20, "sphere"): (3096, 2904, 2940),
    (20, "ellipsoid"): (19332, 18336, 12972),
    (20, "rosenbrock"): (20040, 19908, 16692),
}
FUNCTIONS = ["sphere", "ellipsoid", "rosenbrock"]
VARIANTS = ["full", "active", "rank-mu"]


def pagmo_tool():
    """Builds scripts/bench/opt/pagmo_cmaes.cpp against Debian's libpagmo-dev (installing it
    if missing) into build/bench-pagmo. pagmo stays out of granevo's own build."""
    if subprocess.run(["dpkg-query", "-W", "-f=${Status}", "libpagmo-dev"], capture_output=True, text=True).stdout.find(
            "install ok installed") < 0:
        sudo = [] if os.geteuid() == 0 else ["sudo"]
        subprocess.run(sudo + ["apt-get", "update"], check=True)
        subprocess.run(sudo + ["apt-get", "install", "-y", "--no-install-recommends", "libpagmo-dev"], check=True)
    build = os.path.join(c.ROOT, "build", "bench-pagmo")
    subprocess.run(["cmake", "-S", os.path.join(c.ROOT, "scripts", "bench", "opt", "pagmo"), "-B", build,
                    "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", build], check=True, stdout=subprocess.DEVNULL)
    return os.path.join(build, "pagmo_cmaes")


def run_pagmo(tool, function, dim, seeds):
    import json
    cmd = ["nice", "-n", "10", tool, "--function", function, "--dim", str(dim), "--seeds", str(seeds)]
    print("  $ " + " ".join(cmd[3:]), file=sys.stderr, flush=True)
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=11)
    args = ap.parse_args()
    c.ensure_built()
    tool = pagmo_tool()
    rows = []
    for dim in (10, 20):
        for fn in FUNCTIONS:
            row = {"dim": dim, "function": fn,
                   "reference": dict(zip(["purecma", "libcmaes default", "libcmaes active"], REFERENCE[(dim, fn)]))}
            for v in VARIANTS:
                row[v] = c.granevo_json(["bench", "functions", "--function", fn, "--dim", dim, "--seeds", args.seeds,
                                         "--variant", v])
            row["ipop"] = c.granevo_json(["bench", "functions", "--function", fn, "--dim", dim, "--seeds", args.seeds,
                                          "--restarts", "ipop"])
            row["pagmo"] = run_pagmo(tool, fn, dim, args.seeds)
            starts_granevo = [r["x0_first"] for r in row["full"]["runs"]]
            assert starts_granevo == row["pagmo"]["x0_first"], "pagmo and granevo must start from the same points"
            for k in VARIANTS + ["ipop"]:
                for r in row[k]["runs"]:
                    r.pop("x0_first", None)
            rows.append(row)
            med = {k: row[k]["median_evaluations"] for k in VARIANTS + ["ipop", "pagmo"]}
            print(f"N={dim} {fn}: {med} reference {row['reference']}", file=sys.stderr)
    c.save("functions.json", {"seeds": args.seeds, "target": 1e-10, "sigma0": 0.3,
                              "start": "x0 uniform in [0,1]^N, the same for granevo and pagmo2", "rows": rows})
    plot(rows)


def plot(rows):
    plt = c.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    series = [("purecma", lambda r: r["reference"]["purecma"], "#bbbbbb"),
              ("libcmaes default", lambda r: r["reference"]["libcmaes default"], "#888888"),
              ("libcmaes active", lambda r: r["reference"]["libcmaes active"], "#555555"),
              ("pagmo2 cmaes", lambda r: r["pagmo"]["median_evaluations"], "#d62728"),
              ("granevo full", lambda r: r["full"]["median_evaluations"], "#1f77b4"),
              ("granevo active", lambda r: r["active"]["median_evaluations"], "#2ca02c"),
              ("granevo rank-mu", lambda r: r["rank-mu"]["median_evaluations"], "#ff7f0e")]
    width = 0.8 / len(series)
    for ax, dim in zip(axes, (10, 20)):
        sub = [r for r in rows if r["dim"] == dim]
        for k, (label, get, color) in enumerate(series):
            xs = [i + (k - len(series) / 2 + 0.5) * width for i in range(len(sub))]
            ys = [get(r) or 0 for r in sub]
            ax.bar(xs, ys, width, label=label, color=color)
        ax.set_xticks(range(len(sub)))
        ax.set_xticklabels([r["function"] for r in sub])
        ax.set_yscale("log")
        ax.set_title(f"N = {dim}: median evaluations to f <= 1e-10")
        ax.grid(axis="y", which="both", alpha=0.3)
    axes[0].set_ylabel("evaluations (median of seeds)")
    axes[1].legend(fontsize=8, loc="upper left")
    c.save_figure(fig, "functions.png")


def table(rows):
    """The markdown table of docs/optimizer.md."""
    def cell(r):
        if r["median_evaluations"] is None:
            return "-"
        s = f"{r['median_evaluations']:.0f} [{r['min_evaluations']:.0f}-{r['max_evaluations']:.0f}]"
        return s + (f" ({r['successes']}/{r['seeds']})" if r["successes"] < r["seeds"] else "")
    print("| N | function | purecma | libcmaes default | libcmaes active | pagmo2 cmaes | granevo full | granevo active "
          "| granevo rank-mu | granevo full + IPOP |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ref = r["reference"]
        print(f"| {r['dim']} | {r['function']} | {ref['purecma']} | {ref['libcmaes default']} | {ref['libcmaes active']} | "
              + " | ".join(cell(r[k]) for k in ("pagmo", "full", "active", "rank-mu", "ipop")) + " |")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--plot-only":
        plot(c.load("functions.json")["rows"])
    elif len(sys.argv) > 1 and sys.argv[1] == "--table":
        table(c.load("functions.json")["rows"])
    else:
        main()
