// Google Benchmark: learner updates (the same work as `batchnav bench`'s learner rows).
//   BM_DdpgUpdate/minibatch    one DDPG gradient step, 400-300 networks (updates/s = items/s)
//   BM_PpoEpoch/network        one full-batch PPO epoch on 8000 samples (0 residual, 1 mlp)
//   BM_ActorInference/batch    the residual actor's mean action (samples/s = items/s)
#include <benchmark/benchmark.h>

#include "bench/bench_learners.hpp"
#include "core/rng.hpp"
#include "learners/ddpg.hpp"
#include "learners/ppo.hpp"

using namespace batchnav;

namespace {

void BM_DdpgUpdate(benchmark::State& st) {
  DdpgSettings s;
  s.batch = int(st.range(0));
  s.buffer = 100000;
  Ddpg agent(s, 1, 16, 1);
  CounterRng rng(stream_key(5, 1));
  float o[16], o2[16], a[2];
  for (int64_t i = 0; i < s.buffer; ++i) {
    for (int k = 0; k < 16; ++k) o[k] = rng.uniform(-1, 1), o2[k] = rng.uniform(-1, 1);
    a[0] = rng.uniform(), a[1] = rng.uniform(-1, 1);
    agent.replay().push(o, a, rng.uniform(-1, 1), o2, false);
  }
  for (auto _ : st) agent.gradient_step();
  st.SetItemsProcessed(st.iterations());
}

void BM_PpoEpoch(benchmark::State& st) {
  PpoSettings s;
  s.network = st.range(0) == 0 ? "residual" : "mlp";
  s.hidden = st.range(0) == 0 ? "512" : "400,300";
  s.steps_per_env = 8000;
  Ppo agent(s, 1, 16, 1);
  RolloutBuffer& rb = agent.rollout();
  CounterRng rng(stream_key(6, 1));
  for (Eigen::Index k = 0; k < rb.obs.cols(); ++k) {
    for (int i = 0; i < 16; ++i) rb.obs(i, k) = rng.uniform(-1, 1);
    rb.act(0, k) = rng.uniform(), rb.act(1, k) = rng.uniform(-1, 1);
    rb.logp[size_t(k)] = -2.0f, rb.advantage[size_t(k)] = rng.uniform(-1, 1);
    rb.ret[size_t(k)] = rng.uniform(-10, 10);
  }
  const std::vector<int64_t> all;
  for (auto _ : st) agent.gradient_step(all);
}

void BM_ActorInference(benchmark::State& st) {
  const int n = int(st.range(0));
  PpoSettings s;
  s.steps_per_env = 1;
  Ppo agent(s, n, 16, 1);
  std::vector<float> obs(size_t(n) * 16, 0.1f), act(size_t(n) * 2);
  for (auto _ : st) agent.act_deterministic(obs.data(), n, act.data());
  st.SetItemsProcessed(st.iterations() * n);
}

}  // namespace

BENCHMARK(BM_DdpgUpdate)->Arg(64)->Arg(100)->Arg(256);
BENCHMARK(BM_PpoEpoch)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ActorInference)->Arg(1)->Arg(4096);
