#!/usr/bin/env python3
"""Data no granevo model made: the same drained triaxial test run by another DEM code (YADE), written
as a granevo dataset (manifest.json + one CSV per experiment) with the initial packing fraction.

    /usr/bin/python3 scripts/peers/yade_dataset.py                   # 4 shapes x 40/85/170 kPa, 300 clumps, 2 seeds
    /usr/bin/python3 scripts/peers/yade_dataset.py --seeds 1 --shapes tri --pressures 85000 --out /tmp/yade_tri

It installs YADE (Debian package `yade`, benchmark-only) if missing, runs scripts/peers/yade_triax_clumps.py
(granevo's copy of ../shared/peers/yade/triax_clumps.py with spheres and dimers added; its docstring lists
every change) for sphere / dimer / straight trimer / triangle trimer x 40 / 85 / 170 kPa, at most --jobs (2)
YADE processes at once, each on one thread, and resumes: a run whose result.json exists is not run again.

The peer's physics is granevo's stock model (linear springs k_n = 2 pi 70 MPa R, k_t / k_n = 0.2, friction
0.25 between grains and on the platens, frictionless lateral walls, R = 2.5 mm, rho = 1200, 1 /s to 4 %)
except for the damping (0.5 of critical for the clump's mass, granevo: 0.3 of two spheres') and the sample
preparation: YADE grows the grains from 0.5 R with every wall servoed at the confining stress and the
grains at their full friction 0.25 (granevo: from 0.7 R, isotropic compaction, packing friction 0.1), in a
cuboid cell of 6 walls (granevo: a 12-gon of plates).

Dataset: every curve is the mean of the seeds' curves, read every --step (0.05 %) strain from 0 to --epsmax;
total axial stress = top platen force / initial cross-section; volumetric strain = 1 - V / V0 (compaction
positive) with V the cuboid's volume; initial_packing_fraction = mean over seeds of YADE's phi at the start
of compression, the solid volume of the clumps over the volume enclosed by the 6 walls (the same definition
as granevo's, solid volume over the volume inside the walls, but a cuboid instead of a 12-gon: see
docs/calibration.md, "Sample preparation"). Its uncertainty is --phi-uncertainty (0.002, for the difference
between the two cells' wall effects), the stress uncertainty the reading noise of YADE's instantaneous wall
forces (estimated from the curve's second differences beyond 0.5 % strain, divided by sqrt(seeds)).
Compare it with --measured-sample-factor 1/seeds.

Writes --out (default examples/datasets/yade_peer) and --summary (default
scripts/peers/results/yade_dataset.json: per run phi, wall and CPU time, load average, commit).
"""
import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
PEER = os.path.join(HERE, "yade_triax_clumps.py")
R = 0.0025
SHAPES = {  # granevo id prefix, YADE shape, centres (metres), words
    "sphere": ("sphere", "sphere", [[0, 0, 0]]),
    "dimer": ("dimer", "dimer", [[0, 0, 0], [2 * R, 0, 0]]),
    "rod3": ("rod3", "rod3", [[0, 0, 0], [2 * R, 0, 0], [4 * R, 0, 0]]),
    "tri": ("tri", "tri", [[0, 0, 0], [2 * R, 0, 0], [R, R * math.sqrt(3.0), 0]]),
}


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def commit():
    try:
        return subprocess.check_output(["git", "-C", ROOT, "rev-parse", "HEAD"], text=True).strip()
    except Exception:
        return "unknown"


def ensure_yade():
    if shutil.which("yade"):
        return
    print("[yade_dataset] installing yade (apt-get install -y yade)", file=sys.stderr)
    sudo = [] if os.geteuid() == 0 else ["sudo"]
    subprocess.check_call(sudo + ["apt-get", "install", "-y", "yade"], env=dict(os.environ, DEBIAN_FRONTEND="noninteractive"))


def read_triax(run_dir):
    """The compression samples: strain, total axial stress, volumetric strain."""
    eps, sig, vol = [], [], []
    v0 = None
    with open(os.path.join(run_dir, "triax.dat")) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            c = [float(x) for x in line.split()]
            # step eps sig_eng sig_a_true sig_r sig_bot H w d phi ke
            v = c[6] * c[7] * c[8]
            if v0 is None:
                v0 = v
            if eps and not c[1] > eps[-1]:
                continue
            eps.append(c[1]); sig.append(c[2]); vol.append(1.0 - v / v0)
    return eps, sig, vol


def interp(x, y, at):
    if at < x[0] or at > x[-1]:
        return None
    lo, hi = 0, len(x) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if x[mid] <= at:
            lo = mid
        else:
            hi = mid
    if x[hi] == at:
        return y[hi]
    t = (at - x[lo]) / (x[hi] - x[lo])
    return y[lo] + t * (y[hi] - y[lo])


