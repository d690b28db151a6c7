#!/usr/bin/python3
"""The campaign table of docs/campaign.md: stiffest n = 3, 4, 5, 6 and softest n = 3, 4 at 300
clumps, against the paper's rule (the most compact (n+1)-cluster minus one sphere, every
distinct removal: `granevo bench rule`) and the straight rod, every shape re-measured on the
same 8 fresh packings (seeds 101-108, never used by a campaign).

    /usr/bin/python3 scripts/bench/campaign/rule_table.py [--rows stiffest4,softest3] [--runs runs/table]
                     [--remeasure-only] [--np 3]

Runs (or resumes) each row's campaign from its example configuration under
`mpirun -np 3` (one scheduler + two LIGGGHTS workers: at most two engine processes at once),
then re-measures the shapes two at a time. Everything already finished is reused: run it
again after a kill, or row by row. Writes scripts/bench/campaign/results/rule_table.json, the
markdown table rule_table.md (also between the rule-table markers of docs/campaign.md), and
STL files and pictures of every shape under docs/figures/campaign/table/.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
GRANEVO = os.path.join(ROOT, "build", "bin", "granevo")
RESULTS = os.path.join(ROOT, "scripts", "bench", "campaign", "results")
FIGURES = os.path.join(ROOT, "docs", "figures", "campaign", "table")
DOC = os.path.join(ROOT, "docs", "campaign.md")

ROWS = {
    "stiffest3": ("stiffest", 3, "examples/evolve_stiffest_trimer.json"),
    "stiffest4": ("stiffest", 4, "examples/evolve_stiffest_tetramer.json"),
    "stiffest5": ("stiffest", 5, "examples/evolve_stiffest_pentamer.json"),
    "stiffest6": ("stiffest", 6, "examples/evolve_stiffest_hexamer.json"),
    "softest3": ("softest", 3, "examples/evolve_softest_trimer.json"),
    "softest4": ("softest", 4, "examples/evolve_softest_tetramer.json"),
}
SEED0, SEEDS, PARTICLES = 101, 8, 300


def log(msg):
    print(time.strftime("%H:%M:%S ") + msg, file=sys.stderr, flush=True)


def load_json(path):
    with open(path) as f:
        return json.load(f)


def run_campaign(name, config, runs, np_):
    out = os.path.join(runs, name)
    if os.path.exists(os.path.join(out, "final.json")) and load_json(os.path.join(out, "final.json")).get("complete"):
        log(f"{name}: finished campaign found in {out}")
        return out
    mpi = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(np_)] if np_ > 1 else []
    if os.path.exists(os.path.join(out, "config.json")):
        cmd = mpi + [GRANEVO, "resume", out, "--quiet"]
    else:
        cmd = mpi + [GRANEVO, "evolve", os.path.join(ROOT, config), "--out", out, "--quiet"]
    log(f"{name}: " + " ".join(cmd))
    subprocess.run(cmd, check=True)
    return out


def rule_shapes(n):
    r = json.loads(subprocess.run([GRANEVO, "bench", "rule", "--n", str(n), "--json"], check=True, capture_output=True,
                                  text=True).stdout)
    shapes = []
    for k, s in enumerate(r["shapes"]):
        shapes.append({"label": f"rule: {n + 1}-cluster minus one ({s['contacts']} contacts)", "kind": "rule",
                       "angles": s["angles"], "contacts": s["contacts"], "aspect_ratio": s["aspect_ratio"]})
    return shapes, r


def remeasure(shape, runs, key):
    """The shape on packings SEED0 .. SEED0 + 7 of 300 clumps; a shape too long for a sample of
    300 (granevo refuses samples narrower than 2 particle lengths) gets 450, then 600."""
    for particles in (PARTICLES, 450, 600):
        out = os.path.join(runs, "remeasure", f"{key}_N{particles}")
        result_path = os.path.join(out, "result.json")
        if os.path.exists(result_path):
            r = load_json(result_path)
            if len(r.get("runs", [])) >= SEEDS:
                r["particles"] = particles
                return r
        angles = ",".join(repr(a) for a in shape["angles"])
        cmd = [GRANEVO, "triaxial", "--fitness", "--particles", str(particles), "--seeds", str(SEEDS), "--seed",
               str(SEED0), "--out", out, "--no-plot", "--timeout", "1800", f"--angles={angles}"]
        log("re-measure " + key + ": " + " ".join(cmd[1:]))
        p = subprocess.run(cmd, capture_output=True, text=True)
        if os.path.exists(result_path):
            r = load_json(result_path)
            r["particles"] = particles
            return r
        if "particle lengths wide" not in p.stderr:
            return {"status": "failed", "message": p.stderr.strip()[-400:], "runs": [], "particles": particles}
        log(f"  {key}: too long for {particles} clumps ({p.stderr.strip()[-120:]}); more clumps")
    return {"status": "failed", "message": "too long even for 600 clumps", "runs": [], "particles": 600}


def centre_drift(out):
    """The search distribution's centre generation by generation (centres.jsonl; a generation
    redone after a kill keeps its last line): its shape descriptors, sigma, and the first
    generation from which the centre's radius of gyration stays within 2 % and its contact count
    stays equal to the final centre's (the centre "stops drifting" there)."""
    path = os.path.join(out, "centres.jsonl")
    if not os.path.exists(path):
        return None
    by_gen = {}
    for line in open(path):
        if line.strip():
            c = json.loads(line)
            by_gen[c["generation"]] = c
    gens = [by_gen[g] for g in sorted(by_gen)]
    if not gens:
        return None
    track = [{"generation": c["generation"], "simulations": c["simulations"], "sigma": c["sigma"],
              "radius_of_gyration": c["mean_descriptors"]["radius_of_gyration"],
              "aspect_ratio": c["mean_descriptors"]["aspect_ratio"], "contacts": c["mean_descriptors"]["contacts"]}
             for c in gens]
    final = track[-1]
    settled = final["generation"]
    for t in reversed(track):
        if abs(t["radius_of_gyration"] - final["radius_of_gyration"]) <= 0.02 * final["radius_of_gyration"] and \
                t["contacts"] == final["contacts"]:
            settled = t["generation"]
        else:
            break
    # `simulations` in centres.jsonl counts one generation's packings, so the share is by generation.
    settled_gens = sum(1 for t in track if t["generation"] >= settled)
    return {"generations": len(track), "settled_from_generation": settled,
            "settled_share_of_simulations": settled_gens / len(track), "final_angles": gens[-1]["mean_evaluated_angles"],
            "track": track}


