"""batchnav from Python: a Gymnasium-style vector env over the simulator's own buffers, training,
trained policies and their evaluation (docs/PYTHON.md).

    import batchnav
    with batchnav.VecEnv("tb3_4x4_simple", 64, seed=1) as env:
        obs, info = env.reset()
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Config keys are keyword arguments with ``__`` for the dot (``reward__arrive=150`` is the CLI's
``reward.arrive=150``), or a dict ``config={"reward.arrive": 150}``; both may be given.
"""

import json as _json
import operator as _operator
import os as _os

import numpy as _np

from . import _core

__all__ = ["VecEnv", "Box", "Policy", "train", "evaluate", "evaluate_policy", "worlds",
           "presets"]


def _overrides(config, kwargs):
    """key=value strings from a config dict and ``a__b=v`` keyword arguments."""
    items = []
    if config is not None:
        if not isinstance(config, dict):
            raise TypeError(f"config must be a dict of config keys, got {type(config).__name__}")
        items += list(config.items())
    items += [(k.replace("__", "."), v) for k, v in kwargs.items()]
    out = []
    for k, v in items:
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = ",".join(str(x) for x in v)
        out.append(f"{k}={v}")
    return out


def _int(name, value, lo, hi):
    """An integer argument (an int or a NumPy integer, not a float) in [lo, hi]."""
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got bool")
    try:
        v = _operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if not lo <= v <= hi:
        raise ValueError(f"{name} = {v} is out of range [{lo}, {hi}]")
    return v


def _threads(threads, default):
    """threads=None -> default; else an integer in [0, 1024] (0: all hardware threads)."""
    return default if threads is None else _int("threads", threads, 0, 1024)


def _world(world):
    if not isinstance(world, str) or not world:
        raise ValueError(f"world must be a world preset's name (batchnav.worlds()), got {world!r}")
    return world


_SEED_MAX = 1 << 62


try:  # gymnasium's Box where it is installed, else the small one below
    from gymnasium.spaces import Box as _GymBox
except ImportError:  # pragma: no cover - depends on the machine
    _GymBox = None


class _SmallBox:
    """A box in R^n with gymnasium.spaces.Box's basic fields: shape, dtype, low, high,
    sample() and contains()."""

    def __init__(self, low, high, shape, dtype=_np.float32, seed=None):
        self.shape = tuple(shape)
        self.dtype = _np.dtype(dtype)
        self.low = _np.broadcast_to(_np.asarray(low, dtype=self.dtype), self.shape).copy()
        self.high = _np.broadcast_to(_np.asarray(high, dtype=self.dtype), self.shape).copy()
        self._rng = _np.random.default_rng(seed)

    def seed(self, seed=None):
        self._rng = _np.random.default_rng(seed)

    def sample(self):
        lo = _np.where(_np.isfinite(self.low), self.low, -1.0)
        hi = _np.where(_np.isfinite(self.high), self.high, 1.0)
        return self._rng.uniform(lo, hi).astype(self.dtype)

    def contains(self, x):
        x = _np.asarray(x)
        return x.shape == self.shape and bool(_np.all(x >= self.low) and _np.all(x <= self.high))

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


def Box(low, high, shape, dtype=_np.float32):
    """gymnasium.spaces.Box when gymnasium is importable, else an equivalent small Box."""
    if _GymBox is not None:
        return _GymBox(low=_np.broadcast_to(_np.asarray(low, dtype), shape).copy(),
                       high=_np.broadcast_to(_np.asarray(high, dtype), shape).copy(),
                       shape=shape, dtype=dtype)
    return _SmallBox(low, high, shape, dtype)


