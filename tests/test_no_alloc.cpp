// The hot paths allocate nothing after warm-up: BatchEnv::step, and the agents' act(),
// act_deterministic() and update() (PPO MLP and residual, minibatches of unequal sizes; DDPG;
// MDDPG with the outcome rings), and DDPG's / MDDPG's observe().
//
// How allocations are seen: this file replaces the global operator new and delete (every
// form) with counting ones, and, outside the sanitizer build (whose runtime owns malloc), also
// malloc and its relatives (forwarding to glibc's __libc_*), which is what Eigen's matrices
// allocate with. The learners are built with EIGEN_RUNTIME_NO_MALLOC and the measured calls run
// with Eigen::internal::set_is_malloc_allowed(false), but Eigen checks that flag with
// eigen_assert, which NDEBUG (Release, RelWithDebInfo) turns off: there the malloc count is
// what catches an Eigen allocation.
//
// Known and left out: PPO's observe() with ppo.bootstrap (the default) forwards the final
// observations of the step's timeouts through the critic as one batch of that many columns,
// and a batch of another width reshapes its workspace.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "learners/make_agent.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_news{0}, g_mallocs{0};

inline void count(std::atomic<long>& c) {
  if (g_counting.load(std::memory_order_relaxed)) c.fetch_add(1, std::memory_order_relaxed);
}
void* counted_new(std::size_t n) {
  count(g_news);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* counted_new_aligned(std::size_t n, std::align_val_t a) {
  count(g_news);
  void* p = nullptr;
  const std::size_t al = std::max(sizeof(void*), std::size_t(a));
  if (posix_memalign(&p, al, n ? n : 1) == 0) return p;
  throw std::bad_alloc();
}
}  // namespace