def reading_noise(eps, y, from_strain=0.005):
    """One-sigma noise of single readings from second differences: Var(y_i - (y_i-1 + y_i+1)/2) = 1.5 s^2."""
    d = [y[i] - 0.5 * (y[i - 1] + y[i + 1]) for i in range(1, len(y) - 1) if eps[i] >= from_strain]
    if len(d) < 5:
        return 0.0
    return math.sqrt(sum(v * v for v in d) / len(d) / 1.5)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=os.path.join(ROOT, "examples", "datasets", "yade_peer"))
    p.add_argument("--runs", default="/tmp/granevo_yade_runs", help="YADE run folders (kept; resumable)")
    p.add_argument("--summary", default=os.path.join(HERE, "results", "yade_dataset.json"))
    p.add_argument("--shapes", default="sphere,dimer,rod3,tri")
    p.add_argument("--pressures", default="40000,85000,170000")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--N", type=int, default=300)
    p.add_argument("--epsmax", type=float, default=0.04)
    p.add_argument("--step", type=float, default=0.0005, help="dataset strain spacing (0.05 %%)")
    p.add_argument("--nupd-shear", type=int, default=100, help="YADE steps between compression samples")
    p.add_argument("--jobs", type=int, default=2, help="YADE processes at once (at most 2 on this machine)")
    p.add_argument("--phi-uncertainty", type=float, default=0.002)
    a = p.parse_args()
    ensure_yade()
    shapes = a.shapes.split(",")
    pressures = [float(x) for x in a.pressures.split(",")]
    for s in shapes:
        if s not in SHAPES:
            sys.exit("unknown shape %s (known: %s)" % (s, ", ".join(SHAPES)))
    runs = []
    for s in shapes:
        for pr in pressures:
            for seed in range(1, a.seeds + 1):
                eid = "%s_p%03dk" % (SHAPES[s][0], int(round(pr / 1e3)))
                runs.append(dict(shape=s, pressure=pr, seed=seed, id=eid,
                                 dir=os.path.join(a.runs, "%s_N%d_seed%d" % (eid, a.N, seed))))
    load_before = loadavg()
    t0 = time.time()
    pending = [r for r in runs if not os.path.exists(os.path.join(r["dir"], "result.json"))]
    active = []
    print("[yade_dataset] %d runs, %d to do, %d at once" % (len(runs), len(pending), a.jobs), file=sys.stderr)
    while pending or active:
        while pending and len(active) < a.jobs:
            r = pending.pop(0)
            os.makedirs(r["dir"], exist_ok=True)
            cmd = ["yade", "-j1", "-n", "-x", PEER, "--shape", SHAPES[r["shape"]][1], "--N", str(a.N), "--sig", str(r["pressure"]),
                   "--seed", str(r["seed"]), "--epsmax", str(a.epsmax), "--nupd_shear", str(a.nupd_shear), "--out", r["dir"]]
            log = open(os.path.join(r["dir"], "yade.log"), "w")
            r["start"] = time.time()
            r["proc"] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, OMP_NUM_THREADS="1"))
            active.append(r)
            print("[yade_dataset] started %s seed %d" % (r["id"], r["seed"]), file=sys.stderr)
        pid, status, usage = os.wait4(-1, 0)
        for r in list(active):
            if r["proc"].pid == pid:
                active.remove(r)
                r["wall_s"] = time.time() - r["start"]
                r["cpu_s"] = usage.ru_utime + usage.ru_stime
                ok = status == 0 and os.path.exists(os.path.join(r["dir"], "result.json"))
                with open(os.path.join(r["dir"], "timing.json"), "w") as f:
                    json.dump({"wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "exit_status": status}, f)
                print("[yade_dataset] %s seed %d %s in %.0f s (cpu %.0f s)" % (r["id"], r["seed"], "ok" if ok else "FAILED",
                                                                           r["wall_s"], r["cpu_s"]), file=sys.stderr)
    load_after = loadavg()

    # The dataset: one experiment per (shape, pressure), the mean over its seeds.
    os.makedirs(a.out, exist_ok=True)
    for f in os.listdir(a.out):
        if f.endswith(".csv"):
            os.remove(os.path.join(a.out, f))
    experiments, summary_runs = [], []
    grid = [round(k * a.step, 10) for k in range(int(round(a.epsmax / a.step)) + 1)]
    for s in shapes:
        for pr in pressures:
            eid = "%s_p%03dk" % (SHAPES[s][0], int(round(pr / 1e3)))
            members = [r for r in runs if r["id"] == eid]
            curves, phis, noise_s, noise_v = [], [], [], []
            for r in members:
                res = json.load(open(os.path.join(r["dir"], "result.json")))
                timing = json.load(open(os.path.join(r["dir"], "timing.json"))) if os.path.exists(os.path.join(r["dir"], "timing.json")) else {}
                eps, sig, vol = read_triax(r["dir"])
                curves.append((eps, sig, vol))
                phis.append(res["phi0"])
                noise_s.append(reading_noise(eps, sig))
                noise_v.append(reading_noise(eps, vol))
                summary_runs.append(dict(id=eid, seed=r["seed"], phi0=res["phi0"], relaxed=res.get("relaxed"),
                                         relax_steps=res.get("relax_steps"), sa0=res.get("sa0"), sr0=res.get("sr0"),
                                         E_lin025=res.get("E_lin025"), eps_end=res.get("eps_end"),
                                         wall_s=timing.get("wall_s"), cpu_s=timing.get("cpu_s"),
                                         reading_noise_Pa=noise_s[-1]))
            m = len(curves)
            rows = []
            for e in grid:
                vals = [interp(c[0], c[1], e) for c in curves]
                vvals = [interp(c[0], c[2], e) for c in curves]
                if e == 0.0:  # the first sample is at strain 0
                    vals = [c[1][0] for c in curves]
                    vvals = [0.0 for c in curves]
                if any(v is None for v in vals + vvals):
                    continue
                rows.append((e, sum(vals) / m, sum(vvals) / m))
            fname = eid + ".csv"
            with open(os.path.join(a.out, fname), "w") as f:
                f.write("axial_strain,axial_stress_Pa,volumetric_strain\n")
                for e, sv, vv in rows:
                    f.write("%r,%.6f,%.9g\n" % (e, sv, vv))
            phi = sum(phis) / m
            experiments.append({
                "id": eid,
                "shape": {"sphere_radius_m": R, "centers_m": SHAPES[s][2]},
                "confining_pressure_Pa": pr,
                "n_particles": a.N,
                "strain_rate_per_s": 1.0,
                "file": fname,
                "stress_uncertainty_Pa": round(max(noise_s) / math.sqrt(m), 1),
                "volumetric_strain_uncertainty": float("%.3g" % max(max(noise_v) / math.sqrt(m), 1e-6)),
                "initial_packing_fraction": round(phi, 5),
                "initial_packing_fraction_uncertainty": a.phi_uncertainty,
                "notes": "YADE 2023.02a, %d clumps, mean of %d packings (seeds %s; phi0 %s)" % (
                    a.N, m, ", ".join(str(r["seed"]) for r in members), ", ".join("%.4f" % v for v in phis)),
            })
    manifest = {
        "name": "yade-peer",
        "units": "SI",
        "description": ("Triaxial tests run by YADE 2023.02a (scripts/peers/yade_dataset.py, scripts/peers/yade_triax_clumps.py), "
                        "not by granevo: spheres, dimers, straight and triangle trimers (R = 2.5 mm, rho = 1200) x 40/85/170 kPa, "
                        "%d clumps, 1 /s to %g %%, each curve the mean of %d packings read every %g %% strain (compare with "
                        "--measured-sample-factor %g). Same nominal physics as granevo's stock model (linear springs, k_t/k_n 0.2, "
                        "friction 0.25, frictionless lateral walls) except damping 0.5 and the sample preparation: grains grown "
                        "from 0.5 R at their full friction 0.25 with the walls servoed at the confining stress, in a cuboid "
                        "cell of 6 walls. initial_packing_fraction: solid volume / cuboid volume at the start of compression."
                        % (a.N, 100 * a.epsmax, a.seeds, 100 * a.step, 1.0 / a.seeds)),
        "experiments": experiments,
    }
    with open(os.path.join(a.out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=2)
        f.write("\n")
    os.makedirs(os.path.dirname(a.summary), exist_ok=True)
    total_cpu = sum(r["cpu_s"] or 0 for r in summary_runs)
    with open(a.summary, "w") as f:
        json.dump({"commit": commit(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "yade": subprocess.run(
            ["dpkg-query", "-W", "-f=${Version}", "yade"], capture_output=True, text=True).stdout,
                   "load_average_before": load_before, "load_average_after": load_after,
                   "wall_s_this_invocation": time.time() - t0, "cpu_s_all_runs": total_cpu,
                   "N": a.N, "seeds": a.seeds, "epsmax": a.epsmax, "runs": summary_runs}, f, indent=1)
        f.write("\n")
    print("wrote %d experiments to %s (YADE CPU time %.2f core-hours)" % (len(experiments), a.out, total_cpu / 3600.0))


if __name__ == "__main__":
    main()
