#!/usr/bin/env python3
"""VecEnv.step from Python against the same env stepped in a C++ loop (docs/PYTHON.md).

    PYTHONPATH=build/python python3 bench/python_step.py [--rounds 5] [--json F]

Per case (world, envs, threads): windows of `env.step(actions)` called from a Python loop and
of `step_n(actions, k)` (the same BatchEnv::step(actions) k times in C++, the action copy
included in both) alternate, `rounds` of each; each figure is the median of its windows with
their range, the ratio the median of the rounds' ratios. The per-call overhead is the Python
step's time minus the C++ step's, in microseconds. Also: a random-action loop through Python
(actions drawn with NumPy every step) against bench/numpy_model.py's vectorised model of the
same world (the alternative a user would write), both at 4096 envs. And the cost of the
pose/target/ranges views: the C++ loop of an env with all three turned on against one without,
interleaved, at 4096 envs.
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

import batchnav


def window(fn, seconds):
    """fn() steps some instances; robot steps per second over whole calls for >= seconds."""
    done, t0 = 0, time.perf_counter()
    while True:
        done += fn()
        t = time.perf_counter() - t0
        if t >= seconds:
            return done / t


def interleaved(f, g, rounds, seconds):
    """One warm-up call of each, then `rounds` windows of f and g in turn: their rates."""
    f(), g()
    a, b = [], []
    for _ in range(rounds):
        a.append(window(f, seconds))
        b.append(window(g, seconds))
    return a, b


def fixed_actions(n):
    """The (n, 2) float32 actions every step of a case repeats: v in [0, 1), w in [-1, 1)."""
    rng = np.random.default_rng(0)
    a = np.empty((n, 2), np.float32)
    a[:, 0] = rng.uniform(0, 1, n)
    a[:, 1] = rng.uniform(-1, 1, n)
    return a


def case(world, n, threads, rounds, seconds):
    env = batchnav.VecEnv(world, n, seed=1, threads=threads)
    env.reset()
    a = fixed_actions(n)
    k = max(1, 40000 // n)

    def py_loop():
        for _ in range(k):
            env.step(a)
        return k * n

    def cpp_loop():
        env._core.step_n(a, k)
        return k * n

    py, cpp = interleaved(py_loop, cpp_loop, rounds, seconds)
    ratios = [p / c for p, c in zip(py, cpp)]
    over = [1e6 * n / p - 1e6 * n / c for p, c in zip(py, cpp)]  # us per call
    env.close()
    return {"world": world, "n_envs": n, "threads": threads, "rays": 10,
            "python_steps_per_s": py, "cpp_steps_per_s": cpp,
            "median_python": statistics.median(py), "median_cpp": statistics.median(cpp),
            "ratio": statistics.median(ratios), "ratio_range": [min(ratios), max(ratios)],
            "overhead_us": statistics.median(over), "overhead_us_range": [min(over), max(over)]}


def views_case(world, n, threads, rounds, seconds):
    envs = [batchnav.VecEnv(world, n, seed=1, threads=threads) for _ in range(2)]
    for e in envs:
        e.reset()
    envs[1].pose, envs[1].target, envs[1].ranges  # turns the three view blocks on
    a = fixed_actions(n)
    k = max(1, 40000 // n)

    def loop(e):
        def f():
            e._core.step_n(a, k)
            return k * n
        return f

    a_off, a_on = interleaved(loop(envs[0]), loop(envs[1]), rounds, seconds)
    ratios = [b / c for b, c in zip(a_on, a_off)]
    for e in envs:
        e.close()
    return {"world": world, "n_envs": n, "threads": threads, "without_views_steps_per_s": a_off,
            "with_views_steps_per_s": a_on, "ratio": statistics.median(ratios),
            "ratio_range": [min(ratios), max(ratios)]}


def numpy_case(world, n, rounds, seconds):
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import numpy_model
    env = batchnav.VecEnv(world, n, seed=1, threads=1)
    env.reset()
    model = numpy_model.Model(world, n, seed=1)
    rng = np.random.default_rng(0)
    k = 10

    def draw():
        a = np.empty((n, 2), np.float32)
        a[:, 0] = rng.random(n, dtype=np.float32)
        a[:, 1] = rng.random(n, dtype=np.float32) * 2 - 1
        return a

    def bn_loop():
        for _ in range(k):
            env.step(draw())
        return k * n

    def np_loop():
        for _ in range(k):
            model.step(draw())
        return k * n

    bn, nm = interleaved(bn_loop, np_loop, rounds, seconds)
    ratios = [b / m for b, m in zip(bn, nm)]
    return {"world": world, "n_envs": n, "threads": 1, "batchnav_steps_per_s": bn,
            "numpy_steps_per_s": nm, "median_batchnav": statistics.median(bn),
            "median_numpy": statistics.median(nm), "ratio": statistics.median(ratios),
            "ratio_range": [min(ratios), max(ratios)]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--world", default="tb3_8x8_complex")
    ap.add_argument("--json")
    ap.add_argument("--no-numpy", action="store_true", help="skip the NumPy model's row")
    args = ap.parse_args()
    rows = [case(args.world, n, t, args.rounds, args.seconds)
            for n, t in [(4096, 1), (4096, 2), (64, 1)]]
    for r in rows:
        print(f"{r['world']} {r['n_envs']:5d} envs {r['threads']} thread(s): Python "
              f"{r['median_python']:.3g} steps/s, C++ loop {r['median_cpp']:.3g}: ratio "
              f"{r['ratio']:.3f} ({r['ratio_range'][0]:.3f}-{r['ratio_range'][1]:.3f}); "
              f"overhead {r['overhead_us']:.2f} us per call "
              f"({r['overhead_us_range'][0]:.2f}-{r['overhead_us_range'][1]:.2f})")
    out = {"machine": os.uname().machine, "rows": rows}
    out["views"] = [views_case(args.world, 4096, t, args.rounds, args.seconds) for t in (1, 2)]
    for r in out["views"]:
        print(f"{r['world']} {r['n_envs']} envs {r['threads']} thread(s): with the pose, target "
              f"and ranges views on, {r['ratio']:.3f} x the step rate without "
              f"({r['ratio_range'][0]:.3f}-{r['ratio_range'][1]:.3f})")
    if not args.no_numpy:
        r = numpy_case(args.world, 4096, args.rounds, args.seconds)
        out["numpy"] = r
        print(f"random actions, {r['n_envs']} envs: batchnav from Python "
              f"{r['median_batchnav']:.3g} steps/s, NumPy model {r['median_numpy']:.3g}: "
              f"{r['ratio']:.1f} x ({r['ratio_range'][0]:.1f}-{r['ratio_range'][1]:.1f})")
    if args.json:
        with open(args.json + ".tmp", "w") as f:
            json.dump(out, f, indent=2)
        os.replace(args.json + ".tmp", args.json)


if __name__ == "__main__":
    main()
