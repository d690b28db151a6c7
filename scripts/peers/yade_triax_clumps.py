# -*- coding: utf-8 -*-
"""YADE peer of the LIGGGHTS multisphere drained triaxial prototype (tools/proto-liggghts in the steering repo).

granevo's copy of ../shared/peers/yade/triax_clumps.py, adapted for scripts/peers/yade_dataset.py. Changes from
the shared peer (nothing else differs):
  * --shape also takes "sphere" (single spheres, no clump) and "dimer" (two touching spheres);
  * --nupd_shear: steps between compression samples (default: --nupd), so that a dataset can be read finely;
  * result.json also records the volume of the cell at the start of compression (V0) and the solid volume (Vs).

Run:  yade -j1 -n -x triax_clumps.py --shape tri --N 200 --seed 1 --out RUN_DIR
Writes RUN_DIR/consol.dat (generation), triax.dat (compression), result.json (timings, moduli).

Protocol (mirrors the gen_triax.py options of the prototype timing runs):
  * N clumps of 3 touching spheres (tri = compact triangle, rod3 = straight), R = 2.5 mm, rho = 1200.
  * Contact (--law viscel, default): ViscElMat + Law2_ScGeom_ViscElPhys_Basic with explicit
    kn = 2*pi*70e6*R, ks = kn/5 and absolute viscous damping gn = zeta*2*sqrt(kn*M/2), gt = zeta*2*sqrt(ks*M/2)
    (zeta = 0.5, M = clump mass): the LIGGGHTS 'hooke/stiffness ... absolute_damping on' model.
    NewtonIntegrator damping = 0. (YADE clamps the normal force at >= 0; LIGGGHTS does not.)
    --law cundall: FrictMat + Law2_ScGeom_FrictPhys_CundallStrack (young = kn/R, poisson = ks/kn gives the
    same kn, ks), no contact damping, NewtonIntegrator local damping --ndamp (default 0.2).
  * Friction grain-grain 0.25, grain-lateral wall 0, grain-platen 0.25 (during generation too).
  * Cell: cuboid of 6 walls driven by TriaxialStressController (axial axis = y), square section L, H = 2 L,
    initial volume Vs/phi0 (phi0 = 0.5 at full size, as the LIGGGHTS cylinder). No gravity.
  * Generation: random sequential insertion (uniform position and orientation, no sphere overlap, inset
    0.5 mm) of clumps with the FINAL centre spacing (2R) and radii 0.5 R (mass/inertia of the final clump);
    radius expansion 0.5R -> R, linear over --ngrow steps, updated every 10 steps (as 'fix adapt 10'), with all
    6 walls servoed to 85 kPa; then consolidation at 85 kPa until |sig_top/sig0-1| < tol, |sig_r/sig0-1| < tol
    and translational KE per clump < 0.5 M vtol^2 (checked every 200 steps, at most --nrelax steps).
  * Servo: stressDamping 0.9 (the default 0.25 chatters with period 2 under this contact damping: the
    servo assumes F = K x, but the dashpot adds cn/(kn dt) = 6.9 times more force per step; stability needs
    1-stressDamping < 0.24). max_vel 1 (lower values let the stress overshoot to MPa during expansion).
  * Compression: y walls strain-controlled at total platen speed rate*H0 (goal2 updated every 200 steps),
    start from rest smoothed by strainDamping = 1-2/nramp (lag nramp/2 steps = the lag of the LIGGGHTS
    1000-step kp ramp); lateral walls stress-controlled at 85 kPa; 1000 + 26000 steps, as in LIGGGHTS.
  * E_lin025 = least-squares slope of sig_eng = F_top/A0 vs (H0-H)/H0 over 0-0.25 % strain, (0, 85 kPa) included.
"""
import sys, os, time, math, json, argparse
import numpy as np
from yade import *
from yade import utils

