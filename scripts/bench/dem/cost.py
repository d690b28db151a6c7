#!/usr/bin/python3
"""Cost of one DEM triaxial evaluation: core-seconds for 200, 500 and 2000 triangle trimers
(full default protocol: pack, consolidate to 85 kPa, compress to 4 %) split by stage, the
cost per sphere-step, and granevo's overhead over LIGGGHTS' own loop time.

    /usr/bin/python3 scripts/bench/dem/cost.py [--sizes 200,500,2000] [--seeds 1]
        [--out scripts/bench/dem/results/cost.json]

Overhead = (wall time of the whole evaluation in the worker) / (sum of LIGGGHTS' "Loop time"
over every run command) - 1: what granevo adds (deck rendering, instance creation, the
runs' set-ups, servo updates between runs, output) to the time LIGGGHTS spends integrating;
split into LIGGGHTS' own set-up of each run command (run wall time - loop time) and
granevo's work between the run commands. Wall times suffer from other processes on a shared
machine; overhead_cpu = core-seconds of the evaluation / core-seconds inside LIGGGHTS' run
commands - 1 is the same figure in CPU time, which they disturb much less.
Runs one evaluation at a time under nice; results are cached in build/bench-cache/cost/.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import ROOT, provenance, load_cache, log, stats, triaxial  # noqa: E402

PROTOCOLS = {
    "full (to 4 %)": {},
    "full, rate 2/s": {"loading.strain_rate_per_s": 2.0},
    "fitness (--fitness)": {"fitness": True},
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="200,500,2000")
    ap.add_argument("--shape", default="tri")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "cost.json"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "cost")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    cache = load_cache(cache_path)
    report = {"provenance": provenance(), "benchmark": "dem cost per evaluation", "shape": a.shape, "rows": []}
    for pname, protocol in PROTOCOLS.items():
        for n in [int(x) for x in a.sizes.split(",")]:
            overrides = dict(protocol)
            fitness = overrides.pop("fitness", False)
            config = {"shape": a.shape, "particles": n, "set": overrides}
            if fitness:
                config["fitness"] = True
            runs = [triaxial(config, seed, work, cache, cache_path) for seed in range(1, a.seeds + 1)]
            ok = [r for r in runs if r.get("status") == "ok"]
            if not ok:
                log(f"{pname} N={n}: failed: {runs[0].get('message')}")
                continue
            stages = {}
            for r in ok:
                for s in r["stages"]:
                    stages.setdefault(s["name"], []).append(s["core_seconds"])
            wall = stats([r["wall_seconds"] for r in ok])["mean"]
            run_wall = stats([r.get("run_wall_seconds") for r in ok])["mean"]
            run_core = stats([r.get("run_core_seconds") for r in ok])["mean"]
            loop = stats([r.get("liggghts_loop_seconds") for r in ok])["mean"]
            core = stats([r["core_seconds"] for r in ok])["mean"]
            steps = stats([r["steps"] for r in ok])["mean"]
            row = {"protocol": pname, "clumps": n, "spheres": ok[0]["spheres"], "runs": len(ok),
                   "core_seconds": core, "wall_seconds": wall, "liggghts_loop_seconds": loop,
                   "overhead": wall / loop - 1 if loop else None,
                   "overhead_liggghts_run_setup": (run_wall - loop) / loop if loop and run_wall else None,
                   "overhead_granevo_between_runs": (wall - run_wall) / loop if loop and run_wall else None,
                   "overhead_cpu": core / run_core - 1 if run_core else None,
                   "steps": steps,
                   "microseconds_per_sphere_step": 1e6 * core / (steps * ok[0]["spheres"]),
                   "stages_core_seconds": {k: sum(v) / len(v) for k, v in stages.items()},
                   "youngs_modulus_Pa": stats([r["youngs_modulus_Pa"] for r in ok])["mean"],
                   "packing_fraction": stats([r["packing_fraction"] for r in ok])["mean"],
                   "timestep_s": ok[0]["timestep_s"]}
            report["rows"].append(row)
            log(json.dumps(row))
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"{'protocol':18s} {'clumps':>6s} {'core-s':>7s} {'insert':>7s} {'grow':>6s} {'consol':>7s} "
          f"{'shear':>7s} {'output':>6s} {'us/sph-step':>11s} {'overhead':>8s} {'(set-ups':>8s} {'between)':>8s} {'cpu ovh':>8s} {'E (MPa)':>8s}")
    for r in report["rows"]:
        s = r["stages_core_seconds"]
        print(f"{r['protocol']:18s} {r['clumps']:6d} {r['core_seconds']:7.1f} {s.get('insert', 0):7.2f} "
              f"{s.get('grow', 0):6.2f} {s.get('consolidate', 0):7.2f} {s.get('shear', 0):7.2f} "
              f"{s.get('output', 0):6.2f} {r['microseconds_per_sphere_step']:11.3f} "
              f"{100 * (r['overhead'] or 0):7.1f}% {100 * (r['overhead_liggghts_run_setup'] or 0):7.1f}% "
              f"{100 * (r['overhead_granevo_between_runs'] or 0):7.1f}% {100 * (r['overhead_cpu'] or 0):7.1f}% "
              f"{r['youngs_modulus_Pa'] / 1e6:8.1f}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
