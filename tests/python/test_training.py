"""batchnav.train, Policy and evaluate: the round trip against the CLI, the report callback
(stop and resume, an exception), and the errors."""

import json
import os
import subprocess

import numpy as np
import pytest

import batchnav

BIN = os.environ.get("BATCHNAV_BIN", "")
FAST = dict(train__steps=8192, train__eval_episodes=20, run__n_envs=16, ppo__steps_per_env=128)


def test_train_load_act_evaluate_round_trip(tmp_path):
    out = tmp_path / "run"
    s = batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, **FAST)
    assert s["env_steps"] == 8192 and s["updates"] >= 1 and not s["stopped"]
    assert s["eval"]["episodes"] == 20 and 0.0 <= s["eval"]["success_rate"] <= 1.0
    assert (out / "checkpoint").is_dir() and (out / "eval.json").is_file()
    assert s["eval"] == json.load(open(out / "eval.json"))
    assert s["eval"]["world"] == "tb3_4x4_simple"

    p = batchnav.Policy.load(out)
    assert p.world == "tb3_4x4_simple" and p.algo == "ppo" and p.env_steps == 8192
    env = batchnav.VecEnv(p.world, 32, seed=3)
    obs, _ = env.reset()
    a = p.act(obs)
    assert a.shape == (32, 2) and a.dtype == np.float32
    assert np.all((a[:, 0] >= 0) & (a[:, 0] <= 1) & (a[:, 1] >= -1) & (a[:, 1] <= 1))
    assert np.array_equal(a, p.act(np.ascontiguousarray(obs)))  # deterministic
    env.step(a)

    # evaluate(): the same fields and values as `batchnav eval --json`.
    r = batchnav.evaluate(out, episodes=50, seed=7)
    if BIN:
        cli = json.loads(subprocess.run([BIN, "eval", "--checkpoint", str(out), "--episodes", "50",
                                         "--seed", "7"], capture_output=True, text=True,
                                        check=True).stdout)
        assert r == cli
    assert r["episodes"] == 50 and r["world"] == "tb3_4x4_simple"
    r2 = p.evaluate(episodes=50, seed=7, threads=2)
    assert r2 == r  # any thread count
    r3 = p.evaluate(episodes=50, seed=7, env__test_arrival_radius=0.5)
    assert r3["arrival_radius_m"] == 0.5

    # The evaluator with a Python callable: the policy's own act gives the same episodes.
    calls = []

    def fn(o):
        calls.append(o.shape)
        return p.act(np.ascontiguousarray(o))

    r4 = batchnav.evaluate_policy(fn, "tb3_4x4_simple", episodes=50, seed=7)
    assert calls and calls[0] == (50, p.obs_dim)
    assert {k: v for k, v in r4.items() if k not in ("checkpoint", "wall_s")} == \
        {k: v for k, v in r.items() if k not in ("checkpoint", "wall_s")}
    with pytest.raises(ValueError, match=r"shape \(50, 2\)"):
        batchnav.evaluate_policy(lambda o: np.zeros((3, 2), np.float32), "tb3_4x4_simple",
                                 episodes=50)
    with pytest.raises(TypeError, match="callable"):
        batchnav.evaluate_policy(None, "tb3_4x4_simple")
    with pytest.raises(ZeroDivisionError):
        batchnav.evaluate_policy(lambda o: 1 / 0, "tb3_4x4_simple", episodes=4)


def test_callback_stops_and_resume_finishes(tmp_path):
    out = tmp_path / "run"
    seen = []

    def cb(report):
        seen.append(report)
        return report["env_steps"] < 4096

    s = batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, callback=cb, **FAST)
    assert s["stopped"] and s["eval"] is None and s["env_steps"] == 4096
    assert seen and seen[0]["kind"] == "update" and "policy_loss" in seen[0]
    s = batchnav.train(None, out, resume=True)
    assert s["env_steps"] == 8192 and not s["stopped"] and s["eval"] is not None

    # The run stopped and resumed is the uninterrupted run, bit for bit.
    whole = tmp_path / "whole"
    batchnav.train("tb3_4x4_simple_ppo_mlp_fast", whole, **FAST)
    pa, pb = batchnav.Policy.load(out), batchnav.Policy.load(whole)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, pa.obs_dim)).astype(np.float32)
    assert np.array_equal(pa.act(obs), pb.act(obs))