T_START = time.time()
p = argparse.ArgumentParser()
p.add_argument("--out", default=".")
p.add_argument("--shape", default="tri", choices=["tri", "rod3", "dimer", "sphere"])
p.add_argument("--N", type=int, default=200)
p.add_argument("--R", type=float, default=0.0025)
p.add_argument("--rho", type=float, default=1200.)
p.add_argument("--sigy", type=float, default=70e6)     # kn = 2 pi sigy R
p.add_argument("--ktkn", type=float, default=0.2)
p.add_argument("--mu", type=float, default=0.25)
p.add_argument("--mulat", type=float, default=0.0)
p.add_argument("--muplate", type=float, default=0.25)
p.add_argument("--zeta", type=float, default=0.5)
p.add_argument("--law", default="viscel", choices=["viscel", "cundall"])
p.add_argument("--ndamp", type=float, default=None)     # NewtonIntegrator damping (default 0 viscel, 0.2 cundall)
p.add_argument("--sig", type=float, default=85e3)
p.add_argument("--aspect", type=float, default=2.0)
p.add_argument("--phi0", type=float, default=0.5)
p.add_argument("--rscale", type=float, default=0.5)
p.add_argument("--dt", type=float, default=1.5e-6)
p.add_argument("--verlet", type=float, default=-0.5)   # InsertionSortCollider.verletDist (<0: relative to min radius = Yade default -0.5 -> 0.625 mm)
p.add_argument("--ngrow", type=int, default=20000)
p.add_argument("--growevery", type=int, default=10)
p.add_argument("--nrelax", type=int, default=60000)
p.add_argument("--nupd", type=int, default=200)
p.add_argument("--nupd_shear", type=int, default=None)  # steps between compression samples (default: --nupd)
p.add_argument("--tol", type=float, default=0.01)
p.add_argument("--vtol", type=float, default=3e-3)
p.add_argument("--maxvel", type=float, default=1.0)   # TriaxialStressController.max_vel (per-wall cap: lateral 0.75*maxvel, axial 1.5*maxvel, times (1-stressDamping)/(1-0.8))
p.add_argument("--stressdamp", type=float, default=None)  # TriaxialStressController.stressDamping (default 0.9 viscel, 0.25 cundall)
p.add_argument("--stressdamp_sh", type=float, default=None)  # stressDamping during compression (default: same)
p.add_argument("--rate", type=float, default=1.0)
p.add_argument("--nramp", type=int, default=1000)
p.add_argument("--epsmax", type=float, default=0.04)
p.add_argument("--nshear", type=int, default=None)     # override number of compression steps (partial runs)
p.add_argument("--seed", type=int, default=1)
p.add_argument("--timing", action="store_true")        # O.timingEnabled + yade.timing.stats() at the end (profiling only)
a = p.parse_args(sys.argv[1:])
os.makedirs(a.out, exist_ok=True)

R = a.R; r0 = a.rscale*R
S3 = math.sqrt(3.)
TPL = {"tri": [[0, 0, 0], [1, 0, 0], [0.5, S3/2, 0]], "rod3": [[0, 0, 0], [1, 0, 0], [2, 0, 0]],
       "dimer": [[0, 0, 0], [1, 0, 0]], "sphere": [[0, 0, 0]]}[a.shape]
rel = np.array(TPL, float)*2*R
rel -= rel.mean(axis=0)
nsph = len(rel)
m1 = 4/3.*math.pi*R**3*a.rho
M = nsph*m1
kn = 2*math.pi*a.sigy*R; ks = a.ktkn*kn
gn = a.zeta*2*math.sqrt(kn*M/2); gt = a.zeta*2*math.sqrt(ks*M/2)
Vs = a.N*nsph*4/3.*math.pi*R**3
V0 = Vs/a.phi0
L0 = (V0/a.aspect)**(1/3.); H0i = a.aspect*L0
skin = 0.4*R      # LIGGGHTS neighbour skin; used here only for the insertion inset (0.5 skin), as in gen_triax.py

# ---------------- materials ----------------
if a.law == "viscel":
    def mat(fr, lab):   # explicit parameters: Ip2 combines 1/(1/x1+1/x2) -> give 2x per material
        return O.materials.append(ViscElMat(kn=2*kn, ks=2*ks, cn=2*gn, cs=2*gt, frictionAngle=math.atan(fr),
                                             density=a.rho, young=kn/R, poisson=a.ktkn, label=lab))
    ndamp = 0.0 if a.ndamp is None else a.ndamp
