#!/usr/bin/python3
"""Benchmark: many consecutive packings of the four stock shapes at 40, 85 and 170 kPa, packing
only (loading.stop_after = "packing"), the smallest samples the cell allows: every packing must
consolidate or be regenerated (a new derived seed inside the same run), none may be lost.

    /usr/bin/python3 scripts/bench/dem/packings.py                    # 4 shapes x 3 pressures x 42 seeds = 504
    /usr/bin/python3 scripts/bench/dem/packings.py --seeds 2          # the CI test's size (24)

Per packing it runs `granevo triaxial --set loading.stop_after=packing --seeds K` (one worker
per call, reused for the K seeds) and reads every run's result.json: status, packing
attempts, rejected packings and their reasons, consolidation stress error, packing fraction,
core seconds. Writes --json (default scripts/bench/dem/results/packings.json) with the totals
(packings, regenerated, lost), the rejection reasons, phi per shape and pressure (mean, sd),
the load average, the commit and the machine reference figures (`granevo bench machine`).
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(HERE)))
sys.path.insert(0, HERE)

# The smallest packings the 12-plate cell accepts per shape (the CI test's sizes).
SHAPES = {"sphere": 250, "rod2": 100, "rod3": 130, "tri": 64}


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--granevo", default=os.path.join(ROOT, "build", "bin", "granevo"))
    p.add_argument("--seeds", type=int, default=42)
    p.add_argument("--pressures", default="40000,85000,170000")
    p.add_argument("--shapes", default=",".join(SHAPES))
    p.add_argument("--out", default="/tmp/granevo_bench_packings")
    p.add_argument("--json", default=os.path.join(HERE, "results", "packings.json"))
    p.add_argument("--no-reference", action="store_true", help="skip the machine reference figure")
    a = p.parse_args()
    load0 = loadavg()
    t0 = time.time()
    rows, reasons = [], {}
    total = lost = regenerated = 0
    core = 0.0
    for shape in a.shapes.split(","):
        for p0 in [float(x) for x in a.pressures.split(",")]:
            out = os.path.join(a.out, f"{shape}_{int(p0 / 1e3)}k")
            cmd = [a.granevo, "triaxial", "--shape", shape, "--particles", str(SHAPES[shape]), "--seeds", str(a.seeds),
                   "--confining-pressure", str(p0), "--set", "loading.stop_after=packing",
                   "--out", out, "--no-plot", "--json"]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0 and "error:" in r.stderr:
                print(f"[packings] {shape} {p0:.0f} Pa: {r.stderr.strip()[-300:]}", file=sys.stderr)
            results = []
            for f in sorted(glob.glob(os.path.join(out, "**", "result.json"), recursive=True)):
                with open(f) as fh:
                    j = json.load(fh)
                if "packing_attempts" in j:
                    results.append(j)
            phis = [j["packing_fraction"] for j in results if j.get("status") == "ok" and j.get("packing_fraction")]
            ok = sum(1 for j in results if j.get("status") == "ok")
            regen = sum(1 for j in results if j.get("packing_attempts", 1) > 1)
            for j in results:
                for why in j.get("rejected_packings", []):
                    key = why.split(":")[0][:80]
                    reasons[key] = reasons.get(key, 0) + 1
            n_lost = a.seeds - ok
            total += a.seeds
            lost += n_lost
            regenerated += regen
            core += sum(j.get("core_seconds", 0.0) or 0.0 for j in results)
            mean = sum(phis) / len(phis) if phis else float("nan")
            sd = math.sqrt(sum((x - mean) ** 2 for x in phis) / (len(phis) - 1)) if len(phis) > 1 else float("nan")
            row = {"shape": shape, "clumps": SHAPES[shape], "pressure_Pa": p0, "packings": a.seeds, "ok": ok, "lost": n_lost,
                   "regenerated": regen, "phi_mean": mean, "phi_sd": sd, "exit_code": r.returncode}
            rows.append(row)
            print(f"[packings] {shape:6s} {p0 / 1e3:5.0f} kPa: {ok}/{a.seeds} ok, {regen} regenerated, lost {n_lost}, "
                  f"phi {mean:.4f} +- {sd:.4f}", flush=True)
    ref = None
    if not a.no_reference:  # this machine's figures as the run plan uses them (measured once, cached)
        r = subprocess.run([a.granevo, "bench", "machine", "--json"], capture_output=True, text=True)
        try:
            m = json.loads(r.stdout)
            m.pop("details", None)
            ref = m
        except ValueError:
            ref = {"error": r.stderr.strip()[-300:]}
    try:
        commit = subprocess.check_output(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True).strip()
    except Exception:  # noqa: BLE001
        commit = "unknown"
    summary = {"packings": total, "lost": lost, "regenerated": regenerated, "rejection_reasons": reasons,
               "core_seconds": core, "wall_seconds": time.time() - t0, "rows": rows, "load_before": load0,
               "load_after": loadavg(), "commit": commit, "machine_reference": ref}
    os.makedirs(os.path.dirname(a.json), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(summary, f, indent=1)
    print(f"[packings] {total} packings, {regenerated} regenerated, {lost} lost, {core / 3600:.2f} core-h; {a.json}")
    return 0 if lost == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
