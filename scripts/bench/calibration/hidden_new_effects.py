#!/usr/bin/python3
"""Hidden effects of issue 15 on engine data: capillary bridges, elastic-plastic contacts, and
two effects at once, each diagnosed with the whole effect library (or --candidates).

    nice /usr/bin/python3 scripts/bench/calibration/hidden_new_effects.py --case capillary
        [--case elastic_plastic | pair] [--candidates a,b,c] [--seeds 2] [--budget 3]
        [--particles 64] [--lab-samples 4] [--final-strain 0.01] [--jobs 2]
        [--cycles none | AT:AMPLITUDE,...]
        [--out scripts/bench/calibration/results/hidden_new_effects_CASE.json]

Cases (triangle trimers, 2.5 mm spheres; each "lab" curve the mean of --lab-samples packings,
read every 0.05 % strain with 1 kPa (capillary: 0.1 kPa) stress noise and 2e-4 volumetric noise;
the diagnosis gets only the dataset and the stock model, with --measured-sample-factor
1 / lab-samples):
  capillary        bridges of a 0.5 N/m liquid (1 % liquid, contact angle 0) between 0.8 mm
                   spheres at 5, 10 and 20 kPa, compressed at 1.5 /s (inertial number 1.2e-3 at
                   5 kPa): capillary cohesion matters only where F0 = 2 pi R* gamma (1.26 mN here)
                   is not negligible against the contact forces, about p d^2 (12.8 mN at 5 kPa:
                   F0 / (p d^2) = 0.1, 0.05, 0.025). Water on the stock 2.5 mm spheres gives 0.005 at
                   5 kPa: invisible (docs/effects.md); --hidden-value 0.072 and --sphere-radius 0.0025
                   run that case.
  elastic_plastic  k2 / k1 = 4 (restitution 0.5) at 40, 100 and 200 kPa, 1 /s, one unload-reload
                   cycle of 0.05 % at 0.3 % read every 0.005 % (--cycles none: monotonic only);
                   the sample's own strain rate (rate_rule strain-rate: under the platen-speed
                   rule these 64-clump samples compress ~3x faster and their platens disagree).
                   To 1 % the cycle shows the effect but not which one (tangential springs and
                   contact_stiffness stiffen the unloading too); --final-strain 0.03 (past the
                   peak, as the verdict recommends) resolves it (docs/effects.md section 7).
  soft_kt          k_t / k_n = 0.06 instead of 0.2 at 100, 150 and 200 kPa, 1 /s, the same cycle
                   (issue 13 (c): resolved with cycles, not claimed without: run it twice).
  pair             adhesion F0 = 0.1 N and elastic_plastic k2 / k1 = 3 together (an adhesive,
                   yielding polymer) at 20, 50 and 100 kPa, 1 /s, the same cycle.
Writes JSON: provenance, design, the machine reference (engine microseconds per sphere-step of
the stock 64-trimer fitness test, measured in the same run), the load average, synthesis and
diagnosis cost, the verdict and the ranking. Work files go to build/bench-cache/hidden_new_effects/CASE/.
"""
import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import threading
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
GRANEVO = os.environ.get("GRANEVO", os.path.join(ROOT, "build", "bin", "granevo"))
BASE_PROTOCOL = {"packing": {"growth_steps": 1500}}