else:
    def mat(fr, lab):   # Ip2_FrictMat: kn = 2 E1 R1 E2 R2/(E1 R1 + E2 R2) = E R (sphere-sphere and box-sphere)
        return O.materials.append(FrictMat(young=kn/R, poisson=a.ktkn, frictionAngle=math.atan(fr), density=a.rho, label=lab))
    ndamp = 0.2 if a.ndamp is None else a.ndamp
# Yade's wall servo moves a wall by (1-stressDamping)*dF/K per step (K = sum of contact kn). With absolute
# viscous contact damping the force also responds to the wall velocity (cn/(kn dt) = 6.9 here), which makes the
# default stressDamping=0.25 chatter with period 2 (stability needs 1-stressDamping < 0.24); use 0.9.
sdamp = a.stressdamp if a.stressdamp is not None else (0.9 if a.law == "viscel" else 0.25)
mGrain = mat(a.mu, "grain"); mLat = mat(a.mulat, "lat"); mPlat = mat(a.muplate, "plat")

# ---------------- walls: ids 0..5 = x-, x+, y-, y+, z-, z+ ----------------
walls = utils.aabbWalls([Vector3(0, 0, 0), Vector3(L0, H0i, L0)], thickness=0, oversizeFactor=1.5, material=mLat)
O.bodies.append(walls)
for wid in (2, 3):
    O.bodies[wid].mat = O.materials[mPlat]

# ---------------- random sequential insertion (sphere-level overlap check at radius r0) ----------------
rng = np.random.default_rng(1000 + a.seed)
def rand_rot():
    u1, u2, u3 = rng.random(3)
    x, y, z, w = (math.sqrt(1-u1)*math.sin(2*math.pi*u2), math.sqrt(1-u1)*math.cos(2*math.pi*u2),
                  math.sqrt(u1)*math.sin(2*math.pi*u3), math.sqrt(u1)*math.cos(2*math.pi*u3))
    return np.array([[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)],
                     [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)],
                     [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]])
lo = np.array([0.5*skin]*3) + r0
hi = np.array([L0, H0i, L0]) - 0.5*skin - r0
ext = np.abs(rel).max()
P = np.empty((a.N*nsph, 3)); npl = 0; ntry_tot = 0
for i in range(a.N):
    for t in range(100000):
        ntry_tot += 1
        c = lo + ext + rng.random(3)*(hi - lo - 2*ext)
        pts = c + rel @ rand_rot().T
        if (pts < lo).any() or (pts > hi).any():
            continue
        if npl:
            d2 = ((P[:npl, None, :] - pts[None, :, :])**2).sum(axis=2)
            if (d2 < (2*r0)**2).any():
                continue
        P[npl:npl+nsph] = pts; npl += nsph
        break
    else:
        raise RuntimeError("insertion failed at clump %d" % i)
clumpIds = []; sphIds = []
for i in range(a.N):
    sp = [utils.sphere(tuple(P[i*nsph+k]), R, material=mGrain) for k in range(nsph)]   # final radius -> final mass/inertia
    if nsph == 1:   # a single sphere is its own body (no clump)
        bid = O.bodies.append(sp[0])
        clumpIds.append(bid); sphIds.append(bid)
        continue
    cid, mids = O.bodies.appendClumped(sp)
    clumpIds.append(cid); sphIds += list(mids)
sphShapes = [O.bodies[i].shape for i in sphIds]
for s in sphShapes:
    s.radius = r0        # shrink radii only (centres stay at final spacing, clump mass/inertia stay final)
Mclump = O.bodies[clumpIds[0]].state.mass
Iclump = O.bodies[clumpIds[0]].state.inertia

# ---------------- engines ----------------
if a.law == "viscel":
    ip2 = Ip2_ViscElMat_ViscElMat_ViscElPhys(); law2 = Law2_ScGeom_ViscElPhys_Basic()
else:
    ip2 = Ip2_FrictMat_FrictMat_FrictPhys(); law2 = Law2_ScGeom_FrictPhys_CundallStrack()
