// batchnav._core: the C++ side of the Python package (python/batchnav/__init__.py builds the
// Gymnasium-shaped API on it). The env's exported blocks (obs, final_obs, reward, terminated,
// truncated, outcome, action) are handed out as NumPy arrays over BatchState's own columns:
// no copy per step. Each such array holds a reference to the env's state (a capsule with a
// shared_ptr), so the memory stays valid while any array lives, also after close().
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "envs/worlds.hpp"
#include "learners/checkpoint.hpp"
#include "learners/evaluate.hpp"
#include "learners/learner_settings.hpp"
#include "learners/trainer.hpp"

namespace py = pybind11;
using namespace batchnav;

namespace {

// Every call that runs the simulator or a learner takes this lock (with the GIL released):
// the thread budget is the process's and is set between parallel loops, from one thread at a
// time (core/parallel.hpp), so such calls run one at a time per process.
// Recursive: a training callback or a Python policy may call back into batchnav on the
// thread that holds it. Taken without holding the GIL (lock_compute), so that a thread waiting
// for it never blocks the thread that holds it and needs the GIL for a callback.
std::recursive_mutex g_compute;

std::unique_lock<std::recursive_mutex> lock_compute() {
  std::unique_lock<std::recursive_mutex> lock(g_compute, std::defer_lock);
  if (PyGILState_Check()) {
    py::gil_scoped_release nogil;
    lock.lock();
  } else {
    lock.lock();
  }
  return lock;
}

// The thread budget n (0: all hardware threads) for the call that follows; changing it
// resizes the pool, so envs stepped in turn should share one thread count. Call with
// g_compute held.
void use_threads(int n) {
  if (thread_budget() != (n > 0 ? n : int(std::thread::hardware_concurrency())))
    set_thread_budget(n);
}

struct EnvCore {
  std::unique_ptr<BatchEnv> env;
};

// An ndarray of native float32 (any dtype object equivalent to it), aligned and C-contiguous,
// of the given shape; `what` names it in the messages. Returns its data.
const float* checked_floats(const py::object& x, const char* what, py::ssize_t rows,
                            py::ssize_t cols) {
  const std::string want = "(" + (rows >= 0 ? std::to_string(rows) : std::string("n")) + ", " +
                           std::to_string(cols) + ")";
  if (!py::isinstance<py::array>(x))
    throw py::type_error(std::string(what) + " must be a numpy.ndarray of float32, shape " + want +
                         "; got " + std::string(py::str(py::type::of(x))));
  const auto a = py::reinterpret_borrow<py::array>(x);
  if (!py::isinstance<py::array_t<float>>(a))
    throw py::type_error(std::string(what) + " must be float32; got " +
                         std::string(py::str(a.dtype())) + " (use " + what +
                         ".astype(numpy.float32))");
  if (a.ndim() != 2 || (rows >= 0 && a.shape(0) != rows) || a.shape(1) != cols) {
    std::string shape = "(";
    for (py::ssize_t k = 0; k < a.ndim(); ++k)
      shape += (k ? ", " : "") + std::to_string(a.shape(k));
    shape += a.ndim() == 1 ? ",)" : ")";
    throw std::invalid_argument(std::string(what) + " must have shape " + want + "; got " + shape);
  }
  constexpr int kAligned = py::detail::npy_api::NPY_ARRAY_ALIGNED_;
  if (!(a.flags() & py::array::c_style) || !(a.flags() & kAligned))
    throw std::invalid_argument(std::string(what) +
                                " must be C-contiguous and aligned (use numpy.ascontiguousarray(" +
                                what + "))");
  return static_cast<const float*>(a.data());
}

// A NumPy array over `data` (shape, element strides) that keeps `owner` alive.
template <class T>
py::array view(const std::shared_ptr<EnvCore>& owner, T* data, std::vector<py::ssize_t> shape,
               bool writeable, const py::dtype& dt = py::dtype::of<T>()) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t s = py::ssize_t(sizeof(T));
  for (size_t k = shape.size(); k-- > 0;) {
    strides[k] = s;
    s *= shape[k];
  }
  auto* keep = new std::shared_ptr<EnvCore>(owner);
  py::capsule base(keep, [](void* p) { delete static_cast<std::shared_ptr<EnvCore>*>(p); });
  py::array a(dt, shape, strides, data, base);
  if (!writeable) a.attr("setflags")(py::arg("write") = false);
  return a;
}

