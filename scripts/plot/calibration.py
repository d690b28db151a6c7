#!/usr/bin/python3
"""Plots of granevo's model-versus-measurement commands (Debian python3-matplotlib).

  calibration.py overlay   OUT/overlay.json      OUT/overlay.png     measured curves over each model's seed band
  calibration.py residuals OUT/overlay.json      OUT/residuals.png   errors against the experiment features
  calibration.py ranking   OUT/diagnosis.json    OUT/ranking.png     delta criterion per candidate effect
  calibration.py history   OUT/calibration.json  OUT/calibration.png the error falling iteration by iteration
"""
import json
import math
import sys
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = ["tab:blue", "tab:red", "tab:green", "tab:purple"]


def load(path):
    with open(path) as f:
        return json.load(f)


def overlay(data, out):
    exps = data["experiments"]
    n = len(exps)
    has_vol = any("volumetric_strain" in e["measured"] for e in exps)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows * (2 if has_vol else 1), cols, figsize=(4.2 * cols, 3.3 * rows * (2 if has_vol else 1)),
                             squeeze=False)
    for i, e in enumerate(exps):
        r, c = divmod(i, cols)
        ax = axes[r * (2 if has_vol else 1)][c]
        m = e["measured"]
        strain = [100 * x for x in m["axial_strain"]]
        for k, model in enumerate(e["models"]):
            col = COLOURS[k % len(COLOURS)]
            s = [100 * x for x in model["axial_strain"]]
            for rep in model["replicates_deviator_Pa"]:
                ax.plot(s, [q / 1e3 for q in rep], color=col, lw=0.4, alpha=0.35)
            mean = [q / 1e3 for q in model["deviator_mean_Pa"]]
            sd = [q / 1e3 for q in model["deviator_sd_Pa"]]
            ax.fill_between(s, [a - b for a, b in zip(mean, sd)], [a + b for a, b in zip(mean, sd)], color=col, alpha=0.2)
            label = "%s (error %.0f %%)" % (model["label"], 100 * model["stress_rmse_rel"])
            ax.plot(s, mean, color=col, lw=1.6, label=label)
        ax.plot(strain, [q / 1e3 for q in m["deviator_Pa"]], "k.", ms=2.5, label="measured")
        # Unload-reload cycles: measured loops (black line) and each seed's simulated loop, in an inset.
        if m.get("cycles"):
            ins = ax.inset_axes([0.52, 0.08, 0.45, 0.4])
            for k, model in enumerate(e["models"]):
                col = COLOURS[k % len(COLOURS)]
                for rep in model.get("replicates_cycles", []):
                    for cy in rep[:len(m["cycles"])]:
                        ins.plot([100 * x for x in cy["axial_strain"]], [q / 1e3 for q in cy["deviator_Pa"]], color=col,
                                 lw=0.6, alpha=0.6)
            for cy in m["cycles"]:
                ins.plot([100 * x for x in cy["axial_strain"]], [q / 1e3 for q in cy["deviator_Pa"]], "k.-", ms=2, lw=0.6)
            errs = [v for model in e["models"][:1] for v in model.get("unload_reload_rel_error", []) if v is not None]
            ins.set_title("unload-reload" + (" (%+.0f %%)" % (100 * errs[0]) if errs else ""), fontsize=6)
            ins.tick_params(labelsize=5)
        title = "%s  (%.0f kPa)" % (e["id"], e["confining_pressure_Pa"] / 1e3)
        if "initial_packing_fraction" in m:
            sims = ", ".join("%.3f" % model["initial_packing_fraction_mean"] for model in e["models"]
                             if "initial_packing_fraction_mean" in model)
            title += "\nphi measured %.3f, simulated %s" % (m["initial_packing_fraction"], sims or "-")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("axial strain (%)", fontsize=8)
        ax.set_ylabel("deviator q (kPa)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="lower right")
        if has_vol:
            av = axes[r * 2 + 1][c]
            if "volumetric_strain" in m:
                for k, model in enumerate(e["models"]):
                    if "volumetric_mean" not in model:
                        continue
                    col = COLOURS[k % len(COLOURS)]
                    s = [100 * x for x in model["axial_strain"]]
                    mean = [100 * v for v in model["volumetric_mean"]]
                    sd = [100 * v for v in model["volumetric_sd"]]
                    av.fill_between(s, [a - b for a, b in zip(mean, sd)], [a + b for a, b in zip(mean, sd)], color=col,
                                    alpha=0.2)
                    av.plot(s, mean, color=col, lw=1.4)
                av.plot(strain, [100 * v for v in m["volumetric_strain"]], "k.", ms=2.5)
            av.set_xlabel("axial strain (%)", fontsize=8)
            av.set_ylabel("volumetric strain (%, compaction +)", fontsize=8)
            av.tick_params(labelsize=7)
    for j in range(n, rows * cols):
        r, c = divmod(j, cols)
        axes[r * (2 if has_vol else 1)][c].axis("off")
        if has_vol:
            axes[r * 2 + 1][c].axis("off")
    fig.suptitle("%s: measured (dots) vs simulated mean +- 1 seed-to-seed sd (band) and each seed (thin)" % data["dataset"],
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))  # leave the suptitle its own line
    fig.savefig(out, dpi=110)