triax = TriaxialStressController(internalCompaction=False, stressMask=7, goal1=-a.sig, goal2=-a.sig, goal3=-a.sig,
                                 max_vel=a.maxvel, stressDamping=sdamp, thickness=0, label="triax")
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=R/r0, label="bo1s"), Bo1_Box_Aabb()], verletDist=a.verlet, label="collider"),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()], [ip2], [law2]),
    triax,
    PyRunner(iterPeriod=a.growevery, command="ctrl()", label="ctrlr"),
    NewtonIntegrator(damping=ndamp, gravity=(0, 0, 0), label="newton"),
]
O.dt = a.dt

def wall_state():
    x0, x1 = O.bodies[0].state.pos[0], O.bodies[1].state.pos[0]
    y0, y1 = O.bodies[2].state.pos[1], O.bodies[3].state.pos[1]
    z0, z1 = O.bodies[4].state.pos[2], O.bodies[5].state.pos[2]
    w, h, d = x1-x0, y1-y0, z1-z0
    f = [O.forces.f(i) for i in range(6)]
    sx = 0.5*(f[1][0]-f[0][0])/(h*d); sz = 0.5*(f[5][2]-f[4][2])/(h*w)
    stop = f[3][1]/(w*d); sbot = -f[2][1]/(w*d)
    return w, h, d, stop, sbot, 0.5*(sx+sz), f[3][1]
def ke_body():
    s = 0.
    for i in clumpIds:
        st = O.bodies[i].state; s += st.mass*st.vel.squaredNorm()
    return 0.5*s/a.N