class VecEnvCore {
 public:
  VecEnvCore(const std::string& world, int n, int64_t seed, int threads,
             const std::vector<std::string>& overrides) {
    if (n < 1 || n > (1 << 24))
      throw std::invalid_argument("num_envs = " + std::to_string(n) +
                                  " is out of range [1, 16777216]");
    if (seed < 0) throw std::invalid_argument("seed = " + std::to_string(seed) + " is negative");
    if (threads < 0 || threads > 1024)
      throw std::invalid_argument("threads = " + std::to_string(threads) +
                                  " is out of range [0, 1024] (0: all hardware threads)");
    Settings s = resolve_settings(world, "", overrides);
    s.n_envs = n;
    s.seed = seed;
    s.threads = threads;
    validate_settings(s);
    threads_ = threads;
    seed_ = uint64_t(seed);
    auto lock = lock_compute();
    use_threads(threads_);
    core_ = std::make_shared<EnvCore>();
    core_->env = std::make_unique<BatchEnv>(s);
  }

  void close() { core_.reset(); }
  bool closed() const { return !core_; }

  void reset(std::optional<int64_t> seed) {
    auto c = live();
    if (seed) {
      if (*seed < 0)
        throw std::invalid_argument("seed = " + std::to_string(*seed) + " is negative");
      seed_ = uint64_t(*seed);
      resets_ = 0;
    }
    // The first reset after the constructor or a seed uses that seed as it is (the state the
    // constructor made); later ones without a seed draw the next seed of its stream.
    const uint64_t s =
        resets_ == 0 ? seed_ : stream_key(seed_, 0x5245534554ull /* RESET */, uint64_t(resets_));
    ++resets_;
    py::gil_scoped_release nogil;
    auto lock = lock_compute();
    use_threads(threads_);
    c->env->reset(s);
  }

  // actions: None (the action block holds them) or a C-contiguous float32 (num_envs, 2) array.
  void step(const py::object& actions) {
    auto c = live();
    BatchEnv& env = *c->env;
    const float* data = nullptr;
    if (!actions.is_none()) {
      data = checked_floats(actions, "actions", env.n_envs(), 2);
      // Memory the step writes, as the actions, would change under the step's copy.
      const BatchState& st = env.state();
      const auto* p = reinterpret_cast<const char*>(data);
      const size_t bytes = sizeof(float) * size_t(env.n_envs()) * 2;
      auto overlaps = [&](const void* col, size_t n) {
        const auto* q = static_cast<const char*>(col);
        return p < q + n && q < p + bytes;
      };
      const size_t obs_bytes = sizeof(float) * size_t(st.n) * size_t(st.obs_dim);
      auto block = [&](const Column<float>& c) {
        return overlaps(c.data(), sizeof(float) * c.size());
      };
      if (overlaps(st.obs.data(), obs_bytes) || overlaps(st.final_obs.data(), obs_bytes) ||
          overlaps(st.reward.data(), sizeof(float) * size_t(st.n)) || block(st.pose_view) ||
          block(st.target_view) || block(st.ranges_view))
        throw std::invalid_argument(
            "actions overlap the env's own obs, final_obs, reward, pose, target or ranges: pass "
            "a copy");
    }
    py::gil_scoped_release nogil;
    auto lock = lock_compute();
    use_threads(threads_);
    if (data == nullptr || data == env.action_block())
      env.step();
    else
      env.step(std::span<const float>(data, size_t(env.n_envs()) * 2));
  }

  // k steps in C++ with the same actions each (copied in as step(actions) does), without
  // returning to Python between them: the figure VecEnv.step is compared with.
  void step_n(py::array_t<float, py::array::c_style> actions, int64_t k) {
    auto c = live();
    BatchEnv& env = *c->env;
    if (actions.ndim() != 2 || actions.shape(0) != env.n_envs() || actions.shape(1) != 2)
      throw std::invalid_argument("step_n: actions must have shape (" +
                                  std::to_string(env.n_envs()) + ", 2)");
    const std::span<const float> a(actions.data(), size_t(env.n_envs()) * 2);
    py::gil_scoped_release nogil;
    auto lock = lock_compute();
    use_threads(threads_);
    for (int64_t t = 0; t < k; ++t) env.step(a);
  }