@pytest.mark.parametrize("ret", ["stop", [], np.array([True, False])])
def test_callback_returning_a_non_bool(tmp_path, ret):
    # A value with a truth value counts as one ("stop" is True, [] False); one without (a
    # 2-element array) raises, as an exception in the callback: the run kept, resumable.
    out = tmp_path / "run"
    if isinstance(ret, np.ndarray):
        with pytest.raises(ValueError, match="truth value"):
            batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, callback=lambda r: ret, **FAST)
        assert (out / "checkpoint").is_dir()
    else:
        s = batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, callback=lambda r: ret, **FAST)
        assert s["stopped"] == (not ret)


def test_callback_exception_is_raised_and_the_run_kept(tmp_path):
    out = tmp_path / "run"

    def cb(report):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, callback=cb, **FAST)
    assert (out / "checkpoint").is_dir()  # stopped with a checkpoint: resumable
    s = batchnav.train(None, out, resume=True)
    assert s["env_steps"] == 8192


def test_selection_reports(tmp_path):
    kinds = set()
    batchnav.train("tb3_4x4_simple_ppo_mlp_fast", tmp_path / "r",
                   callback=lambda r: kinds.add(r["kind"]), train__select_every=4096,
                   train__select_episodes=10, **FAST)
    assert kinds == {"update", "selection"}


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown training preset 'nope'"):
        batchnav.train("nope", tmp_path / "a")
    with pytest.raises(ValueError, match="ppo.epochs"):
        batchnav.train("tb3_4x4_simple_ppo_mlp_fast", tmp_path / "b", ppo__epochs=0)
    (tmp_path / "c").mkdir()
    with pytest.raises(ValueError, match="resume"):
        batchnav.train("tb3_4x4_simple_ppo_mlp_fast", tmp_path / "c", resume=True,
                       train__steps=10)
    with pytest.raises(FileNotFoundError):
        batchnav.Policy.load(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no such run folder to resume"):
        batchnav.train(None, tmp_path / "missing", resume=True)
    with pytest.raises(ValueError, match="threads = 2000"):
        batchnav.train("tb3_4x4_simple_ppo_mlp_fast", tmp_path / "d", threads=2000)
    with pytest.raises(TypeError, match="callable"):
        batchnav.train("tb3_4x4_simple_ppo_mlp_fast", tmp_path / "d", callback=3)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty"):
        batchnav.Policy.load(tmp_path / "empty")
    out = tmp_path / "run"
    batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, **dict(FAST, train__steps=2048))
    p = batchnav.Policy.load(out)
    with pytest.raises(ValueError, match=r"shape \(n, 16\)"):
        p.act(np.zeros((3, 5), np.float32))
    with pytest.raises(TypeError, match="float32"):
        p.act(np.zeros((3, 16)))
    with pytest.raises(ValueError, match="episodes = 0"):
        p.evaluate(episodes=0)
    with pytest.raises(TypeError, match="episodes must be an integer"):
        p.evaluate(episodes=2.5)
    assert p.act(np.zeros((0, 16), np.float32)).shape == (0, 2)
    with pytest.raises(ValueError, match="gives"):
        p.evaluate(episodes=4, world="tb3_4x4_simple", sensor__n_rays=30)


def test_ctrl_c_stops_the_run_with_a_checkpoint(tmp_path):
    import _thread
    import threading

    out = tmp_path / "run"
    timer = threading.Timer(1.0, _thread.interrupt_main)  # as a Ctrl-C would
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            batchnav.train("tb3_4x4_simple_ppo_mlp_fast", out, train__steps=10_000_000,
                           run__n_envs=16)
    finally:
        timer.cancel()
    assert (out / "checkpoint").is_dir()
    p = batchnav.Policy.load(out)
    assert 0 < p.env_steps < 10_000_000
