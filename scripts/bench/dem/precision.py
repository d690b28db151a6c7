#!/usr/bin/python3
"""Precision per cost of granevo's DEM fitness (issue 4's headline question).

For a compact trimer (the triangle) and a straight rod it measures, across packing sizes and
protocol variants, the seed-to-seed scatter of every modulus estimator and the core-seconds a
replicate costs, and from them the core-seconds needed for a 3 % standard error of the mean
modulus: cost_per_run x max(1, (cv / 0.03)^2) (and with a whole number of seeds).

    /usr/bin/python3 scripts/bench/dem/precision.py [--part sizes|variants|all] [--seeds 8]
        [--out scripts/bench/dem/results/precision.json] [--quick]

Runs `granevo triaxial` (build/bin; set GRANEVO= to use another) one run at a time under
nice; each finished run is cached in build/bench-cache/, so an interrupted benchmark resumes.
Prints a table and writes JSON.
"""
import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import ROOT, provenance, estimators, load_cache, log, stats, triaxial  # noqa: E402

# The study's baseline: the default protocol of commit feb4bb3 (servo stability fraction
# 0.25) compressed to 1 %, enough for every estimator near zero strain, so a replicate costs
# about what a campaign pays for it. The "headline" part measures the shipped defaults
# instead: TriaxialProtocol::fitness() (granevo triaxial --fitness).
FITNESS = {"loading.final_strain": 0.01, "analysis.hyperbolic_max_strain": 0.01,
           "analysis.secant_strains": [0.001, 0.0025, 0.005], "servo.stability_fraction": 0.25}
HEADLINE_SIZES = [300, 600]
SHAPES = {"tri": "triangle trimer", "rod3": "straight rod"}
SIZES = [150, 300, 600, 1200]
VARIANT_SIZE = 300
VARIANTS = {
    "default": {},
    "rate 0.5/s": {"loading.strain_rate_per_s": 0.5},
    "rate 2/s": {"loading.strain_rate_per_s": 2.0},
    "dt 0.24 sqrt(m/k)": {"numerics.timestep_fraction": 0.24},
    "servo gain x2": {"servo.stability_fraction": 0.5},
    "packing friction 0": {"packing.friction": 0.0},
    "packing friction 0.25": {"packing.friction": 0.25},
    "consolidation speed 2e-3": {"consolidation.speed_tolerance_m_per_s": 0.002},
    "compaction 10/s": {"packing.compaction_strain_rate_per_s": 10.0},
    "unload-reload at 0.3 %": {"loading.unload_reload.enabled": True, "loading.unload_reload.at_strain": 0.003,
                               "loading.unload_reload.amplitude": 0.0005},
}
TARGET = 0.03


def summarise(results):
    ok = [r for r in results if r.get("status") == "ok"]
    per_est = {}
    for r in ok:
        for k, v in estimators(r).items():
            per_est.setdefault(k, []).append(v)
    cost = stats([r.get("core_seconds") for r in ok])
    out = {"runs": len(results), "failed": len(results) - len(ok), "core_seconds_per_run": cost["mean"],
           "packing_fraction": stats([r.get("packing_fraction") for r in ok]),
           "lateral_stress_max_error": stats([r.get("lateral_stress_max_error") for r in ok]),
           "inertial_number": ok[0].get("inertial_number") if ok else None, "estimators": {}}
    for k, values in per_est.items():
        s = stats(values)
        if s["n"] < 3 or s["cv"] is None:
            continue
        seeds_needed = max(1.0, (s["cv"] / TARGET) ** 2)
        s["seeds_for_3pct"] = seeds_needed
        s["core_seconds_for_3pct"] = seeds_needed * cost["mean"]
        s["core_seconds_for_3pct_whole_seeds"] = math.ceil(seeds_needed) * cost["mean"]
        s["values_Pa"] = values
        out["estimators"][k] = s
    return out


def run_set(name, shape, particles, overrides, seeds, cache, cache_path, work, fitness_flag=False):
    config = {"shape": shape, "particles": particles, "set": dict(FITNESS, **overrides)}
    if fitness_flag:
        config = {"shape": shape, "particles": particles, "fitness": True, "set": overrides}
    results = []
    for seed in seeds:
        r = triaxial(config, seed, work, cache, cache_path)
        log(f"{name} {shape} N={particles} seed {seed}: {r.get('status')} E={r.get('youngs_modulus_Pa')} "
            f"core={r.get('core_seconds')} {r.get('message', '')[:80]}")
        results.append(r)
    return summarise(results)