  int n_envs() { return live()->env->n_envs(); }
  int obs_dim() { return live()->env->obs_dim(); }
  int threads() const { return threads_; }
  std::string world() { return live()->env->settings().world; }
  int n_readings() { return live()->env->lidar().n_readings(); }
  uint64_t state_hash() {
    auto c = live();
    auto lock = lock_compute();
    return c->env->state().hash();
  }

  py::array obs() {
    auto c = live();
    BatchState& st = state(*c);
    return view(c, st.obs.data(), {st.n, st.obs_dim}, false);
  }
  py::array final_obs() {
    auto c = live();
    BatchState& st = state(*c);
    return view(c, st.final_obs.data(), {st.n, st.obs_dim}, false);
  }
  py::array reward() {
    auto c = live();
    BatchState& st = state(*c);
    return view(c, st.reward.data(), {st.n}, false);
  }
  py::array terminated() {
    auto c = live();
    BatchState& st = state(*c);  // 0 / 1 bytes: a bool array's representation
    return view(c, st.terminated.data(), {st.n}, false, py::dtype("bool"));
  }
  py::array truncated() {
    auto c = live();
    BatchState& st = state(*c);
    return view(c, st.truncated.data(), {st.n}, false, py::dtype("bool"));
  }
  py::array outcome() {
    auto c = live();
    BatchState& st = state(*c);
    return view(c, st.outcome.data(), {st.n}, false);
  }
  py::array actions() {
    auto c = live();
    return view(c, c->env->action_block(), {c->env->n_envs(), 2}, true);
  }

  // Views of the view blocks (BatchEnv::set_views): the first one asked for turns its block on,
  // and from then on every step writes it (the columns behind them are split in per-thread
  // parts, and pose and target join several columns).
  py::array pose() {
    auto c = live();
    return view(c, with_view(*c, kViewPose)->pose_view.data(), {c->env->n_envs(), 3}, false);
  }
  py::array target() {
    auto c = live();
    return view(c, with_view(*c, kViewTarget)->target_view.data(), {c->env->n_envs(), 2}, false);
  }
  py::array ranges() {
    auto c = live();
    const py::ssize_t rays = c->env->lidar().n_readings();
    return view(c, with_view(*c, kViewRanges)->ranges_view.data(), {c->env->n_envs(), rays}, false);
  }

 private:
  std::shared_ptr<EnvCore> live() const {
    if (!core_) throw std::runtime_error("the VecEnv is closed");
    return core_;
  }
  static BatchState& state(EnvCore& c) { return const_cast<BatchState&>(c.env->state()); }
  static const BatchState* with_view(EnvCore& c, unsigned bit) {
    if (!(c.env->state().views & bit)) {
      auto lock = lock_compute();
      c.env->set_views(c.env->state().views | bit);
    }
    return &c.env->state();
  }

  std::shared_ptr<EnvCore> core_;
  int threads_ = 0;
  uint64_t seed_ = 0;
  int64_t resets_ = 0;  // resets since the seed was set (the constructor's is not counted)
};

