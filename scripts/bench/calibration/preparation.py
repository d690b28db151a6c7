#!/usr/bin/env python3
"""Benchmark: preparing granevo's packings to a measured initial packing fraction.

    /usr/bin/python3 scripts/bench/calibration/preparation.py                    # the YADE peer dataset
    /usr/bin/python3 scripts/bench/calibration/preparation.py --dataset DIR --seeds 4
    # issue 13's accuracy table: the phi reached on 12 fresh seeds (3..14) per experiment, the
    # curves cut at 0.2 % strain (phi is the state at the start of shear), YADE's looser targets:
    /usr/bin/python3 scripts/bench/calibration/preparation.py --seeds 14 --strain-limit 0.002 \
        --max-packing-friction 0.6 --skip-stock --json scripts/bench/calibration/results/preparation_accuracy.json

Runs `granevo compare DATASET` twice with the same seeds, first with the stock preparation (packing
friction 0.1), then with --match-packing (the packing friction searched per experiment on probe seeds 1
and 2, docs/calibration.md "Sample preparation"), keeping every run folder; reads each run's packing
fraction, cost and steps from its result.json and writes, per experiment: the target (the dataset's
initial_packing_fraction), the phi reached by every run and by the fresh runs alone (seeds 3..: seeds
1 and 2 are the probes' own packings, so their phi is not an independent check), with the fresh
runs' standard error and whether the target lies within 0.005 of their mean (and of its 2-sigma
interval), the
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


def run_compare(granevo, dataset, out, seeds, factor, match, jobs, model=None):
    cmd = [granevo, "compare", dataset, "--out", out, "--seeds", str(seeds), "--measured-sample-factor", str(factor),
           "--jobs", str(jobs), "--keep-runs", "--no-plot"]
    if model:
        cmd += ["--model", model]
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


def cut_dataset(dataset, out, strain_limit):
    """A copy of DATASET whose curves stop at STRAIN_LIMIT (the manifest unchanged): the initial
    packing fraction is the state at the start of shear, so the rest of the curve only costs."""
    os.makedirs(out, exist_ok=True)
    manifest = json.load(open(os.path.join(dataset, "manifest.json")))
    for e in manifest["experiments"]:
        with open(os.path.join(dataset, e["file"])) as f:
            lines = f.read().splitlines()
        kept = [lines[0]] + [l for l in lines[1:] if l.strip() and float(l.split(",")[0]) <= strain_limit + 1e-12]
        with open(os.path.join(out, e["file"]), "w") as f:
            f.write("\n".join(kept) + "\n")
    manifest["description"] = manifest.get("description", "") + " (cut at %g axial strain by preparation.py)" % strain_limit
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    return out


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
    p.add_argument("--strain-limit", type=float, default=None,
                   help="cut the dataset's curves at this axial strain (the preparation only needs the start)")
    p.add_argument("--max-packing-friction", type=float, default=None,
                   help="model.preparation.max_packing_friction (the default range ends at the grains' friction)")
    p.add_argument("--skip-stock", action="store_true", help="run only the matched comparison")
    p.add_argument("--json", default=os.path.join(ROOT, "scripts", "bench", "calibration", "results", "preparation.json"))
    a = p.parse_args()
    load_before = loadavg()
    results = {"commit": commit(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "dataset": os.path.relpath(a.dataset, ROOT),
               "seeds": a.seeds, "measured_sample_factor": a.measured_sample_factor, "load_average_before": load_before}
    dataset = a.dataset
    if a.strain_limit is not None:
        dataset = cut_dataset(a.dataset, os.path.join(a.out, "dataset"), a.strain_limit)
        results["strain_limit"] = a.strain_limit
    model = None
    if a.max_packing_friction is not None:
        model = os.path.join(a.out, "model.json")
        os.makedirs(a.out, exist_ok=True)
        with open(model, "w") as f:
            json.dump({"preparation": {"max_packing_friction": a.max_packing_friction}}, f)
        results["max_packing_friction"] = a.max_packing_friction
    outs = {}
    for label, match in (("stock", False), ("matched", True)):
        if label == "stock" and a.skip_stock:
            continue
        out = os.path.join(a.out, label)
        subprocess.run(["rm", "-rf", out])
        print("[preparation] granevo compare (%s)" % label, file=sys.stderr)
        stdout, wall = run_compare(a.granevo, dataset, out, a.seeds, a.measured_sample_factor, match, a.jobs, model)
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
    stock_prep = {e["id"]: e for e in outs["stock"]["comparison"]["preparation"]["experiments"]} if "stock" in outs else {}
    for e in outs["matched"]["comparison"]["preparation"]["experiments"]:
        eid = e["id"]
        runs = outs["matched"]["runs"].get(eid, [])
        phis = [r["packing_fraction"] for r in runs if r.get("status") == "ok"]
        # Seeds 1 and 2 are the probes' packings; the others are independent draws at the friction found.
        probe_seeds = {r.get("seed") for r in outs["matched"]["probes"].get(eid, [])}
        fresh = [r["packing_fraction"] for r in runs if r.get("status") == "ok" and r.get("seed") not in probe_seeds]
        fresh_mean, fresh_se = mean(fresh), sd(fresh) / math.sqrt(len(fresh)) if len(fresh) >= 2 else float("nan")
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
            "fresh_runs": len(fresh),
            "fresh_mean": fresh_mean,
            "fresh_se": fresh_se,
            "fresh_error": fresh_mean - e["measured"] if fresh and e.get("measured") is not None else None,
            "fresh_within_0.005": abs(fresh_mean - e["measured"]) <= 0.005 if fresh and e.get("measured") is not None else None,
            "fresh_2se_interval_within_0.005": (abs(fresh_mean - e["measured"]) + 2 * fresh_se <= 0.005)
            if len(fresh) >= 2 and e.get("measured") is not None else None,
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
        "compare_stock": summary(outs["stock"]["comparison"]) if "stock" in outs else None,
        "compare_matched": summary(outs["matched"]["comparison"]),
        "stdout_stock": outs["stock"]["stdout"] if "stock" in outs else None,
        "stdout_matched": outs["matched"]["stdout"],
    })
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(results, f, indent=1)
        f.write("\n")
    print("| experiment | target | stock | achieved, all runs (mean +- sd) | fresh seeds: mean +- se (n) | error | packing friction "
          "| probes | extra core-s per run |")
    for x in experiments:
        print("| %s | %.4f | %.4f | %.4f +- %.4f | %.4f +- %.4f (%d) | %+.4f | %.3f | %s | %.1f (%.0f %%) |" % (
            x["id"], x["target"], x["stock_packing_fraction"] or float("nan"), x["achieved_mean"], x["achieved_sd"],
            x["fresh_mean"], x["fresh_se"], x["fresh_runs"], x["fresh_error"] if x["fresh_error"] is not None else float("nan"),
            x["packing_friction"] or float("nan"), x["probes"], x["extra_core_seconds_per_run"],
            100 * (x["extra_cost_fraction_per_run"] or 0)))
    print("wrote", a.json)


if __name__ == "__main__":
    main()
