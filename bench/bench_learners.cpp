#include "bench/bench_learners.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "learners/ddpg.hpp"
#include "learners/ppo.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

constexpr int kObs = 16;

void random_obs(CounterRng& rng, float* o) {
  for (int k = 0; k < kObs; ++k) o[k] = rng.uniform(-1.0f, 1.0f);
}

}  // namespace

Interleaved ddpg_update_windows(int minibatch, const std::vector<int>& threads, double window_s,
                                int rounds) {
  DdpgSettings s;  // D1: 400-300, lr 1e-4 / 1e-3, tau 0.005
  s.batch = minibatch;
  s.buffer = 100000;
  Ddpg agent(s, 1, kObs, 1);
  CounterRng rng(stream_key(5, 1));
  float o[kObs], o2[kObs], a[2];
  for (int64_t i = 0; i < s.buffer; ++i) {
    random_obs(rng, o), random_obs(rng, o2);
    a[0] = rng.uniform(), a[1] = rng.uniform(-1.0f, 1.0f);
    agent.replay().push(o, a, rng.uniform(-1.0f, 1.0f), o2, rng.uniform() < 0.01f);
  }
  for (int i = 0; i < 5; ++i) agent.gradient_step();
  std::vector<std::function<double()>> variants;
  for (int t : threads)
    variants.push_back([&agent, t, window_s] {
      set_thread_budget(t);
      auto work = [&] {
        for (int i = 0; i < 10; ++i) agent.gradient_step();
        return 10.0;
      };
      const double rate = window_rate(window_s, work);
      set_thread_budget(1);
      return rate;
    });
  return measure_interleaved(variants, rounds);
}

namespace {
PpoSettings bench_ppo(const std::string& network, int samples) {
  PpoSettings s;
  s.network = network == "residual" ? "residual" : "mlp";
  s.hidden = network == "residual" ? "512" : "400,300";
  s.steps_per_env = samples;
  return s;
}

void fill_rollout(Ppo& agent) {
  RolloutBuffer& rb = agent.rollout();
  CounterRng rng(stream_key(6, 1));
  for (Eigen::Index k = 0; k < rb.obs.cols(); ++k) {
    random_obs(rng, rb.obs.col(k).data());
    rb.act(0, k) = rng.uniform(), rb.act(1, k) = rng.uniform(-1.0f, 1.0f);
    rb.logp[size_t(k)] = rng.uniform(-3.0f, -1.0f);
    rb.advantage[size_t(k)] = rng.uniform(-1.0f, 1.0f);
    rb.ret[size_t(k)] = rng.uniform(-10.0f, 10.0f);
  }
}
}  // namespace

Interleaved ppo_epoch_windows(const std::string& network, int samples,
                              const std::vector<int>& threads, double window_s, int rounds) {
  Ppo agent(bench_ppo(network, samples), 1, kObs, 1);
  fill_rollout(agent);
  const std::vector<int64_t> all;  // empty: the whole batch, as the reference's epochs
  for (int t : threads) {          // each thread count's buffers, before any window
    set_thread_budget(t);
    agent.gradient_step(all);
  }
  set_thread_budget(1);
  std::vector<std::function<double()>> variants;
  for (int t : threads)
    variants.push_back([&agent, &all, t, window_s] {
      set_thread_budget(t);
      auto work = [&] {
        agent.gradient_step(all);
        return 1.0;
      };
      const double seconds_per_epoch = 1.0 / window_rate(window_s, work);
      set_thread_budget(1);
      return seconds_per_epoch;
    });
  return measure_interleaved(variants, rounds);
}

double measure_inference(const std::string& network, int batch, double seconds) {
  Ppo agent(bench_ppo(network, 1), batch, kObs, 1);
  std::vector<float> obs(size_t(batch) * kObs), act(size_t(batch) * 2);
  CounterRng rng(stream_key(7, 1));
  for (int i = 0; i < batch; ++i) random_obs(rng, obs.data() + size_t(i) * kObs);
  agent.act_deterministic(obs.data(), batch, act.data());
  const int reps = std::max(1, 4096 / batch);
  return best_rate(seconds, [&] {
    for (int r = 0; r < reps; ++r) agent.act_deterministic(obs.data(), batch, act.data());
    return double(reps) * batch;
  });
}

double measure_env_inference(int n_envs, int threads, double seconds) {
  set_thread_budget(threads);
  Settings s = resolve_settings("tb3_8x8_simple", "", {});
  s.n_envs = n_envs;
  BatchEnv env(s);
  Ppo agent(bench_ppo("residual", 1), n_envs, env.obs_dim(), 1);
  const BatchState& st = env.state();
  const double rate = best_rate(seconds, [&] {
    for (int t = 0; t < 4; ++t) {
      agent.act_deterministic(st.obs.data(), n_envs, env.action_block());
      env.step();
    }
    return 4.0 * n_envs;
  });
  set_thread_budget(1);
  return rate;
}

