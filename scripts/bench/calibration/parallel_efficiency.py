#!/usr/bin/env python3
"""Parallel efficiency of a diagnosis on the run service: measured at P = 1..3 ranks on this
machine, and a schedule simulation to 64 ranks that replays the measured run times and the
batch structure of the same diagnosis.

Measured: one small engine diagnosis (the example dataset: 3 experiments of 64 triangle
trimers to 2 %; 2 fitting + 2 held-out seeds; candidates friction and rolling resistance, budget 3) run
  serially (--jobs 1), under `mpirun -np 2` (1 scheduling + 1 running rank) and
  `mpirun -np 3` (1 + 2). Efficiency E = T(serial) / (runners x T(P)); the busy fraction
  (sum of the runs' wall times / (runners x T)) separates scheduling losses from the
  slowdown of runs that share the machine's 2 cores (and other users' load).
Simulated: the serial run's ledger (runs.jsonl: every run's wall time, its batch and
  candidate) replayed on R = 1..63 running ranks: batches run one after another (each
  depends on the previous one's results), the runs of a batch are handed out to the first
  free rank with the measured per-run dispatch overhead, in submission order (the
  MpiScheduler's rule) and, as an alternative rule, longest predicted cost first (LPT on the
  cost model's `predicted_core_seconds`, recorded with every run). LPT was tried and not
  adopted: on 9 recorded diagnoses it gained nothing (the prediction correlates ~0.26 with a
  run's wall time within a batch: what varies is the packing, not the protocol).
  Two batch structures: as recorded (today's diagnose: one batch per minimiser round of one
  candidate) and stage-parallel (the k-th round of every candidate in one batch, as a staged
  diagnosis submits with simulate_batch). Efficiency = sum of run times / (R x makespan),
  overall and over the batches with at least as many runs as ranks.
Writes scripts/bench/calibration/results/parallel_efficiency.json (load before/after, commit,
the machine reference figure of `granevo bench machine`).

  /usr/bin/python3 scripts/bench/calibration/parallel_efficiency.py [--granevo build/bin/granevo]
"""
import argparse
import heapq
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import OrderedDict

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
MPIRUN = ["mpirun", "--allow-run-as-root", "--oversubscribe"]


def loadavg():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def commit():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


def diagnose(granevo, data, out, prefix, extra):
    cmd = prefix + [granevo, "diagnose", data, "--out", out, "--seeds", "2", "--validation-seeds", "2",
                    "--budget", "3", "--candidates", "friction,rolling_resistance",
                    "--measured-sample-factor", "0.25", "--no-plot", "--quiet"] + extra
    t0 = time.time()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.time() - t0
    runs = [json.loads(l) for l in open(os.path.join(out, "runs.jsonl")) if l.strip()]
    verdict = json.load(open(os.path.join(out, "diagnosis.json")))["verdict"]["statement"]
    return wall, runs, verdict


def makespan(runs, ranks, overhead, lpt):
    """runs: (wall seconds, predicted core seconds) in submission order."""
    order = sorted(runs, key=lambda r: -r[1]) if lpt and ranks > 1 else runs
    free = [0.0] * ranks
    heapq.heapify(free)
    end = 0.0
    for t, _ in order:
        start = heapq.heappop(free)
        finish = start + overhead + t
        end = max(end, finish)
        heapq.heappush(free, finish)
    return end


def simulate(batches, ranks, overhead, lpt):
    work = lambda b: sum(t for t, _ in b)
    total_work = sum(work(b) for b in batches)
    span = sum(makespan(b, ranks, overhead, lpt) for b in batches)
    full = [b for b in batches if len(b) >= ranks]
    full_work = sum(work(b) for b in full)
    full_span = sum(makespan(b, ranks, overhead, lpt) for b in full)
    return {"ranks": ranks, "makespan_s": span, "efficiency": total_work / (ranks * span) if span else None,
            "batches_with_more_runs_than_ranks": len(full),
            "efficiency_while_more_runs_than_ranks": full_work / (ranks * full_span) if full_span else None,
            "share_of_work_in_those_batches": full_work / total_work if total_work else None}