S = dict(stage="grow", it0=0, t_grow0=None, log_c=[], log_s=[])
fc = open(os.path.join(a.out, "consol.dat"), "w"); fc.write("#step H w d sa sr sb phi ke rmax\n")
ft = open(os.path.join(a.out, "triax.dat"), "w"); ft.write("#step eps sig_eng sig_a_true sig_r sig_bot H w d phi ke\n")
def ctrl():
    it = O.iter
    if S["stage"] == "grow":
        k = it - S["it0"]
        if k < a.ngrow:
            r = r0 + (R - r0)*k/a.ngrow
            for s in sphShapes: s.radius = r
            bo1s.aabbEnlargeFactor = R/r
        else:
            for s in sphShapes: s.radius = R
            bo1s.aabbEnlargeFactor = -1
            S["t_grow"] = time.time() - S["t0"]; S["t1"] = time.time()
            S["stage"] = "relax"; S["it1"] = it
            ctrlr.iterPeriod = a.nupd
        if k % a.nupd == 0:
            w, h, d, st, sb, sr, _ = wall_state()
            fc.write("%d %.8g %.8g %.8g %.8g %.8g %.8g %.6g %.6g %.6g\n" % (it, h, w, d, st, sr, sb, Vs/(w*h*d), ke_body(), sphShapes[0].radius))
        return
    if S["stage"] == "relax":
        w, h, d, st, sb, sr, _ = wall_state()
        ke = ke_body()
        fc.write("%d %.8g %.8g %.8g %.8g %.8g %.8g %.6g %.6g %.6g\n" % (it, h, w, d, st, sr, sb, Vs/(w*h*d), ke, R))
        ok = abs(st/a.sig-1) < a.tol and abs(sr/a.sig-1) < a.tol and ke < 0.5*Mclump*a.vtol**2
        if ok or it - S["it1"] >= a.nrelax:
            S["relaxed"] = ok; S["t_relax"] = time.time() - S["t1"]; S["relax_steps"] = it - S["it1"]
            S["sa0"], S["sr0"], S["phi0"], S["ke0"] = st, sr, Vs/(w*h*d), ke
            # ---- start compression ----
            S["H0"], S["A0"] = h, w*d
            triax.stressMask = 5; triax.goal1 = -a.sig; triax.goal3 = -a.sig
            if a.stressdamp_sh is not None: triax.stressDamping = a.stressdamp_sh
            triax.strainDamping = 1 - 2./max(a.nramp, 2)     # exponential start, time constant nramp/2 steps
            triax.goal2 = -a.rate*S["H0"]/h
            O.bodies[2].state.vel = Vector3(0, 0, 0); O.bodies[3].state.vel = Vector3(0, 0, 0)   # ramp from rest
            S["stage"] = "shear"; S["it2"] = it; S["t2"] = time.time(); S["V0"] = w*h*d
            if a.nupd_shear: ctrlr.iterPeriod = a.nupd_shear
            nup = a.nupd_shear or a.nupd
            S["nsh"] = a.nshear if a.nshear else a.nramp + (int(round(a.epsmax/a.rate/a.dt)) - a.nramp//2)//nup*nup
            ft.write("%d %.8g %.8g %.8g %.8g %.8g %.8g %.8g %.8g %.6g %.6g\n" % (it, 0., st*w*d/S["A0"], 0.5*(st+sb), sr, sb, h, w, d, Vs/(w*h*d), ke))
        return
    if S["stage"] == "shear":
        w, h, d, st, sb, sr, ftop = wall_state()
        eps = (S["H0"]-h)/S["H0"]
        S["log_s"].append((eps, ftop/S["A0"], sr))
        ft.write("%d %.8g %.8g %.8g %.8g %.8g %.8g %.8g %.8g %.6g %.6g\n" % (it, eps, ftop/S["A0"], 0.5*(st+sb), sr, sb, h, w, d, Vs/(w*h*d), ke_body()))
        triax.goal2 = -a.rate*S["H0"]/h
        if it - S["it2"] >= S["nsh"]:
            S["t_shear"] = time.time() - S["t2"]; S["shear_steps"] = it - S["it2"]
            S["stage"] = "done"
            O.pause()

T_SETUP = time.time() - T_START
S["t0"] = time.time()
if a.timing: O.timingEnabled = True
O.run(); O.wait()
if a.timing:
    from yade import timing; timing.stats()
fc.close(); ft.close()

def linfit(E, Sg, e1, e2, s0):
    pts = [(0.0, s0)] + [(e, s) for e, s in zip(E, Sg) if e1 <= e <= e2]
    n = len(pts); sx = sum(q[0] for q in pts); sy = sum(q[1] for q in pts)
    sxx = sum(q[0]**2 for q in pts); sxy = sum(q[0]*q[1] for q in pts)
    return (n*sxy - sx*sy)/(n*sxx - sx*sx) if n > 2 else float('nan')
def interp(E, Sg, e):
    for i in range(1, len(E)):
        if E[i] >= e:
            t = (e-E[i-1])/(E[i]-E[i-1]); return Sg[i-1] + t*(Sg[i]-Sg[i-1])
    return float('nan')
E = [q[0] for q in S["log_s"]]; Sg = [q[1] for q in S["log_s"]]; Sr = [q[2] for q in S["log_s"]]
res = dict(shape=a.shape, N=a.N, seed=a.seed, law=a.law, newton_damping=ndamp, stressDamping=sdamp, max_vel=a.maxvel, dt=a.dt, nthreads=O.numThreads,
           pwave_dt=utils.PWaveTimeStep(), tc=math.sqrt(m1/kn), kn=kn, ks=ks, gn=gn, gt=gt, M_clump=Mclump,
           I_clump=list(Iclump), L0=L0, H0_cell=H0i, insert_tries=ntry_tot,
           t_setup=T_SETUP, t_grow=S.get("t_grow"), t_relax=S.get("t_relax"), t_shear=S.get("t_shear"),
           grow_steps=a.ngrow, relax_steps=S.get("relax_steps"), shear_steps=S.get("shear_steps"), relaxed=S.get("relaxed"),
           sa0=S.get("sa0"), sr0=S.get("sr0"), phi0=S.get("phi0"), H0=S.get("H0"), A0=S.get("A0"), V0=S.get("V0"), Vs=Vs,
           E_lin01=linfit(E, Sg, 0, 0.001, a.sig), E_lin025=linfit(E, Sg, 0, 0.0025, a.sig),
           E_sec05=(interp(E, Sg, 0.005)-a.sig)/0.005, E_sec1=(interp(E, Sg, 0.01)-a.sig)/0.01,
           sig_peak=max(Sg) if Sg else None, eps_end=E[-1] if E else None,
           sr_max_dev=max(abs(x/a.sig-1) for x in Sr) if Sr else None,
           n_inter=O.interactions.countReal(), verletDist=collider.verletDist, t_total_in_script=time.time()-T_START)
json.dump(res, open(os.path.join(a.out, "result.json"), "w"), indent=1)
print("RESULT " + json.dumps(res))
sys.stdout.flush()
