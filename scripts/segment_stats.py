#!/usr/bin/env python3
"""What a run's average reward per step is made of (docs/REPRO.md): over the last N segments of
each episodes.csv given, the share that arrived, the median length (steps) and return of the
arriving segments, and the median average reward per step of all of them (the study's metric).

    python3 scripts/segment_stats.py [--last 1000] RUN/episodes.csv ...
    python3 scripts/segment_stats.py repro/s1/fast/8x8_simple_ppo_res/trials/*/episodes.csv
"""
import argparse
import csv
import statistics


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--last", type=int, default=1000)
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    print("| episodes.csv | segments | arrived | median length of arrivals | median return of "
          "arrivals | median reward/step |")
    print("|---|---:|---:|---:|---:|---:|")
    for f in a.files:
        rows = list(csv.DictReader(open(f)))[-a.last:]
        if not rows:
            print(f"| {f} | 0 | - | - | - | - |")
            continue
        arr = [r for r in rows if r["outcome"] == "arrival"]
        med = lambda key, rs: f"{statistics.median(float(r[key]) for r in rs):.4g}" if rs else "-"
        print(f"| {f} | {len(rows)} | {len(arr) / len(rows):.3f} | {med('length', arr)} | "
              f"{med('return', arr)} | {med('avg_reward_per_step', rows)} |")


if __name__ == "__main__":
    main()
