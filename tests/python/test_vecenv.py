"""batchnav.VecEnv: the API's shape, zero-copy views, same-step autoreset against the C++ env's
own rollout (bit for bit), thread-count independence, and every error path."""

import gc
import os
import sys
import warnings

import numpy as np
import pytest

import batchnav
from batchnav import _core


def random_actions(rng, t, n):
    a = np.empty((t, n, 2), dtype=np.float32)
    a[..., 0] = rng.uniform(0.0, 1.0, (t, n))
    a[..., 1] = rng.uniform(-1.0, 1.0, (t, n))
    return a


def test_worlds_and_presets():
    w = batchnav.worlds()
    assert "tb3_4x4_simple" in w and "cleaning_park" in w and all(isinstance(v, str) for v in w.values())
    p = batchnav.presets()
    assert p["tb3_4x4_simple_ppo_mlp_fast"]["world"] == "tb3_4x4_simple"


def test_api_shape_and_dtypes():
    with batchnav.VecEnv("tb3_4x4_simple", 8, seed=3, threads=1) as env:
        assert env.num_envs == 8 and env.world == "tb3_4x4_simple"
        d = env.single_observation_space.shape[0]
        assert env.single_observation_space.dtype == np.float32
        assert env.single_action_space.shape == (2,)
        assert list(env.single_action_space.low) == [0.0, -1.0]
        assert list(env.single_action_space.high) == [1.0, 1.0]
        assert env.observation_space.shape == (8, d) and env.action_space.shape == (8, 2)
        assert env.action_space.sample().shape == (8, 2)
        obs, info = env.reset(seed=5)
        assert info == {} and obs.shape == (8, d) and obs.dtype == np.float32
        out = env.step(env.action_space.sample().astype(np.float32))
        assert len(out) == 5
        obs, rew, term, trunc, info = out
        assert rew.shape == (8,) and rew.dtype == np.float32
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == (8,)
        assert set(info) == {"final_obs", "_final_obs", "outcome"}
        assert info["final_obs"].shape == (8, d) and info["_final_obs"].dtype == np.bool_
        assert info["outcome"].dtype == np.uint8
        assert env.pose.shape == (8, 3) and env.target.shape == (8, 2)
        assert env.ranges.shape == (8, 10) and env.ranges.dtype == np.float32
        assert np.all(env.ranges > 0)
        for a in (env.pose, env.target, env.ranges, env.outcome, obs, rew):
            with pytest.raises(ValueError):
                a[0] = 0  # read-only
    assert env.closed


def test_zero_copy_views_are_stable():
    env = batchnav.VecEnv("tb3_8x8_simple", 16, seed=1)
    obs0, _ = env.reset()
    ptr = obs0.__array_interface__["data"][0]
    rng = np.random.default_rng(0)
    for a in random_actions(rng, 20, 16):
        obs, rew, term, trunc, info = env.step(a)
        assert obs is obs0 and obs.__array_interface__["data"][0] == ptr
        assert not obs.flags.writeable and not rew.flags.writeable
        assert np.shares_memory(info["final_obs"], env._final_obs)
    # The action block: written in place, stepped without an argument or with itself.
    a = env.actions
    assert a.flags.writeable and a.flags.c_contiguous and a.shape == (16, 2)
    a[:] = 0.5
    env.step()
    h1 = env.state_hash()
    env2 = batchnav.VecEnv("tb3_8x8_simple", 16, seed=1)
    env2.reset()
    for x in random_actions(np.random.default_rng(0), 20, 16):
        env2.step(x)
    env2.step(np.full((16, 2), 0.5, dtype=np.float32))
    assert env2.state_hash() == h1
    env.actions[:] = 0.25
    env.step(env.actions)
    env2.step(np.full((16, 2), 0.25, dtype=np.float32))
    assert env.state_hash() == env2.state_hash()


SANITIZED = bool(os.environ.get("BATCHNAV_SANITIZED"))


@pytest.mark.skipif(SANITIZED, reason="PyTorch is not loaded under the preloaded sanitizers")
def test_torch_from_numpy_shares_memory():
    torch = pytest.importorskip("torch")
    env = batchnav.VecEnv("tb3_4x4_simple", 4)
    obs, _ = env.reset()
    with warnings.catch_warnings():  # PyTorch warns once that the view is read-only
        warnings.simplefilter("ignore", UserWarning)
        t = torch.from_numpy(obs)
    assert t.data_ptr() == obs.__array_interface__["data"][0]  # no copy
    env.step(np.full((4, 2), 0.5, np.float32))
    assert torch.equal(t, torch.from_numpy(obs.copy()))  # the tensor sees each step's obs
    a = torch.from_numpy(env.actions)
    assert a.data_ptr() == env.actions.__array_interface__["data"][0]
    a[:, 0] = 1.0
    assert np.all(env.actions[:, 0] == 1.0)


