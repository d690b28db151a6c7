#!/usr/bin/python3
"""Plots triaxial stress-strain curves written by `granevo triaxial` (stress_strain.csv).

    /usr/bin/python3 scripts/plot_stress_strain.py --out curve.png run/stress_strain.csv [more.csv ...]

Top: deviator stress (axial - lateral) against axial strain, with the modulus window marked;
bottom left: the first 1 % of strain; bottom right: volumetric strain. Uses Debian's
python3-matplotlib (run it with /usr/bin/python3).
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    cols = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            for k, v in row.items():
                cols.setdefault(k, []).append(float(v))
    return cols


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--confining-pressure", type=float, default=85e3)
    ap.add_argument("--window", type=float, default=0.0025, help="modulus window (strain)")
    ap.add_argument("--title", default=None)
    a = ap.parse_args()

    fig = plt.figure(figsize=(10, 7))
    top = fig.add_subplot(2, 1, 1)
    zoom = fig.add_subplot(2, 2, 3)
    vol = fig.add_subplot(2, 2, 4)
    max_strain = 0.0
    for i, path in enumerate(a.csv):
        c = read(path)
        max_strain = max(max_strain, 100 * max(c["axial_strain"]))
        eps = [100 * e for e in c["axial_strain"]]
        q = [(s - l) / 1e3 for s, l in zip(c["axial_stress_Pa"], c["lateral_stress_Pa"])]
        label = os.path.basename(os.path.dirname(os.path.abspath(path))) if len(a.csv) > 1 else None
        top.plot(eps, q, lw=1, label=label)
        zoom.plot(eps, [(s - c["axial_stress_Pa"][0]) / 1e3 for s in c["axial_stress_Pa"]], lw=1)
        vol.plot(eps, [100 * v for v in c["volumetric_strain"]], lw=1)
    for ax in (top, zoom):
        ax.axvspan(0, 100 * a.window, color="0.9", zorder=0)
    top.set_xlabel("axial strain (%)")
    top.set_ylabel("deviator stress q (kPa)")
    top.set_title(a.title or f"drained triaxial test, confining stress {a.confining_pressure / 1e3:.0f} kPa "
                  f"(grey: modulus window 0-{100 * a.window:g} %)")
    if len(a.csv) > 1 and len(a.csv) <= 12:
        top.legend(fontsize=7, ncol=4)
    zoom.set_xlim(0, min(1.0, max_strain) if max_strain > 0 else 1.0)
    zoom.set_xlabel("axial strain (%), first 1 %")
    zoom.set_ylabel("axial stress - initial (kPa)")
    vol.set_xlabel("axial strain (%)")
    vol.set_ylabel("volumetric strain (%, compaction > 0)")
    for ax in (top, zoom, vol):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)


if __name__ == "__main__":
    main()
