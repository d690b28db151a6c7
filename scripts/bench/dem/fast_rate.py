#!/usr/bin/python3
"""The faster platen after the small-strain window (loading.fast_rate_factor beyond
loading.fast_after_strain = 0.3 %): what it saves and what it biases, paired by seed.

    /usr/bin/python3 scripts/bench/dem/fast_rate.py [--sizes 200,2000] [--factors 1,2,4,8]
        [--seeds 3] [--seeds-2000 1] [--out scripts/bench/dem/results/fast_rate.json]

Full default test of triangle trimers (pack, consolidate to 85 kPa, compress to 4 %), the same
packings (seeds 1..K) at every factor. Per factor: core-seconds, the small-strain modulus
(0-0.1 %, before the speed-up: must be the same to the last digit), the peak deviator, the
strain at the peak and the volumetric strain at 4 %, each as its paired difference from
factor 1 (mean and standard error over seeds). One run at a time under nice, cached in
build/bench-cache/fast_rate/; the machine figure before and after.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import (ROOT, load_cache, log, machine_figure, print_machine_figures, provenance, stats,  # noqa: E402
                      triaxial, write_report)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="200,2000")
    ap.add_argument("--factors", default="1,2,4,8")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seeds-2000", type=int, default=1)
    ap.add_argument("--shape", default="tri")
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "fast_rate.json"))
    a = ap.parse_args()
    work = os.path.join(ROOT, "build", "bench-cache", "fast_rate")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    cache = load_cache(cache_path)
    factors = [float(f) for f in a.factors.split(",")]
    report = {"provenance": provenance(), "benchmark": "fast_rate_factor beyond 0.3 %: cost and bias", "shape": a.shape,
              "machine_figure_before": machine_figure(work), "rows": []}
    quantities = {"modulus_MPa": lambda r: r["youngs_modulus_Pa"] / 1e6,
                  "peak_deviator_kPa": lambda r: r["peak_deviator_Pa"] / 1e3,
                  "strain_at_peak_pct": lambda r: 100 * r["strain_at_peak"],
                  "final_volumetric_strain_pct": lambda r: 100 * r["final_volumetric_strain"],
                  "core_seconds": lambda r: r["core_seconds"]}
    for n in [int(s) for s in a.sizes.split(",")]:
        seeds = list(range(1, (a.seeds_2000 if n >= 2000 else a.seeds) + 1))
        runs = {}
        for f in factors:
            config = {"shape": a.shape, "particles": n, "set": {"loading.fast_rate_factor": f}}
            runs[f] = {}
            for s in seeds:
                log(f"N={n} factor {f} seed {s} ...")
                r = triaxial(config, s, work, cache, cache_path)
                if r.get("status") == "ok":
                    runs[f][s] = r
                else:
                    log(f"  failed: {r.get('message')}")
        for f in factors:
            common = [s for s in seeds if s in runs[f] and s in runs[factors[0]]]
            row = {"clumps": n, "factor": f, "seeds": common}
            for q, get in quantities.items():
                vals = [get(runs[f][s]) for s in common]
                diffs = [get(runs[f][s]) - get(runs[factors[0]][s]) for s in common]
                row[q] = stats(vals)
                row[q + "_minus_factor1"] = stats(diffs)
            report["rows"].append(row)
    report["machine_figure_after"] = machine_figure(work)
    write_report(a.out, report)

    def pm(s):
        if s["mean"] is None:
            return "-"
        return f"{s['mean']:+.3g}" + (f" +- {s['stderr']:.2g}" if s["stderr"] is not None else "")
    print(f"{'clumps':>6} {'factor':>6} {'core-s':>7} {'E 0-0.1% (MPa)':>15} {'d peak q (kPa)':>16} "
          f"{'d strain@peak (%)':>18} {'d eps_v(4%) (%)':>16}")
    for r in report["rows"]:
        print(f"{r['clumps']:6d} {r['factor']:6g} {r['core_seconds']['mean']:7.1f} {r['modulus_MPa']['mean']:15.2f} "
              f"{pm(r['peak_deviator_kPa_minus_factor1']):>16} {pm(r['strain_at_peak_pct_minus_factor1']):>18} "
              f"{pm(r['final_volumetric_strain_pct_minus_factor1']):>16}")
    print_machine_figures(report)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
