// learners/evaluate.hpp: eval.json is byte for byte what the hand-written writer before it
// printed (the reference below: "%.6g" numbers, two-space indent) for finite values below
// 10^6, valid JSON with null for a non-finite value (the old writer printed nothing there),
// and strings escaped; evaluate() counts every episode once.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"
#include "learners/evaluate.hpp"
#include "learners/make_agent.hpp"
#include "learners/ppo.hpp"

using namespace batchnav;

namespace {

// The eval.json writer of batchnav before nlohmann (learners/trainer.cpp at 0f1fad8).
std::string old_num(double v) {
  if (!std::isfinite(v)) return "";
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}
std::string old_eval_json(const EvalResult& r, const std::string& world, const std::string& src) {
  std::ostringstream o;
  o << "{\n  \"world\": \"" << world << "\",\n  \"checkpoint\": \"" << src << "\",\n"
    << "  \"arrival_radius_m\": " << old_num(r.arrival_radius_m) << ",\n"
    << "  \"episodes\": " << r.episodes << ",\n  \"success_rate\": " << old_num(r.success_rate)
    << ",\n  \"collision_rate\": " << old_num(r.collision_rate)
    << ",\n  \"timeout_rate\": " << old_num(r.timeout_rate)
    << ",\n  \"impassable_rate\": " << old_num(r.impassable_rate)
    << ",\n  \"targets_per_episode\": " << r.targets_per_episode
    << ",\n  \"mean_targets_collected\": " << old_num(r.mean_targets_collected)
    << ",\n  \"mean_path_length_m\": " << old_num(r.mean_path_length_m)
    << ",\n  \"mean_steps\": " << old_num(r.mean_steps)
    << ",\n  \"mean_time_to_target_s\": " << old_num(r.mean_time_to_target_s)
    << ",\n  \"mean_steps_all\": " << old_num(r.mean_steps_all)
    << ",\n  \"note\": \"mean_path_length_m, mean_steps and mean_time_to_target_s are over "
       "successful episodes\"\n}\n";
  return o.str();
}

EvalResult result_of(int episodes, int arrivals, int collisions, double steps_ok, double len_ok,
                     double radius, double dt) {
  EvalResult r;
  r.episodes = episodes;
  r.arrivals = arrivals;
  r.collisions = collisions;
  r.timeouts = episodes - arrivals - collisions;
  r.success_rate = double(arrivals) / episodes;
  r.collision_rate = double(collisions) / episodes;
  r.timeout_rate = double(r.timeouts) / episodes;
  r.mean_targets_collected = double(arrivals) / episodes;
  r.arrival_radius_m = float(radius);
  if (arrivals > 0) {
    r.mean_steps = steps_ok / arrivals;
    r.mean_path_length_m = len_ok / arrivals;
    r.mean_time_to_target_s = r.mean_steps * float(dt);
  }
  r.mean_steps_all = (steps_ok + 100.0 * r.timeouts) / episodes;
  return r;
}

}  // namespace

TEST(EvalJson, SameBytesAsTheHandWrittenWriter) {
  int cases = 0;
  for (int episodes : {1, 3, 7, 20, 50, 100, 200, 1000, 99991})
    for (int arrivals : {0, 1, 2, episodes / 3, episodes - 1, episodes})
      for (double radius : {0.3, 0.15, 0.4, 0.2}) {
        if (arrivals < 0 || arrivals > episodes) continue;
        const int collisions = (episodes - arrivals) / 2;
        const double steps = 29.18 * arrivals + 0.37 * episodes;
        const EvalResult r = result_of(episodes, arrivals, collisions, steps,
                                       1.36815 * arrivals + 1e-5 * episodes, radius, 0.2);
        EXPECT_EQ(eval_json(r, "tb3_4x4_simple", "/tmp/run/best/checkpoint"),
                  old_eval_json(r, "tb3_4x4_simple", "/tmp/run/best/checkpoint"))
            << episodes << " episodes, " << arrivals << " arrivals";
        ++cases;
      }
  EvalResult small;  // small and exponent-form values
  small.episodes = 100000;
  small.collision_rate = 1e-5, small.timeout_rate = 0.000123, small.success_rate = 0.999877;
  small.mean_steps = 123456.7, small.mean_path_length_m = 0.5, small.arrival_radius_m = 0.3f;
  EXPECT_EQ(eval_json(small, "w", "c"), old_eval_json(small, "w", "c"));
  EXPECT_GT(cases, 100);
}

