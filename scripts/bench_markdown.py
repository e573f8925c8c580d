#!/usr/bin/env python3
"""Turns `batchnav bench --json FILE` output into the Markdown tables of docs/BENCHMARKS.md:
the simulator rows (mode `env`, with the Box2D baseline of the same run and, for rows on more
than one thread, the gain over the same case on one thread measured beside it, and that 1-thread
figure on each CPU it was pinned to in turn), then the rows with a
policy in the loop (modes `env+inference` and `env+training`) beside the `env` row they compare
with.

Given several files (runs of the same grid), every figure is the median over the runs with
their range, "median (min-max)", and the per-CPU column is left out."""
import json
import statistics
import sys


def fig(r, key):
    """A row's figure; a missing one, or null (a figure that was not finite), reads as 0: none."""
    v = r.get(key)
    return v if isinstance(v, (int, float)) and not isinstance(v, bool) else 0


def g3(v):
    return f"{v:.3g}" if v > 0 else "-"


def key(r):
    return (r["world"], r["n_rays"], r["n_envs"], r["threads"], r["mode"], r.get("preset", ""),
            bool(r.get("broadphase")))


def spread(values, fmt):
    """median (min-max) of the figures that were measured (> 0); '-' if none was."""
    v = sorted(x for x in values if x > 0)
    if not v:
        return "-"
    med = statistics.median(v)
    return fmt(med) if len(v) == 1 else f"{fmt(med)} ({fmt(v[0])}-{fmt(v[-1])})"


def runs_table(runs) -> int:
    """The tables for several runs of one grid: each figure's median over the runs and range."""
    by_key = {}
    for data in runs:
        for r in data["rows"]:
            by_key.setdefault(key(r), []).append(r)
    print(f"Machine: {runs[0]['machine']}; {len(runs)} runs, each figure the median (range)\n")
    print("| world | rays | n_envs | threads | colliders | tree | robot steps/s | x Box2D | x 1 thread, side by side |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    env_rows = [rs for rs in by_key.values() if rs[0]["mode"] == "env" and fig(rs[0], "box2d_steps_per_s") > 0]
    for rs in env_rows:
        r = rs[0]
        print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['colliders']} | "
              f"{'yes' if r.get('broadphase') else 'no'} | "
              f"{spread([fig(x, 'steps_per_s') for x in rs], g3)} | "
              f"{spread([fig(x, 'speedup_vs_box2d') for x in rs], lambda v: f'{v:.1f}')} | "
              f"{spread([fig(x, 'speedup_vs_1_thread') for x in rs], lambda v: f'{v:.2f}')} |")
    policy = [rs for rs in by_key.values() if rs not in env_rows]
    if policy:
        print()
        print("| world | rays | n_envs | threads | mode | preset | robot steps/s |")
        print("|---|---:|---:|---:|---|---|---:|")
        for rs in policy:
            r = rs[0]
            print(f"| {r['world']} | {r['n_rays']} | {r['n_envs']} | {r['threads']} | {r['mode']} | "
                  f"{r.get('preset', '')} | {spread([fig(x, 'steps_per_s') for x in rs], g3)} |")
    return 0


def main() -> int:
    if len(sys.argv) < 2:
        print("usage: scripts/bench_markdown.py BENCH.json [MORE.json ...]", file=sys.stderr)
        return 2
    runs = []
    for path in sys.argv[1:]:
        with open(path) as f:
            runs.append(json.load(f))
    if len(runs) > 1:
        return runs_table(runs)
    data = runs[0]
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
