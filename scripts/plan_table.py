#!/usr/bin/env python3
"""The planners table of docs/PLANNERS.md: `batchnav plan` on each world, --runs times, and per
world and planner the success rate, mean path length, mean smoothed length (over the pairs it
solved), its smoothed length over smoothed A*'s (per pair, averaged over the pairs both solved),
and the mean planning time per pair as the median of the runs with their range.

    python3 scripts/plan_table.py --batchnav build/app/batchnav --pairs 20 --runs 3 --out plan_table
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

WORLDS = [
    ("tb3_8x8_complex", []),
    ("robotis_stage4", []),
    ("cleaning_park", ["--world", "cleaning_park", "target.count=0"]),
    ("office (examples/maps)", ["--world", "tb3_8x8_simple", "map.file=examples/maps/office.yaml",
                                "target.reject=none"]),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batchnav", default="build/app/batchnav")
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--planners", default="astar,dijkstra,rrtstar,prm")
    ap.add_argument("--time-budget", default="1")
    ap.add_argument("--out", default="plan_table", help="folder for the JSON of every run")
    ap.add_argument("--reuse", action="store_true",
                    help="read the runs' JSON already in --out instead of running them again")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print("| world | planner | success | mean length m | mean smoothed m | smoothed / A* smoothed, "
          "pairs both solved | ms per pair, median [range] |")
    print("|---|---|---|---|---|---|---|")
    for name, extra in WORLDS:
        world_args = extra if extra else ["--world", name]
        runs = []
        for r in range(a.runs):
            out = os.path.join(a.out, f"{name.split()[0]}_{r}.json")
            if not (a.reuse and os.path.exists(out)):
                subprocess.run([a.batchnav, "plan", *world_args, "--pairs", str(a.pairs), "--seed", "0",
                                "--planner", a.planners, "--time-budget", a.time_budget,
                                "--json", out], check=True, stdout=subprocess.DEVNULL)
            runs.append(json.load(open(out)))
        def ratio(run, planner):
            both = [x["smoothed_length"] / y["smoothed_length"]
                    for x, y in zip(run["planners"][planner]["results"],
                                    run["planners"]["astar"]["results"])
                    if x["found"] and y["found"]]
            return statistics.mean(both) if both else float("nan")

        for planner in a.planners.split(","):
            p = [r["planners"][planner] for r in runs]
            ms = [x["mean_ms"] for x in p]
            med = lambda key: statistics.median(x[key] if x[key] is not None else float("nan")
                                                for x in p)
            rat = statistics.median(ratio(r, planner) for r in runs)
            print(f"| {name} | {planner} | {med('success_rate'):.3f} | {med('mean_length'):.3f} "
                  f"| {med('mean_smoothed_length'):.3f} | {rat:.3f} "
                  f"| {statistics.median(ms):.3g} [{min(ms):.3g}, {max(ms):.3g}] |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
