#!/usr/bin/python3
"""What each effect does to a triaxial curve on the engine: small-strain modulus, largest
deviator and volumetric strain, effect on minus off, paired over packings (docs/effects.md).

    nice /usr/bin/python3 scripts/bench/calibration/effect_directions.py [--set 40k|5k|all]
        [--only LABEL] [--packings 4] [--particles 64] [--final-strain 0.01] [--jobs 2]
        [--out scripts/bench/calibration/results/effect_directions.json]

Each model is run by `granevo synthesize` on --packings experiments that differ only in their id
(so in their packing seed) and are the same for every model (common random numbers): the change
an effect makes is measured packing by packing, and its mean is compared with the standard error
of those paired changes. Modulus: least-squares slope of the deviator over 0-0.25 % strain (the
compare/diagnose estimator); peak: largest deviator up to --final-strain; volumetric strain at
--final-strain (compaction positive). Work files: build/bench-cache/effect_directions/.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
GRANEVO = os.environ.get("GRANEVO", os.path.join(ROOT, "build", "bin", "granevo"))
BASE_PROTOCOL = {"packing": {"growth_steps": 1500}}
USER = os.path.join(ROOT, "examples", "effects", "rolling_variants")

# (set, label, pressure Pa, strain rate 1/s, effects)
MODELS = [
    ("40k", "base", 40e3, 2.0, []),
    ("40k", "elastic_plastic k2/k1=4", 40e3, 2.0, [("elastic_plastic", {"unloading_stiffness_ratio": 4.0})]),
    ("40k", "contact_stiffness Y=2.8e8 (4x)", 40e3, 2.0, [("contact_stiffness", {"yield_stress_Pa": 2.8e8})]),
    ("40k", "contact_stiffness Y=1.75e7 (1/4)", 40e3, 2.0, [("contact_stiffness", {"yield_stress_Pa": 1.75e7})]),
    ("40k", "kinetic_friction 0.5", 40e3, 2.0, [("kinetic_friction", {"ratio": 0.5})]),
    ("40k", "adhesion F0=0.1 N", 40e3, 2.0, [("adhesion", {"pull_off_force_N": 0.1})]),
    ("40k", "capillary gamma=0.5", 40e3, 2.0, [("capillary", {"surface_tension_N_per_m": 0.5})]),
    ("40k", "rolling_resistance (epsd2) 0.2", 40e3, 2.0, [("rolling_resistance", {"coefficient": 0.2})]),
    ("40k", "rolling_resistance_cdt 0.2", 40e3, 2.0, [("rolling_resistance_cdt", {"coefficient": 0.2})]),
    ("40k", "rolling_resistance_epsd 0.2", 40e3, 2.0, [("rolling_resistance_epsd", {"coefficient": 0.2})]),
    ("5k", "base", 5e3, 0.5, []),
    ("5k", "capillary gamma=0.072 (water)", 5e3, 0.5, [("capillary", {"surface_tension_N_per_m": 0.072})]),
    ("5k", "capillary gamma=0.5", 5e3, 0.5, [("capillary", {"surface_tension_N_per_m": 0.5})]),
    ("5k", "adhesion F0=0.01 N", 5e3, 0.5, [("adhesion", {"pull_off_force_N": 0.01})]),
]


def curve_metrics(path, pressure, final_strain):
    rows = list(csv.DictReader(open(path)))
    e = [float(r["axial_strain"]) for r in rows]
    q = [float(r["axial_stress_Pa"]) - pressure for r in rows]
    v = [float(r["volumetric_strain"]) for r in rows]
    pts = [(a, b) for a, b in zip(e, q) if a <= 0.0025 + 1e-12]
    me, mq = sum(a for a, _ in pts) / len(pts), sum(b for _, b in pts) / len(pts)
    slope = sum((a - me) * (b - mq) for a, b in pts) / sum((a - me) ** 2 for a, _ in pts)
    keep = [i for i, a in enumerate(e) if a <= final_strain + 1e-12]
    return {"modulus_Pa": slope, "peak_deviator_Pa": max(q[i] for i in keep), "volumetric_strain": v[keep[-1]]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="all", choices=["all", "40k", "5k"])
    ap.add_argument("--only", default=None, help="run only the models whose label contains this (and the base of their set)")
    ap.add_argument("--packings", type=int, default=4)
    ap.add_argument("--particles", type=int, default=64)
    ap.add_argument("--final-strain", type=float, default=0.01)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "calibration", "results", "effect_directions.json"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "effect_directions")
    os.makedirs(work, exist_ok=True)
    loads = [os.getloadavg()[0]]
    results = []
    for group, label, pressure, rate, effects in MODELS:
        if a.set != "all" and group != a.set:
            continue
        if a.only and label != "base" and a.only not in label:
            continue
        tag = "".join(c if c.isalnum() else "_" for c in f"{group}_{label}")
        spec = {"name": tag.replace("_", "-").lower(), "description": f"effect_directions.py: {label} at {pressure / 1e3:g} kPa",
                "model": {"protocol": BASE_PROTOCOL, "effects": [{"name": n, "parameters": p} for n, p in effects]},
                "experiments": [{"id": f"pk{k}", "shape": "tri", "confining_pressure_Pa": pressure, "n_particles": a.particles,
                                 "strain_rate_per_s": rate, "final_strain": a.final_strain} for k in range(1, a.packings + 1)],
                "measurement": {"strain_step": 0.0005, "stress_noise_Pa": 0, "volumetric_noise": 0, "samples": 1, "seed": 1}}
        spec_path, data = os.path.join(work, tag + ".spec.json"), os.path.join(work, tag)
        json.dump(spec, open(spec_path, "w"), indent=1)
        subprocess.run(["rm", "-rf", data], check=True)
        t0 = time.time()
        r = subprocess.run([GRANEVO, "synthesize", spec_path, "--out", data, "--quiet", "--jobs", str(a.jobs), "--effects", USER],
                           capture_output=True, text=True)
        loads.append(os.getloadavg()[0])
        entry = {"set": group, "model": label, "pressure_Pa": pressure, "strain_rate_per_s": rate,
                 "effects": [{"name": n, "parameters": p} for n, p in effects], "wall_seconds": time.time() - t0}
        if r.returncode != 0:
            entry["error"] = (r.stderr or r.stdout)[-600:]
            print(f"{label} at {pressure / 1e3:g} kPa: FAILED {entry['error'][-200:]}", flush=True)
            results.append(entry)
            continue
        text = r.stdout + r.stderr
        entry["engine_core_hours"] = float(text.split("engine time ")[-1].split(" ")[0]) if "engine time " in text else None
        entry["packings"] = [curve_metrics(os.path.join(data, f"pk{k}.csv"), pressure, a.final_strain)
                             for k in range(1, a.packings + 1)]
        results.append(entry)
        print(f"{label} at {pressure / 1e3:g} kPa: " + "; ".join(
            f"E {m['modulus_Pa'] / 1e6:.1f} MPa, q {m['peak_deviator_Pa'] / 1e3:.1f} kPa, ev {100 * m['volumetric_strain']:.3f} %"
            for m in entry["packings"]), flush=True)
    # Paired changes against the base of the same set.
    for entry in results:
        base = next((b for b in results if b["set"] == entry["set"] and b["model"] == "base" and "packings" in b), None)
        if not base or "packings" not in entry or entry is base:
            continue
        changes = {}
        for key, relative in (("modulus_Pa", True), ("peak_deviator_Pa", True), ("volumetric_strain", False)):
            d = [(m[key] / b[key] - 1.0) if relative else (m[key] - b[key]) for m, b in zip(entry["packings"], base["packings"])]
            mean = sum(d) / len(d)
            se = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1) / len(d)) if len(d) > 1 else float("nan")
            changes[key] = {"paired": d, "mean": mean, "standard_error": se, "relative": relative}
        entry["change_vs_base"] = changes
        c = changes
        print(f"{entry['model']} at {entry['pressure_Pa'] / 1e3:g} kPa vs base: modulus {100 * c['modulus_Pa']['mean']:+.0f} % "
              f"(se {100 * c['modulus_Pa']['standard_error']:.0f}), peak {100 * c['peak_deviator_Pa']['mean']:+.0f} % "
              f"(se {100 * c['peak_deviator_Pa']['standard_error']:.0f}), volumetric {100 * c['volumetric_strain']['mean']:+.3f} % strain "
              f"(se {100 * c['volumetric_strain']['standard_error']:.3f})")
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    out = {"benchmark": "effect directions: paired changes of modulus, peak deviator and volumetric strain",
           "provenance": {"commit": commit, "date": time.strftime("%Y-%m-%d %H:%M"), "host_cpus": os.cpu_count()},
           "design": {"shape": "tri", "particles": a.particles, "packings": a.packings, "final_strain": a.final_strain,
                      "protocol": BASE_PROTOCOL},
           "load_average_1min": {"min": min(loads), "max": max(loads), "mean": sum(loads) / len(loads)},
           "models": results}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    json.dump(out, open(a.out, "w"), indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