struct TrainingLoop::Impl {
  RunConfig c;
  BatchEnv env;
  std::unique_ptr<Agent> agent;
  int threads;
  int64_t step = 0, env_steps = 0;
  Impl(const std::string& preset, int t)
      : c(resolve_run_config(preset, "", {"run.threads=" + std::to_string(t)})),
        env(c.env),
        threads(t) {
    agent = make_agent(c, env.obs_dim());
    env.reset(1);
  }
  // Whole rollout-and-update cycles of at least 4096 env steps, so that the learner's share
  // is counted in full.
  double cycle() {
    const BatchState& st = env.state();
    const int64_t start = env_steps;
    do {
      agent->act(st, env.action_block(), step++);
      env.step();
      env_steps += st.n;
      agent->observe(st, env_steps);
      while (agent->update_due()) agent->update();
    } while (!agent->at_boundary() || env_steps - start < 4096);
    return double(env_steps - start);
  }
};

TrainingLoop::TrainingLoop(const std::string& preset, int threads)
    : impl_(std::make_unique<Impl>(preset, threads)) {
  set_thread_budget(threads);
  // Warm-up: past DDPG's random steps and learning_starts, so that every window updates.
  do impl_->cycle();
  while (impl_->agent->updates() == 0 && impl_->env_steps < 1000000);
  impl_->cycle();
  set_thread_budget(1);
}

TrainingLoop::~TrainingLoop() = default;

double TrainingLoop::window(double seconds) {
  set_thread_budget(impl_->threads);
  const auto t0 = Clock::now();
  double done = 0.0;
  do done += impl_->cycle();
  while (since(t0) < seconds);
  const double rate = done / since(t0);
  set_thread_budget(1);
  return rate;
}