TEST(EvalJson, ValidJsonWithNullForNonFiniteValuesAndEscapedStrings) {
  EvalResult r = result_of(10, 4, 3, 120, 5, 0.3, 0.2);
  r.mean_steps = NAN;
  r.mean_path_length_m = INFINITY;
  const std::string text = eval_json(r, "a \"quoted\" world", "C:\\runs\\x\n");
  ASSERT_EQ(text.back(), '\n');
  const nlohmann::json j = nlohmann::json::parse(text);
  EXPECT_TRUE(j["mean_steps"].is_null());
  EXPECT_TRUE(j["mean_path_length_m"].is_null());
  EXPECT_EQ(j["world"], "a \"quoted\" world");
  EXPECT_EQ(j["checkpoint"], "C:\\runs\\x\n");
  EXPECT_EQ(j["episodes"], 10);
  EXPECT_EQ(j["success_rate"].get<double>(), 0.4);
  EXPECT_TRUE(j["targets_per_episode"].is_number_integer());
  // From 10^6 on a number prints with all its digits (the old writer: 1.23457e+06).
  EvalResult big = r;
  big.mean_steps_all = 1234567.0;
  const nlohmann::json jb = nlohmann::json::parse(eval_json(big, "w", "c"));
  EXPECT_EQ(jb["mean_steps_all"].get<double>(), 1234570.0);
}

TEST(Evaluate, EveryEpisodeEndsOnceAndRatesAddUp) {
  const RunConfig c = resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "",
                                         {"ppo.hidden=8", "run.n_envs=4", "env.max_steps=40"});
  std::unique_ptr<Agent> agent = make_agent(c, observation_dim(c.env));
  std::vector<std::vector<Vec2>> paths;
  std::vector<Vec2> targets;
  const EvalResult r = evaluate(*agent, c.env, 12, 3, &paths, &targets);
  EXPECT_EQ(r.episodes, 12);
  EXPECT_EQ(r.arrivals + r.collisions + r.timeouts + r.impassables, 12);
  EXPECT_DOUBLE_EQ(r.success_rate + r.collision_rate + r.timeout_rate + r.impassable_rate, 1.0);
  EXPECT_EQ(paths.size(), 12u);
  EXPECT_EQ(targets.size(), 12u);
  EXPECT_LE(r.mean_steps_all, 40.0);
  for (const auto& p : paths) EXPECT_GE(p.size(), 1u);
  // The same policy and seed: the same result.
  const EvalResult again = evaluate(*agent, c.env, 12, 3);
  EXPECT_EQ(again.arrivals, r.arrivals);
  EXPECT_EQ(again.mean_steps_all, r.mean_steps_all);
}

TEST(Evaluate, DrawsEveryTargetInAWorldWithAFixedFirstGoal) {
  // The ROBOTIS stages start a run at the fixed goal (0.6, 0); evaluation's episodes are each
  // an instance's first, so they draw their targets from the region instead.
  const RunConfig c =
      resolve_run_config("robotis_stage1_ddpg", "",
                         {"ddpg.actor_hidden=8", "ddpg.critic_hidden=8,8", "env.max_steps=5"});
  BatchEnv training(c.env);  // training keeps the first goal
  EXPECT_FLOAT_EQ(training.state().target_x[0], 0.6f);
  EXPECT_FLOAT_EQ(training.state().target_y[0], 0.0f);
  std::unique_ptr<Agent> agent = make_agent(c, observation_dim(c.env));
  std::vector<Vec2> targets;
  evaluate(*agent, c.env, 40, 3, nullptr, &targets);
  ASSERT_EQ(targets.size(), 40u);
  int at_first_goal = 0;
  for (const Vec2& t : targets) {
    at_first_goal += t.x == 0.6f && t.y == 0.0f;
    EXPECT_LE(std::fabs(t.x), 1.2f);
    EXPECT_LE(std::fabs(t.y), 1.2f);
  }
  EXPECT_LE(at_first_goal, 2) << "the grid has hundreds of cells";
}

TEST(Evaluate, BatchedInferenceIsTheSameForAnyThreadCount) {
  // The deterministic policy over 1000 instances runs in 4 chunks of 250 on the pool's threads
  // (ChunkedForward): the same bits on 1, 2 and 3 threads; over 200 (one chunk) it is the one
  // forward of agent.hpp's mean_actions.
  const RunConfig c = resolve_run_config("tb3_4x4_simple_ppo_res_fast", "", {"ppo.hidden=32"});
  std::unique_ptr<Agent> agent = make_agent(c, observation_dim(c.env));
  const int n = 1000, d = observation_dim(c.env);
  std::vector<float> obs(size_t(n) * d);
  CounterRng rng(stream_key(3, 4));
  for (float& x : obs) x = rng.uniform(-1.0f, 1.0f);
  std::vector<std::vector<float>> out;
  for (int t : {1, 2, 3}) {
    set_thread_budget(t);
    out.emplace_back(size_t(n) * 2);
    agent->act_deterministic(obs.data(), n, out.back().data());
  }
  set_thread_budget(1);
  EXPECT_EQ(out[0], out[1]);
  EXPECT_EQ(out[0], out[2]);
  Network& actor = dynamic_cast<Ppo&>(*agent).actor();
  Workspace ws;
  std::vector<float> one(200 * 2), batched(200 * 2);
  mean_actions(actor, ws, obs.data(), d, 200, one.data());
  agent->act_deterministic(obs.data(), 200, batched.data());
  EXPECT_EQ(one, batched);
}
