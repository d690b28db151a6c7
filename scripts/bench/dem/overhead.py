#!/usr/bin/python3
"""granevo's overhead over LIGGGHTS' own loop time, one worker per evaluation (before worker
reuse, `--fresh-worker`) and one long-lived worker for all of them (after, the default), for
the full test and the fitness protocol at 200, 500 and 2000 triangle trimers.

    /usr/bin/python3 scripts/bench/dem/overhead.py [--sizes 200,500,2000] [--seeds 3]
        [--seeds-2000 2] [--out scripts/bench/dem/results/overhead.json]

Each cell is one `granevo triaxial --seeds K` process (seeds 1..K, common random numbers) run
to completion, niced, one at a time, fresh and reused alternating which goes first. Figures:

    overhead (wall)   wall time of the whole granevo process / sum of LIGGGHTS' "Loop time"
                      over every run command of every seed's log - 1: everything that is not
                      LIGGGHTS integrating (process and worker starts, library load, instance
                      creation, deck set-up, the runs' set-ups, granevo's servo loop, output)
    overhead (CPU)    CPU time of the process tree (getrusage of the children) / sum of the
                      CPU time inside LIGGGHTS' run commands (run_core_seconds) - 1
    per evaluation    the same for seeds 2..K only, from each seed's result.json (wall_seconds
                      the caller waited, core_seconds of the worker for that job): the cost a
                      campaign pays per evaluation once its worker is running

The machine figure (dem_runs.machine_figure) is measured before and after.
"""
import argparse
import json
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import (GRANEVO, ROOT, log, loadavg, loop_seconds, machine_figure, print_machine_figures,  # noqa: E402
                      provenance, timed, write_report)

PROTOCOLS = {"full (to 4 %)": [], "fitness (--fitness)": ["--fitness"]}
MODES = {"fresh worker (before)": ["--fresh-worker"], "reused worker (after)": []}


def run_cell(n, seeds, proto_args, mode_args, out):
    shutil.rmtree(out, ignore_errors=True)
    cmd = ["nice", "-n", "10", GRANEVO, "triaxial", "--shape", "tri", "--particles", str(n), "--seeds", str(seeds),
           "--json", "--no-plot", "--out", out] + proto_args + mode_args
    wall, cpu, rc = timed(cmd, out + ".log")
    per = []
    for s in range(1, seeds + 1):
        d = os.path.join(out, f"seed_{s}") if seeds > 1 else out
        with open(os.path.join(d, "result.json")) as f:
            r = json.load(f)
        per.append({"seed": s, "status": r.get("status"), "wall_s": r.get("wall_seconds"), "core_s": r.get("core_seconds"),
                    "run_core_s": r.get("run_core_seconds"), "loop_s": loop_seconds(os.path.join(d, "log")),
                    "worker_run": r.get("worker_run"), "worker_start_core_s": r.get("worker_start_core_seconds"),
                    "modulus_MPa": (r.get("youngs_modulus_Pa") or 0) / 1e6})
    loop = sum(x["loop_s"] or 0 for x in per)
    run_core = sum(x["run_core_s"] or 0 for x in per)
    later = per[1:]
    cell = {"clumps": n, "seeds": seeds, "rc": rc, "wall_s": wall, "cpu_s": cpu, "loop_s": loop,
            "run_core_s": run_core, "overhead_wall": wall / loop - 1 if loop else None,
            "overhead_cpu": cpu / run_core - 1 if run_core else None, "per_seed": per}
    if later:
        lw, ll = sum(x["wall_s"] for x in later), sum(x["loop_s"] for x in later)
        lc, lr = sum(x["core_s"] for x in later), sum(x["run_core_s"] for x in later)
        cell["per_evaluation_overhead_wall"] = lw / ll - 1
        cell["per_evaluation_overhead_cpu"] = lc / lr - 1
    return cell


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="200,500,2000")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seeds-2000", type=int, default=2, help="seeds at 2000 clumps and more")
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "overhead.json"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "overhead")
    os.makedirs(work, exist_ok=True)
    report = {"provenance": provenance(), "benchmark": "granevo overhead over LIGGGHTS loop time, fresh vs reused worker",
              "machine_figure_before": machine_figure(work), "rows": []}
    flip = False
    for n in [int(s) for s in a.sizes.split(",")]:
        seeds = a.seeds_2000 if n >= 2000 else a.seeds
        for pname, pargs in PROTOCOLS.items():
            modes = list(MODES.items())
            if flip:
                modes.reverse()
            flip = not flip
            for mname, margs in modes:
                log(f"N={n} {pname} {mname} ...")
                cell = run_cell(n, seeds, pargs, margs, os.path.join(work, f"N{n}_{'fit' if pargs else 'full'}_{'fresh' if margs else 'reuse'}"))
                cell.update({"protocol": pname, "mode": mname, "loadavg_after": loadavg()})
                report["rows"].append(cell)
                log(f"  overhead wall {100 * cell['overhead_wall']:.1f} %, cpu {100 * cell['overhead_cpu']:.1f} %")
                write_report(a.out, report, partial=True)
    report["machine_figure_after"] = machine_figure(work)
    write_report(a.out, report)
    print(f"{'protocol':20s} {'clumps':>6s} {'mode':24s} {'seeds':>5s} {'wall s':>7s} {'loop s':>7s} {'ovh wall':>8s} "
          f"{'ovh cpu':>8s} {'per eval wall':>13s} {'per eval cpu':>12s}")
    for r in report["rows"]:
        pe = r.get("per_evaluation_overhead_wall")
        pc = r.get("per_evaluation_overhead_cpu")
        print(f"{r['protocol']:20s} {r['clumps']:6d} {r['mode']:24s} {r['seeds']:5d} {r['wall_s']:7.1f} {r['loop_s']:7.1f} "
              f"{100 * r['overhead_wall']:7.1f}% {100 * r['overhead_cpu']:7.1f}% "
              f"{(100 * pe if pe is not None else float('nan')):12.1f}% {(100 * pc if pc is not None else float('nan')):11.1f}%")
    print_machine_figures(report)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
