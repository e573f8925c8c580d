#!/usr/bin/env python3
"""The simulator step on the thread pool against oneTBB, interleaved (docs/BENCHMARKS.md, Threads).

  python3 scripts/ab_pool.py BATCHNAV ROUNDS [--envs 1024 4096 16384] [--threads 2]

For each robot count, ROUNDS rounds of two `batchnav bench` runs (tb3_8x8_complex, 10 rays,
0.5 s windows): one on the pool and one with BATCHNAV_POOL=0 (every parallel step on oneTBB),
alternating which goes first. Prints the median (min-max) robot steps/s of each, their speed-up
over 1 thread, and the median (min-max) of the per-round ratio pool / oneTBB.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def bench(binary: str, envs: int, threads: int, pool: bool):
    env = dict(os.environ)
    if not pool:
        env["BATCHNAV_POOL"] = "0"
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        r = subprocess.run([binary, "bench", "--world", "tb3_8x8_complex", "--rays", "10",
                            "--envs", str(envs), "--threads", str(threads), "--no-baseline",
                            "--seconds", "0.5", "--json", f.name],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            sys.exit(f"ab_pool.py: {binary} bench failed (exit {r.returncode}): {r.stderr.strip()}")
        row = json.load(open(f.name))["rows"][0]
        return row["steps_per_s"], row["speedup_vs_1_thread"]


def spread(values):
    return f"{statistics.median(values):.3g} ({min(values):.3g}-{max(values):.3g})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("binary", help="the batchnav program, e.g. build/app/batchnav")
    ap.add_argument("rounds", type=int, help="interleaved rounds per robot count (>= 3)")
    ap.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.rounds < 3:
        ap.error("rounds: at least 3 (a median and its range)")
    for n in args.envs:
        pool, tbb, ratio = [], [], []
        for k in range(args.rounds):
            order = (True, False) if k % 2 == 0 else (False, True)
            got = {p: bench(args.binary, n, args.threads, p) for p in order}
            pool.append(got[True])
            tbb.append(got[False])
            ratio.append(got[True][0] / got[False][0])
        print(f"{n:6d} robots: pool {spread([x[0] for x in pool])} steps/s, "
              f"x1t {spread([x[1] for x in pool])}; oneTBB {spread([x[0] for x in tbb])}, "
              f"x1t {spread([x[1] for x in tbb])}; pool/oneTBB {spread(ratio)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