// The C++ env's own rollout of the same world, seed and actions (T, n, 2), for the tests:
// every step's obs, final_obs, reward, terminated, truncated and outcome stacked, the pose,
// target and readings read from the state's own columns, and the state hash at the end.
py::dict reference_rollout(const std::string& world, int n, int64_t seed, int threads,
                           const std::vector<std::string>& overrides,
                           py::array_t<float, py::array::c_style | py::array::forcecast> acts) {
  if (acts.ndim() != 3 || acts.shape(1) != n || acts.shape(2) != 2)
    throw std::invalid_argument("actions must have shape (T, n, 2)");
  Settings s = resolve_settings(world, "", overrides);
  s.n_envs = n, s.seed = seed, s.threads = threads;
  auto lock = lock_compute();
  use_threads(threads);
  BatchEnv env(s);
  const py::ssize_t T = acts.shape(0), d = env.obs_dim();
  py::array_t<float> obs({T, py::ssize_t(n), d}), fin({T, py::ssize_t(n), d}),
      rew({T, py::ssize_t(n)});
  py::array_t<uint8_t> term({T, py::ssize_t(n)}), trunc({T, py::ssize_t(n)}),
      outc({T, py::ssize_t(n)});
  const int rays = env.lidar().n_readings();
  py::array_t<float> pose({T, py::ssize_t(n), py::ssize_t(3)}),
      target({T, py::ssize_t(n), py::ssize_t(2)}), ranges({T, py::ssize_t(n), py::ssize_t(rays)});
  auto po = pose.mutable_unchecked<3>(), ta = target.mutable_unchecked<3>(),
       ra = ranges.mutable_unchecked<3>();
  const BatchState& st = env.state();
  for (py::ssize_t t = 0; t < T; ++t) {
    env.step(std::span<const float>(acts.data(t, 0, 0), size_t(n) * 2));
    std::memcpy(obs.mutable_data(t), st.obs.data(), sizeof(float) * size_t(n * d));
    std::memcpy(fin.mutable_data(t), st.final_obs.data(), sizeof(float) * size_t(n * d));
    std::memcpy(rew.mutable_data(t), st.reward.data(), sizeof(float) * size_t(n));
    std::memcpy(term.mutable_data(t), st.terminated.data(), size_t(n));
    std::memcpy(trunc.mutable_data(t), st.truncated.data(), size_t(n));
    std::memcpy(outc.mutable_data(t), st.outcome.data(), size_t(n));
    for (int i = 0; i < n; ++i) {
      po(t, i, 0) = st.x[size_t(i)], po(t, i, 1) = st.y[size_t(i)], po(t, i, 2) = st.yaw[size_t(i)];
      ta(t, i, 0) = st.target_x[size_t(i)], ta(t, i, 1) = st.target_y[size_t(i)];
      for (int k = 0; k < rays; ++k) ra(t, i, k) = st.ranges.row(size_t(i))[k];
    }
  }
  py::dict out;
  out["obs"] = obs, out["final_obs"] = fin, out["reward"] = rew;
  out["terminated"] = term, out["truncated"] = trunc, out["outcome"] = outc;
  out["pose"] = pose, out["target"] = target, out["ranges"] = ranges;
  out["hash"] = st.hash();
  return out;
}

// A trained policy: the run's agent, acting deterministically on batches of observations.
class PolicyCore {
 public:
  explicit PolicyCore(const std::string& dir) : dir_(run_folder_of(dir)) {
    LoadedCheckpoint ck = load_checkpoint(dir_);
    config_ = ck.config;
    agent_ = std::move(ck.agent);
    env_steps_ = ck.env_steps;
    obs_dim_ = observation_dim(config_.env);
  }
  py::array_t<float> act(const py::object& obs_in) {
    const float* o = checked_floats(obs_in, "obs", -1, obs_dim_);
    const int n = int(py::reinterpret_borrow<py::array>(obs_in).shape(0));
    py::array_t<float> out({py::ssize_t(n), py::ssize_t(2)});
    float* a = out.mutable_data();
    {
      py::gil_scoped_release nogil;
      auto lock = lock_compute();
      if (n > 0) agent_->act_deterministic(o, n, a);
    }
    return out;
  }
  // The same fields as `batchnav eval --json`, as the JSON text.
  std::string evaluate(int episodes, int64_t seed, const std::string& world,
                       const std::vector<std::string>& overrides, int threads) {
    if (episodes < 1 || episodes > (1 << 20))
      throw std::invalid_argument("episodes = " + std::to_string(episodes) +
                                  " is out of range [1, 1048576]");
    if (seed < 0) throw std::invalid_argument("seed = " + std::to_string(seed) + " is negative");
    Settings s = eval_settings(config_.env, *agent_, world, overrides, episodes);
    if (threads >= 0) s.threads = threads;
    py::gil_scoped_release nogil;
    auto lock = lock_compute();
    use_threads(s.threads);
    const EvalResult r = batchnav::evaluate(*agent_, s, episodes, uint64_t(seed));
    return eval_json(r, s.world, dir_);
  }
  int obs_dim() const { return obs_dim_; }
  std::string world() const { return config_.env.world; }
  std::string algo() const { return config_.train.algo; }
  int64_t env_steps() const { return env_steps_; }
  std::string dir() const { return dir_; }

 private:
  std::string dir_;
  RunConfig config_;
  std::unique_ptr<Agent> agent_;
  int64_t env_steps_ = 0;
  int obs_dim_ = 0;
};

