#!/usr/bin/env python3
"""The trained policies beside A* (docs/PLANNERS.md): one `batchnav plan` of A* on N pairs, then
`batchnav eval --pairs-from` of every checkpoint on those pairs, and per policy (its seeds'
checkpoints) the success rate, the mean path length of its arrivals, the median over pairs of the policy's path length over smoothed
A*'s (to the arrival circle), the ratio of the total lengths, and the decision time per robot
step, each as the median of the seeds with their range.

    python3 scripts/policy_table.py --world cleaning_park --pairs 200 --seed 12345 \\
        --policy 'MDDPG=RUNS/mddpg/trials/*' --policy 'DDPG=RUNS/ddpg/trials/*' target.count=0

Overrides after the options (key=value) go to both plan and eval (they must see the same world
and target keys). The plan and every evaluation's JSON are kept in --out.
"""
import argparse
import glob
import json
import os
import statistics
import subprocess
import sys


def med_range(xs, fmt="{:.3g}"):
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    return (fmt + " [" + fmt + ", " + fmt + "]").format(statistics.median(xs), min(xs), max(xs))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batchnav", default="build/app/batchnav")
    ap.add_argument("--world", required=True)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--policy", action="append", required=True, metavar="LABEL=GLOB",
                    help="a policy's run folders (one per seed), e.g. 'PPO=runs/ppo_s*'")
    ap.add_argument("--out", default="policy_table", help="folder for the JSON files")
    ap.add_argument("--reuse", action="store_true", help="read JSON already in --out")
    ap.add_argument("overrides", nargs="*", help="key=value for plan and eval")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    plan = os.path.join(a.out, "plan.json")
    if not (a.reuse and os.path.exists(plan)):
        subprocess.run([a.batchnav, "plan", "--world", a.world, "--pairs", str(a.pairs), "--seed",
                        str(a.seed), "--planner", "astar", "--json", plan, *a.overrides],
                       check=True, stdout=subprocess.DEVNULL)
    p = json.load(open(plan))["planners"]["astar"]
    print(f"{a.world}: {a.pairs} pairs (seed {a.seed}); A* solved "
          f"{sum(r['found'] for r in p['results'])}, mean smoothed length "
          f"{p['mean_smoothed_length']:.3g} m, {p['mean_ms']:.3g} ms per pair", file=sys.stderr)
    print("| policy | seeds | success | mean path m (arrivals) | path over smoothed A*, median of "
          "pairs | total path over total smoothed A* | decision us per robot step |")
    print("|---|---|---|---|---|---|---|")
    for spec in a.policy:
        label, _, pattern = spec.partition("=")
        runs = sorted(glob.glob(pattern))
        if not runs:
            sys.exit(f"--policy {spec}: no run folder matches {pattern}")
        rows = []
        for k, run in enumerate(runs):
            out = os.path.join(a.out, f"{label.replace(' ', '_').replace('/', '_')}_{k}.json")
            if not (a.reuse and os.path.exists(out)):
                subprocess.run([a.batchnav, "eval", "--checkpoint", run, "--world", a.world,
                                "--pairs-from", plan, "--json", out, *a.overrides], check=True,
                               stdout=subprocess.DEVNULL)
            rows.append(json.load(open(out)))
        s = [r["against_planners"]["astar"] for r in rows]
        print(f"| {label} | {len(rows)} | {med_range([r['success_rate'] for r in rows])} | "
              f"{med_range([r['mean_path_length_m'] for r in rows])} | "
              f"{med_range([x['median_path_over_smoothed'] for x in s])} | "
              f"{med_range([x['total_path_over_smoothed'] for x in s])} | "
              f"{med_range([1e3 * r['decision_ms_per_robot_step'] for r in rows])} |")


if __name__ == "__main__":
    main()
