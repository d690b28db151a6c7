#!/usr/bin/python3
"""Refines the cluster ground truth for n = 8..12, where the table of
../shared/docs/paper-notes.md has 8 decimals (relative resolution 5e-10 to 8e-10, coarser
than the bench's 1e-10 success criterion). For each objective and n: long BIPOP searches
without a target, then each objective's best cluster is polished under the other objective
(sigma0 0.01 from its blueprint), and the lowest value found is the refined reference. Prints
the table for driver/bench_command.cpp (cluster_reference) and writes
docs/figures/opt/references.json with every value and its difference from the paper table.
    /usr/bin/python3 scripts/bench/opt/refine_references.py [--seeds 6] [--budget 4000000]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import _common as c  # noqa: E402

TABLE = {  # paper-notes.md, n = 8..12
    "sum-dist": {8: 6.42551482, 9: 7.56992144, 10: 8.72059954, 11: 9.86826052, 12: 10.96314497},
    "second-moment": {8: 5.28916855, 9: 6.47474487, 10: 7.95697407, 11: 9.45866068, 12: 10.70406469},
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--budget", type=int, default=4000000)
    args = ap.parse_args()
    c.ensure_built()
    found = {}
    for obj in TABLE:
        for n in TABLE[obj]:
            r = c.granevo_json(["bench", "clusters", "--objective", obj, "--n", n, "--seeds", args.seeds, "--restarts",
                                "bipop", "--budget", args.budget, "--target-error", 0])
            found[(obj, n)] = {"search": r["best_value"], "angles": r["best_angles"]}
    out = []
    for obj in TABLE:
        other = "second-moment" if obj == "sum-dist" else "sum-dist"
        for n in TABLE[obj]:
            polish = c.granevo_json(["bench", "clusters", "--objective", obj, "--n", n, "--seeds", 2, "--budget", 200000,
                                     "--sigma0", 0.01, "--target-error", 0,
                                     "--start-angles=" + ",".join(repr(a) for a in found[(other, n)]["angles"])])
            search = found[(obj, n)]["search"]
            best = min(search, polish["best_value"])
            out.append({"objective": obj, "n": n, "table": TABLE[obj][n], "search": search,
                        "polished_from_" + other: polish["best_value"], "refined": best,
                        "refined_minus_table": best - TABLE[obj][n],
                        "agrees_with_table": abs(best - TABLE[obj][n]) <= 5.01e-9})
            print(f"{obj:13s} n={n:2d} table {TABLE[obj][n]:.8f} search {search:.12f} "
                  f"polished {polish['best_value']:.12f} -> {best:.12f} ({best - TABLE[obj][n]:+.2e})", file=sys.stderr)
    c.save("references.json", {"seeds": args.seeds, "budget": args.budget, "references": out})
    print("\n// cluster_reference() table:")
    for r in out:
        name = "SumDist" if r["objective"] == "sum-dist" else "SecondMoment"
        print(f"      {{geometry::GeometricObjective::{name}, {r['n']}, {r['refined']:.12f}}},")


if __name__ == "__main__":
    main()