def run_times(r):
    """A run's (wall seconds, predicted core seconds); without a prediction (an old ledger) the
    LPT replay falls back to submission order for it."""
    return (r["wall_seconds"], r.get("predicted_core_seconds", 0.0))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--granevo", default=os.path.join(ROOT, "build", "bin", "granevo"))
    ap.add_argument("--out", default=os.path.join(HERE, "results", "parallel_efficiency.json"))
    ap.add_argument("--ledger", help="only simulate: replay this runs.jsonl (e.g. of a real diagnosis)")
    args = ap.parse_args()

    load_before = loadavg()
    machine = json.loads(subprocess.check_output([args.granevo, "bench", "machine", "--json", "--refresh"], text=True))
    measured, verdicts, reference_runs = [], {}, None
    work = tempfile.mkdtemp(prefix="granevo_pe_")
    if args.ledger:
        reference_runs = [json.loads(l) for l in open(args.ledger) if l.strip()]
    else:
        data = os.path.join(ROOT, "examples", "datasets", "trimer_hidden_friction")
        for label, prefix, extra, runners in (("serial", [], ["--jobs", "1"], 1),
                                              ("mpirun -np 2", MPIRUN + ["-np", "2"], [], 1),
                                              ("mpirun -np 3", MPIRUN + ["-np", "3"], [], 2)):
            out = os.path.join(work, label.replace(" ", "_"))
            la = loadavg()
            wall, runs, verdict = diagnose(args.granevo, data, out, prefix, extra)
            busy = sum(r["wall_seconds"] for r in runs)
            measured.append({"configuration": label, "running_ranks": runners, "wall_seconds": wall,
                             "runs": len(runs), "run_wall_seconds_sum": busy,
                             "run_core_seconds_sum": sum(r["core_seconds"] for r in runs),
                             "busy_fraction": busy / (runners * wall), "load_at_start": la})
            verdicts[label] = verdict
            if label == "serial":
                reference_runs = runs
        t1 = measured[0]["wall_seconds"]
        for m in measured:
            m["efficiency"] = t1 / (m["running_ranks"] * m["wall_seconds"])
            m["speedup"] = t1 / m["wall_seconds"]

    # The dispatch overhead per run in the serial run: wall time between runs not spent in them.
    runs = reference_runs
    order = sorted(runs, key=lambda r: (r["session"], r["finished_s"]))
    span = order[-1]["finished_s"] - (order[0]["finished_s"] - order[0]["wall_seconds"])
    gap = max(0.0, (span - sum(r["wall_seconds"] for r in runs)) / len(runs))
    recorded = OrderedDict()
    for r in order:
        recorded.setdefault((r["session"], r["batch"]), []).append(run_times(r))
    # Stage-parallel: candidates side by side, the k-th batch of every candidate together.
    rounds = {}  # candidate -> its batches in order
    for r in order:
        rounds.setdefault(r.get("candidate", ""), OrderedDict()).setdefault((r["session"], r["batch"]), None)
    staged = OrderedDict()
    for r in order:
        c = r.get("candidate", "")
        k = list(rounds[c]).index((r["session"], r["batch"]))
        staged.setdefault(("base", k) if not c else ("candidates", k), []).append(run_times(r))
    # A plan at the size of issue 11 (ASSUMED structure, not a recorded run): 12 experiments x
    # 4 seeds = 48 runs per model evaluation; base + held-out base; screening of 8 candidates at
    # 2 values in one batch; 3 refinement rounds of 3 survivors; held-out validation of 3
    # finalists. Run times drawn (fixed seed) from the measured ones.
    import random
    rng = random.Random(11)
    times = [run_times(r) for r in runs]
    plan = [96, 8 * 2 * 48, 3 * 48, 3 * 48, 3 * 48, 3 * 48]
    structures = {"as recorded": list(recorded.values()), "stage-parallel": list(staged.values()),
                  "issue-11 plan (assumed, 12 experiments x 4 seeds)": [[rng.choice(times) for _ in range(n)] for n in plan]}
    simulated = {}
    for name, batches in structures.items():
        simulated[name] = {"batches": len(batches), "runs_per_batch": [len(b) for b in batches],
                           "ranks": [simulate(batches, R, gap, False) for R in (1, 2, 4, 8, 16, 32, 63)],
                           "ranks_longest_predicted_first": [simulate(batches, R, gap, True) for R in (1, 2, 4, 8, 16, 32, 63)]}
    result = {"benchmark": "parallel efficiency of a diagnosis on the run service",
              "provenance": {"commit": commit(), "load_before": load_before, "load_after": loadavg(),
                             "machine_reference": machine, "cores": os.cpu_count(),
                             "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
              "measured": measured, "verdicts": verdicts,
              "replayed_runs": len(runs), "dispatch_overhead_s": gap,
              "run_wall_seconds": {"mean": sum(r["wall_seconds"] for r in runs) / len(runs),
                                   "min": min(r["wall_seconds"] for r in runs), "max": max(r["wall_seconds"] for r in runs)},
              "simulated": simulated,
              "goal": "efficiency >= 85 % while there are more runs than ranks",
              "dispatch_rule": "ranks: submission order (the scheduler's rule); ranks_longest_predicted_first: LPT on the predicted core seconds, an alternative tried and not adopted"}
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    for m in measured:
        print(f"{m['configuration']:>14}: {m['wall_seconds']:7.1f} s wall, speedup {m['speedup']:.2f}, efficiency "
              f"{100 * m['efficiency']:.0f} %, busy {100 * m['busy_fraction']:.0f} %")
    for name, s in simulated.items():
        for key, rule in (("ranks", "in submission order"), ("ranks_longest_predicted_first", "longest predicted first")):
            line = ", ".join(f"R={x['ranks']}: {100 * x['efficiency']:.0f} %"
                             + (f" ({100 * x['efficiency_while_more_runs_than_ranks']:.0f} %)" if x['efficiency_while_more_runs_than_ranks'] else "")
                             for x in s[key])
            print(f"simulated, {name} ({s['batches']} batches), {rule}: {line}")
    print("wrote", args.out)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
