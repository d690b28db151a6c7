#!/usr/bin/python3
"""LIGGGHTS reference decks for the DEM benchmarks: the per-sphere-step cost of LIGGGHTS itself
for granevo's spheres, contact law, time step and neighbour settings, at the same pressure,
without granevo (scripts/bench/dem/reference/*.in, run by the `liggghts` executable).

    kinds: "spheres"  periodic box, the clumps' spheres as single spheres (no multisphere)
           "clumps"   periodic box, the clumps (fix multisphere)
           "walls"    the clumps in granevo's cell: 12 lateral plates + 2 platens, 14 static
                      mesh walls, sized to granevo's consolidated sample

Every line of the contact law, the neighbour settings, the time step and the particle
templates is copied from a deck granevo rendered (RUN_DIR/deck), so the physics is the same by
construction. The packing is grown from 0.6 R to the confining pressure (pressure-controlled
radius expansion, reference/grow_to_pressure.in), then a timed run at the grains' friction.
The timed run's cost is read as the liggghts process's CPU time between two markers of its
log (from /proc/PID/stat) and as LIGGGHTS' own "Loop time" (wall).

Used by limit.py, peer_speed.py and the machine figure; `reference_run(...)` is the entry point. Also the machine
figure every DEM benchmark JSON records: machine_figure() = the "clumps" deck at 200 triangle
trimers (us per sphere-step of LIGGGHTS itself on this machine, now).
"""
import json
import math
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DECKS = os.path.join(HERE, "reference")
LIGGGHTS = os.environ.get("LIGGGHTS", "liggghts")
CLK_TCK = os.sysconf("SC_CLK_TCK")


def deck_lines(deck_text):
    """The lines of a rendered granevo deck the references copy, by role."""
    lines = [l.strip() for l in deck_text.splitlines()]
    pick = lambda pred: [l for l in lines if pred(l)]  # noqa: E731
    common = pick(lambda l: l.startswith("neighbor ") or l.startswith("neigh_modify") or l.startswith("timestep")
                  or l.startswith("pair_style") or l.startswith("pair_coeff")
                  or (l.startswith("fix") and " property/global " in l and "coefficientFriction" not in l))
    friction = pick(lambda l: l.startswith("fix") and "property/global coefficientFriction" in l)
    templates = pick(lambda l: l.startswith("fix") and (" particletemplate/" in l or " particledistribution/" in l))
    wall = pick(lambda l: l.startswith("fix") and " wall/gran " in l)
    multisphere = any(" particletemplate/multisphere " in l for l in templates)
    # setup defines the grains' friction, the insert stage the packing friction, packed the grains' again
    return {"common": common, "friction": friction[0], "packing_friction": friction[1] if len(friction) > 1 else friction[0],
            "templates": templates, "wall": wall[0] if wall else None, "multisphere": multisphere}


def scale_template_radii(line, factor):
    """A particle template line with every sphere radius multiplied by `factor` (mass and
    inertia, given explicitly, stay the full-size ones)."""
    if " particletemplate/multisphere " in line:
        head, rest = line.split(" spheres ", 1)
        values, tail = re.match(r"([-0-9.eE+ ]+?)\s+(type .*)", rest).groups()
        v = [float(x) for x in values.split()]
        for i in range(3, len(v), 4):
            v[i] *= factor
        return head + " spheres " + " ".join(repr(x) for x in v) + " " + tail
    if " particletemplate/sphere " in line:
        return re.sub(r"radius constant (\S+)", lambda m: f"radius constant {float(m.group(1)) * factor!r}", line)
    return line


def sphere_templates(lines, full_radius, factor):
    """Single-sphere templates standing for the clumps' spheres (the 'spheres' reference)."""
    t = [l for l in lines if " particletemplate/multisphere " in l][0]
    seed = t.split()[4]
    density = re.search(r"density constant (\S+)", t).group(1)
    dist = [l for l in lines if " particledistribution/" in l][0].split()
    return [f"fix pts1 all particletemplate/sphere {seed} atom_type 1 density constant {density} radius constant {full_radius * factor!r}",
            f"fix pdd all particledistribution/discrete {dist[4]} 1 pts1 1.0"]