def print_table(title, rows):
    print(f"\n{title}")
    ests = ["slope-0-0.05%", "slope-0-0.1%", "initial-slope", "secant-0.1%", "secant-0.25%", "hyperbolic",
            "unload-reload"]
    if any("small-strain-slope" in s["estimators"] for _, s in rows):
        ests = ["small-strain-slope", "initial-slope", "secant-0.1%", "secant-0.25%", "hyperbolic"]
    print(f"{'configuration':38s} {'core-s/run':>10s} " + " ".join(f"{e:>22s}" for e in ests))
    for label, s in rows:
        cells = []
        for e in ests:
            v = s["estimators"].get(e)
            cells.append(f"{v['mean'] / 1e6:6.1f}MPa {100 * v['cv']:4.1f}% {v['core_seconds_for_3pct']:5.0f}s"
                         if v else f"{'-':>22s}")
        print(f"{label:38s} {s['core_seconds_per_run'] or 0:10.1f} " + " ".join(cells))
    print("(each estimator: mean modulus, seed-to-seed coefficient of variation, core-seconds for a 3 % standard error)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=["sizes", "variants", "headline", "all"], default="all")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "precision.json"))
    ap.add_argument("--quick", action="store_true", help="3 seeds, smallest size only (smoke test)")
    a = ap.parse_args()
    seeds = list(range(1, (3 if a.quick else a.seeds) + 1))
    work = os.path.join(ROOT, "build", "bench-cache", "precision")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    cache = load_cache(cache_path)
    report = {"provenance": provenance(), "benchmark": "dem precision per cost", "target_relative_stderr": TARGET, "fitness_protocol": FITNESS,
              "seeds": seeds, "sizes": {}, "variants": {}, "headline": {}}
    if os.path.exists(a.out):
        with open(a.out) as f:
            old = json.load(f)
        report["sizes"], report["variants"] = old.get("sizes", {}), old.get("variants", {})
        report["headline"] = old.get("headline", {})
        report["provenance_of_parts"] = old.get("provenance_of_parts", {})
    report.setdefault("provenance_of_parts", {})
    if a.part in ("sizes", "all"):
        for shape in SHAPES:
            for n in (SIZES[:1] if a.quick else SIZES):
                report["sizes"][f"{shape} N={n}"] = dict(shape=shape, particles=n,
                                                         **run_set("size", shape, n, {}, seeds, cache, cache_path, work))
    if a.part in ("headline", "all"):
        report["provenance_of_parts"]["headline"] = report["provenance"]
        for shape in SHAPES:
            for n in HEADLINE_SIZES:
                report["headline"][f"{shape} N={n}"] = dict(
                    shape=shape, particles=n, protocol="TriaxialProtocol::fitness() (--fitness)",
                    **run_set("headline", shape, n, {}, seeds, cache, cache_path, work, fitness_flag=True))
    if a.part in ("sizes", "all"):
        report["provenance_of_parts"]["sizes"] = report["provenance"]
    if a.part in ("variants", "all"):
        report["provenance_of_parts"]["variants"] = report["provenance"]
        for name, overrides in VARIANTS.items():
            for shape in SHAPES:
                report["variants"][f"{name} / {shape}"] = dict(
                    shape=shape, particles=VARIANT_SIZE, overrides=overrides,
                    **run_set(name, shape, VARIANT_SIZE, overrides, seeds, cache, cache_path, work))
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    if report["sizes"]:
        print_table("Packing size (fitness protocol: default protocol compressed to 1 %)", sorted(
            report["sizes"].items(), key=lambda kv: (kv[1]["shape"], kv[1]["particles"])))
    if report["variants"]:
        print_table(f"Protocol variants at {VARIANT_SIZE} clumps", list(report["variants"].items()))
    if report["headline"]:
        print_table("Headline: the shipped fitness protocol (granevo triaxial --fitness), default estimator "
                    "small-strain-slope = slope-0-0.1%", list(report["headline"].items()))
    print(f"\nwrote {a.out}")


if __name__ == "__main__":
    main()
