#!/usr/bin/python3
"""granevo vs the YADE peer (../shared/peers/yade/triax_clumps.py), the same triaxial test of
triangle trimers run interleaved on one machine: whole-process wall and CPU time of each code,
seed by seed, their ratios, and the machine's reference figure (LIGGGHTS' own microseconds per
sphere-step, dem_runs.machine_figure) measured before and after.

    /usr/bin/python3 scripts/bench/dem/peer_speed.py [--sizes 200,2000] [--seeds 2]
        [--out scripts/bench/dem/results/peer_speed.json]

granevo: `granevo triaxial --shape tri --particles N --seed S` (default protocol: pack,
consolidate to 85 kPa, compress to 4 %; its own worker process); YADE: `yade -j1 -n -x
triax_clumps.py --shape tri --N N --seed S` (one thread). One run at a time, alternating codes
(granevo first for odd seeds, YADE first for even ones), so both see the same machine load;
neither is niced. Costs are the child process tree's CPU time (getrusage) and wall time. A YADE
run needs the `yade` package (tools/install-deps does not install it: it is a peer, not a
dependency); without it the script stops with that message. Finished runs are cached in
build/bench-cache/peer_speed/runs.jsonl (rerun to resume; --fresh to discard).
"""
import argparse
import json
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dem_runs import GRANEVO, ROOT, loadavg, machine_figure, print_machine_figures, provenance, timed  # noqa: E402

PEER = os.environ.get("YADE_PEER", os.path.abspath(os.path.join(ROOT, "..", "shared", "peers", "yade", "triax_clumps.py")))


def run_granevo(n, seed, work):
    out = os.path.join(work, f"granevo_N{n}_s{seed}")
    shutil.rmtree(out, ignore_errors=True)
    wall, cpu, rc = timed([GRANEVO, "triaxial", "--shape", "tri", "--particles", str(n), "--seed", str(seed), "--json",
                           "--no-plot", "--out", out], out + ".log")
    rec = {"code": "granevo", "N": n, "seed": seed, "wall_s": wall, "cpu_s": cpu, "rc": rc}
    try:
        r = json.load(open(os.path.join(out, "result.json")))
        rec.update({"status": r.get("status"), "modulus_MPa": (r.get("youngs_modulus_Pa") or 0) / 1e6,
                    "steps": r.get("steps"), "spheres": r.get("spheres"), "engine_core_s": r.get("core_seconds"),
                    "settle_steps": r.get("settle_steps"),
                    "stages": {s["name"]: s.get("core_seconds") for s in r.get("stages", [])}})
    except (OSError, ValueError, KeyError, TypeError) as e:
        rec["error"] = str(e)
    return rec


def run_yade(n, seed, work):
    out = os.path.join(work, f"yade_N{n}_s{seed}")
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    wall, cpu, rc = timed(["yade", "-j1", "-n", "-x", PEER, "--shape", "tri", "--N", str(n), "--seed", str(seed),
                           "--out", out], out + ".log")
    rec = {"code": "yade", "N": n, "seed": seed, "wall_s": wall, "cpu_s": cpu, "rc": rc}
    try:
        r = json.load(open(os.path.join(out, "result.json")))
        rec["result"] = {k: v for k, v in r.items() if not isinstance(v, (list, dict))}
    except (OSError, ValueError) as e:
        rec["error"] = str(e)
    return rec


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="200,2000")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--out", default=os.path.join(ROOT, "scripts", "bench", "dem", "results", "peer_speed.json"))
    a = ap.parse_args()
    if shutil.which("yade") is None:
        sys.exit("peer_speed.py: the YADE peer needs the `yade` executable (apt-get install -y yade)")
    if not os.path.isfile(PEER):
        sys.exit(f"peer_speed.py: no YADE peer script at {PEER} (set YADE_PEER)")
    work = os.path.join(ROOT, "build", "bench-cache", "peer_speed")
    os.makedirs(work, exist_ok=True)
    cache_path = os.path.join(work, "runs.jsonl")
    if a.fresh and os.path.exists(cache_path):
        os.remove(cache_path)
    cache = {}
    if os.path.exists(cache_path):
        for line in open(cache_path):
            if line.strip():
                r = json.loads(line)
                cache[(r["code"], r["N"], r["seed"])] = r
    report = {"provenance": provenance(), "benchmark": "granevo vs the YADE peer, triangle trimers, full test to 4 %",
              "peer": PEER, "machine_figure_before": machine_figure(work)}
    print("machine figure:", report["machine_figure_before"], flush=True)
    rows = []
    for n in [int(s) for s in a.sizes.split(",")]:
        for seed in range(1, a.seeds + 1):
            order = ("granevo", "yade") if seed % 2 else ("yade", "granevo")
            pair = {}
            for code in order:
                key = (code, n, seed)
                if key not in cache:
                    print(f"{code} N={n} seed {seed} ...", flush=True)
                    rec = run_granevo(n, seed, work) if code == "granevo" else run_yade(n, seed, work)
                    rec["loadavg_after"] = loadavg()
                    cache[key] = rec
                    with open(cache_path, "a") as f:
                        f.write(json.dumps(rec) + "\n")
                pair[code] = cache[key]
                print(f"  {code}: {pair[code]['wall_s']:.1f} s wall, {pair[code]['cpu_s']:.1f} core-s, rc {pair[code]['rc']}",
                      flush=True)
            g, y = pair["granevo"], pair["yade"]
            rows.append({"N": n, "seed": seed, "granevo": g, "yade": y,
                         "ratio_wall": y["wall_s"] / g["wall_s"], "ratio_cpu": y["cpu_s"] / g["cpu_s"]})
    report["machine_figure_after"] = machine_figure(work)
    summary = {}
    for n in sorted({r["N"] for r in rows}):
        rs = [r for r in rows if r["N"] == n]
        gw = sum(r["granevo"]["cpu_s"] for r in rs)
        yw = sum(r["yade"]["cpu_s"] for r in rs)
        summary[str(n)] = {"runs_per_code": len(rs), "granevo_cpu_s_mean": gw / len(rs), "yade_cpu_s_mean": yw / len(rs),
                           "ratio_cpu_of_totals": yw / gw,
                           "ratio_wall_of_totals": sum(r["yade"]["wall_s"] for r in rs) / sum(r["granevo"]["wall_s"] for r in rs),
                           "granevo_modulus_MPa": [r["granevo"].get("modulus_MPa") for r in rs]}
    report["rows"], report["summary"] = rows, summary
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"{'N':>6} {'granevo core-s':>15} {'YADE core-s':>12} {'YADE/granevo':>13}")
    for n, s in summary.items():
        print(f"{n:>6} {s['granevo_cpu_s_mean']:15.1f} {s['yade_cpu_s_mean']:12.1f} {s['ratio_cpu_of_totals']:13.2f}")
    print_machine_figures(report)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