class VecEnv:
    """``num_envs`` instances of one world stepped together in C++ (Gymnasium's vector-env
    shape, same-step autoreset).

    ``step(actions)`` returns ``(obs, reward, terminated, truncated, info)``. Those arrays are
    NumPy views of the env's own buffers: the same objects every step, their contents
    overwritten by the next ``step()`` or ``reset()`` (copy what you keep). Where an instance's
    segment ended (terminated or truncated), ``obs`` is already the first observation of the next
    one and ``info["final_obs"]`` holds the observation it ended with (valid where
    ``info["_final_obs"]`` is True); ``info["outcome"]`` says how it ended (0 none, 1 arrival,
    2 collision, 3 timeout, 4 impassable zone). The views are read-only; ``env.actions`` is the
    writable action block (``num_envs x 2``, float32): write it in place and call ``step()``
    with no argument (or pass it) to step without a copy. A view keeps the buffers alive after
    ``close()``, with its last contents.

    ``pose``, ``target`` and ``ranges`` are read-only views too, of blocks the step fills only
    once they have been asked for: the first read of one turns its block on, and from then on
    every ``step()`` and ``reset()`` writes it (the columns behind them are stored in per-thread
    parts, and pose and target join several columns).
    """

    metadata = {"autoreset_mode": "same-step"}

    def __init__(self, world, num_envs, seed=0, threads=None, config=None, **overrides):
        o = _overrides(config, overrides)
        for k, arg in (("run.seed", "seed"), ("run.n_envs", "num_envs"), ("run.threads", "threads")):
            if any(x.startswith(k + "=") for x in o):
                raise ValueError(f"VecEnv: {k} is VecEnv's {arg}= argument; pass it there")
        self._core = _core.VecEnvCore(_world(world), _int("num_envs", num_envs, 1, 1 << 24),
                                      _int("seed", seed, 0, _SEED_MAX), _threads(threads, 0), o)
        c = self._core
        self.num_envs = c.n_envs
        self.world = c.world
        self._obs, self._final_obs = c.obs(), c.final_obs()
        self._reward, self._terminated, self._truncated = c.reward(), c.terminated(), c.truncated()
        self._outcome, self._actions = c.outcome(), c.actions()
        self._pose = self._target = self._ranges = None  # made on first read (their blocks too)
        self._mask = _np.zeros(self.num_envs, dtype=bool)  # written by step(); handed out
        self._mask_view = self._mask.view()                 # read-only
        self._mask_view.setflags(write=False)
        d = c.obs_dim
        self.single_observation_space = Box(-_np.inf, _np.inf, (d,))
        self.single_action_space = Box(_np.array([0.0, -1.0]), _np.array([1.0, 1.0]), (2,))
        self.observation_space = Box(-_np.inf, _np.inf, (self.num_envs, d))
        self.action_space = Box(_np.tile([0.0, -1.0], (self.num_envs, 1)),
                                _np.tile([1.0, 1.0], (self.num_envs, 1)), (self.num_envs, 2))

    # -- Gymnasium's vector API
    def reset(self, seed=None, options=None):
        """Every instance at the start pose with a fresh target. ``seed`` seeds every random
        stream; without one, the first reset uses the constructor's seed (the state the
        constructor made) and each later one the next seed of its stream. ``options`` is accepted and must be None or empty."""
        if options:
            raise ValueError(f"reset: options are not supported, got {options!r}")
        self._core.reset(None if seed is None else _int("seed", seed, 0, _SEED_MAX))
        return self._obs, {}

    def step(self, actions=None):
        """``actions``: float32, shape (num_envs, 2), C-contiguous (a0 in [0, 1]: forward speed,
        a1 in [-1, 1]: turn rate; values outside are clamped; NaN or infinite values follow
        the config key ``env.nonfinite_action``: an error by default, the env left as it was).
        None: the actions already written into ``env.actions``."""
        self._core.step(actions)
        _np.logical_or(self._terminated, self._truncated, out=self._mask)
        info = {"final_obs": self._final_obs, "_final_obs": self._mask_view,
                "outcome": self._outcome}
        return self._obs, self._reward, self._terminated, self._truncated, info

    def close(self):
        self._core.close()

    @property
    def closed(self):
        return self._core.closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        state = "closed" if self.closed else f"{self.num_envs} envs"
        return f"VecEnv({self.world!r}, {state})"

    # -- views and copies
    @property
    def actions(self):
        self._core.n_envs  # raises on a closed env
        return self._actions

    @property
    def obs(self):
        self._core.n_envs
        return self._obs

    @property
    def outcome(self):
        self._core.n_envs
        return self._outcome

    @property
    def pose(self):
        """(num_envs, 3) float32 read-only view: x, y (m), yaw (rad) after the last step."""
        if self._pose is None:
            self._pose = self._core.pose()
        self._core.n_envs
        return self._pose

    @property
    def target(self):
        """(num_envs, 2) float32 read-only view: the current target's x, y (m)."""
        if self._target is None:
            self._target = self._core.target()
        self._core.n_envs
        return self._target

    @property
    def ranges(self):
        """(num_envs, readings) float32 read-only view: the last LiDAR scan (m)."""
        if self._ranges is None:
            self._ranges = self._core.ranges()
        self._core.n_envs
        return self._ranges

    @property
    def threads(self):
        return self._core.threads

    def state_hash(self):
        """The simulated state's hash (BatchState::hash): equal states, equal hashes."""
        return self._core.state_hash()