def values_of(result):
    vals = [r.get("youngs_modulus_Pa") for r in result.get("runs", []) if r.get("status") == "ok"]
    return [v for v in vals if v is not None and math.isfinite(v)]


def stats(vals):
    n = len(vals)
    if n == 0:
        return None, None
    m = sum(vals) / n
    sd = math.sqrt(sum((v - m) ** 2 for v in vals) / (n - 1)) if n > 1 else float("nan")
    return m, sd / math.sqrt(n)


def picture(angles, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    centres = [np.zeros(3)]
    # The build rule, as granevo applies it (unit diameter): slide in along the ray to first contact.
    for k in range(len(angles) // 2):
        th, ph = angles[2 * k], angles[2 * k + 1]
        u = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
        t = -math.inf
        for c in centres:
            b = u.dot(c)
            disc = b * b - c.dot(c) + 1.0
            if disc >= 0:
                t = max(t, b + math.sqrt(disc))
        centres.append(t * u)
    com = sum(centres) / len(centres)
    fig = plt.figure(figsize=(2.6, 2.6))
    ax = fig.add_subplot(111, projection="3d")
    uu, vv = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    for c in centres:
        c = c - com
        ax.plot_surface(c[0] + 0.5 * np.cos(uu) * np.sin(vv), c[1] + 0.5 * np.sin(uu) * np.sin(vv),
                        c[2] + 0.5 * np.cos(vv), color="#4c72b0", shade=True, linewidth=0, antialiased=True)
    r = max(np.linalg.norm(c - com) for c in centres) + 0.5
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-r, r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    ax.set_title(title, fontsize=7)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def write_stl(angles, path):
    tmp = path + ".json"
    subprocess.run([GRANEVO, "shape", f"--angles={','.join(repr(a) for a in angles)}" if angles else "--shape=sphere",
                    "--radius", "0.5", "--stl", path], check=True, capture_output=True)
    if os.path.exists(tmp):
        os.remove(tmp)


def markdown(table):
    lines = ["| n | shape | from | contacts | aspect ratio | E (MPa), 8 fresh packings | vs best of n |",
             "|---|---|---|---|---|---|---|"]
    for n, rows in sorted(table["by_n"].items(), key=lambda kv: int(kv[0])):
        best = max((r for r in rows if r["mean_MPa"] is not None), key=lambda r: r["mean_MPa"], default=None)
        for r in sorted(rows, key=lambda r: -(r["mean_MPa"] or 0)):
            if r["mean_MPa"] is None:
                val, diff = "failed", ""
            else:
                val = f"{r['mean_MPa']:.1f} +- {r['stderr_MPa']:.1f}"
                if best is r:
                    diff = "best"
                else:
                    se = math.hypot(r["stderr_MPa"], best["stderr_MPa"])
                    diff = f"{r['mean_MPa'] - best['mean_MPa']:+.1f} ({(r['mean_MPa'] - best['mean_MPa']) / se:+.1f} s.e.)"
            pic = f"![{r['key']}](figures/campaign/table/{r['key']}.png)"
            clumps = "" if r.get("particles", PARTICLES) == PARTICLES else f" ({r['particles']} clumps: too long for 300)"
            lines.append(f"| {n} | {pic} {r['label']} ([STL](figures/campaign/table/{r['key']}.stl)) | {r['source']} | "
                         f"{r['contacts']} | {r['aspect_ratio']:.2f} | {val}{clumps} | {diff} |")
    lines.append("")
    lines.append("| campaign | commit | evaluations | simulations | core-hours (search + final stage) | final-stage winner | "
                 "P(winner better than runner-up) | centre settled (Rg within 2 %, same contacts) |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for name, c in sorted(table["campaigns"].items()):
        cd = c.get("centre")
        settled = "-" if not cd else (f"from generation {cd['settled_from_generation']} of {cd['generations']} "
                                      f"(the last {100 * cd['settled_share_of_simulations']:.0f} % of its generations)")
        lines.append(f"| {name} | {c.get('commit', '?')} | {c['evaluations']} | {c['simulations']} | "
                     f"{c['core_hours']:.3f} | {c['winner']} | {c['probability']:.2f} (shrunk {c['probability_shrunk']:.2f}) | "
                     f"{settled} |")
    return "\n".join(lines) + "\n"


def insert_into_doc(md):
    text = open(DOC).read()
    begin, end = "<!-- rule-table:begin -->", "<!-- rule-table:end -->"
    if begin in text and end in text:
        text = text[:text.index(begin) + len(begin)] + "\n" + md + text[text.index(end):]
        open(DOC, "w").write(text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--runs", default=os.path.join(ROOT, "runs", "table"))
    ap.add_argument("--np", type=int, default=3)
    ap.add_argument("--remeasure-only", action="store_true", help="no campaigns: re-measure what has finished")
    args = ap.parse_args()
    try:  # checked before any run: the pictures come last, after an hour of campaigns
        import matplotlib  # noqa: F401
        import numpy  # noqa: F401
    except ImportError as e:
        sys.exit(f"rule_table.py needs matplotlib and numpy ({e}); run it with /usr/bin/python3 "
                 f"(scripts/setup installs python3-matplotlib python3-numpy), not {sys.executable}")
    os.makedirs(RESULTS, exist_ok=True)
    os.makedirs(FIGURES, exist_ok=True)
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    out_path = os.path.join(RESULTS, "rule_table.json")
    table = load_json(out_path) if os.path.exists(out_path) else {"campaigns": {}, "by_n": {}}
    table.setdefault("provenance", []).append({"commit": commit, "started": time.strftime("%Y-%m-%d %H:%M"),
                                              "loadavg_before": open("/proc/loadavg").read().split()[:3]})
    rows = [r for r in args.rows.split(",") if r]
    campaigns = {}
    for name in rows:
        objective, n, config = ROWS[name]
        out = os.path.join(args.runs, name)
        if not args.remeasure_only:
            run_campaign(name, config, args.runs, args.np)
        final_path = os.path.join(out, "final.json")
        if not os.path.exists(final_path):
            log(f"{name}: no finished campaign in {out}; skipped")
            continue
        final = load_json(final_path)
        summary = load_json(os.path.join(out, "summary.json"))
        ledger = [json.loads(line) for line in open(os.path.join(out, "evaluations.jsonl")) if line.strip()]
        sims = sum(len(r["replicates"]) for r in ledger if r.get("kind") == "evaluation")
        w = final["winner"]
        campaigns[name] = {"objective": objective, "n": n, "winner": w["label"], "winner_angles": w["angles"],
                           "probability": final.get("probability_winner_better", 1.0),
                           "probability_shrunk": final.get("probability_winner_better_shrunk", 1.0),
                           "core_hours": summary["core_hours"], "evaluations": summary["evaluations"],
                           "simulations": sims, "termination": summary["termination"],
                           "commit": table["campaigns"].get(name, {}).get("commit", commit)}
        campaigns[name]["centre"] = centre_drift(out)
        table["campaigns"][name] = campaigns[name]
    # The shapes of every n touched: rod, the rule's, the evolved ones.
    ns = sorted({ROWS[r][1] for r in rows})
    jobs = []
    for n in ns:
        shapes = [{"label": "straight rod", "kind": "rod", "angles": [0.0] * (2 * (n - 1)), "source": "-"}]
        rule, _ = rule_shapes(n)
        for s in rule:
            s["source"] = "paper's rule"
        shapes += rule
        for name, c in table["campaigns"].items():
            if c["n"] == n:
                shapes.append({"label": f"evolved {c['objective']}", "kind": "evolved", "angles": c["winner_angles"],
                               "source": f"campaign {name}"})
        for k, s in enumerate(shapes):
            s["key"] = f"n{n}_{s['kind']}{k}"
            jobs.append((n, s))
    with ThreadPoolExecutor(max_workers=2) as pool:  # two LIGGGHTS processes at once
        results = list(pool.map(lambda job: remeasure(job[1], args.runs, job[1]["key"]), jobs))
    for n in ns:  # only the n of the rows run now: the others' rows stay
        table["by_n"].pop(str(n), None)
    for (n, s), result in zip(jobs, results):
        vals = values_of(result)
        mean, se = stats(vals)
        desc = json.loads(subprocess.run([GRANEVO, "shape", f"--angles={','.join(repr(a) for a in s['angles'])}",
                                          "--json"], check=True, capture_output=True, text=True).stdout)
        d = desc.get("descriptors", desc)
        row = {"key": s["key"], "label": s["label"], "source": s["source"], "angles": s["angles"],
               "contacts": d["contacts"], "aspect_ratio": d["aspect_ratio"], "values_MPa": [v / 1e6 for v in vals],
               "mean_MPa": mean / 1e6 if mean is not None else None, "stderr_MPa": se / 1e6 if se is not None else None,
               "core_seconds": sum(r.get("core_seconds", 0) for r in result.get("runs", [])), "seeds": [SEED0, SEED0 + SEEDS - 1],
               "particles": result.get("particles", PARTICLES), "message": result.get("message", "")}
        table["by_n"].setdefault(str(n), []).append(row)
        write_stl(s["angles"], os.path.join(FIGURES, s["key"] + ".stl"))
        picture(s["angles"], os.path.join(FIGURES, s["key"] + ".png"), s["label"][:40])
    table["provenance"][-1]["loadavg_after"] = open("/proc/loadavg").read().split()[:3]
    with open(out_path, "w") as f:
        json.dump(table, f, indent=1)
    md = markdown(table)
    with open(os.path.join(RESULTS, "rule_table.md"), "w") as f:
        f.write(md)
    insert_into_doc(md)
    log("wrote " + os.path.relpath(out_path, ROOT) + " and rule_table.md")
    print(md)


if __name__ == "__main__":
    main()