CASES = {
    "capillary": {
        "hidden": [{"name": "capillary", "parameters": {"surface_tension_N_per_m": 0.5}}],
        "pressures": [5e3, 10e3, 20e3], "strain_rate": 1.5, "stress_noise": 100.0, "sphere_radius_m": 0.0008,
    },
    "elastic_plastic": {
        "hidden": [{"name": "elastic_plastic", "parameters": {"unloading_stiffness_ratio": 4.0}}],
        "pressures": [40e3, 100e3, 200e3], "strain_rate": 1.0, "stress_noise": 1000.0,
        "cycles": [[0.003, 0.0005]], "protocol": {"loading": {"rate_rule": "strain-rate"}},
    },
    "soft_kt": {
        "hidden": [{"name": "tangential_stiffness_ratio", "parameters": {"ratio": 0.06}}],
        "pressures": [100e3, 150e3, 200e3], "strain_rate": 1.0, "stress_noise": 1000.0,
        "cycles": [[0.003, 0.0005]], "protocol": {"loading": {"rate_rule": "strain-rate"}},
    },
    "pair": {
        "hidden": [{"name": "adhesion", "parameters": {"pull_off_force_N": 0.1}},
                   {"name": "elastic_plastic", "parameters": {"unloading_stiffness_ratio": 3.0}}],
        "pressures": [20e3, 50e3, 100e3], "strain_rate": 1.0, "stress_noise": 1000.0,
        "cycles": [[0.003, 0.0005]], "protocol": {"loading": {"rate_rule": "strain-rate"}},
    },
}