// A policy written in Python, for evaluate(): act_deterministic calls fn(obs) with the
// observations as an (n, obs_dim) float32 array (a copy) and takes its (n, 2) result.
class CallablePolicy final : public Agent {
 public:
  CallablePolicy(py::function fn, int obs_dim) : fn_(std::move(fn)), obs_dim_(obs_dim) {}
  void act_deterministic(const float* obs, int n, float* actions) override {
    py::array_t<float> o({py::ssize_t(n), py::ssize_t(obs_dim_)});
    std::memcpy(o.mutable_data(), obs, sizeof(float) * size_t(n) * size_t(obs_dim_));
    const py::object r = fn_(o);
    py::array_t<float, py::array::c_style | py::array::forcecast> a;
    try {
      a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(r);
    } catch (py::error_already_set&) {
      a = {};
    }
    if (!a || a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 2)
      throw std::invalid_argument("evaluate_policy: the policy must return actions of shape (" +
                                  std::to_string(n) + ", 2)");
    std::memcpy(actions, a.data(), sizeof(float) * size_t(n) * 2);
  }
  void act(const BatchState&, float*, int64_t) override { unused(); }
  void observe(const BatchState&, int64_t) override { unused(); }
  bool update_due() const override { return false; }
  UpdateStats update() override { unused(); }
  int64_t updates() const override { return 0; }
  void save(TensorFile&) const override { unused(); }
  void load(const TensorFile&) override { unused(); }

 private:
  [[noreturn]] static void unused() {
    throw std::logic_error("CallablePolicy only acts deterministically");
  }
  py::function fn_;
  int obs_dim_;
};

std::string evaluate_callable(const std::string& world, py::function fn, int episodes, int64_t seed,
                              const std::vector<std::string>& overrides, int threads) {
  if (episodes < 1 || episodes > (1 << 20))
    throw std::invalid_argument("episodes = " + std::to_string(episodes) +
                                " is out of range [1, 1048576]");
  if (seed < 0) throw std::invalid_argument("seed = " + std::to_string(seed) + " is negative");
  Settings s = resolve_settings(world, "", overrides);
  if (threads >= 0) s.threads = threads;
  s.n_envs = episodes;
  validate_settings(s);
  CallablePolicy policy(std::move(fn), observation_dim(s));
  auto lock = lock_compute();
  use_threads(s.threads);
  // The GIL stays held: the policy is Python, called every step.
  const EvalResult r = evaluate(policy, s, episodes, uint64_t(seed));
  return eval_json(r, s.world, "python");
}

