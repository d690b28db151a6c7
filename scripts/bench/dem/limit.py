#!/usr/bin/python3
"""Know the limit: granevo's shear stage against LIGGGHTS itself, per sphere-step, at the same
spheres, contacts per sphere, time step and contact law (reference.py's decks).

    /usr/bin/python3 scripts/bench/dem/limit.py [--sizes 200,2000] [--steps 4000]
        [--granevo-runs N=DIR,...] [--out scripts/bench/dem/results/limit.json]

For every size: one granevo test of triangle trimers (default protocol, seed 1, to 4 %; or an
existing run folder given with --granevo-runs, e.g. peer_speed.py's), then the three reference
decks built from that run's deck and result.json, run by the `liggghts` executable:

    spheres   periodic box, the clumps' spheres as single spheres (no multisphere)
    clumps    periodic box, the clumps (fix multisphere)
    walls     the clumps in granevo's cell: 12 lateral plates + 2 platens, 14 static meshes

each grown to granevo's measured confining pressure and timed over --steps steps at the grains'
friction. granevo's figure is its shear stage (result.json stages: core-seconds / (steps x
spheres), the one set-up and the settle included). Printed and written: us per sphere-step
(CPU) of each, contacts per sphere, and the ratios shear / clumps (the issue's goal: <= 1.3),
shear / walls, clumps / spheres (the multisphere's cost) and walls / clumps (the meshes'). One
process at a time, niced; the machine figure (dem_runs.machine_figure) before and after.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference  # noqa: E402
from dem_runs import (ROOT, load_cache, loadavg, log, machine_figure, print_machine_figures,  # noqa: E402
                      provenance, triaxial, write_report)

KINDS = ("spheres", "clumps", "walls")


def granevo_run(n, work):
    """granevo's full default test at n clumps, seed 1 (cached like every DEM benchmark run);
    returns its run folder."""
    cache_path = os.path.join(work, "runs.jsonl")
    r = triaxial({"shape": "tri", "particles": n, "set": {}}, 1, work, load_cache(cache_path), cache_path)
    return r["run_dir"]


def shear_figure(run_dir):
    with open(os.path.join(run_dir, "result.json")) as f:
        r = json.load(f)
    if r.get("status") != "ok":
        raise RuntimeError(f"granevo run {run_dir}: {r.get('status')}: {r.get('message')}")
    shear = next(s for s in r["stages"] if s["name"] == "shear")
    return {"run_dir": run_dir, "spheres": r["spheres"], "clumps": r["clumps"], "shear_steps": shear["steps"],
            "shear_core_seconds": shear["core_seconds"], "shear_wall_seconds": shear["wall_seconds"],
            "core_seconds": r["core_seconds"], "settle_steps": r.get("settle_steps"),
            "us_per_sphere_step_cpu": 1e6 * shear["core_seconds"] / (shear["steps"] * r["spheres"]),
            "youngs_modulus_MPa": r["youngs_modulus_Pa"] / 1e6, "timestep_s": r["timestep_s"]}


def print_table(report):
    print(f"{'clumps':>6} {'granevo shear':>13} {'spheres':>8} {'clumps':>8} {'walls':>8}  (us per sphere-step, CPU)"
          f"  {'shear/clumps':>12} {'shear/walls':>11} {'clumps/spheres':>14} {'walls/clumps':>12}")
    for r in report["rows"]:
        q = r["ratios"]
        print(f"{r['N']:>6} {r['granevo']['us_per_sphere_step_cpu']:13.3f} {r['spheres']['us_per_sphere_step_cpu']:8.3f} "
              f"{r['clumps']['us_per_sphere_step_cpu']:8.3f} {r['walls']['us_per_sphere_step_cpu']:8.3f}  {'':24}"
              f"  {q['shear_over_clumps']:12.2f} {q['shear_over_walls']:11.2f} {q['clumps_over_spheres']:14.2f} "
              f"{q['walls_over_clumps']:12.2f}")
    for r in report["rows"]:
        print(f"  contacts per sphere at N={r['N']}: " +
              ", ".join(f"{k} {r[k]['contacts_per_sphere']:.2f}" for k in KINDS))
    print_machine_figures(report)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="200,2000")
    ap.add_argument("--steps", type=int, default=4000, help="timed steps of each reference deck")
    ap.add_argument("--granevo-runs", default="", help="N=RUN_DIR,... existing granevo runs to use")
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "limit.json"))
    ap.add_argument("--print", action="store_true", help="print the table of an existing --out JSON and exit")
    a = ap.parse_args()
    if a.print:
        with open(a.out) as f:
            print_table(json.load(f))
        return
    work = os.path.join(ROOT, "build", "bench-cache", "limit")
    os.makedirs(work, exist_ok=True)
    given = dict(kv.split("=", 1) for kv in a.granevo_runs.split(",") if kv)
    report = {"provenance": provenance(), "benchmark": "granevo's shear stage vs LIGGGHTS reference decks",
              "timed_steps": a.steps, "machine_figure_before": machine_figure(work), "rows": []}
    for n in [int(s) for s in a.sizes.split(",")]:
        run_dir = given.get(str(n)) or granevo_run(n, work)
        row = {"N": n, "granevo": shear_figure(run_dir)}
        for kind in KINDS:
            log(f"reference {kind} N={n} ...")
            r = reference.reference_run(kind, run_dir, os.path.join(work, f"ref_{kind}_N{n}"), a.steps)
            if r["us_per_sphere_step_cpu"] is None:
                sys.exit(f"limit.py: the {kind} reference's timed run at N={n} was too short to time (its CPU time is "
                         f"read every 50 ms): raise --steps (now {a.steps})")
            row[kind] = {k: r[k] for k in ("us_per_sphere_step_cpu", "us_per_sphere_step_loop", "contacts_per_sphere",
                                           "pressure_Pa", "target_pressure_Pa", "radius_over_R", "max_overlap_ratio",
                                           "timed_cpu_seconds", "spheres", "atoms")}
            row[kind]["loadavg"] = loadavg()
        g = row["granevo"]["us_per_sphere_step_cpu"]
        row["ratios"] = {"shear_over_clumps": g / row["clumps"]["us_per_sphere_step_cpu"],
                         "shear_over_walls": g / row["walls"]["us_per_sphere_step_cpu"],
                         "clumps_over_spheres": row["clumps"]["us_per_sphere_step_cpu"] / row["spheres"]["us_per_sphere_step_cpu"],
                         "walls_over_clumps": row["walls"]["us_per_sphere_step_cpu"] / row["clumps"]["us_per_sphere_step_cpu"]}
        report["rows"].append(row)
        write_report(a.out, report, partial=True)
    report["machine_figure_after"] = machine_figure(work)
    write_report(a.out, report)
    print_table(report)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
