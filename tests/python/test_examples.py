"""The examples run: the Optuna mini-study (SQLite storage, pruning, a rerun continues the
study) and the CleanRL-style PPO on a short budget (its full-budget figure is in
docs/PYTHON.md)."""

import json
import os
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples")


def run(script, *args):
    p = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), *map(str, args)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def test_optuna_mini_study(tmp_path):
    pytest.importorskip("optuna")
    db = tmp_path / "study.db"
    steps = 8192 if os.environ.get("BATCHNAV_SANITIZED") else 20000  # a slower build
    common = ["--steps", steps, "--report-every", 4096, "--eval-episodes", 40,
              "--storage", f"sqlite:///{db}", "--out", tmp_path / "runs"]
    out = run("optuna_sweep.py", "--trials", 6, "--json", tmp_path / "best.json", *common)
    best = json.load(open(tmp_path / "best.json"))
    assert len(best["states"]) == 6 and set(best["states"]) <= {"COMPLETE", "PRUNED"}
    assert "COMPLETE" in best["states"] and 0 <= best["best"]["value"] <= 1
    assert set(best["best"]["params"]) == {"arrive", "collision", "progress"}
    assert "6 trials" in out
    # The study is in SQLite: a rerun continues it.
    run("optuna_sweep.py", "--trials", 1, "--json", tmp_path / "best2.json", *common)
    assert len(json.load(open(tmp_path / "best2.json"))["states"]) == 7


@pytest.mark.skipif(bool(os.environ.get("BATCHNAV_SANITIZED")),
                    reason="PyTorch is not loaded under the preloaded sanitizers")
def test_cleanrl_ppo_short_budget(tmp_path):
    pytest.importorskip("torch")
    out = run("cleanrl_ppo.py", "--total-timesteps", 16384, "--eval-episodes", 20,
              "--eval-every", 8192, "--json", tmp_path / "s.json")
    s = json.load(open(tmp_path / "s.json"))
    assert s["env_steps"] == 16384 and s["world"] == "tb3_4x4_simple"
    assert [e[0] for e in s["evaluations"]] == [8192, 16384]
    assert s["eval"]["episodes"] == 20 and 0 <= s["eval"]["success_rate"] <= 1
    assert "deterministic success" in out
