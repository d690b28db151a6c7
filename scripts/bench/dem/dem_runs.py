#!/usr/bin/python3
"""Shared helpers for the DEM benchmarks: run `granevo triaxial` for one configuration and
seed (in a worker process, niced), cache every finished run in a JSONL file so an interrupted
benchmark resumes, and summarise replicate statistics.

Used by the benchmarks in this folder (cost, precision, landscape, limit, overhead, fast_rate,
rate_rule, peer_speed); not run directly.
"""
import json
import math
import os
import resource
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
GRANEVO = os.environ.get("GRANEVO", os.path.join(ROOT, "build", "bin", "granevo"))


def provenance():
    """The commit and binary the figures come from."""
    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip() != ""
    except OSError:
        commit, dirty = "unknown", False
    return {"commit": commit + ("+dirty" if dirty else ""), "granevo": GRANEVO, "host_cpus": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M"), "loadavg_before": loadavg()}


def loadavg():
    """/proc/loadavg now (1, 5 and 15 minute load averages)."""
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def machine_figure(work_dir, steps=6000):
    """The machine reference figure of a DEM benchmark: LIGGGHTS' own microseconds per
    sphere-step (CPU) for 200 triangle trimers in a periodic box at 85 kPa (the 'clumps'
    reference deck, reference.py), measured now. Runs a packing-only granevo run for the deck."""
    import reference
    out = os.path.join(work_dir, "machine_figure")
    cmd = ["nice", "-n", "10", GRANEVO, "triaxial", "--shape", "tri", "--particles", "200", "--seed", "1",
           "--set", "loading.stop_after=\"packing\"", "--json", "--no-plot", "--out", out]
    subprocess.run(cmd, capture_output=True, text=True)
    r = reference.reference_run("clumps", out, os.path.join(work_dir, "machine_figure_ref"), steps)
    return {"deck": "scripts/bench/dem/reference/periodic.in (clumps), 200 triangle trimers, 85 kPa",
            "us_per_sphere_step_cpu": r["us_per_sphere_step_cpu"], "us_per_sphere_step_wall": r["us_per_sphere_step_loop"],
            "timed_steps": steps, "loadavg": loadavg()}


def timed(cmd, log_path=None):
    """Runs cmd to completion (output to log_path, or discarded); returns (wall s, CPU s of the
    child process tree, return code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.time()
    with open(log_path or os.devnull, "w") as out:
        rc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT).returncode
    wall = time.time() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), rc


def write_report(path, report, partial=False):
    """Writes a benchmark's report JSON; partial=True writes PATH.partial (the rows so far, for
    a benchmark that is stopped), and the final write removes it."""
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path + ".partial" if partial else path, "w") as f:
        json.dump(report, f, indent=1)
    if not partial and os.path.exists(path + ".partial"):
        os.remove(path + ".partial")


def print_machine_figures(report):
    print("machine figure (LIGGGHTS us/sphere-step, CPU):", report["machine_figure_before"].get("us_per_sphere_step_cpu"),
          "->", report["machine_figure_after"].get("us_per_sphere_step_cpu"))


def run_key(config, seed):
    return json.dumps({"c": config, "seed": seed}, sort_keys=True)


def load_cache(path):
    cache = {}
    if os.path.exists(path):
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line:
                    rec = json.loads(line)
                    cache[rec["key"]] = rec["result"]
    return cache


def triaxial(config, seed, work_dir, cache, cache_path, keep_curve=False):
    """Runs one test (or returns the cached result). config: dict with 'shape' or 'angles',
    'particles', and 'set' (protocol overrides key.path -> value)."""
    key = run_key(config, seed)
    if key in cache:
        return cache[key]
    out = os.path.join(work_dir, f"run_{abs(hash(key)) % 10**12:012d}")
    cmd = ["nice", "-n", "10", GRANEVO, "triaxial", "--out", out, "--seed", str(seed), "--json", "--no-plot"]
    if config.get("fitness"):
        cmd.append("--fitness")
    if "shape" in config:
        cmd += ["--shape", config["shape"]]
    else:
        cmd += ["--angles=" + ",".join(repr(a) for a in config["angles"])]
    cmd += ["--particles", str(config["particles"])]
    for k, v in sorted(config.get("set", {}).items()):
        cmd += ["--set", f"{k}={json.dumps(v)}"]
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t0
    try:
        result = json.loads(p.stdout)
    except json.JSONDecodeError:
        result = {"status": "failed", "message": "no JSON from granevo: " + p.stderr[-500:]}
    result["bench_wall_seconds"] = wall
    if keep_curve and os.path.exists(os.path.join(out, "stress_strain.csv")):
        result["curve_csv"] = os.path.join(out, "stress_strain.csv")
    loop = loop_seconds(os.path.join(out, "log"))
    if loop is not None:
        result["liggghts_loop_seconds"] = loop
    with open(cache_path, "a") as f:
        f.write(json.dumps({"key": key, "result": result}) + "\n")
    cache[key] = result
    return result


def loop_seconds(log_path):
    """Sum of LIGGGHTS' own 'Loop time of X' over every run in a log."""
    if not os.path.exists(log_path):
        return None
    total = 0.0
    with open(log_path) as f:
        for line in f:
            if line.startswith("Loop time of "):
                total += float(line.split()[3])
    return total


def stats(values):
    v = [x for x in values if x is not None and math.isfinite(x)]
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": None, "stddev": None, "stderr": None, "cv": None}
    m = sum(v) / n
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (n - 1)) if n > 1 else None
    return {"n": n, "mean": m, "stddev": sd, "stderr": sd / math.sqrt(n) if sd is not None else None,
            "cv": sd / abs(m) if sd is not None and m else None}


WINDOWS = [0.0005, 0.001, 0.0025, 0.005]


def window_slopes(csv_path):
    """Least-squares slopes of axial stress over [0, w] on the loading branch, for each w in
    WINDOWS, from a run's stress_strain.csv (the library's initial-slope estimator with
    analysis.window_strain = w)."""
    import csv
    eps, sig = [], []
    with open(csv_path) as f:
        for row in csv.DictReader(f):
            if int(row["phase"]) == 0 and (not eps or float(row["axial_strain"]) >= eps[-1]):
                eps.append(float(row["axial_strain"]))
                sig.append(float(row["axial_stress_Pa"]))
    out = {}
    for w in WINDOWS:
        x = [e for e in eps if e <= w * (1 + 1e-9)]
        y = sig[:len(x)]
        n = len(x)
        if n < 3 or x[-1] < 0.9 * w:
            continue
        mx, my = sum(x) / n, sum(y) / n
        sxx = sum((a - mx) ** 2 for a in x)
        out[f"slope-0-{100 * w:g}%"] = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sxx
    return out


def estimators(result):
    """Every modulus estimator of one run result, by name (Pa)."""
    m = result.get("moduli", {})
    out = {"small-strain-slope": m.get("small_strain_slope_Pa"), "initial-slope": m.get("initial_slope_Pa"),
           "hyperbolic": m.get("hyperbolic_Pa"),
           "unload-reload": m.get("unload_reload_Pa"), "reload": m.get("reload_Pa")}
    for s in m.get("secants", []):
        out[f"secant-{100 * s['strain']:g}%"] = s.get("modulus_Pa")
    csv_path = os.path.join(result.get("run_dir", ""), "stress_strain.csv")
    if result.get("status") == "ok" and os.path.exists(csv_path):
        out.update(window_slopes(csv_path))
    return out


def log(*args):
    print(*args, file=sys.stderr, flush=True)
