// `batchnav rollout`: steps a batch with actions from a CSV file or a random policy and writes
// one CSV row per env per step, the state after that step's action (README.md, "Using it").
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "app/common.hpp"
#include "core/atomic_file.hpp"
#include "core/parallel.hpp"

namespace batchnav {

namespace {

struct RolloutCommandArgs {
  CommonArgs common;
  RolloutArgs rollout;
};

int run_rollout_command(const RolloutCommandArgs& a) {
  const RolloutArgs& r = a.rollout;
  const Settings s = rollout_settings(a.common, r);
  // One CSV row per env per step, ~100+ bytes each: refuse what no disk would hold.
  if (double(r.steps) * s.n_envs > 2e8)
    throw std::runtime_error(
        "--steps x run.n_envs = " + std::to_string(double(r.steps) * s.n_envs) +
        " rows is more than the 2e8 a rollout CSV may have");
  set_thread_budget(s.threads);
  BatchEnv env(s);
  const int envs = env.n_envs();
  AtomicFile f(r.out);
  auto& os = f.stream();
  os << "step,env,x,y,yaw";
  for (int k = 0; k < env.state().n_readings; ++k) os << ",r" << k;
  os << ",reward,terminated,truncated,target_x,target_y,outcome\n";
  os.precision(7);
  const BatchState& st = env.state();
  long arrivals = 0, collisions = 0, timeouts = 0;
  run_rollout(env, r.actions, r.steps, [&](int t) {
    for (int i = 0; i < st.n; ++i) {
      os << t << ',' << i << ',' << st.x[i] << ',' << st.y[i] << ',' << st.yaw[i];
      for (int k = 0; k < st.n_readings; ++k) os << ',' << st.ranges_of(i)[k];
      os << ',' << st.reward[i] << ',' << int(st.terminated[i]) << ',' << int(st.truncated[i])
         << ',' << st.target_x[i] << ',' << st.target_y[i] << ',' << int(st.outcome[i]) << '\n';
      arrivals += st.outcome[i] == kArrival;
      collisions += st.outcome[i] == kCollision;
      timeouts += st.outcome[i] == kTimeout;
    }
  });
  f.commit();
  std::fprintf(
      stderr,
      "rollout: %s, %d envs x %d steps -> %s (%ld arrivals, %ld collisions, %ld timeouts)\n",
      s.world.c_str(), envs, r.steps, r.out.c_str(), arrivals, collisions, timeouts);
  return 0;
}

}  // namespace

Command add_rollout(CLI::App& app) {
  auto a = std::make_shared<RolloutCommandArgs>();
  CLI::App* cmd =
      app.add_subcommand("rollout", "step a batch and write one CSV row per env per step");
  add_common(cmd, a->common);
  add_rollout_options(cmd, a->rollout, 100000000, 1 << 24, "output CSV");
  return {cmd, [a] { return run_rollout_command(*a); }};
}

}  // namespace batchnav
