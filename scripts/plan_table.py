#!/usr/bin/env python3
"""The planners table of docs/PLANNERS.md: `batchnav plan` on each world, --runs times, and per
world and planner the success rate, mean path length, mean smoothed length, smoothed length over
smoothed A*'s, and the mean planning time per pair as the median of the runs with their range.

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
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print("| world | planner | success | mean length m | mean smoothed m | smoothed / A* smoothed "
          "| ms per pair, median [range] |")
    print("|---|---|---|---|---|---|---|")
    for name, extra in WORLDS:
        world_args = extra if extra else ["--world", name]
        runs = []
        for r in range(a.runs):
            out = os.path.join(a.out, f"{name.split()[0]}_{r}.json")
            subprocess.run([a.batchnav, "plan", *world_args, "--pairs", str(a.pairs), "--seed", "0",
                            "--planner", a.planners, "--time-budget", a.time_budget,
                            "--json", out], check=True, stdout=subprocess.DEVNULL)
            runs.append(json.load(open(out)))
        ref = statistics.median(r["planners"]["astar"]["mean_smoothed_length"] for r in runs)
        for planner in a.planners.split(","):
            p = [r["planners"][planner] for r in runs]
            ms = [x["mean_ms"] for x in p]
            sm = statistics.median(x["mean_smoothed_length"] for x in p)
            print(f"| {name} | {planner} | {statistics.median(x['success_rate'] for x in p):.3f} "
                  f"| {statistics.median(x['mean_length'] for x in p):.3f} | {sm:.3f} "
                  f"| {sm / ref:.3f} | {statistics.median(ms):.3g} [{min(ms):.3g}, {max(ms):.3g}] |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
