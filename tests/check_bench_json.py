#!/usr/bin/env python3
"""Checks the side-by-side 1-thread figures in `batchnav bench --json FILE` output (used by
Cli.BenchNamedCases): a row on one thread has none; a row on more threads has one, and, where
this process can pin itself to one of two or more CPUs, one figure per CPU (at least two) whose
mean it is; where it cannot, none per CPU."""
import json
import os
import sys


def can_pin() -> bool:
    cpus = os.sched_getaffinity(0)
    if len(cpus) < 2:
        return False
    try:
        os.sched_setaffinity(0, {min(cpus)})
        os.sched_setaffinity(0, cpus)
        return True
    except OSError:
        return False


def main() -> int:
    rows = [r for r in json.load(open(sys.argv[1]))["rows"] if r["mode"] == "env"]
    pinnable = can_pin()
    for r in rows:
        name = f"{r['world']} {r['n_envs']} envs {r['threads']} threads"
        one, per = r["one_thread_steps_per_s"], r["one_thread_per_cpu"]
        if not isinstance(one, (int, float)) or any(not isinstance(x["steps_per_s"], (int, float)) for x in per):
            return print(f"{name}: a 1-thread figure that is not a number (null: not finite): {one}, {per}") or 1
        if r["threads"] == 1:
            if one != 0 or per:
                return print(f"{name}: a 1-thread figure on a 1-thread row") or 1
            continue
        if one <= 0:
            return print(f"{name}: no 1-thread figure") or 1
        if not pinnable:
            if per:
                return print(f"{name}: per-CPU figures where no thread can be pinned") or 1
            continue
        if len(per) < 2 or len({x["cpu"] for x in per}) != len(per):
            return print(f"{name}: expected a figure for each of two or more CPUs, got {per}") or 1
        mean = sum(x["steps_per_s"] for x in per) / len(per)
        if min(x["steps_per_s"] for x in per) <= 0 or abs(mean - one) > 1e-4 * one:
            return print(f"{name}: 1-thread figure {one} is not the mean {mean} of {per}") or 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