def test_views_outlive_close():
    env = batchnav.VecEnv("tb3_4x4_simple", 4)
    obs, _ = env.reset()
    kept = obs.copy()
    env.close()
    del env
    gc.collect()
    assert np.array_equal(obs, kept)  # the buffers live as long as a view does


@pytest.mark.parametrize("world,n,steps", [("tb3_4x4_simple", 16, 400), ("robotis_stage3", 8, 300)])
def test_autoreset_and_final_obs_match_the_cpp_rollout(world, n, steps):
    acts = random_actions(np.random.default_rng(7), steps, n)
    ref = _core.reference_rollout(world, n, 11, 1, [], acts)
    env = batchnav.VecEnv(world, n, seed=11, threads=1)
    env.reset(seed=11)
    ended = 0
    for t in range(steps):
        obs, rew, term, trunc, info = env.step(acts[t])
        assert np.array_equal(obs, ref["obs"][t])
        assert np.array_equal(rew, ref["reward"][t])
        assert np.array_equal(term, ref["terminated"][t].astype(bool))
        assert np.array_equal(trunc, ref["truncated"][t].astype(bool))
        assert np.array_equal(info["outcome"], ref["outcome"][t])
        m = info["_final_obs"]
        assert np.array_equal(m, term | trunc)
        assert np.array_equal(info["final_obs"][m], ref["final_obs"][t][m])
        ended += int(m.sum())
    assert ended > 0, "no segment ended: the test would not check the autoreset"
    assert env.state_hash() == ref["hash"]


def test_same_results_for_any_thread_count():
    acts = random_actions(np.random.default_rng(1), 100, 600)
    hashes = []
    for threads in (1, 2, 3):
        env = batchnav.VecEnv("tb3_8x8_complex", 600, seed=4, threads=threads)
        env.reset()
        total = 0.0
        for a in acts:
            total += float(env.step(a)[1].sum())
        hashes.append((env.state_hash(), total))
    assert hashes[0] == hashes[1] == hashes[2]


def test_reset_seeds():
    env = batchnav.VecEnv("tb3_4x4_simple", 4, seed=2)
    a, _ = env.reset(seed=9)
    a = a.copy()
    b, _ = env.reset(seed=9)
    assert np.array_equal(a, b)
    c = env.reset()[0].copy()  # the next seed of the stream: other targets
    d = env.reset()[0].copy()
    assert not np.array_equal(c, b) and not np.array_equal(c, d)


def test_float32_arrays_of_any_dtype_object():
    # Arrays whose dtype is float32 but not numpy's own float32 object (unpickled, from
    # another process) are float32.
    import pickle
    env = batchnav.VecEnv("tb3_4x4_simple", 4)
    env.reset()
    a = pickle.loads(pickle.dumps(np.full((4, 2), 0.5, np.float32)))
    env.step(a)
    env.step(np.array(a) + 0)


def test_reset_without_seed_first_gives_the_constructors_state():
    a = batchnav.VecEnv("tb3_4x4_simple", 4, seed=1)
    h0 = a.state_hash()
    a.reset()
    assert a.state_hash() == h0
    b = batchnav.VecEnv("tb3_4x4_simple", 4, seed=7)
    b.reset(seed=1)
    assert b.state_hash() == h0


def test_two_python_threads_stepping_one_env():
    import threading
    env = batchnav.VecEnv("tb3_4x4_simple", 64)
    env.reset()
    a = np.full((64, 2), 0.5, np.float32)
    errors = []

    def loop():
        try:
            for _ in range(2000):
                env.step(a)
                env.pose
        except Exception as e:  # noqa: BLE001 - any error fails the test
            errors.append(e)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        ts = [threading.Thread(target=loop) for _ in range(4)]
        [t.start() for t in ts]
        [t.join() for t in ts]
    finally:
        sys.setswitchinterval(old)
    assert not errors, errors


def test_overrides_as_keywords_and_dict():
    env = batchnav.VecEnv("tb3_4x4_simple", 2, reward__arrive=150, config={"sensor.n_rays": 30})
    assert env.ranges.shape == (2, 30)


