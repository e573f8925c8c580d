#!/usr/bin/env python3
"""Turns `batchnav bench --json FILE` output into the Markdown tables of docs/BENCHMARKS.md:
the simulator rows (mode `env`, with the Box2D baseline of the same run and, for rows on more
than one thread, the gain over the same case on one thread measured beside it, and that 1-thread
figure on each CPU it was pinned to in turn), then the rows with a
policy in the loop (modes `env+inference` and `env+training`) beside the `env` row they compare
with."""
import json
import sys


def fig(r, key):
    """A row's figure; a missing one, or null (a figure that was not finite), reads as 0: none."""
    v = r.get(key)
    return v if isinstance(v, (int, float)) and not isinstance(v, bool) else 0


def g3(v):
    return f"{v:.3g}" if v > 0 else "-"


def main() -> int:
    if len(sys.argv) != 2:
        print("usage: scripts/bench_markdown.py BENCH.json", file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        data = json.load(f)
    rows = data["rows"]
    print(f"Machine: {data['machine']}\n")
    print("| world | rays | n_envs | threads | colliders | tree | robot steps/s | Box2D baseline steps/s | x Box2D | x 1 thread, side by side | 1 thread per CPU |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---|")
    for r in rows:
        if r["mode"] != "env" or fig(r, "box2d_steps_per_s") <= 0:
            continue
        scaling, speedup = fig(r, "speedup_vs_1_thread"), fig(r, "speedup_vs_box2d")
        per_cpu = ", ".join(f"CPU {x['cpu']}: {g3(fig(x, 'steps_per_s'))}" for x in r.get("one_thread_per_cpu", []))
        print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['colliders']} | "
              f"{'yes' if r.get('broadphase') else 'no'} | {g3(fig(r, 'steps_per_s'))} | "
              f"{g3(fig(r, 'box2d_steps_per_s'))} | {f'{speedup:.1f}' if speedup > 0 else '-'} | "
              f"{f'{scaling:.2f}' if scaling > 0 else '-'} | {per_cpu or '-'} |")
    policy = [r for r in rows if r["mode"] != "env" or fig(r, "box2d_steps_per_s") <= 0]
    if policy:
        print()
        print("| world | rays | n_envs | threads | mode | preset | robot steps/s |")
        print("|---|---:|---:|---:|---|---|---:|")
        for r in policy:
            print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['mode']} | "
                  f"{r.get('preset', '')} | {g3(fig(r, 'steps_per_s'))} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