void* operator new(std::size_t n) {
  return counted_new(n);
}
void* operator new[](std::size_t n) {
  return counted_new(n);
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_new(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept {
  return operator new(n, t);
}
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_new_aligned(n, a);
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_new_aligned(n, a);
}
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try {
    return counted_new_aligned(n, a);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t& t) noexcept {
  return operator new(n, a, t);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
#define BATCHNAV_COUNT_MALLOC 1
extern "C" {
void* __libc_malloc(size_t);
void __libc_free(void*);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void* __libc_valloc(size_t);
void* __libc_pvalloc(size_t);

void* malloc(size_t n) noexcept {
  count(g_mallocs);
  return __libc_malloc(n);
}
void free(void* p) noexcept {
  __libc_free(p);
}
void* calloc(size_t a, size_t b) noexcept {
  count(g_mallocs);
  return __libc_calloc(a, b);
}
void* realloc(void* p, size_t n) noexcept {
  count(g_mallocs);
  return __libc_realloc(p, n);
}
void* memalign(size_t a, size_t n) noexcept {
  count(g_mallocs);
  return __libc_memalign(a, n);
}
void* aligned_alloc(size_t a, size_t n) noexcept {
  count(g_mallocs);
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, size_t a, size_t n) noexcept {
  count(g_mallocs);
  void* p = __libc_memalign(a, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
void* valloc(size_t n) noexcept {
  count(g_mallocs);
  return __libc_valloc(n);
}
void* pvalloc(size_t n) noexcept {
  count(g_mallocs);
  return __libc_pvalloc(n);
}
}
#else
#define BATCHNAV_COUNT_MALLOC 0
#endif

using namespace batchnav;

namespace {

// Counts the allocations made while it lives, with Eigen's heap use forbidden.
struct Counting {
  long news0 = g_news.load(), mallocs0 = g_mallocs.load();
  Counting() {
    Eigen::internal::set_is_malloc_allowed(false);
    g_counting = true;
  }
  ~Counting() { stop(); }
  void stop() {
    g_counting = false;
    Eigen::internal::set_is_malloc_allowed(true);
  }
  long news() const { return g_news.load() - news0; }
  long mallocs() const { return g_mallocs.load() - mallocs0; }
};

#define EXPECT_NO_ALLOC(what, ...)                                                      \
  do {                                                                                  \
    Counting counting_;                                                                 \
    __VA_ARGS__;                                                                        \
    counting_.stop();                                                                   \
    EXPECT_EQ(counting_.news(), 0) << what << ": operator new";                         \
    EXPECT_EQ(counting_.mallocs(), 0) << what << ": malloc (Eigen, or a new's malloc)"; \
  } while (0)

// Uniform random actions into the env's action block (no allocation).
void random_actions(BatchEnv& env, CounterRng& rng) {
  float* a = env.action_block();
  for (int i = 0; i < env.n_envs(); ++i) {
    a[2 * i] = rng.uniform(0.0f, 1.0f);
    a[2 * i + 1] = rng.uniform(-1.0f, 1.0f);
  }
}

}  // namespace

TEST(NoAlloc, TheCountersSeeAnAllocation) {
  Counting c;
  auto p = std::make_unique<std::vector<float>>(100);
  c.stop();
  EXPECT_GE(c.news(), 1);
  if (BATCHNAV_COUNT_MALLOC) {
    EXPECT_GE(c.mallocs(), 1);
  }
  {
    Counting e;
    Eigen::internal::set_is_malloc_allowed(true);  // (the assert would fire in a debug build)
    Eigen::MatrixXf m(64, 64);
    m.setZero();
    e.stop();
    if (BATCHNAV_COUNT_MALLOC) {
      EXPECT_GE(e.mallocs(), 1) << "an Eigen matrix";
    }
  }
}

TEST(NoAlloc, BatchEnvStep) {
  for (const int threads : {1, 2})
    for (const std::string world :
         {"tb3_8x8_complex", "robotis_stage4", "cleaning_park", "bench_dense64"}) {
      SCOPED_TRACE(world + ", " + std::to_string(threads) + " thread(s)");
      set_thread_budget(threads);
      Settings s = resolve_settings(world, "", {});
      s.n_envs = 300;
      s.max_steps = 40;  // timeouts and resets within the measured steps
      BatchEnv env(s);
      env.reset(7);
      CounterRng rng(stream_key(7, 1));
      for (int t = 0; t < 60; ++t) random_actions(env, rng), env.step();
      EXPECT_NO_ALLOC(
          "BatchEnv::step", for (int t = 0; t < 100; ++t) {
            random_actions(env, rng);
            env.step();
          });
    }
  set_thread_budget(1);
}

namespace {

// Drives `agent` on env for `cycles` updates; from the second update on (past DDPG's random
// steps: every path has run once), every act(), update() and act_deterministic() (and
// observe() where `observe_too`) is counted.
void drive(const RunConfig& c, int cycles, bool observe_too) {
  BatchEnv env(c.env);
  env.reset(3);
  std::unique_ptr<Agent> agent = make_agent(c, env.obs_dim());
  std::vector<float> det(size_t(2 * env.n_envs()));
  int64_t step = 0, env_steps = 0;
  int updates = 0;
  while (updates < cycles) {
    const bool warm = updates >= 2;
    if (warm) {
      EXPECT_NO_ALLOC("act", agent->act(env.state(), env.action_block(), step));
    } else {
      agent->act(env.state(), env.action_block(), step);
    }
    env.step();
    ++step, env_steps += env.n_envs();
    if (warm && observe_too) {
      EXPECT_NO_ALLOC("observe", agent->observe(env.state(), env_steps));
    } else {
      agent->observe(env.state(), env_steps);
    }
    while (agent->update_due()) {
      if (warm) {
        EXPECT_NO_ALLOC("update", agent->update());
      } else {
        agent->update();
      }
      ++updates;
    }
    if (warm) {
      EXPECT_NO_ALLOC("act_deterministic",
                      agent->act_deterministic(env.state().obs.data(), env.n_envs(), det.data()));
    } else {
      agent->act_deterministic(env.state().obs.data(), env.n_envs(), det.data());
    }
  }
}

}  // namespace

TEST(NoAlloc, PpoActAndUpdate) {
  const std::vector<std::vector<std::string>> cases = {
      {"ppo.network=mlp", "ppo.hidden=32,32", "ppo.minibatches=1"},
      // 12 x 11 = 132 samples in 5 minibatches of 26 or 27
      {"ppo.network=mlp", "ppo.hidden=16", "ppo.minibatches=5", "ppo.steps_per_env=11"},
      {"ppo.network=residual", "ppo.hidden=32", "ppo.minibatches=3", "ppo.learned_std=true"},
      // chunks of at most 512 samples: 7 x 75 = 525 in chunks of 263 and 262
      {"ppo.network=mlp", "ppo.hidden=8", "ppo.minibatches=1", "run.n_envs=7",
       "ppo.steps_per_env=75"}};
  for (const auto& o : cases) {
    std::vector<std::string> ov = {"run.n_envs=12", "ppo.steps_per_env=16", "ppo.epochs=2",
                                   "env.max_steps=30"};
    ov.insert(ov.end(), o.begin(), o.end());
    SCOPED_TRACE(::testing::PrintToString(o));
    drive(resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "", ov), 5, false);
  }
  // Without bootstrapping, observe() too.
  drive(resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "",
                           {"run.n_envs=12", "ppo.steps_per_env=16", "ppo.epochs=2",
                            "ppo.hidden=16", "ppo.bootstrap=false", "env.max_steps=30"}),
        4, true);
}

TEST(NoAlloc, DdpgAndMddpgActObserveAndUpdate) {
  const std::vector<std::string> small = {"ddpg.actor_hidden=32,16",
                                          "ddpg.critic_hidden=32,16",
                                          "run.n_envs=12",
                                          "ddpg.buffer=600",
                                          "ddpg.batch=24",
                                          "ddpg.update_every=24",
                                          "ddpg.updates_per_round=2",
                                          "ddpg.learning_starts=48",
                                          "ddpg.random_steps=48",
                                          "env.max_steps=30"};
  for (const std::string noise : {"gaussian", "ou"}) {
    std::vector<std::string> o = small;
    o.push_back("ddpg.noise=" + noise);
    SCOPED_TRACE("ddpg, " + noise);
    drive(resolve_run_config("tb3_4x4_simple_ddpg_fast", "", o), 8, true);
  }
  std::vector<std::string> m = small;
  m.insert(m.end(), {"mddpg.actors=3", "mddpg.replay=outcome"});
  SCOPED_TRACE("mddpg");
  drive(resolve_run_config("cleaning_park_mddpg", "", m), 8, true);
}
