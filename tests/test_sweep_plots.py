#!/usr/bin/env python3
"""Tests of scripts/sweep_plots.py (the figures of `batchnav sweep report`) on synthetic report
folders in a temporary directory: python3 tests/test_sweep_plots.py

Cases: a 3-key grid with 3 seeds and successive halving, a 1-key random sweep without halving,
a 2-key random sweep (binned heatmap), a sweep where no metric is finite, and bad input (a
malformed points.csv, a missing trials.csv, a malformed report.json). Each checks the figures
that must be there (valid PNG files), those that must not, and the exit status and message.
Standard library only; the script picks its own interpreter with numpy and matplotlib."""
import csv
import json
import math
import os
import random
import struct
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts",
                      "sweep_plots.py")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def write_csv(path, header, rows):
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def make_report(folder, params, values, seeds, budgets, log_params=(), finite=True):
    """Writes a report folder for the points `values` (one tuple per point). With more than one
    budget, successive halving with eta 3: a third of the points go on to each next rung."""
    os.makedirs(folder)
    rng, halving = random.Random(1), len(budgets) > 1
    score = lambda v: sum(math.log10(x) if k in log_params else x / 20  # noqa: E731
                          for k, x in zip(params, v))
    result = {}  # (point, seed) -> [metric at each rung finished]
    alive = list(range(len(values)))
    for rung in range(len(budgets)):
        for p in alive:
            for s in range(seeds):
                m = 1 / (1 + math.exp(-score(values[p]))) * (0.5 + 0.5 * (rung + 1) / len(budgets))
                result.setdefault((p, s), []).append(min(1.0, m + rng.gauss(0, 0.03)))
        mean = {p: sum(result[p, s][rung] for s in range(seeds)) / seeds for p in alive}
        alive = sorted(alive, key=mean.get, reverse=True)[:max(1, len(alive) // 3)]
    failed = (len(values) - 1, seeds - 1) if halving else None  # no rung finished
    result.pop(failed, None)
    top = len(budgets) - 1
    report = {"metric": "eval.success_rate", "goal": "max", "tiebreak": "eval.mean_steps",
              "params": params, "log_params": list(log_params), "curve": "success_rate",
              "halving": halving, "rung_budgets": budgets}
    with open(os.path.join(folder, "report.json"), "w") as f:
        json.dump(report, f)

    def metric_at(p, s):
        return result[p, s][-1] if finite and (p, s) in result else math.nan

    def reached(p):
        return max(len(result.get((p, s), [])) for s in range(seeds)) - 1

    order = sorted(range(len(values)), key=lambda p: (-reached(p), -sum(
        metric_at(p, s) for s in range(seeds) if (p, s) in result)))
    points = []
    for rank, p in enumerate(order, 1):
        ms = [metric_at(p, s) for s in range(seeds) if (p, s) in result]
        mean = sum(ms) / len(ms) if ms else math.nan
        status = "finalist" if reached(p) == top else "pruned"
        points.append([rank, p, *values[p], reached(p), len(ms), mean, "", "", "", "",
                       "nan", status])
    write_csv(os.path.join(folder, "points.csv"), ["rank", "point", *params, "rung", "seeds",
              "mean", "std", "iqm", "ci_low", "ci_high", "tiebreak_mean", "status"], points)
    trials, rungs, metrics = [], [], []
    for p, v in enumerate(values):
        for s in range(seeds):
            t = p * seeds + s
            done = result.get((p, s), [])
            status = "failed" if (p, s) == failed else "done" if len(done) - 1 in (top, -1) \
                else "pruned"
            message = "boom, at step 12\nsecond \"line\"" if (p, s) == failed else ""
            trials.append([t, p, s, *v, status, len(done) - 1, budgets[max(0, len(done) - 1)],
                           "" if not done else metric_at(p, s), "", f"trials/{t:04d}", 0,
                           "host", "", "", message])
            for r, m in enumerate(done):
                decision = "final" if r == top else "promoted" if r + 1 < len(done) else "pruned"
                rungs.append([t, p, s, r, budgets[r] + 17, m if finite else "nan", "", decision])
            steps = budgets[len(done) - 1] if done else budgets[0] // 4
            for e in range(0, steps + 1, max(1, budgets[0] // 5)) if finite else []:
                y = (done[-1] if done else 0.1) * e / steps
                metrics += [[t, p, s, e, "success_rate", y], [t, p, s, e, "policy_loss", 1 - y]]
    write_csv(os.path.join(folder, "trials.csv"), ["trial", "point", "seed", *params, "status",
              "rung", "env_steps", "metric", "tiebreak", "folder", "worker", "host", "started",
              "ended", "message"], trials)
    write_csv(os.path.join(folder, "metrics.csv"), ["trial", "point", "seed", "env_steps",
              "name", "value"], metrics)
    if halving:
        write_csv(os.path.join(folder, "rungs.csv"), ["trial", "point", "seed", "rung",
                  "env_steps", "metric", "tiebreak", "decision"], rungs)


def run(folder):
    return subprocess.run([sys.executable, SCRIPT, folder], capture_output=True, text=True,
                          timeout=120)


class SweepPlots(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="sweep_plots_")
        self.addCleanup(self.tmp.cleanup)

    def folder(self, name):
        return os.path.join(self.tmp.name, name)

    def check(self, folder, expected):
        """Runs the script; exactly `expected` PNG files are in the folder, each a valid PNG."""
        res = run(folder)
        self.assertEqual(res.returncode, 0, res.stderr)
        pngs = {n for n in os.listdir(folder) if n.endswith(".png")}
        self.assertEqual(pngs, set(expected), res.stdout)
        for name in expected:
            with open(os.path.join(folder, name), "rb") as f:
                data = f.read()
            self.assertEqual(data[:8], PNG_MAGIC, name)
            self.assertEqual(data[12:16], b"IHDR", name)
            width, height = struct.unpack(">II", data[16:24])
            self.assertTrue(width > 100 and height > 100, name)
            self.assertEqual(data[-8:-4], b"IEND", name)
            self.assertIn(f"sweep report: wrote {os.path.join(folder, name)}", res.stdout)
        return res

    def test_grid_three_keys_halving(self):
        d = self.folder("grid")
        values = [(a, c, g) for a in (5.0, 10.0, 20.0) for c in (-5.0, -10.0)
                  for g in (0.01, 0.1, 1.0)]
        make_report(d, ["reward.arrive", "reward.collision", "reward.progress"], values, 3,
                    [1000, 3000, 9000], log_params=["reward.progress"])
        res = self.check(d, ["metric_vs_reward_arrive.png", "metric_vs_reward_collision.png",
                             "metric_vs_reward_progress.png",
                             "heatmap_reward_arrive__reward_collision.png",
                             "heatmap_reward_arrive__reward_progress.png",
                             "heatmap_reward_collision__reward_progress.png",
                             "curves_top5.png", "rungs.png"])
        self.assertEqual(res.stdout.count("sweep report: wrote"), 8)

    def test_random_one_key_no_halving(self):
        d = self.folder("random1")
        rng = random.Random(2)
        make_report(d, ["reward.progress"], [(10 ** rng.uniform(-3, 0),) for _ in range(20)], 2,
                    [5000], log_params=["reward.progress"])
        self.check(d, ["metric_vs_reward_progress.png", "curves_top5.png"])

    def test_random_two_keys_binned(self):
        d = self.folder("random2")
        rng = random.Random(3)
        make_report(d, ["reward.arrive", "ppo.lr"],
                    [(rng.uniform(1, 30), 10 ** rng.uniform(-5, -3)) for _ in range(30)], 1,
                    [5000], log_params=["ppo.lr"])
        self.check(d, ["metric_vs_reward_arrive.png", "metric_vs_ppo_lr.png",
                       "heatmap_reward_arrive__ppo_lr.png", "curves_top5.png"])

    def test_no_finite_metric(self):
        d = self.folder("nan")
        make_report(d, ["reward.arrive", "reward.collision"],
                    [(a, c) for a in (5.0, 10.0) for c in (-5.0, -10.0)], 2, [1000, 3000],
                    finite=False)
        for stale in ("heatmap_reward_arrive__reward_collision.png", "rungs.tmp.png"):
            with open(os.path.join(d, stale), "wb") as f:
                f.write(PNG_MAGIC)  # left by an earlier report: removed
        res = self.check(d, [])
        self.assertIn("no trial has a finite eval.success_rate", res.stdout)
        self.assertIn("no rungs.png", res.stdout)
        self.assertIn("no curves_top5.png", res.stdout)

    def bad_input(self, edit, needle):
        d = self.folder("bad")
        make_report(d, ["reward.arrive"], [(5.0,), (10.0,), (20.0,)], 2, [1000])
        edit(d)
        res = run(d)
        self.assertEqual(res.returncode, 2, res.stdout + res.stderr)
        self.assertIn(needle, res.stderr)
        self.assertNotIn("Traceback", res.stderr)
        self.assertFalse([n for n in os.listdir(d) if n.endswith(".png")])

    def test_malformed_points_csv(self):
        def edit(d):
            path = os.path.join(d, "points.csv")
            with open(path) as f:
                lines = f.read().splitlines()
            fields = lines[2].split(",")
            fields[5] = "abc"  # the mean of the second point
            lines[2] = ",".join(fields)
            with open(path, "w") as f:
                f.write("\n".join(lines) + "\n")
        self.bad_input(edit, os.path.join(self.folder("bad"), "points.csv") + ":3: column mean")

    def test_points_csv_short_row(self):
        def edit(d):
            with open(os.path.join(d, "points.csv"), "a") as f:
                f.write("4,3,1.0\n")
        self.bad_input(edit, "points.csv:5: 3 fields")

    def test_missing_trials_csv(self):
        self.bad_input(lambda d: os.unlink(os.path.join(d, "trials.csv")),
                       os.path.join(self.folder("bad"), "trials.csv") + ": file not found")

    def test_malformed_report_json(self):
        def edit(d):
            with open(os.path.join(d, "report.json"), "w") as f:
                f.write('{"metric": "eval.success_rate",\n "goal": }\n')
        self.bad_input(edit, "report.json:2: not valid JSON")


if __name__ == "__main__":
    unittest.main(verbosity=2)