class Policy:
    """A trained policy (a `batchnav train` run folder), acting deterministically in C++."""

    def __init__(self, core):
        self._core = core

    @classmethod
    def load(cls, checkpoint_dir):
        """The run folder D (or D/checkpoint)."""
        d = _os.fspath(checkpoint_dir)
        if not _os.path.isdir(d):
            raise FileNotFoundError(f"{d}: no such run folder")
        return cls(_core.PolicyCore(d))

    def act(self, obs):
        """Mean actions (n, 2) float32 for observations (n, obs_dim) float32."""
        return self._core.act(obs)

    @property
    def obs_dim(self):
        return self._core.obs_dim

    @property
    def world(self):
        return self._core.world

    @property
    def algo(self):
        return self._core.algo

    @property
    def env_steps(self):
        return self._core.env_steps

    def evaluate(self, episodes=200, seed=12345, world=None, threads=None, config=None,
                 **overrides):
        """`batchnav eval`: ``episodes`` deterministic episodes, the same fields as
        ``eval --json`` as a dict."""
        text = self._core.evaluate(_int("episodes", episodes, 1, 1 << 20),
                                   _int("seed", seed, 0, _SEED_MAX),
                                   "" if world is None else _world(world),
                                   _overrides(config, overrides), _threads(threads, -1))
        return _json.loads(text)


def evaluate(checkpoint_dir, episodes=200, seed=12345, world=None, threads=None, config=None,
             **overrides):
    """`batchnav eval --checkpoint DIR --json`: the same fields, as a dict."""
    return Policy.load(checkpoint_dir).evaluate(episodes, seed, world, threads, config,
                                                **overrides)


def evaluate_policy(policy, world, episodes=200, seed=12345, threads=None, config=None,
                    **overrides):
    """batchnav's evaluator for a policy written in Python: each step ``policy(obs)`` gets the
    observations of all ``episodes`` instances, (episodes, obs_dim) float32 (a copy), and
    returns their actions, (episodes, 2) (clamped by the env; an ended episode's are not
    used). The episodes, their targets and the fields are those of `batchnav eval`: one
    episode per instance from the start pose, ending at the first arrival, collision,
    timeout or impassable zone."""
    if not callable(policy):
        raise TypeError("evaluate_policy: policy must be callable (obs -> actions)")
    text = _core.evaluate_callable(_world(world), policy, _int("episodes", episodes, 1, 1 << 20),
                                   _int("seed", seed, 0, _SEED_MAX),
                                   _overrides(config, overrides), _threads(threads, -1))
    return _json.loads(text)


def train(preset, out, callback=None, resume=False, force=False, threads=None, quiet=True,
          config=None, **overrides):
    """`batchnav train --preset PRESET --out OUT key=value...` in this process (threads=None:
    the config's run.threads).

    ``callback(report)``, if given, sees each updates.csv row (``report["kind"] ==
    "update"``) and each selection evaluation (``"selection"``) as a dict; returning False
    stops the run at that update boundary with a checkpoint (``resume=True`` takes it on).
    An exception in the callback stops the run the same way and is raised here. Returns a
    dict: env_steps, episodes, updates, wall_s, env_steps_per_s, stopped, out, and eval (the
    final evaluation's ``eval --json`` fields, None when the run was stopped)."""
    o = _overrides(config, overrides)
    out = _os.fspath(out)
    if resume and not _os.path.isdir(out):
        raise FileNotFoundError(f"{out}: no such run folder to resume")
    if callback is not None and not callable(callback):
        raise TypeError("train: callback must be callable (report -> bool)")
    s = _core.train("" if preset is None else str(preset), out, o, bool(resume), bool(force),
                    _threads(threads, -1), bool(quiet), callback)
    evaluated = s.pop("evaluated")
    s["eval"] = None
    if evaluated:  # what the trainer wrote: the evaluation's own world and checkpoint
        with open(_os.path.join(out, "eval.json")) as f:
            s["eval"] = _json.load(f)
    return s


def worlds():
    """{name: description} of the world presets."""
    return dict(_core.worlds())


def presets():
    """{name: {"world": ..., "description": ...}} of the training presets."""
    return {n: {"world": w, "description": d} for n, w, d in _core.presets()}