def rectangle_stl(name, center, u, v, hu, hv):
    def sub(a, b): return [a[i] - b[i] for i in range(3)]  # noqa: E704
    def add(a, b): return [a[i] + b[i] for i in range(3)]  # noqa: E704
    def mul(a, s): return [a[i] * s for i in range(3)]  # noqa: E704
    def cross(a, b): return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]  # noqa: E704
    p0 = sub(sub(center, mul(u, hu)), mul(v, hv)); p1 = sub(add(center, mul(u, hu)), mul(v, hv))  # noqa: E702
    p2 = add(add(center, mul(u, hu)), mul(v, hv)); p3 = add(sub(center, mul(u, hu)), mul(v, hv))  # noqa: E702
    out = [f"solid {name}"]
    for a, b, c in ((p0, p1, p2), (p0, p2, p3)):
        n = cross(sub(b, a), sub(c, a)); ln = math.sqrt(sum(x * x for x in n)); n = [x / ln for x in n]  # noqa: E702
        out += [f" facet normal {n[0]!r} {n[1]!r} {n[2]!r}", "  outer loop"]
        out += [f"   vertex {p[0]!r} {p[1]!r} {p[2]!r}" for p in (a, b, c)]
        out += ["  endloop", " endfacet"]
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


def write_cell(work, plates, apothem, height, wall_line):
    """granevo's cell at a given size as 14 static stress meshes (the 'walls' reference); returns
    the pressure variable (mean of 2 x lateral and axial wall stress) and the box extents."""
    os.makedirs(os.path.join(work, "mesh"), exist_ok=True)
    side = 2 * apothem * math.tan(math.pi / plates)
    zlo, zhi = -0.05 * height, 1.05 * height
    fixes, lateral = [], []
    for i in range(plates):
        t = 2 * math.pi * i / plates
        n = (math.cos(t), math.sin(t))
        stl = os.path.join(work, "mesh", f"side{i}.stl")
        with open(stl, "w") as f:
            f.write(rectangle_stl(f"side{i}", [apothem * n[0], apothem * n[1], 0.5 * (zlo + zhi)], [-n[1], n[0], 0],
                                  [0, 0, 1], 1.25 * side / 2, 0.5 * (zhi - zlo)))
        fixes.append(f"fix side{i} all mesh/surface/stress file {stl} type 2")
        lateral.append(f"f_side{i}[1]*({n[0]!r})+f_side{i}[2]*({n[1]!r})")
    platen = 1.1 * 1.05 * apothem / math.cos(math.pi / plates)
    for name, z, typ in (("top", height, 3), ("bottom", 0.0, 3)):
        stl = os.path.join(work, "mesh", f"{name}.stl")
        with open(stl, "w") as f:
            f.write(rectangle_stl(name, [0, 0, z], [1, 0, 0], [0, 1, 0], platen, platen))
        fixes.append(f"fix {name} all mesh/surface/stress file {stl} type {typ}")
    # The wall/gran line of granevo's deck, on these meshes (the same model chain).
    fixes.append(wall_line)
    # Compaction: plates and top platen in at strain rate v_rate (compact_cell.in).
    moves = [f"fix move_side{i} all move/mesh mesh side{i} linear "
             f"$(-v_rate*{apothem * math.cos(2 * math.pi * i / plates)!r}) $(-v_rate*{apothem * math.sin(2 * math.pi * i / plates)!r}) 0"
             for i in range(plates)]
    moves.append(f"fix move_top all move/mesh mesh top linear 0 0 $(-v_rate*{height!r})")
    with open(os.path.join(work, "move_walls.in"), "w") as f:
        f.write("\n".join(moves) + "\n")
    with open(os.path.join(work, "unmove_walls.in"), "w") as f:
        f.write("\n".join(f"unfix {m.split()[1]}" for m in moves) + "\n")
    lateral_area = plates * side * height
    section = plates * math.tan(math.pi / plates) * apothem ** 2
    pn = f"(2*({'+'.join(lateral)})/{lateral_area!r}+(f_top[3]-f_bottom[3])/(2*{section!r}))/3"
    with open(os.path.join(work, "walls_fixes.in"), "w") as f:
        f.write("\n".join(fixes) + f"\nvariable pn equal {pn}\n")
    box = 1.2 * max(platen, math.hypot(1.05 * apothem, 1.25 * side / 2))
    return {"B": box, "zlo": -0.1 * height, "zhi": 1.1 * height, "rins": apothem - 0.05e-3, "hins": height - 0.1e-3}


