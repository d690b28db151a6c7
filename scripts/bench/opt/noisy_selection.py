#!/usr/bin/python3
"""Noise-aware selection, benchmarked before any DEM time is spent: campaigns on the
`surrogate-stiffest` test function (docs/optimizer.md, "Noise-aware selection"), whose
landscape matches the trimer modulus measured at 200 clumps (flat within 1 MPa over the
compact half, 57 -> 47 MPa towards the rod) and whose noise is the DEM fitness's (4.9 % per
packing at 300 clumps, independent between shapes even with the same seed, as measured).

Every strategy gets the same number of packings (search + final stage), the budget of a
0.5-core-hour DEM campaign at 4.5 core-s per packing (400 packings). Per strategy and seed it
records the noise-free value of the shape the campaign recommends (the final stage's winner,
or the best single evaluation for the old recommendation), the distribution centre's, and
whether the final stage's probability statement was right.

    /usr/bin/python3 scripts/bench/opt/noisy_selection.py [--seeds 20] [--n 3,4] [--packings 400]
Writes docs/figures/opt/noisy_selection.json and noisy_selection.png.
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

TOP = 57e6  # the surrogate's maximum (the most compact cluster), Pa
NOISE_CV = 0.049
FINAL_K, FINAL_M = 4, 8


def strategies():
    """name -> (optimizer section, fitness section, geometry section, final stage on)."""
    rank_mu = {"variant": "rank-mu", "sigma0": 0.5}
    return {
        "today: rank-mu, 2 packings (CRN)": (dict(rank_mu), {"replicates": 2}, {}),
        "rank-mu, 1 packing": (dict(rank_mu), {"replicates": 1}, {}),
        "UH-CMA-ES, 1 packing": (dict(rank_mu, noise={"enabled": True}), {"replicates": 1}, {}),
        "mirrored, 2x lambda, 1 packing": (dict(rank_mu, mirrored=True, lambda_factor2=True), {"replicates": 1}, {}),
        "racing 1-4 packings": (dict(rank_mu), {"replicates": 1, "racing": {"enabled": True, "max_replicates": 4}}, {}),
        "racing 1-4, mirrored 2x lambda": (dict(rank_mu, mirrored=True, lambda_factor2=True),
                                           {"replicates": 1, "racing": {"enabled": True, "max_replicates": 4}}, {}),
        "racing 1-4, full CMA": ({"variant": "full", "sigma0": 0.5},
                                 {"replicates": 1, "racing": {"enabled": True, "max_replicates": 4}}, {}),
        "racing 1-4, snap 0.15": (dict(rank_mu), {"replicates": 1, "racing": {"enabled": True, "max_replicates": 4}},
                                  {"snap_gap": 0.15}),
        "rank-mu, 1 packing, snap 0.15": (dict(rank_mu), {"replicates": 1}, {"snap_gap": 0.15}),
        "UH-CMA-ES, 1 packing, snap 0.15": (dict(rank_mu, noise={"enabled": True}), {"replicates": 1}, {"snap_gap": 0.15}),
    }


def default_lambda(n):
    return 4 + int(math.floor(3 * math.log(2 * (n - 1))))


def config_for(name, spec, n, seed, packings, exponent=3.0):
    opt, fitness, geometry = (json.loads(json.dumps(x)) for x in spec)
    if opt.pop("lambda_factor2", False):
        opt["lambda"] = 2 * default_lambda(n)
    fitness["surrogate_noise_cv"] = NOISE_CV
    fitness["surrogate_exponent"] = exponent
    fitness["common_random_numbers"] = True
    cfg = {"name": f"{name} n={n} seed {seed}", "objective": "surrogate-stiffest", "n_spheres": n, "seed": seed,
           "optimizer": opt, "fitness": fitness,
           "budget": {"max_simulations": packings - FINAL_K * FINAL_M},
           "final_stage": {"candidates": FINAL_K, "replicates": FINAL_M},
           "outputs": {"shapes": False, "plots": False, "keep_runs": "none"}}
    if geometry:
        cfg["geometry"] = geometry
    return cfg


def read_ledger(directory):
    with open(os.path.join(directory, "evaluations.jsonl")) as f:
        return [json.loads(line) for line in f if line.strip()]


def run_one(cfg, workdir):
    cfg_path = os.path.join(workdir, "config.json")
    out = os.path.join(workdir, "run")
    shutil.rmtree(out, ignore_errors=True)
    with open(cfg_path, "w") as f:
        json.dump(cfg, f)
    subprocess.run(["nice", "-n", "10", c.GRANEVO, "evolve", cfg_path, "--out", out, "--quiet"], check=True,
                   capture_output=True)
    ledger = read_ledger(out)
    truth = {}  # replicate id -> noise-free value
    for r in ledger:
        if r.get("kind") == "replicate" and r.get("status") == "ok":
            truth[r["id"]] = r["details"]["noise_free_Pa"]
    evaluations = [r for r in ledger if r.get("kind") == "evaluation" and r.get("status") == "ok"]
    best_single = max(evaluations, key=lambda r: r["quantity"])
    final = json.load(open(os.path.join(out, "final.json")))
    finals = []
    for k, f in enumerate(final["finalists"]):
        finals.append({"label": f["label"], "measured_Pa": f["quantity"], "stderr_Pa": f["quantity_stderr"],
                       "true_Pa": truth[f"final-c{k:02d}-r0"], "contacts": f["descriptors"]["contacts"]})
    order = final["order"]
    winner, runner = finals[order[0]], finals[order[1]] if len(order) > 1 else None
    centre = next((f for f in finals if f["label"] == "distribution centre"), None)
    sims = sum(len(r["replicates"]) for r in evaluations)
    gens = set()
    if os.path.exists(os.path.join(out, "centres.jsonl")):
        for line in open(os.path.join(out, "centres.jsonl")):
            if line.strip():
                gens.add(json.loads(line)["generation"])
    return {
        "simulations_search": sims,
        "simulations_total": sims + FINAL_K * FINAL_M,
        "generations": len(gens),
        "best_single_true_Pa": truth[best_single["replicates"][0]],
        "best_single_measured_Pa": best_single["quantity"],
        "winner_true_Pa": winner["true_Pa"],
        "winner_label": winner["label"],
        "winner_contacts": winner["contacts"],
        "centre_true_Pa": centre["true_Pa"] if centre else None,
        "probability_winner_better": final.get("probability_winner_better"),
        "probability_winner_better_shrunk": final.get("probability_winner_better_shrunk"),
        "winner_truly_better": (winner["true_Pa"] >= runner["true_Pa"]) if runner else True,
        "finalists": finals,
    }


def summarise(runs, se8):
    def regret(v):
        return (TOP - v) / TOP

    out = {}
    for key in ("winner_true_Pa", "best_single_true_Pa", "centre_true_Pa"):
        vals = [r[key] for r in runs if r[key] is not None]
        reg = sorted(regret(v) for v in vals)
        out[key.replace("_true_Pa", "")] = {
            "median_regret_pct": 100 * reg[len(reg) // 2],
            "mean_true_MPa": sum(vals) / len(vals) / 1e6,
            "within_1se_of_optimum": sum(1 for x in reg if x <= se8) / len(reg),
            "within_half_pct": sum(1 for x in reg if x <= 0.005) / len(reg),
        }
    probs = [r["probability_winner_better"] for r in runs if r["probability_winner_better"] is not None]
    out["mean_reported_probability"] = sum(probs) / len(probs)
    shrunk = [r["probability_winner_better_shrunk"] for r in runs if r.get("probability_winner_better_shrunk") is not None]
    out["mean_reported_probability_shrunk"] = sum(shrunk) / len(shrunk) if shrunk else None
    out["fraction_winner_truly_better"] = sum(1 for r in runs if r["winner_truly_better"]) / len(runs)
    out["mean_simulations_total"] = sum(r["simulations_total"] for r in runs) / len(runs)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--n", default="3,4")
    ap.add_argument("--packings", type=int, default=400)
    ap.add_argument("--only", default="", help="semicolon-separated strategy names (default all)")
    ap.add_argument("--merge", action="store_true", help="keep the other cases already in --out")
    ap.add_argument("--exponent", type=float, default=3.0,
                    help="the surrogate's landscape exponent: 3 = the trimer's flat top, 1.5 = compact shapes a few %% apart")
    ap.add_argument("--out", default="noisy_selection.json")
    args = ap.parse_args()
    c.ensure_built()
    se8 = NOISE_CV / math.sqrt(FINAL_M)
    results = {"test_function": "surrogate-stiffest", "noise_cv": NOISE_CV, "exponent": args.exponent, "packings_per_campaign": args.packings,
               "final_stage": {"candidates": FINAL_K, "replicates": FINAL_M}, "top_Pa": TOP,
               "one_standard_error_of_8_packings": se8, "seeds": args.seeds, "cases": []}
    only = [s for s in args.only.split(";") if s]
    if args.merge and os.path.exists(os.path.join(c.RESULTS, args.out)):
        old = c.load(args.out)
        results["cases"] = [case for case in old["cases"]
                            if not (case["strategy"] in (only or strategies()) and
                                    case["n"] in [int(v) for v in args.n.split(",")])]
    workdir = tempfile.mkdtemp(prefix="granevo_noisy_")
    load0 = open("/proc/loadavg").read().split()[:3]
    try:
        for n in (int(v) for v in args.n.split(",")):
            for name, spec in strategies().items():
                if only and name not in only:
                    continue
                runs = []
                for seed in range(1, args.seeds + 1):
                    runs.append(run_one(config_for(name, spec, n, seed, args.packings, args.exponent), workdir))
                s = summarise(runs, se8)
                results["cases"].append({"n": n, "strategy": name, "summary": s, "runs": runs})
                print(f"n={n} {name}: winner regret {s['winner']['median_regret_pct']:.2f} % "
                      f"(within 1 SE {s['winner']['within_1se_of_optimum']:.2f}), best-single regret "
                      f"{s['best_single']['median_regret_pct']:.2f} %, centre {s['centre']['median_regret_pct']:.2f} %, "
                      f"P reported {s['mean_reported_probability']:.2f} vs right {s['fraction_winner_truly_better']:.2f}",
                      file=sys.stderr, flush=True)
                results["provenance"] = {"commit": subprocess.run(["git", "-C", c.ROOT, "rev-parse", "--short", "HEAD"],
                                                                  capture_output=True, text=True).stdout.strip(),
                                         "loadavg_before": load0,
                                         "loadavg_after": open("/proc/loadavg").read().split()[:3]}
                c.save(args.out, results)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    plot(results, args.out.replace(".json", ".png"))


def plot(results, name="noisy_selection.png"):
    plt = c.pyplot()
    ns = sorted({case["n"] for case in results["cases"]})
    fig, axes = plt.subplots(1, len(ns), figsize=(7 * len(ns), 4.8), squeeze=False)
    for ax, n in zip(axes[0], ns):
        cases = [case for case in results["cases"] if case["n"] == n]
        names = [case["strategy"] for case in cases]
        for k, (key, color, label) in enumerate((("winner_true_Pa", "C2", "final-stage winner"),
                                                 ("best_single_true_Pa", "C3", "best single evaluation"),
                                                 ("centre_true_Pa", "C0", "distribution centre"))):
            for i, case in enumerate(cases):
                vals = [100 * (TOP - r[key]) / TOP for r in case["runs"] if r[key] is not None]
                ax.scatter([i + 0.22 * (k - 1)] * len(vals), vals, s=9, color=color, alpha=0.6,
                           label=label if i == 0 else None)
                vals.sort()
                ax.plot([i + 0.22 * (k - 1) - 0.08, i + 0.22 * (k - 1) + 0.08], [vals[len(vals) // 2]] * 2, color="k")
        ax.axhline(100 * results["one_standard_error_of_8_packings"], color="0.5", ls="--", lw=0.8,
                   label="one standard error of 8 packings")
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=35, ha="right", fontsize=8)
        ax.set_ylabel("regret of the noise-free value (% below the optimum)")
        ax.set_title(f"n = {n}, landscape exponent {results.get('exponent', 3)}: {results['packings_per_campaign']} "
                     f"packings, noise {100 * results['noise_cv']:.1f} %", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    c.save_figure(fig, name)


if __name__ == "__main__":
    main()