def test_errors():
    env = batchnav.VecEnv("tb3_4x4_simple", 4)
    env.reset()
    h = env.state_hash()
    with pytest.raises(ValueError, match=r"shape \(4, 2\); got \(3, 2\)"):
        env.step(np.zeros((3, 2), np.float32))
    with pytest.raises(ValueError, match=r"got \(8,\)"):
        env.step(np.zeros(8, np.float32))
    with pytest.raises(TypeError, match="float32; got float64"):
        env.step(np.zeros((4, 2)))
    with pytest.raises(TypeError, match="numpy.ndarray"):
        env.step([[0.0, 0.0]] * 4)
    with pytest.raises(ValueError, match="C-contiguous"):
        env.step(np.zeros((2, 4), np.float32).T)
    with pytest.raises(ValueError, match="aligned"):
        raw = np.zeros(4 * 2 * 4 + 1, np.uint8)[1:]
        env.step(raw.view(np.float32).reshape(4, 2))
    with pytest.raises(TypeError, match="float32; got >f4"):
        env.step(np.zeros((4, 2), ">f4"))
    with pytest.raises(ValueError, match="overlap"):
        env.step(env._final_obs.reshape(-1)[:8].reshape(4, 2))
    for view in (env.pose, env.ranges):  # blocks the step writes too, once they are on
        with pytest.raises(ValueError, match="overlap"):
            env.step(view.reshape(-1)[:8].reshape(4, 2))
    bad = np.zeros((4, 2), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="(?i)nan|finite"):
        env.step(bad)
    assert env.state_hash() == h  # the env is left as it was
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"x": 1})
    with pytest.raises(ValueError, match=r"seed = -1 is out of range"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed must be an integer"):
        env.reset(seed=1.5)
    env.close()
    for call in (lambda: env.step(), lambda: env.reset(), lambda: env.pose, lambda: env.actions,
                 lambda: env.state_hash()):
        with pytest.raises(RuntimeError, match="closed"):
            call()
    with pytest.raises(ValueError, match="reward.nope"):
        batchnav.VecEnv("tb3_4x4_simple", 4, reward__nope=1)
    with pytest.raises(ValueError, match="sensor.n_rays"):
        batchnav.VecEnv("tb3_4x4_simple", 4, sensor__n_rays=-3)
    with pytest.raises(ValueError, match="unknown world 'nope'"):
        batchnav.VecEnv("nope", 4)
    with pytest.raises(ValueError, match="num_envs = 0"):
        batchnav.VecEnv("tb3_4x4_simple", 0)
    with pytest.raises(ValueError, match="num_envs = 4294967296 is out of range"):
        batchnav.VecEnv("tb3_4x4_simple", 1 << 32)
    with pytest.raises(TypeError, match="num_envs must be an integer"):
        batchnav.VecEnv("tb3_4x4_simple", 2.7)
    with pytest.raises(ValueError, match="threads = -2"):
        batchnav.VecEnv("tb3_4x4_simple", 4, threads=-2)
    with pytest.raises(ValueError, match="world must be"):
        batchnav.VecEnv("", 4)
    with pytest.raises(ValueError, match="run.seed is VecEnv's seed= argument"):
        batchnav.VecEnv("tb3_4x4_simple", 4, run__seed=5)
    assert batchnav.VecEnv("tb3_4x4_simple", 4, threads=np.int64(1)).threads == 1
    with pytest.raises(TypeError):
        batchnav.VecEnv("tb3_4x4_simple", 4, config=[("a", 1)])


def test_nonfinite_actions_as_zero_when_configured():
    env = batchnav.VecEnv("tb3_4x4_simple", 2, env__nonfinite_action="zero")
    env.reset()
    a = np.array([[np.inf, 0.0], [0.5, np.nan]], np.float32)
    env.step(a)  # handled as documented: treated as 0
    assert np.all(np.isfinite(env.obs))


def test_map_file_override():
    office = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples",
                          "maps", "office.yaml")
    with batchnav.VecEnv("tb3_8x8_simple", 8, seed=1, threads=1, map__file=office,
                         target__reject="none") as env:
        env.reset()
        for _ in range(20):
            env.step(np.tile(np.float32([0.5, 0.3]), (8, 1)))
        # The office's corridor and rooms are inside +-6 x +-4 m; targets keep off its walls.
        assert np.all(np.abs(env.target[:, 0]) < 6) and np.all(np.abs(env.target[:, 1]) < 4)
    with pytest.raises(ValueError, match="map.file: .*nope.yaml"):
        batchnav.VecEnv("tb3_8x8_simple", 2, map__file="nope.yaml")


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_pose_target_ranges_are_views_the_step_keeps_current(threads):
    n, steps = 600, 60
    acts = random_actions(np.random.default_rng(3), steps, n)
    ref = _core.reference_rollout("tb3_8x8_complex", n, 4, threads, [], acts)
    env = batchnav.VecEnv("tb3_8x8_complex", n, seed=4, threads=threads)
    env.reset(seed=4)
    pose = env.pose  # turned on before the first step ...
    start = pose.copy()
    ptr = pose.__array_interface__["data"][0]
    target = ranges = None
    for t in range(steps):
        env.step(acts[t])
        if t == 20:  # ... and after twenty: filled at once
            target, ranges = env.target, env.ranges
        assert env.pose is pose and pose.__array_interface__["data"][0] == ptr
        assert np.array_equal(pose, ref["pose"][t])
        if target is not None:
            assert env.target is target and env.ranges is ranges
            assert np.array_equal(target, ref["target"][t])
            assert np.array_equal(ranges, ref["ranges"][t])
    assert not pose.flags.writeable and not target.flags.writeable
    assert not ranges.flags.writeable
    assert env.state_hash() == ref["hash"]  # the views change nothing in the simulation
    env.reset(seed=4)
    assert np.array_equal(pose, start)