def residuals(data, out):
    exps = data["experiments"]
    features = sorted({k for e in exps for k in e["features"]})
    varying = [f for f in features if len({e["features"].get(f) for e in exps}) > 1] or ["confining_pressure_Pa"]
    quantities = [("modulus_rel_error", "modulus error"), ("peak_rel_error", "peak error"), ("stress_rmse_rel", "stress RMSE")]
    fig, axes = plt.subplots(len(quantities), len(varying), figsize=(4 * len(varying), 2.8 * len(quantities)), squeeze=False)
    for qi, (q, qname) in enumerate(quantities):
        for fi, f in enumerate(varying):
            ax = axes[qi][fi]
            for k in range(max(len(e["models"]) for e in exps)):
                xs, ys = [], []
                for e in exps:
                    if k < len(e["models"]) and e["models"][k].get(q) is not None and f in e["features"]:
                        xs.append(e["features"][f] / (1e3 if f.endswith("_Pa") else 1))
                        ys.append(100 * e["models"][k][q])
                label = exps[0]["models"][k]["label"] if k < len(exps[0]["models"]) else ""
                ax.plot(xs, ys, "o", color=COLOURS[k % len(COLOURS)], ms=4, label=label)
            ax.axhline(0, color="grey", lw=0.6)
            ax.set_xlabel(f.replace("_Pa", " (kPa)"), fontsize=8)
            ax.set_ylabel("%s (%%)" % qname, fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7)
    statements = [t["statement"] for t in data.get("where_it_fails", {}).get("trends", []) if t.get("significant")]
    title = "residuals (simulated - measured) against experiment features"
    if statements:
        title += "\nsignificant: " + statements[0][:140]
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def ranking(data, out):
    rank = data.get("ranking", [])
    names = [r["effect"] for r in rank]
    # A candidate stopped at screening (staged diagnosis) has no measured delta, only the
    # bound it could reach at most: drawn as an open, hatched bar labelled "<= bound", never
    # as a measured 0.
    bound = [r.get("optimistic_delta_criterion") if r.get("delta_criterion") is None else None for r in rank]
    delta = [r["delta_criterion"] if r.get("delta_criterion") is not None else (b if b is not None else 0.0)
             for r, b in zip(rank, bound)]
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * len(names) + 2.2))
    y = list(range(len(names)))[::-1]
    cols = ["tab:green" if d >= 10 else ("tab:orange" if d > 0 else "tab:grey") for d in delta]
    for yi, d, c, b in zip(y, delta, cols, bound):
        if b is None:
            ax.barh([yi], [d], color=c)
        else:
            ax.barh([yi], [d], facecolor="none", edgecolor="tab:grey", hatch="//", lw=0.8)
    # One candidate far below the base (a grid that overshoots) would squash the rest: a
    # symmetric log axis keeps the threshold region readable; every bar is labelled.
    wide = bool(delta) and max(abs(d) for d in delta) > 200
    if wide:
        ax.set_xscale("symlog", linthresh=10)
    for yi, d, b in zip(y, delta, bound):
        if b is None:
            ax.text(d, yi, " %.3g " % d, va="center", ha="left" if d >= 0 else "right", fontsize=7)
        else:  # right of zero even for a negative bound, clear of the names
            ax.text(max(d, 0.0), yi, " <= %.3g (screened out) " % d, va="center", ha="left", fontsize=7)
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=8)
    ax.axvline(10, color="k", ls="--", lw=0.8)
    ax.axvline(0, color="k", lw=0.6)
    lo, hi = ax.get_xlim()
    grow = 6.0 if wide else 1.3  # room for the labels
    ax.set_xlim(lo * grow if lo < 0 else lo, hi * grow if hi > 0 else hi)
    ax.set_xlabel("delta %s vs the base model (> 10: very strong evidence)" % data.get("criterion", "BIC"), fontsize=8)
    verdict = data.get("verdict", {}).get("statement", "")
    short = verdict if len(verdict) <= 300 else verdict[:297] + "..."
    ax.set_title("\n".join(textwrap.wrap(short, 110)), fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def history(data, out):
    steps = data.get("history", [])
    ev = [s["evaluation"] for s in steps if s["status"] == "ok"]
    err = [100 * s["stress_rmse_rel"] for s in steps if s["status"] == "ok"]
    best = [100 * s["best_stress_rmse_rel"] for s in steps if s["status"] == "ok"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ax = axes[0]
    ax.plot(ev, err, "o", color="tab:blue", label="evaluation")
    ax.step(ev, best, where="post", color="tab:red", label="best so far (chosen by the misfit -2 ln L, not by this error)")
    if "error_before" in data:
        ax.axhline(100 * data["error_before"], color="grey", ls="--", lw=0.8, label="base model")
    ax.set_xlabel("evaluation", fontsize=8)
    ax.set_ylabel("stress error (% of RMS deviator)", fontsize=8)
    ax.legend(fontsize=7)
    ax = axes[1]
    names = data.get("parameter_names", [])
    if names:
        for k, name in enumerate(names):
            vals = [s["values"][k] for s in steps if s["status"] == "ok"]
            ax.plot(vals, err, "o", color=COLOURS[k % len(COLOURS)], label=name)
        ax.set_xlabel("parameter value", fontsize=8)
        ax.set_ylabel("stress error (%)", fontsize=8)
        ax.legend(fontsize=7)
        if len(names) == 1 and all(v > 0 for v in [s["values"][0] for s in steps if s["status"] == "ok"]):
            vals = [s["values"][0] for s in steps if s["status"] == "ok"]
            if max(vals) / min(vals) > 50:
                ax.set_xscale("log")
    fig.suptitle("calibration of %s: the error, iteration by iteration" % " + ".join(data.get("effects", [])), fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("overlay", "residuals", "ranking", "history"):
        print(__doc__)
        sys.exit(2)
    kind, path, out = sys.argv[1:]
    data = load(path)
    {"overlay": overlay, "residuals": residuals, "ranking": ranking, "history": history}[kind](data, out)


if __name__ == "__main__":
    main()
