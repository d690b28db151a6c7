#!/usr/bin/env python3
"""Accuracy of the run plan's cost model against real engine runs.

A dataset of 12 experiments (sphere, dimer, straight trimer, triangle trimer x 40/85/170 kPa,
100/200/300 clumps (spheres and rods 200-300: 100 make too narrow a sample), 1/2/4 % strain; the measured curves are placeholders: only the runs
matter) is compared twice into one folder, as two stages of a plan:
  stage 1: `granevo compare --seeds 2 --seed 1`: 24 runs, predicted before any run finished
           (this machine's figures of `granevo bench machine` and the prior consolidation time);
  stage 2: `granevo compare --seeds 2 --seed 3`: 24 new runs, predicted with what stage 1 taught
           the model (consolidation time per shape and pressure, core-time correction).
Every run's prediction at submission (`predicted_core_seconds`) and its measured core time are
in OUT/runs.jsonl. Writes scripts/bench/runs/results/cost_model.json: per stage, predicted and
measured core-hours and the error (goal: within 30 % per stage), per run, the machine figures,
the load before and after, the commit.

  /usr/bin/python3 scripts/bench/runs/cost_model.py [--granevo build/bin/granevo] [--jobs 2]
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))

R = 0.0025
SHAPES = {
    "sphere": [[0, 0, 0]],
    "dimer": [[0, 0, 0], [0, 0, 2 * R]],
    "rod3": [[0, 0, 0], [0, 0, 2 * R], [0, 0, 4 * R]],
    "tri": [[0, 0, 0], [2 * R, 0, 0], [R, R * math.sqrt(3), 0]],
}


def loadavg():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def commit():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


def write_dataset(folder):
    os.makedirs(folder, exist_ok=True)
    experiments = []
    pressures = [40e3, 85e3, 170e3]
    counts = [100, 200, 300]
    strains = [0.01, 0.02, 0.04]
    i = 0
    for s, (name, centers) in enumerate(SHAPES.items()):
        for k, p in enumerate(pressures):
            n, eps_max = counts[(s + k) % 3], strains[(2 * s + k) % 3]
            if name in ("sphere", "rod3"):  # 100 make too narrow a sample (plates, particle lengths)
                n = max(n, 200)
            eid = f"{name}_p{int(p / 1000):03d}k"
            rows = ["axial_strain,axial_stress_Pa,volumetric_strain"]
            for j in range(21):
                e = eps_max * j / 20
                rows.append(f"{e:.6g},{p + 1.2 * p * math.tanh(e / 0.004):.6g},{0.3 * e:.6g}")
            with open(os.path.join(folder, eid + ".csv"), "w") as f:
                f.write("\n".join(rows) + "\n")
            experiments.append({"id": eid, "shape": {"sphere_radius_m": R, "centers_m": centers},
                                "confining_pressure_Pa": p, "n_particles": n, "strain_rate_per_s": 1.0,
                                "file": eid + ".csv", "stress_uncertainty_Pa": 500})
            i += 1
    with open(os.path.join(folder, "manifest.json"), "w") as f:
        json.dump({"name": "cost-model-12", "units": "SI", "experiments": experiments,
                   "description": "placeholder curves: the cost benchmark only needs the runs"}, f, indent=1)
    return experiments


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--granevo", default=os.path.join(ROOT, "build", "bin", "granevo"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=os.path.join(HERE, "results", "cost_model.json"))
    ap.add_argument("--keep", help="keep the work folder here")
    args = ap.parse_args()

    work = args.keep or tempfile.mkdtemp(prefix="granevo_cost_")
    data, out = os.path.join(work, "data"), os.path.join(work, "out")
    shutil.rmtree(out, ignore_errors=True)
    experiments = write_dataset(data)
    load_before = loadavg()
    machine = json.loads(subprocess.check_output([args.granevo, "bench", "machine", "--json", "--refresh"], text=True))
    stages = []
    for stage, seed in ((1, 1), (2, 3)):
        t0 = time.time()
        subprocess.run([args.granevo, "compare", data, "--out", out, "--seeds", "2", "--seed", str(seed),
                        "--jobs", str(args.jobs), "--no-plot", "--quiet"], check=False)
        stages.append({"stage": stage, "seeds": [seed, seed + 1], "wall_seconds": time.time() - t0})
    load_after = loadavg()

    runs = [json.loads(line) for line in open(os.path.join(out, "runs.jsonl")) if line.strip()]
    rows = []
    for r in runs:
        spec = r["spec"]
        v = r.get("value") or {}
        rows.append({"label": r["label"], "session": r["session"], "ok": r["ok"],
                     "clumps": spec["protocol"]["particles"]["count"],
                     "spheres_per_clump": len(spec["particle"]["centers"]),
                     "confining_pressure_Pa": spec["protocol"]["loading"]["confining_pressure_Pa"],
                     "final_strain": spec["protocol"]["loading"]["final_strain"],
                     "predicted_core_seconds": r.get("predicted_core_seconds", 0.0),
                     "core_seconds": r["core_seconds"],
                     "stage_steps": {s["name"]: s["steps"] for s in v.get("stages", [])},
                     "timestep_s": v.get("timestep_s")})
    for st in stages:
        mine = [x for x in rows if x["session"] == st["stage"]]
        pred = sum(x["predicted_core_seconds"] for x in mine)
        meas = sum(x["core_seconds"] for x in mine)
        errs = [x["predicted_core_seconds"] / x["core_seconds"] - 1 for x in mine if x["core_seconds"] > 0]
        st.update({"runs": len(mine), "predicted_core_hours": pred / 3600, "measured_core_hours": meas / 3600,
                   "error": pred / meas - 1 if meas > 0 else None,
                   "per_run_error_rms": math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None,
                   "per_run_error_max": max((abs(e) for e in errs), default=None)})
    consolidation = [x["stage_steps"].get("consolidate", 0) * (x["timestep_s"] or 0) for x in rows if x["ok"]]
    result = {"benchmark": "cost model of the run plan: predicted vs measured core time",
              "provenance": {"commit": commit(), "load_before": load_before, "load_after": load_after,
                             "machine_reference": machine, "jobs": args.jobs,
                             "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
              "experiments": experiments, "stages": stages, "runs": rows,
              "consolidation_time_s": {"mean": sum(consolidation) / len(consolidation) if consolidation else None,
                                       "min": min(consolidation, default=None), "max": max(consolidation, default=None)},
              "goal": "each stage's predicted core time within 30 % of the measured"}
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    for st in stages:
        print(f"stage {st['stage']}: {st['runs']} runs, predicted {st['predicted_core_hours']:.4f} core-h, "
              f"measured {st['measured_core_hours']:.4f} core-h, error {100 * st['error']:+.1f} %, "
              f"per-run RMS {100 * st['per_run_error_rms']:.1f} %")
    print("wrote", args.out)
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