def cpu_of(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def run_liggghts(deck, work, variables, timeout=7200):
    """Runs one reference deck; returns the timed run's CPU seconds (between the log markers),
    its LIGGGHTS loop time, and the 'granevo-bench' figures the deck printed."""
    log = os.path.join(work, "log")
    if os.path.exists(log):
        os.remove(log)
    # Screen output line-buffered to a file: LIGGGHTS' error message is lost from the log
    # (buffered) when it aborts.
    screen = os.path.join(work, "screen")
    cmd = ["nice", "-n", "10"] + os.environ.get("REFERENCE_WRAPPER", "").split() + ["stdbuf", "-oL", LIGGGHTS, "-in", os.path.join(DECKS, deck), "-log", log,
           "-var", "decks", DECKS]
    for k, v in variables.items():
        cmd += ["-var", k, str(v)]
    p = subprocess.Popen(cmd, stdout=open(screen, "w"), stderr=subprocess.STDOUT, text=True)
    t0, cpu_start, cpu_end = time.time(), None, None
    while p.poll() is None:
        time.sleep(0.05)
        if time.time() - t0 > timeout:
            p.kill()
            break
        # The markers of the timed run, from the line-buffered screen output.
        try:
            with open(screen, errors="replace") as f:
                shown = f.read()
            if cpu_start is None and "granevo-bench timed run" in shown:
                cpu_start = cpu_of(p.pid)
            if cpu_start is not None and cpu_end is None and "Loop time of" in shown.split("granevo-bench timed run", 1)[1]:
                cpu_end = cpu_of(p.pid)
        except (FileNotFoundError, ProcessLookupError, IndexError):
            pass
    with open(log, errors="replace") as f:
        text = f.read()
    with open(screen, errors="replace") as f:
        shown = f.read()
    if "ERROR" in text or "ERROR" in shown or p.returncode != 0:
        line = next((l for l in (text + shown).splitlines() if l.startswith("ERROR")), shown[-400:])
        raise RuntimeError(f"reference deck {deck} failed: {line}")
    after = text.split("granevo-bench timed run", 1)[1]
    loop = float(re.search(r"Loop time of (\S+) on \d+ procs for (\d+) steps", after).group(1))
    num = r"([-+0-9.eE]+)"
    fig = re.search(rf"^granevo-bench pressure_Pa {num} mean_radius_m {num}", text, re.M)
    grown = re.search(r"^granevo-bench grown after (\d+) runs", text, re.M)
    inserted = re.search(r"a total of (\d+) particle templates", text)
    return {"timed_cpu_seconds": (cpu_end - cpu_start) if cpu_start is not None and cpu_end is not None else None,
            "timed_loop_seconds": loop, "pressure_Pa": float(fig.group(1)), "mean_radius_m": float(fig.group(2)),
            "contacts_and_max_overlap": count_contacts(os.path.join(work, "pairs.txt")),
            "growth_runs": int(grown.group(1)) if grown else None, "inserted": int(inserted.group(1)) if inserted else 0, "atoms": int(re.findall(r"with (\d+) atoms", after)[0])}


def count_contacts(path):
    """Grain-grain contacts in a LIGGGHTS local dump of (id1, id2, overlap): distinct pairs
    with a positive overlap, and the largest overlap."""
    pairs, rows, worst = set(), False, 0.0
    with open(path) as f:
        for line in f:
            if line.startswith("ITEM: ENTRIES"):
                rows = True
                continue
            if line.startswith("ITEM:"):
                rows = False
                continue
            if rows:
                a, b, delta = line.split()[:3]
                if float(delta) > 0:
                    pairs.add((min(int(float(a)), int(float(b))), max(int(float(a)), int(float(b)))))
                    worst = max(worst, float(delta))
    return len(pairs), worst


def reference_run(kind, granevo_run_dir, work, steps, seed=10007, dilute_fraction=0.26, extra_common=()):
    """The reference of `kind` for the packing granevo made in `granevo_run_dir` (its deck and
    result.json): same spheres, count, contact law, time step, neighbour settings, pressure."""
    os.makedirs(work, exist_ok=True)
    with open(os.path.join(granevo_run_dir, "deck")) as f:
        d = deck_lines(f.read())
    with open(os.path.join(granevo_run_dir, "result.json")) as f:
        r = json.load(f)
    p0 = r["confining_pressure_measured_Pa"]
    clumps, spheres = r["clumps"], r["spheres"]
    with open(os.path.join(granevo_run_dir, "protocol.json") if os.path.exists(os.path.join(granevo_run_dir, "protocol.json"))
              else os.path.join(granevo_run_dir, "..", "protocol.json")) as f:
        proto = json.load(f)
    R = proto["particles"]["sphere_radius_m"]
    f0 = proto["packing"]["initial_radius_fraction"]
    start = f0  # granevo's insertion radius
    with open(os.path.join(work, "common.in"), "w") as f:
        f.write("\n".join(d["common"] + list(extra_common)) + "\n" + d["friction"] + "\n")
    with open(os.path.join(work, "friction.in"), "w") as f:
        f.write(d["friction"] + "\n")
    with open(os.path.join(work, "packing_friction.in"), "w") as f:
        f.write(d["packing_friction"] + "\n")
    if kind == "spheres":
        templates = sphere_templates(d["templates"], R, start)
        integrator = ["fix integrate all nve/sphere", "compute ke all ke"]
        n = spheres
    else:
        templates = [scale_template_radii(l, start / f0) for l in d["templates"]]
        integrator = ["fix integrate all multisphere", "compute ke all ke/multisphere"] if d["multisphere"] else \
                     ["fix integrate all nve/sphere", "compute ke all ke"]
        n = clumps
    with open(os.path.join(work, "particles.in"), "w") as f:
        f.write("\n".join(templates + integrator) + "\n")
    # The same solid volume in a volume 25 % larger than granevo's consolidated sample: the
    # pressure-controlled growth ends near (slightly above) the full radius.
    height, diameter = r["sample_height_m"], r["sample_diameter_m"]
    plates = proto["walls"]["lateral_plates"]
    apothem = diameter / 2
    volume = plates * math.tan(math.pi / plates) * apothem ** 2 * height
    mass = spheres * 4 / 3 * math.pi * R ** 3 * proto["particles"]["density_kg_per_m3"]
    growth_steps = proto["packing"]["growth_steps"]
    variables = {"dir": work, "n": n, "p0": p0, "steps": steps, "seed": seed, "growth_steps": growth_steps,
                 # fix adapt applies once more at the start of each of the 10 runs
                 "growq": repr((1.0 / start) ** (1.0 / (growth_steps / 10 + 10))),
                 "ke_tol": 0.5 * mass * proto["consolidation"]["speed_tolerance_m_per_s"] ** 2}
    # The container at insertion: as dilute as granevo's insertion cell (solid fraction 0.26 at
    # full size), so the clumps grow without touching; then it is compacted to p0.
    solid = spheres * 4 / 3 * math.pi * R ** 3
    dilute = (solid / dilute_fraction / volume) ** (1 / 3)
    if kind == "walls":
        variables.update(write_cell(work, plates, apothem * dilute, height * dilute, d["wall"]))
        deck = "walls.in"
    else:
        variables["L"] = dilute * volume ** (1 / 3)
        deck = "periodic.in"
    out = run_liggghts(deck, work, variables)
    if out["inserted"] != n:
        raise RuntimeError(f"reference {kind}: fix insert/pack placed {out['inserted']} of {n} particles")
    out.update({"kind": kind, "spheres": spheres, "clumps": clumps, "steps": steps, "target_pressure_Pa": p0,
                "radius_over_R": out["mean_radius_m"] / R})
    out["contacts"], worst = out.pop("contacts_and_max_overlap")
    out["contacts_per_sphere"] = 2.0 * out["contacts"] / spheres
    out["max_overlap_ratio"] = worst / R
    out["us_per_sphere_step_cpu"] = 1e6 * out["timed_cpu_seconds"] / (steps * spheres) if out["timed_cpu_seconds"] else None
    out["us_per_sphere_step_loop"] = 1e6 * out["timed_loop_seconds"] / (steps * spheres)
    return out