Interleaved measure_interleaved(const std::vector<std::function<double()>>& variants, int rounds) {
  Interleaved out;
  out.windows.assign(variants.size(), {});
  for (int r = 0; r < rounds; ++r)
    for (size_t v = 0; v < variants.size(); ++v) out.windows[v].push_back(variants[v]());
  return out;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::vector<LearnerRow> learner_rows(bool quick, double seconds) {
  std::vector<LearnerRow> rows;
  set_thread_budget(1);
  // 1 and 2 threads in turn, 3 rounds: each row the median of its 3 windows.
  const std::vector<int> threads = {1, 2};
  auto add = [&](LearnerRow r, const Interleaved& m, double LearnerRow::*figure) {
    for (size_t t = 0; t < threads.size(); ++t) {
      r.threads = threads[t];
      r.windows = m.windows[t];
      r.*figure = median_of(r.windows);
      rows.push_back(r);
    }
  };
  for (int mb : {64, 100, 256}) {
    LearnerRow r;
    r.algo = "ddpg", r.network = "mlp400-300", r.minibatch = mb;
    add(r, ddpg_update_windows(mb, threads, seconds / 3.0, 3), &LearnerRow::updates_per_s);
  }
  for (const char* net : {"residual", "mlp400-300"}) {
    LearnerRow r;
    r.algo = "ppo", r.network = net, r.minibatch = 8000;
    add(r, ppo_epoch_windows(net, 8000, threads, (quick ? seconds : 2.0 * seconds) / 3.0, 3),
        &LearnerRow::epoch_s);
  }
  for (const char* net : {"residual", "mlp400-300"})
    for (int b : {1, 4096}) {
      LearnerRow r;
      r.algo = "inference", r.network = net, r.minibatch = b;
      r.samples_per_s = measure_inference(net, b, seconds);
      rows.push_back(r);
    }
  return rows;
}

namespace {
const LearnerRow* match(const std::vector<LearnerRow>& rows, const LearnerRow& r) {
  for (const auto& t : rows)
    if (t.algo == r.algo && t.network == r.network && t.minibatch == r.minibatch &&
        t.threads == r.threads)
      return &t;
  return nullptr;
}
}  // namespace

std::string learner_table(const std::vector<LearnerRow>& rows,
                          const std::vector<LearnerRow>& torch_rows) {
  std::ostringstream os;
  char b[256];
  std::snprintf(b, sizeof b, "%-10s %-11s %9s %7s %16s %16s %9s %11s  %s\n", "algo", "network",
                "minibatch", "threads", "batchnav", "pytorch", "x pytorch", "x 1 thread",
                "windows (median of)");
  os << b;
  for (const auto& r : rows) {
    const LearnerRow* t = match(torch_rows, r);
    double ours = 0, theirs = 0, ratio = 0;
    const char* unit = "";
    if (r.algo == "ddpg") ours = r.updates_per_s, theirs = t ? t->updates_per_s : 0, unit = "upd/s";
    if (r.algo == "ppo") ours = r.epoch_s, theirs = t ? t->epoch_s : 0, unit = "s/epoch";
    if (r.algo == "inference")
      ours = r.samples_per_s, theirs = t ? t->samples_per_s : 0, unit = "samples/s";
    if (theirs > 0) ratio = r.algo == "ppo" ? theirs / ours : ours / theirs;
    char o[32], p[32], x[16];
    std::snprintf(o, sizeof o, "%.4g %s", ours, unit);
    if (theirs > 0)
      std::snprintf(p, sizeof p, "%.4g", theirs);
    else
      std::snprintf(p, sizeof p, "-");
    if (ratio > 0)
      std::snprintf(x, sizeof x, "%.2f", ratio);
    else
      std::snprintf(x, sizeof x, "-");
    // Against the same row on one thread, and the windows' range.
    char s[16] = "-", w[96] = "";
    LearnerRow one = r;
    one.threads = 1;
    const LearnerRow* base = r.threads > 1 ? match(rows, one) : nullptr;
    if (base && ours > 0) {
      const double b1 = r.algo == "ddpg"  ? base->updates_per_s
                        : r.algo == "ppo" ? base->epoch_s
                                          : base->samples_per_s;
      std::snprintf(s, sizeof s, "%.2f", r.algo == "ppo" ? b1 / ours : ours / b1);
    }
    if (!r.windows.empty()) {
      const auto [lo, hi] = std::minmax_element(r.windows.begin(), r.windows.end());
      std::snprintf(w, sizeof w, "%zu: [%.4g, %.4g]", r.windows.size(), *lo, *hi);
    }
    std::snprintf(b, sizeof b, "%-10s %-11s %9d %7d %16s %16s %9s %11s  %s", r.algo.c_str(),
                  r.network.c_str(), r.minibatch, r.threads, o, p, x, s, w);
    std::string line = b;
    line.erase(line.find_last_not_of(' ') + 1);  // no trailing blanks where no windows
    os << line << "\n";
  }
  return os.str();
}

nlohmann::ordered_json learner_json(const std::vector<LearnerRow>& rows) {
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (const LearnerRow& r : rows) {
    nlohmann::ordered_json row = {{"impl", r.impl},
                                  {"algo", r.algo},
                                  {"network", r.network},
                                  {"minibatch", r.minibatch},
                                  {"threads", r.threads}};
    if (r.algo == "ddpg") row["updates_per_s"] = finite_or_null(r.updates_per_s);
    if (r.algo == "ppo") row["epoch_s"] = finite_or_null(r.epoch_s);
    if (r.algo == "inference") row["samples_per_s"] = finite_or_null(r.samples_per_s);
    if (!r.windows.empty()) row["windows"] = r.windows;
    if (!r.blas.empty()) row["blas"] = r.blas;
    out.push_back(std::move(row));
  }
  return out;
}

std::vector<LearnerRow> read_torch_rows(const std::string& path) {
  using Json = nlohmann::json;
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the learner rows");
  Json root;
  try {
    root = Json::parse(in);
  } catch (const Json::exception& e) {
    throw std::runtime_error(path + ": not JSON: " + e.what());
  }
  if (root.is_object() && root.contains("learner_rows")) root = root["learner_rows"];
  if (!root.is_array())
    throw std::runtime_error(
        path + ": expected an array of learner rows (or a bench JSON's learner_rows)");
  std::vector<LearnerRow> out;
  for (size_t i = 0; i < root.size(); ++i) {
    const Json& n = root[i];
    const std::string algo = n.is_object() ? n.value("algo", std::string()) : std::string();
    if (algo != "ddpg" && algo != "ppo" && algo != "inference") continue;
    try {
      LearnerRow r;
      r.impl = n.value("impl", std::string("pytorch"));
      r.algo = algo;
      r.network = n.at("network").get<std::string>();
      r.minibatch = n.at("minibatch").get<int>();
      r.threads = n.at("threads").get<int>();
      // A figure written as null (not finite) reads as 0: not measured.
      auto figure = [&](const char* key) {
        return n.contains(key) && !n[key].is_null() ? n[key].get<double>() : 0.0;
      };
      r.updates_per_s = figure("updates_per_s");
      r.epoch_s = figure("epoch_s");
      r.samples_per_s = figure("samples_per_s");
      r.blas = n.value("blas", std::string());
      if (n.contains("windows")) r.windows = n["windows"].get<std::vector<double>>();
      if (r.impl == "pytorch" && r.blas.rfind("OpenBLAS", 0) != 0)
        throw std::runtime_error(
            path + ": learner row " + std::to_string(i) + ": PyTorch's BLAS is " +
            (r.blas.empty() ? std::string("not recorded") : "'" + r.blas + "'") +
            ", not OpenBLAS, which batchnav's learners use: the comparison is refused (Debian's "
            "python3-torch with libopenblas0: scripts/setup --with-torch)");
      out.push_back(r);
    } catch (const Json::exception& e) {
      throw std::runtime_error(path + ": learner row " + std::to_string(i) + ": " + e.what());
    }
  }
  return out;
}

}  // namespace batchnav
