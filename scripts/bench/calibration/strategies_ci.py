#!/usr/bin/python3
"""The hidden-effect cases of the test suite (tests/calibration/test_hidden_effects.cpp), each
diagnosed by the exhaustive and the staged strategy side by side on the same dataset: runs,
core-hours, verdict and winner of each, and their ratio (issue 11: the staged diagnosis must
cost much less with the same verdict and winner, and the no-effect case must stay "none
resolved").

    nice /usr/bin/python3 scripts/bench/calibration/strategies_ci.py [--cases friction,soft_kt,null]
        [--jobs 2] [--out scripts/bench/calibration/results/strategies_ci.json]

Each case is the test's design (its shapes, pressures, sizes, lab packings, lab seed, strain,
cycles, seeds, candidates and budget), synthesized with `granevo synthesize` and diagnosed by
scripts/bench/calibration/diagnose_12.py --strategies exhaustive,staged; work files go to
build/bench-cache/strategies_ci_CASE/, one JSON per case next to --out. The table at the end
is printed from those files (a case whose JSON exists and whose design is unchanged is
reported without rerunning it when --reuse is given).
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
HERE = os.path.dirname(os.path.abspath(__file__))

# The designs of test_hidden_effects.cpp (Design{} defaults: 64 trimers, 4 lab packings, 2 /s to
# 1.95 %, 2 + 2 seeds, budget 5; elastic_plastic_design(): 1 /s at the sample's strain rate, one
# 0.05 % cycle at 0.3 % read every 0.005 %, budget 3).
CYCLED = ["--strain-rate", "1.0", "--cycles", "0.003:0.0005", "--cycle-strain-step", "5e-5",
          "--protocol", json.dumps({"loading": {"rate_rule": "strain-rate"}}), "--budget", "3"]
CASES = {
    "friction": {
        "test": "diagnose finds a hidden grain friction in engine-made data",
        "args": ["--hidden", "friction:coefficient=0.4", "--pressures", "40e3,80e3,140e3,200e3", "--seeds", "3",
                 "--budget", "5", "--final-strain", "0.0195", "--lab-seed", "1000"],
        "candidates": "friction,cohesion,rolling_resistance", "expect": "friction",
    },
    "soft_kt": {
        "test": "a hidden soft tangential spring: resolved with the cycle past the peak and three seeds",
        "args": ["--hidden", "tangential_stiffness_ratio:ratio=0.06", "--pressures", "100e3,150e3,200e3", "--seeds", "3",
                 "--final-strain", "0.03", "--lab-seed", "1000"] + CYCLED,
        "candidates": "tangential_stiffness_ratio,damping,friction,hertz,elastic_plastic", "expect": "tangential_stiffness_ratio",
    },
    "soft_kt_150": {
        "test": "diagnose finds a hidden soft tangential contact spring in engine-made data",
        "args": ["--hidden", "tangential_stiffness_ratio:ratio=0.06", "--pressures", "50e3,100e3,150e3,200e3", "--seeds", "3",
                 "--particles", "150", "--lab-samples", "16", "--budget", "7", "--final-strain", "0.0195", "--lab-seed", "6000"],
        "candidates": "tangential_stiffness_ratio,hertz,cohesion", "expect": "tangential_stiffness_ratio",
    },
    "elastic_plastic": {
        "test": "hidden elastic-plastic contacts: resolved with the cycle past the peak and three seeds",
        "args": ["--hidden", "elastic_plastic:unloading_stiffness_ratio=4", "--pressures", "40e3,100e3,200e3", "--seeds", "3",
                 "--final-strain", "0.03", "--lab-seed", "8000"] + CYCLED,
        "candidates": "elastic_plastic,tangential_stiffness_ratio,contact_stiffness,hertz", "expect": "elastic_plastic",
    },
    "null": {
        "test": "diagnose of engine-made data without a hidden effect resolves none",
        "args": ["--hidden", "none", "--pressures", "40e3,100e3,200e3", "--seeds", "2", "--budget", "5",
                 "--final-strain", "0.0195", "--lab-seed", "3000"],
        "candidates": "friction,hertz", "expect": None,
    },
}
COMMON = ["--shapes", "tri", "--particles", "64", "--lab-samples", "4", "--strategies", "exhaustive,staged"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="friction,soft_kt,null", help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reuse", action="store_true", help="report a case from its JSON when its design is unchanged")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "strategies_ci.json"))
    a = ap.parse_args()
    rows = []
    for name in [c for c in a.cases.split(",") if c]:
        if name not in CASES:
            sys.exit(f"unknown case {name!r}: one of {', '.join(CASES)}")
        case = CASES[name]
        out = os.path.splitext(a.out)[0] + "_" + name + ".json"
        args = COMMON + case["args"] + ["--name", "strategies_ci_" + name, "--jobs", str(a.jobs), "--out", out,
                                        "--extra", "--candidates " + case["candidates"]]
        if not (a.reuse and os.path.isfile(out) and json.load(open(out)).get("bench_arguments") == args):
            print(f"== {name}: {case['test']}", flush=True)
            subprocess.run([sys.executable, os.path.join(HERE, "diagnose_12.py")] + args, check=True)
            r = json.load(open(out))
            r["bench_arguments"] = args
            r["test_case"] = case["test"]
            with open(out, "w") as f:
                json.dump(r, f, indent=1)
        r = json.load(open(out))
        row = {"case": name, "test": case["test"], "expected_winner": case["expect"], "file": os.path.relpath(out, ROOT)}
        for s, x in r["strategies"].items():
            v = x["verdict"]
            row[s] = {"runs": x["engine"].get("runs"), "core_hours": x["engine"].get("core_hours"), "wall_seconds": x["wall_seconds"],
                      "planned_core_hours": x["plan"]["core_hours"], "verdict": v["kind"], "effect": v.get("effect"),
                      "statement": v["statement"]}
        row["comparison"] = r.get("comparison")
        rows.append(row)
    result = {"benchmark": "exhaustive vs staged diagnosis on the test suite's hidden-effect designs", "cases": rows}
    with open(a.out, "w") as f:
        json.dump(result, f, indent=1)
    print("\n| case | exhaustive runs, core-h | staged runs, core-h | ratio (core-h) | verdicts (exhaustive / staged) |")
    print("|---|---|---|---|---|")
    for row in rows:
        e, s, c = row.get("exhaustive", {}), row.get("staged", {}), row.get("comparison") or {}
        print(f"| {row['case']} | {e.get('runs')}, {e.get('core_hours', float('nan')):.3f} | {s.get('runs')}, "
              f"{s.get('core_hours', float('nan')):.3f} | {c.get('core_hours_ratio') or float('nan'):.2f}x | "
              f"{e.get('verdict')} {e.get('effect')} / {s.get('verdict')} {s.get('effect')} |")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
