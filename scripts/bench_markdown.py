#!/usr/bin/env python3
"""Turns `batchnav bench --json FILE` output into the Markdown tables of docs/BENCHMARKS.md:
the simulator rows (mode `env`, with the Box2D baseline of the same run and, for rows on more
than one thread, the gain over the same case on one thread measured beside it), then the rows with a
policy in the loop (modes `env+inference` and `env+training`) beside the `env` row they compare
with."""
import json
import sys


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: scripts/bench_markdown.py BENCH.json", file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        data = json.load(f)
    rows = data["rows"]
    print(f"Machine: {data['machine']}\n")
    print("| world | rays | n_envs | threads | colliders | tree | robot steps/s | Box2D baseline steps/s | x Box2D | x 1 thread, side by side |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|")
    for r in rows:
        if r["mode"] != "env" or r["box2d_steps_per_s"] <= 0:
            continue
        scaling = r.get("speedup_vs_1_thread", 0)
        print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['colliders']} | "
              f"{'yes' if r.get('broadphase') else 'no'} | {r['steps_per_s']:.3g} | "
              f"{r['box2d_steps_per_s']:.3g} | {r['speedup_vs_box2d']:.1f} | "
              f"{f'{scaling:.2f}' if scaling > 0 else '-'} |")
    policy = [r for r in rows if r["mode"] != "env" or r["box2d_steps_per_s"] <= 0]
    if policy:
        print()
        print("| world | rays | n_envs | threads | mode | preset | robot steps/s |")
        print("|---|---:|---:|---:|---|---|---:|")
        for r in policy:
            print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['mode']} | "
                  f"{r.get('preset', '')} | {r['steps_per_s']:.3g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
