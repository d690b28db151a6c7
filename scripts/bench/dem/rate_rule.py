#!/usr/bin/python3
"""The rate rule: the small-strain modulus against sample size (150-2000 triangle trimers) with
the platen speed set by the original rule (strain rate x the sample's own height H0) and by the
new default (strain rate x a reference height of 0.08 m: one platen speed for every size).

    /usr/bin/python3 scripts/bench/dem/rate_rule.py [--sizes 150,300,600,1200,2000] [--seeds 4]
        [--out scripts/bench/dem/results/rate_rule.json]

Fitness protocol (to 0.3 %: the 0-0.1 % window is all it needs), 85 kPa, common seeds: both
rules compress the same packings, so their difference per seed is a paired comparison. One run
at a time under nice, cached in build/bench-cache/rate_rule/; prints the table, writes JSON
with the commit, /proc/loadavg before and after and the machine reference figure.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import ROOT, load_cache, loadavg, log, machine_figure, provenance, stats, triaxial  # noqa: E402

RULES = {"strain-rate (old)": {"loading.rate_rule": "strain-rate"},
         "platen-speed (new)": {"loading.rate_rule": "platen-speed"}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="150,300,600,1200,2000")
    ap.add_argument("--shape", default="tri")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "rate_rule.json"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "rate_rule")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    cache = load_cache(cache_path)
    report = {"provenance": provenance(), "benchmark": "small-strain modulus vs sample size, old and new rate rule",
              "shape": a.shape, "protocol": "fitness (0.3 %), 85 kPa", "machine_figure_before": machine_figure(work),
              "rows": []}
    sizes = [int(x) for x in a.sizes.split(",")]
    for n in sizes:
        per_rule = {}
        for seed in range(1, a.seeds + 1):  # interleaved: both rules on one packing, then the next
            for rule, overrides in RULES.items():
                config = {"shape": a.shape, "particles": n, "fitness": True, "set": overrides}
                r = triaxial(config, seed, work, cache, cache_path)
                per_rule.setdefault(rule, []).append(r)
        row = {"clumps": n}
        for rule, runs in per_rule.items():
            ok = [r for r in runs if r.get("status") == "ok"]
            e = stats([r["youngs_modulus_Pa"] for r in ok])
            row[rule] = {"modulus_Pa": e, "failed": len(runs) - len(ok),
                         "platen_speed_m_per_s": stats([r.get("platen_speed_m_per_s") for r in ok])["mean"],
                         "inertial_number": stats([r.get("inertial_number") for r in ok])["mean"],
                         "sample_height_m": stats([r.get("sample_height_m") for r in ok])["mean"],
                         "core_seconds": stats([r.get("core_seconds") for r in ok])["mean"],
                         "values_Pa": [r.get("youngs_modulus_Pa") for r in runs]}
        old, new = (per_rule[k] for k in RULES)
        diffs = [b["youngs_modulus_Pa"] - c["youngs_modulus_Pa"] for b, c in zip(new, old)
                 if b.get("status") == "ok" and c.get("status") == "ok"]
        row["paired_new_minus_old_Pa"] = stats(diffs)
        report["rows"].append(row)
        log(json.dumps(row))
    report["machine_figure_after"] = machine_figure(work)
    report["provenance"]["loadavg_after"] = loadavg()
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"{'clumps':>6s} {'H0 (m)':>7s} | {'old: E (MPa)':>16s} {'v (m/s)':>8s} | {'new: E (MPa)':>16s} {'v (m/s)':>8s} | {'new-old (MPa)':>14s}")
    for r in report["rows"]:
        o, w = r["strain-rate (old)"], r["platen-speed (new)"]
        d = r["paired_new_minus_old_Pa"]
        fmt = lambda s: f"{s['mean'] / 1e6:7.1f} +- {s['stderr'] / 1e6:4.1f}" if s["stderr"] else "-"  # noqa: E731
        print(f"{r['clumps']:6d} {o['sample_height_m']:7.3f} | {fmt(o['modulus_Pa']):>16s} {o['platen_speed_m_per_s']:8.3f} | "
              f"{fmt(w['modulus_Pa']):>16s} {w['platen_speed_m_per_s']:8.3f} | {fmt(d):>14s}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
