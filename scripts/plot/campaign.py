#!/usr/bin/python3
"""Plots of a granevo campaign: convergence and the fitness landscape seen so far.

    scripts/plot/campaign.py DIR        # reads DIR/evaluations.jsonl, writes DIR/convergence.png,
                                        # DIR/landscape.png and, with two objectives, DIR/pareto.png

Reads the ledger's "evaluation" records (one per candidate): fitness, standard error,
status and the particle's descriptors. Uses Debian's python3-matplotlib (Agg, no display).
"""
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(directory):
    records = []
    with open(Path(directory) / "evaluations.jsonl") as f:
        for line in f:
            line = line.strip()
            if line:
                r = json.loads(line)
                if r.get("kind") == "evaluation":
                    records.append(r)
    return records


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    directory = Path(sys.argv[1])
    records = load(directory)
    if not records:
        print("no evaluations yet", file=sys.stderr)
        return
    header = {}
    header_path = directory / "campaign.json"
    if header_path.exists():
        header = json.loads(header_path.read_text())
    label = header.get("quantity_label", "fitness")
    sense = header.get("sense", "minimise")

    ok = [r for r in records if r.get("status") == "ok"]
    failed = [r for r in records if r.get("status") != "ok"]
    known = header.get("known_optimum")
    if known is not None:
        fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(7, 6.4), sharex=True,
                                         gridspec_kw={"height_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=(7, 4.2))
    xs = [r["evaluation"] for r in ok]
    # Quantities are SI in the ledger; plots use the unit of the label (e.g. Pa -> MPa).
    display = header.get("display_scale", 1.0) or 1.0
    ys = [r["quantity"] * display for r in ok]
    es = [(r.get("quantity_stderr") or 0.0) * display for r in ok]
    ax.errorbar(xs, ys, yerr=es, fmt="o", ms=3, alpha=0.5, lw=0.8, label="evaluations (+- standard error)")
    best, best_x, best_y = None, [], []
    for r in sorted(ok, key=lambda r: r["evaluation"]):
        q = r["quantity"] * display
        better = best is None or (q < best if sense == "minimise" else q > best)
        if better:
            best = q
        best_x.append(r["evaluation"])
        best_y.append(best)
    ax.step(best_x, best_y, where="post", color="C3", label="best so far")
    for r in failed:
        ax.axvline(r["evaluation"], color="0.7", lw=0.8, ls=":")
    if failed:
        ax.plot([], [], color="0.7", ls=":", label=f"failed evaluations ({len(failed)})")
    if known is not None:
        scale = abs(known) if known != 0 else 1.0
        err = [max(abs(y / display - known) / scale, 1e-16) for y in best_y]
        ax_err.semilogy(best_x, err, color="C3")
        ax_err.axhline(1e-10, color="0.5", ls="--", lw=0.8)
        ax_err.set_ylabel("relative error of best\n(known optimum %.10g)" % known)
        ax_err.set_xlabel("evaluation")
    else:
        ax.set_xlabel("evaluation")
    ax.set_ylabel(label)
    ax.set_title(header.get("name", "granevo campaign"))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(directory / "convergence.png", dpi=120)
    plt.close(fig)

    # Landscape: trimers against the bond angle (the paper's theta = angle / 2), else against
    # the aspect ratio and coloured by contact count.
    fig, ax = plt.subplots(figsize=(7, 4.2))
    trimers = all(r.get("descriptors", {}).get("bond_angle_rad") is not None for r in ok)
    if trimers:
        x = [r["descriptors"]["bond_angle_rad"] / 2 for r in ok]
        ax.set_xlabel("theta = bond angle / 2 (rad): 0.524 triangle ... 1.571 rod")
        sc = ax.scatter(x, ys, c=[r["evaluation"] for r in ok], cmap="viridis", s=14)
        fig.colorbar(sc, ax=ax, label="evaluation")
    else:
        x = [r.get("descriptors", {}).get("aspect_ratio", math.nan) for r in ok]
        ax.set_xlabel("aspect ratio (longest / shortest extent)")
        sc = ax.scatter(x, ys, c=[r.get("descriptors", {}).get("contacts", 0) for r in ok], cmap="plasma", s=14)
        fig.colorbar(sc, ax=ax, label="contacts in the particle")
    ax.errorbar(x, ys, yerr=es, fmt="none", ecolor="0.6", lw=0.6, zorder=0)
    ax.set_ylabel(label)
    ax.set_title("fitness landscape seen so far")
    fig.tight_layout()
    fig.savefig(directory / "landscape.png", dpi=120)
    plt.close(fig)

    second = header.get("second")
    if second:
        pareto(directory, header, second, [r for r in ok if r.get("quantity2") is not None])


def pareto(directory, header, second, ok):
    """Both objectives of every evaluated candidate, the non-dominated ones joined."""
    if not ok:
        return
    s1, s2 = header.get("display_scale", 1.0) or 1.0, second.get("display_scale", 1.0) or 1.0
    max1, max2 = header.get("sense") == "maximise", second.get("sense") == "maximise"

    def at_least_as_good(a, b):
        return ((a["quantity"] >= b["quantity"]) if max1 else (a["quantity"] <= b["quantity"])) and \
               ((a["quantity2"] >= b["quantity2"]) if max2 else (a["quantity2"] <= b["quantity2"]))

    front = [a for a in ok if not any(b is not a and at_least_as_good(b, a) and not at_least_as_good(a, b) for b in ok)]
    front.sort(key=lambda r: r["quantity"])
    fig, ax = plt.subplots(figsize=(7, 4.6))
    x = [r["quantity"] * s1 for r in ok]
    y = [r["quantity2"] * s2 for r in ok]
    ax.errorbar(x, y, xerr=[(r.get("quantity_stderr") or 0) * s1 for r in ok],
                yerr=[(r.get("quantity2_stderr") or 0) * s2 for r in ok], fmt="none", ecolor="0.75", lw=0.6, zorder=0)
    sc = ax.scatter(x, y, c=[r["evaluation"] for r in ok], cmap="viridis", s=14, label="evaluated candidates")
    fig.colorbar(sc, ax=ax, label="evaluation")
    ax.plot([r["quantity"] * s1 for r in front], [r["quantity2"] * s2 for r in front], "o-", color="C3", ms=6,
            mfc="none", label=f"Pareto front ({len(front)})")
    ax.set_xlabel(header.get("quantity_label", "first objective") + (" (maximised)" if max1 else " (minimised)"))
    ax.set_ylabel(second.get("quantity_label", "second objective") + (" (maximised)" if max2 else " (minimised)"))
    ax.set_title("two objectives: every candidate, and those no other beats in both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(directory / "pareto.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