def provenance():
    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True).stdout.strip() != ""
    except OSError:
        commit, dirty = "unknown", False
    return {"commit": commit + ("+dirty" if dirty else ""), "granevo": GRANEVO, "host_cpus": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M")}


def run(args, log):
    start = time.time()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as f:
        code = subprocess.run([GRANEVO] + args, stdout=f, stderr=subprocess.STDOUT).returncode
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if code != 0:
        sys.exit(f"granevo {' '.join(args[:2])} failed (exit {code}): see {log}")
    return time.time() - start, cpu


def machine_reference(work):
    """Engine microseconds per sphere-step of one stock 64-trimer fitness test (0.3 % strain)."""
    out = os.path.join(work, "reference")
    r = subprocess.run([GRANEVO, "triaxial", "--shape", "tri", "--particles", "64", "--fitness", "--json", "--no-plot",
                        "--out", out], capture_output=True, text=True)
    if r.returncode != 0:
        return {"error": r.stderr[-500:]}
    j = json.loads(r.stdout)
    res = (j.get("runs") or [j])[0]
    steps, spheres, core = res.get("steps"), res.get("spheres"), res.get("core_seconds")
    if not (steps and spheres and core):
        return {"error": "no steps/spheres/core_seconds in the triaxial result"}
    return {"test": "granevo triaxial --shape tri --particles 64 --fitness", "core_seconds": core, "steps": steps,
            "spheres": spheres, "microseconds_per_sphere_step": 1e6 * core / (steps * spheres)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), required=True)
    ap.add_argument("--candidates", default=None, help="comma-separated effects (default: the whole library)")
    ap.add_argument("--hidden-value", type=float, default=None,
                    help="value of the first hidden effect's parameter (capillary: surface tension in N/m, default 0.072)")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--validation-seeds", type=int, default=None)
    ap.add_argument("--budget", type=int, default=3)
    ap.add_argument("--particles", type=int, default=64)
    ap.add_argument("--sphere-radius", type=float, default=None, help="sphere radius in m (default: the case's, 2.5 mm or 0.8 mm)")
    ap.add_argument("--lab-samples", type=int, default=4)
    ap.add_argument("--lab-seed", type=int, default=None, help="seed of the lab packings and noise (default: the synthesizer's)")
    ap.add_argument("--final-strain", type=float, default=0.01)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cycles", default=None,
                    help="unload-reload cycles of every experiment, 'AT:AMPLITUDE,...' in strain, or 'none' (default: the case's)")
    ap.add_argument("--reuse-data", action="store_true", help="keep a dataset already synthesized from the same spec")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    case = json.loads(json.dumps(CASES[a.case]))
    if a.hidden_value is not None:
        first = case["hidden"][0]["parameters"]
        first[next(iter(first))] = a.hidden_value
    radius = a.sphere_radius or case.get("sphere_radius_m", 0.0025)
    if a.cycles is not None:
        case["cycles"] = [] if a.cycles == "none" else [[float(v) for v in c.split(":")] for c in a.cycles.split(",")]
    cycles = case.get("cycles", [])
    protocol = json.loads(json.dumps(BASE_PROTOCOL))
    for key, value in case.get("protocol", {}).items():
        protocol.setdefault(key, {}).update(value)
    tag = a.case + ("" if a.hidden_value is None else "_%g" % a.hidden_value) + ("" if a.sphere_radius is None else "_R%g" % a.sphere_radius)
    if a.lab_seed is not None:
        tag += "_lab%d" % a.lab_seed
    if a.seeds != ap.get_default("seeds"):
        tag += "_seeds%d" % a.seeds
    if a.candidates:
        # The count and a short digest of the sorted names: two lists of equal length must not
        # share an output file or a work folder.
        names = sorted(c.strip() for c in a.candidates.split(",") if c.strip())
        tag += "_%dcandidates-%s" % (len(names), hashlib.sha1(",".join(names).encode()).hexdigest()[:6])
    if a.final_strain != ap.get_default("final_strain"):
        tag += "_to%g" % a.final_strain
    if a.cycles is not None:
        tag += "_no_cycles" if not cycles else "_cycles_" + "_".join("%g-%g" % tuple(c) for c in cycles)
    out_json = a.out or os.path.join(ROOT, "scripts", "bench", "calibration", "results", f"hidden_new_effects_{tag}.json")
    work = os.path.join(ROOT, "build", "bench-cache", "hidden_new_effects", tag)
    os.makedirs(work, exist_ok=True)
    spec = {
        "name": f"hidden-{a.case.replace('_', '-')}",
        "description": f"Benchmark dataset of scripts/bench/calibration/hidden_new_effects.py --case {a.case}.",
        "model": {"protocol": protocol, "effects": case["hidden"]},
        "experiments": [{"id": "tri_p%03dk" % (p / 1e3), "shape": "tri", "sphere_radius_m": radius, "confining_pressure_Pa": p,
                         "n_particles": a.particles,
                         "strain_rate_per_s": case["strain_rate"], "final_strain": a.final_strain} for p in case["pressures"]],
        "measurement": {"strain_step": 0.0005, "stress_noise_Pa": case["stress_noise"], "volumetric_noise": 0.0002,
                        "samples": a.lab_samples},
    }
    if a.lab_seed is not None:
        spec["measurement"]["seed"] = a.lab_seed
    if cycles:
        for x in spec["experiments"]:
            x["unload_reload"] = [{"at_strain": c[0], "amplitude": c[1]} for c in cycles]
        spec["measurement"]["cycle_strain_step"] = 5e-5
    spec_path, data = os.path.join(work, "spec.json"), os.path.join(work, "data")
    reuse = a.reuse_data and os.path.isfile(os.path.join(data, "manifest.json")) and os.path.isfile(spec_path) \
        and json.load(open(spec_path)) == spec
    with open(spec_path, "w") as f:
        json.dump(spec, f, indent=1)
    with open(os.path.join(work, "base_model.json"), "w") as f:
        json.dump({"protocol": protocol}, f)

    loads, stop = [], threading.Event()

    def sample_load():
        while not stop.is_set():
            loads.append(os.getloadavg()[0])
            stop.wait(30)

    threading.Thread(target=sample_load, daemon=True).start()
    reference_before = machine_reference(work)
    print(f"machine reference: {reference_before}", flush=True)
    if reuse:
        gen_wall, gen_cpu = None, None
    else:
        subprocess.run(["rm", "-rf", data], check=True)
        print(f"synthesizing {len(spec['experiments'])} experiments with hidden {case['hidden']} ...", flush=True)
        gen_wall, gen_cpu = run(["synthesize", spec_path, "--out", data, "--quiet", "--jobs", str(a.jobs)],
                                os.path.join(work, "synthesize.log"))
    out = os.path.join(work, "diagnosis")
    cmd = ["diagnose", data, "--model", os.path.join(work, "base_model.json"), "--out", out, "--seeds", str(a.seeds),
           "--budget", str(a.budget), "--measured-sample-factor", repr(1.0 / a.lab_samples), "--jobs", str(a.jobs)]
    if a.candidates:
        cmd += ["--candidates", a.candidates]
    if a.validation_seeds is not None:
        cmd += ["--validation-seeds", str(a.validation_seeds)]
    print(f"diagnosing ({a.candidates or 'the whole library'}; seeds {a.seeds}, budget {a.budget}) ...", flush=True)
    wall, cpu = run(cmd, os.path.join(work, "diagnose.log"))
    reference_after = machine_reference(work)
    stop.set()
    d = json.load(open(os.path.join(out, "diagnosis.json")))
    keys = ("effect", "parameters", "status", "message", "error_before", "error_after", "misfit_before", "misfit_after",
            "modulus_error_before", "modulus_error_after", "volumetric_error_before", "volumetric_error_after",
            "delta_criterion", "n_parameters", "fixes", "leaves", "worsens")
    ranking = [{k: r.get(k) for k in keys} for r in d["ranking"]]
    truth = [h["name"] for h in case["hidden"]]
    verdict = d["verdict"]
    named = verdict.get("effect")
    result = {
        "provenance": provenance(),
        "benchmark": f"hidden {' + '.join(truth)}: diagnose with {a.candidates or 'the whole effect library'}",
        "case": a.case,
        "hidden_effects": case["hidden"],
        "design": {"shape": "tri", "sphere_radius_m": radius, "particles": a.particles, "pressures_Pa": case["pressures"],
                   "strain_rate_per_s": case["strain_rate"], "final_strain": a.final_strain, "lab_samples": a.lab_samples,
                   "stress_noise_Pa": case["stress_noise"], "volumetric_noise": 0.0002,
                   "unload_reload_cycles": [{"at_strain": c[0], "amplitude": c[1]} for c in cycles], "protocol": protocol},
        "candidates": d.get("candidates"),
        "seeds": a.seeds,
        "validation_seeds": d.get("validation", {}).get("seeds"),
        "budget_per_candidate": a.budget,
        "jobs": a.jobs,
        "machine_reference": {"before": reference_before, "after": reference_after},
        "load_average_1min": {"samples": len(loads), "min": min(loads), "mean": sum(loads) / len(loads), "max": max(loads),
                              "note": "the machine has %d cores and was shared with other work" % os.cpu_count()},
        "synthesize": {"wall_seconds": gen_wall, "core_seconds": gen_cpu, "reused_earlier_dataset": reuse},
        "diagnose": {"wall_seconds": wall, "core_seconds_process_tree": cpu, "core_hours_process_tree": cpu / 3600.0,
                     "engine": d.get("engine")},
        "verdict": verdict,
        "criterion": d["criterion"],
        "ranking": ranking,
        "outcome": {
            "first_ranked": ranking[0]["effect"] if ranking else None,
            "first_ranked_is_hidden": bool(ranking) and ranking[0]["effect"] in truth,
            "named_winner": named,
            "confident_wrong_winner": named is not None and named not in truth,
        },
    }
    os.makedirs(os.path.dirname(out_json), exist_ok=True)
    with open(out_json, "w") as f:
        json.dump(result, f, indent=1)
    print(f"load average (1 min): {min(loads):.1f}-{max(loads):.1f}, mean {sum(loads) / len(loads):.1f}")
    print(f"diagnosis: {wall / 60:.1f} min wall, {cpu / 3600:.3f} core-hours (process tree)")
    print(f"verdict: {verdict['statement']}")
    for i, r in enumerate(ranking, 1):
        p = ", ".join(f"{k} = {v:.4g}" for k, v in (r["parameters"] or {}).items())
        delta = r["delta_criterion"]
        print(f"  {i}. {r['effect']:28s} {p:40s} delta {d['criterion']} {delta if delta is not None else float('nan'):.1f}"
              + ("" if r["status"] == "ok" else f"  [{(r['message'] or '')[:80]}]"))
    print(f"wrote {out_json}")


if __name__ == "__main__":
    main()