// `batchnav train`: the preset (or none) with the overrides into `out`. The callback, if given,
// sees each updates.csv row and selection result as a dict and may stop the run by returning
// False. Returns the summary, with the final evaluation's JSON where one was made.
py::dict train_run(const std::string& preset, const std::string& out,
                   const std::vector<std::string>& overrides, bool resume, bool force, int threads,
                   bool quiet, const py::object& callback) {
  TrainOptions o;
  o.out_dir = out;
  o.resume = resume;
  o.force = force;
  o.quiet = quiet;
  o.stop_on_signals = false;
  RunConfig c;
  if (!resume) {
    c = resolve_run_config(preset, "", overrides);
    if (threads >= 0) c.env.threads = threads;
  } else {
    if (!preset.empty() || !overrides.empty())
      throw std::invalid_argument(
          "train(resume=True) continues the run in `out` with its own config: pass no preset "
          "or overrides");
    o.threads = threads;
  }
  // The report hook runs at every updates.csv row and selection: a pending Ctrl-C
  // (KeyboardInterrupt) or an exception in the callback stops the run there, with a checkpoint,
  // and is raised once the trainer has finished.
  std::exception_ptr callback_error;
  o.on_report = [&](const TrainReport& r) -> bool {
    py::gil_scoped_acquire gil;
    try {
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      if (callback.is_none()) return true;
      {
        py::dict d;
        d["env_steps"] = r.env_steps, d["episodes"] = r.episodes, d["updates"] = r.updates;
        if (r.row) {
          const UpdateRow& u = *r.row;
          d["kind"] = "update";
          d["elapsed_s"] = u.elapsed_s, d["env_steps_per_s"] = u.env_steps_per_s;
          d["policy_loss"] = u.policy_loss, d["value_loss"] = u.value_loss;
          d["entropy"] = u.entropy, d["noise_scale"] = u.noise_scale;
          d["segments"] = u.episodes, d["success_rate"] = u.success_rate;
          d["collision_rate"] = u.collision_rate;
          d["avg_reward_per_step"] = u.avg_reward_per_step;
        } else if (r.selection) {
          const EvalResult& e = *r.selection;
          d["kind"] = "selection";
          d["success_rate"] = e.success_rate, d["collision_rate"] = e.collision_rate;
          d["timeout_rate"] = e.timeout_rate, d["mean_steps"] = e.mean_steps;
        }
        const py::object ret = callback(d);
        if (ret.is_none()) return true;
        const int truth = PyObject_IsTrue(ret.ptr());
        if (truth < 0) throw py::error_already_set();
        return truth != 0;
      }
    } catch (...) {
      callback_error = std::current_exception();
      return false;
    }
  };
  TrainSummary s;
  {
    py::gil_scoped_release nogil;
    auto lock = lock_compute();
    Trainer trainer(c, o);
    while (!trainer.done()) {
      trainer.step();
      if (callback_error) break;
    }
    // A callback that raised stops the run as one returning False: a checkpoint at this
    // update boundary, no final evaluation.
    s = trainer.finish();
  }
  if (callback_error) std::rethrow_exception(callback_error);
  py::dict d;
  d["env_steps"] = s.env_steps, d["episodes"] = s.episodes, d["updates"] = s.updates;
  d["wall_s"] = s.wall_s, d["env_steps_per_s"] = s.env_steps_per_s;
  d["stopped"] = s.stopped;
  d["out"] = out;
  d["evaluated"] = s.evaluated;  // the trainer wrote OUT/eval.json (read by the package)
  return d;
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "batchnav's C++ core (use the batchnav package)";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ConfigError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const CheckpointError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  m.def("worlds", [] {
    std::vector<std::pair<std::string, std::string>> out;
    for (const auto& w : world_presets()) out.emplace_back(w.name, w.description);
    return out;
  });
  m.def("presets", [] {
    std::vector<std::tuple<std::string, std::string, std::string>> out;
    for (const auto& p : train_presets()) out.emplace_back(p.name, p.world, p.description);
    return out;
  });
  m.def("resolve_config", [](const std::string& preset, const std::vector<std::string>& o) {
    RunConfig c = resolve_run_config(preset, "", o);
    return bind_run_config(c).to_yaml();
  });

  py::class_<VecEnvCore>(m, "VecEnvCore")
      .def(py::init<const std::string&, int, int64_t, int, const std::vector<std::string>&>())
      .def("close", &VecEnvCore::close)
      .def_property_readonly("closed", &VecEnvCore::closed)
      .def("reset", &VecEnvCore::reset, py::arg("seed") = py::none())
      .def("step", &VecEnvCore::step, py::arg("actions") = py::none())
      .def("step_n", &VecEnvCore::step_n)
      .def_property_readonly("n_envs", &VecEnvCore::n_envs)
      .def_property_readonly("obs_dim", &VecEnvCore::obs_dim)
      .def_property_readonly("threads", &VecEnvCore::threads)
      .def_property_readonly("world", &VecEnvCore::world)
      .def_property_readonly("n_readings", &VecEnvCore::n_readings)
      .def("state_hash", &VecEnvCore::state_hash)
      .def("obs", &VecEnvCore::obs)
      .def("final_obs", &VecEnvCore::final_obs)
      .def("reward", &VecEnvCore::reward)
      .def("terminated", &VecEnvCore::terminated)
      .def("truncated", &VecEnvCore::truncated)
      .def("outcome", &VecEnvCore::outcome)
      .def("actions", &VecEnvCore::actions)
      .def("pose", &VecEnvCore::pose)
      .def("target", &VecEnvCore::target)
      .def("ranges", &VecEnvCore::ranges);

  py::class_<PolicyCore>(m, "PolicyCore")
      .def(py::init<const std::string&>())
      .def("act", &PolicyCore::act)
      .def("evaluate", &PolicyCore::evaluate)
      .def_property_readonly("obs_dim", &PolicyCore::obs_dim)
      .def_property_readonly("world", &PolicyCore::world)
      .def_property_readonly("algo", &PolicyCore::algo)
      .def_property_readonly("env_steps", &PolicyCore::env_steps)
      .def_property_readonly("dir", &PolicyCore::dir);

  m.def("train", &train_run);
  m.def("reference_rollout", &reference_rollout);
  m.def("evaluate_callable", &evaluate_callable);
}
