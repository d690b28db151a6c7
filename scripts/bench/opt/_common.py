"""Shared helpers of the optimiser benchmark scripts: run the granevo binary, save JSON under
docs/figures/opt/, plot with matplotlib (Debian's, via /usr/bin/python3)."""
import json
import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
GRANEVO = os.path.join(ROOT, "build", "bin", "granevo")
RESULTS = os.path.join(ROOT, "docs", "figures", "opt")


def ensure_built():
    if not os.path.exists(GRANEVO):
        subprocess.run([os.path.join(ROOT, "scripts", "build")], check=True)


def granevo_json(args):
    """Runs `granevo ARGS --json` (niced: the machine is shared) and returns the parsed JSON."""
    cmd = ["nice", "-n", "10", GRANEVO] + [str(a) for a in args] + ["--json"]
    print("  $ " + " ".join(cmd[3:]), file=sys.stderr, flush=True)
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def save(name, data):
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, name)
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
    print("wrote " + os.path.relpath(path, ROOT), file=sys.stderr)
    return path


def load(name):
    with open(os.path.join(RESULTS, name)) as f:
        return json.load(f)


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, name):
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, name)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    print("wrote " + os.path.relpath(path, ROOT), file=sys.stderr)
