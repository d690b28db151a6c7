#!/usr/bin/env python3
"""How well a diagnosis knows its own cost: the plan before the first run, the forecast after
screening, and what was spent, over recorded staged diagnoses.

Each recorded diagnosis folder (plan.json, runs.jsonl, command.json, diagnosis.json) is copied
to a scratch folder and resumed there (`granevo resume COPY`): every run comes from the ledger,
nothing runs in LIGGGHTS (a folder whose resume would run anything is reported and skipped:
the replay compares the code's forecast with the runs the recorded diagnosis spent, so both
must see the same runs). The spent core-hours are the recorded runs' own (the ledger), the
plan is the recorded plan.json (made before that diagnosis' first run), the forecast is the
resumed diagnosis' `forecast` (made when its screening ended). Error = (estimate - spent) /
spent.

  /usr/bin/python3 scripts/bench/calibration/forecast_accuracy.py [DIAGNOSIS_DIR ...]
      [--granevo build/bin/granevo] [--out scripts/bench/calibration/results/forecast_accuracy.json]

Without folders: every diagnosis under build/bench-cache/ (the hidden-effect benchmarks and
diagnose_12). Prints one line per diagnosis and the median / largest absolute errors.
"""
import argparse
import glob
import json
import os
import shutil
import statistics
import subprocess
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))


def provenance():
    def git(*a):
        return subprocess.run(["git", "-C", ROOT] + list(a), capture_output=True, text=True).stdout.strip()
    return {"commit": git("rev-parse", "--short", "HEAD") + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else ""),
            "date": time.strftime("%Y-%m-%d %H:%M"), "host_cpus": os.cpu_count()}


def spent_core_hours(diagnosis):
    return sum(s["core_hours"] for s in diagnosis.get("stages", []))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="*")
    ap.add_argument("--granevo", default=os.path.join(ROOT, "build", "bin", "granevo"))
    ap.add_argument("--out", default=os.path.join(HERE, "results", "forecast_accuracy.json"))
    a = ap.parse_args()
    folders = a.folders or sorted(os.path.dirname(p) for p in glob.glob(os.path.join(ROOT, "build", "bench-cache", "**", "plan.json"),
                                                                      recursive=True))
    rows = []
    scratch = tempfile.mkdtemp(prefix="granevo_forecast_")
    for folder in folders:
        name = os.path.relpath(folder, os.path.join(ROOT, "build", "bench-cache"))
        if not all(os.path.isfile(os.path.join(folder, f)) for f in ("plan.json", "runs.jsonl", "command.json", "diagnosis.json")):
            print(f"{name}: skipped (not a finished diagnosis folder)")
            continue
        recorded = json.load(open(os.path.join(folder, "diagnosis.json")))
        if recorded.get("strategy") != "staged":
            print(f"{name}: skipped ({recorded.get('strategy')} strategy)")
            continue
        copy = os.path.join(scratch, name.replace(os.sep, "_"))
        shutil.copytree(folder, copy)
        for stale in ("diagnosis.json", "report.md"):
            if os.path.exists(os.path.join(copy, stale)):
                os.remove(os.path.join(copy, stale))
        ledger_lines = sum(1 for _ in open(os.path.join(copy, "runs.jsonl")))
        r = subprocess.run([a.granevo, "resume", copy, "--quiet"], capture_output=True, text=True)
        if r.returncode != 0 or not os.path.isfile(os.path.join(copy, "diagnosis.json")):
            print(f"{name}: resume failed (rc {r.returncode}): {r.stderr.strip()[-300:]}")
            continue
        d = json.load(open(os.path.join(copy, "diagnosis.json")))
        new_runs = 0
        for i, line in enumerate(open(os.path.join(copy, "runs.jsonl"))):
            if i >= ledger_lines and '"kind":"run"' in line:
                new_runs += 1
        if new_runs > 0:
            print(f"{name}: skipped: the resume ran {new_runs} new engine runs (the code's design differs from the recorded one)")
            continue
        plan = json.load(open(os.path.join(folder, "plan.json")))
        f = d.get("forecast")
        spent = spent_core_hours(d)
        row = {"diagnosis": name, "verdict": d.get("verdict", {}).get("kind"), "candidates": len(d.get("candidates", [])),
               "spent_core_hours": spent, "spent_runs": d.get("runs"),
               "plan_core_hours": plan["core_hours"], "plan_core_hours_max": plan["core_hours_max"], "plan_runs": plan["runs"],
               "plan_error": (plan["core_hours"] - spent) / spent if spent > 0 else None,
               "recorded_verdict_same": recorded.get("verdict", {}).get("kind") == d.get("verdict", {}).get("kind")}
        if f:
            row.update({"forecast_core_hours": f["core_hours"], "forecast_runs": f["runs"], "forecast_refined": f["refined"],
                        "forecast_pairs": f["pairs"], "done_at_forecast_core_hours": f["core_hours_done"],
                        "forecast_error": (f["core_hours"] - spent) / spent if spent > 0 else None,
                        "refined": [c["effect"] for c in d.get("screening", {}).get("candidates", []) if c.get("refined")]})
        rows.append(row)
        fe = row.get("forecast_error")
        print(f"{name}: spent {spent:.3f} core-h ({row['verdict']}); plan {plan['core_hours']:.3f} ({100 * row['plan_error']:+.0f} %)"
              + (f", forecast {f['core_hours']:.3f} ({100 * fe:+.0f} %; refine {len(f['refined'])}"
                 f"{' + pair' if f['pairs'] else ''}, refined {len(row['refined'])})" if f else ", no forecast"))
    shutil.rmtree(scratch, ignore_errors=True)
    summary = {}
    for key in ("plan_error", "forecast_error"):
        errs = [abs(r[key]) for r in rows if r.get(key) is not None]
        if errs:
            summary[key] = {"median_abs": statistics.median(errs), "max_abs": max(errs), "n": len(errs),
                            "within_30_percent": sum(e <= 0.3 for e in errs)}
            print(f"{key}: median |error| {100 * summary[key]['median_abs']:.0f} %, largest {100 * summary[key]['max_abs']:.0f} %, "
                  f"within 30 %: {summary[key]['within_30_percent']} of {len(errs)}")
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fo:
        json.dump({"provenance": provenance(), "benchmark": "diagnosis cost: plan, forecast after screening, spent",
                   "diagnoses": rows, "summary": summary}, fo, indent=2)
    print("wrote " + os.path.relpath(a.out, ROOT))


if __name__ == "__main__":
    main()
