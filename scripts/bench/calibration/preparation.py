#!/usr/bin/env python3
"""Benchmark: preparing granevo's packings to a measured initial packing fraction.

    /usr/bin/python3 scripts/bench/calibration/preparation.py                    # the YADE peer dataset
    /usr/bin/python3 scripts/bench/calibration/preparation.py --dataset DIR --seeds 4

Runs `granevo compare DATASET` twice with the same seeds, first with the stock preparation (packing
friction 0.1), then with --match-packing (the packing friction searched per experiment on probe seeds 1
and 2, docs/calibration.md "Sample preparation"), keeping every run folder; reads each run's packing
fraction, cost and steps from its result.json and writes, per experiment: the target (the dataset's
initial_packing_fraction), the phi reached by every run (seeds 3.. are not the probes' packings), the
packing friction it took, the probes, and the extra cost per run (the probes' core-seconds shared by the
runs of one evaluation, and as a fraction of a run's own cost). Also the two comparisons' errors (before /
after matching), the load average before and after, the commit, and a machine reference measured in the
same runs: LIGGGHTS microseconds per sphere-step of the compression runs.

Writes --json (default scripts/bench/calibration/results/preparation.json).
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def commit():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


def run_compare(granevo, dataset, out, seeds, factor, match, jobs):
    cmd = [granevo, "compare", dataset, "--out", out, "--seeds", str(seeds), "--measured-sample-factor", str(factor),
           "--jobs", str(jobs), "--keep-runs", "--no-plot"]
    if match:
        cmd.append("--match-packing")
    t0 = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit("granevo compare failed (%s)" % " ".join(cmd))
    return proc.stdout, wall


def runs_of(out):
    """Every compression run's result.json under OUT/runs (experiment -> list), and the probes'."""
    runs, probes = {}, {}
    for path in glob.glob(os.path.join(out, "runs", "*", "*", "seed_*", "result.json")):
        exp = path.split(os.sep)[-4]
        runs.setdefault(exp, []).append(json.load(open(path)))
    for path in glob.glob(os.path.join(out, "runs", "preparation", "*", "*", "result.json")):
        exp = path.split(os.sep)[-3]
        probes.setdefault(exp, []).append(json.load(open(path)))
    return runs, probes


def mean(v):
    return sum(v) / len(v) if v else float("nan")


def sd(v):
    if len(v) < 2:
        return float("nan")
    m = mean(v)
    return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", default=os.path.join(ROOT, "examples", "datasets", "yade_peer"))
    p.add_argument("--granevo", default=os.path.join(ROOT, "build", "bin", "granevo"))
    p.add_argument("--out", default="/tmp/granevo_bench_preparation")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--measured-sample-factor", type=float, default=0.5)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", default=os.path.join(ROOT, "scripts", "bench", "calibration", "results", "preparation.json"))
    a = p.parse_args()
    load_before = loadavg()
    results = {"commit": commit(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "dataset": os.path.relpath(a.dataset, ROOT),
               "seeds": a.seeds, "measured_sample_factor": a.measured_sample_factor, "load_average_before": load_before}
    outs = {}
    for label, match in (("stock", False), ("matched", True)):
        out = os.path.join(a.out, label)
        subprocess.run(["rm", "-rf", out])
        print("[preparation] granevo compare (%s)" % label, file=sys.stderr)
        stdout, wall = run_compare(a.granevo, a.dataset, out, a.seeds, a.measured_sample_factor, match, a.jobs)
        comparison = json.load(open(os.path.join(out, "comparison.json")))
        runs, probes = runs_of(out)
        outs[label] = dict(out=out, stdout=stdout, wall=wall, comparison=comparison, runs=runs, probes=probes)
    load_after = loadavg()

    # Machine reference: microseconds per sphere-step of every compression run (both passes).
    us = []
    for label in outs:
        for rs in outs[label]["runs"].values():
            for r in rs:
                if r.get("steps") and r.get("spheres"):
                    us.append(1e6 * r["core_seconds"] / (r["steps"] * r["spheres"]))
    experiments = []
    stock_prep = {e["id"]: e for e in outs["stock"]["comparison"]["preparation"]["experiments"]}
    for e in outs["matched"]["comparison"]["preparation"]["experiments"]:
        eid = e["id"]
        runs = outs["matched"]["runs"].get(eid, [])
        phis = [r["packing_fraction"] for r in runs if r.get("status") == "ok"]
        run_core = [r["core_seconds"] for r in runs if r.get("status") == "ok"]
        probe_core = e.get("probe_core_seconds") or 0.0
        stock = stock_prep.get(eid, {})
        achieved = mean(phis)
        experiments.append({
            "id": eid,
            "target": e.get("measured"),
            "stock_packing_fraction": stock.get("simulated_mean"),
            "achieved_mean": achieved,
            "achieved_sd": sd(phis),
            "achieved_per_run": e.get("simulated_per_run"),
            "abs_error": abs(achieved - e["measured"]) if e.get("measured") is not None else None,
            "within_0.005": abs(achieved - e["measured"]) <= 0.005 if e.get("measured") is not None else None,
            "packing_friction": e.get("packing_friction"),
            "status": e.get("status"),
            "message": e.get("message"),
            "probes": e.get("new_probes"),
            "probe_runs": len(outs["matched"]["probes"].get(eid, [])),
            "probe_core_seconds": probe_core,
            "run_core_seconds_mean": mean(run_core),
            "extra_core_seconds_per_run": probe_core / max(1, len(run_core)),
            "extra_cost_fraction_per_run": probe_core / max(1, len(run_core)) / mean(run_core) if run_core else None,
        })
    def summary(c):
        return {k: c.get(k) for k in ("stress_rmse_rel", "misfit", "preparation")} | {
            "experiments": [{k: x.get(k) for k in ("id", "stress_rmse_rel", "modulus_rel_error", "peak_rel_error",
                                                   "volumetric_rmse", "stress_bias_rel")} | {
                "beyond_noise": x["misfit"]["p_value"] < 0.01, "chi2": x["misfit"]["chi2"], "n_bins": x["misfit"]["n_bins"]}
                for x in c.get("experiments", [])]}
    results.update({
        "load_average_after": load_after,
        "machine_reference_us_per_sphere_step": {"mean": mean(us), "sd": sd(us), "n": len(us)},
        "wall_seconds": {k: outs[k]["wall"] for k in outs},
        "core_seconds": {k: outs[k]["comparison"].get("core_seconds") for k in outs},
        "experiments": experiments,
        "compare_stock": summary(outs["stock"]["comparison"]),
        "compare_matched": summary(outs["matched"]["comparison"]),
        "stdout_stock": outs["stock"]["stdout"],
        "stdout_matched": outs["matched"]["stdout"],
    })
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(results, f, indent=1)
        f.write("\n")
    print("| experiment | target | stock | achieved (mean +- sd) | packing friction | probes | extra core-s per run |")
    for x in experiments:
        print("| %s | %.4f | %.4f | %.4f +- %.4f | %.3f | %s | %.1f (%.0f %%) |" % (
            x["id"], x["target"], x["stock_packing_fraction"] or float("nan"), x["achieved_mean"], x["achieved_sd"],
            x["packing_friction"], x["probes"], x["extra_core_seconds_per_run"], 100 * (x["extra_cost_fraction_per_run"] or 0)))
    print("wrote", a.json)


if __name__ == "__main__":
    main()
