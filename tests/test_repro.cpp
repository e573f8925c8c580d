// `batchnav repro` (learners/sweep/repro.hpp): the study's experiments against the spec's table
// (section 9), the published figures' metric and the band verdict by hand, each experiment's
// sweep spec, a sweep without swept keys (one point, every seed), and the table read from a
// tiny run of two experiments.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "learners/sweep/repro.hpp"
#include "learners/sweep/spec.hpp"
#include "learners/sweep/sweep.hpp"
#include "tests/test_helpers.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

TEST(Repro, Seed001CoversTheGridWithTheSpecsBands) {
  const ReproStudy* s = find_repro_study("seed001");
  ASSERT_NE(s, nullptr);
  EXPECT_EQ(find_repro_study("seed999"), nullptr);
  // {8x8, 4x4} x {simple, complex} x {PPO final, PPO early, vanilla PPO, DDPG}.
  EXPECT_EQ(s->experiments.size(), 16u);
  std::set<std::string> ids;
  for (const auto& e : s->experiments) {
    EXPECT_TRUE(ids.insert(e.id).second) << e.id;
    EXPECT_NE(find_train_preset(e.preset), nullptr) << e.preset;
    if (!e.fast_preset.empty()) {
      EXPECT_NE(find_train_preset(e.fast_preset), nullptr);
    }
    // Every experiment trains in its world: the preset's world is the experiment's.
    EXPECT_EQ(resolve_run_config(e.preset, "", e.set).env.world, e.world) << e.id;
  }
  auto band = [&](const std::string& id) {
    for (const auto& e : s->experiments)
      if (e.id == id) return std::make_pair(e.band_lo, e.band_hi);
    ADD_FAILURE() << id;
    return std::make_pair(0.0, 0.0);
  };
  // Spec section 9's reference results.
  EXPECT_EQ(band("8x8_simple_ppo_res"), std::make_pair(18.0, 20.0));
  EXPECT_EQ(band("8x8_simple_ddpg"), std::make_pair(12.0, 13.0));
  EXPECT_EQ(band("8x8_simple_ppo_mlp"), std::make_pair(9.0, 10.0));
  EXPECT_EQ(band("8x8_complex_ddpg"), std::make_pair(10.0, 12.0));
  EXPECT_EQ(band("8x8_complex_ppo_res"), std::make_pair(8.0, 10.0));
  EXPECT_EQ(band("4x4_simple_ppo_res"), std::make_pair(8.5, 9.5));
  EXPECT_EQ(band("4x4_simple_ddpg"), std::make_pair(8.5, 9.0));
  EXPECT_EQ(band("4x4_complex_ppo_res"), std::make_pair(3.5, 4.0));
  EXPECT_EQ(band("4x4_complex_ddpg"), std::make_pair(4.0, 6.0));
  // The LILI budgets (15 and 35 iterations of 8000 steps) and the 8x8 million.
  for (const auto& e : s->experiments)
    EXPECT_EQ(e.budget, e.id.rfind("8x8", 0) == 0          ? 1000000
                        : e.id.rfind("4x4_simple", 0) == 0 ? 120000
                                                           : 280000)
        << e.id;
  // The 4x4 early-schedule runs take NAV-early's variance schedule.
  const RunConfig early = resolve_run_config("tb3_4x4_simple_ppo_res", "", s->experiments[9].set);
  const RunConfig ref8 = resolve_run_config("tb3_8x8_simple_ppo_res_early", "", {});
  EXPECT_EQ(s->experiments[9].id, "4x4_simple_ppo_res_early");
  EXPECT_EQ(early.train.ppo.var_init, ref8.train.ppo.var_init);
  EXPECT_EQ(early.train.ppo.var_decay, ref8.train.ppo.var_decay);
  EXPECT_EQ(early.train.ppo.var_decay_after, ref8.train.ppo.var_decay_after);
  EXPECT_EQ(early.train.ppo.var_decay_every, ref8.train.ppo.var_decay_every);
}

// The reference DDPG presets take the DDPG code's observation and one-unit head (spec 3, 5.3);
// their fast variants keep the PPO code's observation and the two-unit head.
TEST(Repro, ReferenceDdpgPresetsAreTheDdpgCodes) {
  for (const char* w : {"tb3_8x8_simple", "tb3_8x8_complex", "tb3_4x4_simple", "tb3_4x4_complex"}) {
    const RunConfig ref = resolve_run_config(std::string(w) + "_ddpg", "", {});
    EXPECT_EQ(ref.env.obs_layout, "ref16_ddpg") << w;
    EXPECT_TRUE(ref.train.ddpg.coupled_head) << w;
    const bool big = std::string(w).find("8x8") != std::string::npos;
    EXPECT_EQ(ref.env.distance_norm, big ? 10.465f : 2.828f) << w;
    const RunConfig fast = resolve_run_config(std::string(w) + "_ddpg_fast", "", {});
    EXPECT_EQ(fast.env.obs_layout, "ref16") << w;
    EXPECT_FALSE(fast.train.ddpg.coupled_head) << w;
    EXPECT_EQ(fast.env.distance_norm, big ? 10.748f : 2.828f) << w;
    // The PPO presets keep the PPO code's observation.
    EXPECT_EQ(resolve_run_config(std::string(w) + "_ppo_res", "", {}).env.obs_layout, "ref16");
  }
}

TEST(Repro, OnlySelectsAnIdAloneOrEveryIdContainingAPart) {
  const ReproStudy& s = *find_repro_study("seed001");
  auto ids = [&](bool fast, std::vector<std::string> only) {
    std::vector<std::string> out;
    for (const ReproExperiment* e : select_experiments(s, fast, only)) out.push_back(e->id);
    return out;
  };
  EXPECT_EQ(ids(false, {}).size(), 16u);
  EXPECT_EQ(ids(true, {}).size(), 12u);  // no fast preset for the early schedule
  EXPECT_EQ(ids(false, {"4x4_simple_ppo_res"}), std::vector<std::string>{"4x4_simple_ppo_res"});
  EXPECT_EQ(ids(false, {"4x4_simple_ppo"}),
            (std::vector<std::string>{"4x4_simple_ppo_res", "4x4_simple_ppo_res_early",
                                      "4x4_simple_ppo_mlp"}));
  EXPECT_EQ(ids(false, {"4x4_complex_ddpg", "8x8_simple_ddpg"}),
            (std::vector<std::string>{"8x8_simple_ddpg", "4x4_complex_ddpg"}));
  EXPECT_TRUE(ids(true, {"4x4_simple_ppo_res_early"}).empty());
  EXPECT_TRUE(ids(false, {"9x9"}).empty());
}

TEST(Repro, TailMedianAndVerdictByHand) {
  EXPECT_TRUE(std::isnan(tail_median({})));
  EXPECT_EQ(tail_median({3, 1, 2}), 2);
  EXPECT_EQ(tail_median({4, 1, 3, 2}), 2.5);
  // Only the last `last` segments count: {100, 100} are dropped.
  EXPECT_EQ(tail_median({100, 100, 1, 5, 3}, 3), 3);
  EXPECT_EQ(tail_median({100, 100, 1, 5, 3, 7}, 4), 4);  // median of {1, 5, 3, 7}
  EXPECT_EQ(band_verdict(8.9, true, 8.5, 9.5), "yes");
  EXPECT_EQ(band_verdict(8.5, true, 8.5, 9.5), "yes");
  EXPECT_EQ(band_verdict(8.4, true, 8.5, 9.5), "below");
  EXPECT_EQ(band_verdict(9.6, true, 8.5, 9.5), "above");
  EXPECT_EQ(band_verdict(9.6, false, 0, 0), "n/a");
  EXPECT_EQ(band_verdict(NAN, true, 8.5, 9.5), "-");
}

TEST(Repro, EachExperimentIsASweepOverSeedsOnly) {
  const ReproStudy& s = *find_repro_study("seed001");
  const ReproExperiment& e = s.experiments[9];  // 4x4 simple, early schedule: with `set`
  const SweepSpec spec = parse_sweep_spec(repro_spec_text(e, 3, false), "x.yaml");
  EXPECT_EQ(spec.base, "tb3_4x4_simple_ppo_res");
  EXPECT_EQ(spec.budget, 120000);
  EXPECT_EQ(spec.seeds, (std::vector<int64_t>{1, 2, 3}));
  EXPECT_TRUE(spec.params.empty());
  EXPECT_EQ(spec.set, e.set);
  const auto pts = expand_points(spec);
  ASSERT_EQ(pts.size(), 1u);
  EXPECT_EQ(pts[0].label(), "(base)");
  EXPECT_EQ(trial_config(spec, pts[0], 2, 1).train.ppo.var_init, 0.5f);
  // --fast: the fast preset and its own budget; --budget replaces either.
  const SweepSpec fast = parse_sweep_spec(repro_spec_text(s.experiments[0], 2, true), "f.yaml");
  EXPECT_EQ(fast.base, "tb3_8x8_simple_ppo_res_fast");
  EXPECT_EQ(fast.budget, resolve_run_config("tb3_8x8_simple_ppo_res_fast", "", {}).train.steps);
  EXPECT_EQ(parse_sweep_spec(repro_spec_text(e, 1, false, 4096), "b.yaml").budget, 4096);
  EXPECT_THROW(repro_spec_text(e, 1, true), std::invalid_argument);  // no fast preset
  // Without swept keys a random search has nothing to draw.
  EXPECT_THROW(parse_sweep_spec("base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 10\nseeds: 1\n"
                                "search: random\nn: 3\nmetric: eval.success_rate\n",
                                "r.yaml"),
               SpecError);
}

TEST(Repro, TheTableReadsEachExperimentsRuns) {
  tst::TempDir d;
  const ReproStudy& s = *find_repro_study("seed001");
  // Two tiny experiments of the fast table, run as repro runs them.
  std::vector<std::string> ids = {"4x4_simple_ppo_mlp", "4x4_simple_ddpg"};
  for (const auto& e : s.experiments) {
    if (e.id != ids[0] && e.id != ids[1]) continue;
    const std::string dir = d / ("fast/" + e.id);
    std::string text = repro_spec_text(e, 2, true, 2048);
    text += e.id == ids[0] ? "set: {train.eval_episodes: 5, run.n_envs: 8, "
                             "ppo.steps_per_env: 32, ppo.hidden: \"16,16\"}\n"
                           : "set: {train.eval_episodes: 5, run.n_envs: 8, ddpg.batch: 32, "
                             "ddpg.actor_hidden: \"16,16\", ddpg.critic_hidden: \"16,16\", "
                             "ddpg.learning_starts: 64, ddpg.random_steps: 64}\n";
    SweepOptions o;
    o.out_dir = dir;
    o.workers = 2;
    o.quiet = true;
    const SweepOutcome r = run_sweep(parse_sweep_spec(text, dir + ".yaml"), o);
    EXPECT_EQ(r.counts.at("done"), 2) << e.id;
  }
  // A run killed and resumed from its checkpoint: the store counts only the time since the
  // resume, the trainer's elapsed_s the whole run. Stand-in: a larger elapsed_s in the last row
  // of the first DDPG run's updates.csv.
  const fs::path killed = d / "fast/4x4_simple_ddpg/trials/1/updates.csv";
  {
    std::ifstream in(killed);
    ASSERT_TRUE(in) << killed;
    std::stringstream all;
    all << in.rdbuf();
    std::string text = all.str(), header = text.substr(0, text.find('\n'));
    ASSERT_NE(text.find('\n', header.size() + 1), std::string::npos) << "no update row";
    std::stringstream hs(header);
    int col = 0, elapsed = -1;
    for (std::string h; std::getline(hs, h, ','); ++col)
      if (h == "elapsed_s") elapsed = col;
    ASSERT_GE(elapsed, 0);
    const size_t last = text.rfind('\n', text.size() - 2) + 1;
    std::stringstream ls(text.substr(last));
    std::string row, c;
    for (int k = 0; std::getline(ls, c, ','); ++k)
      row += (k ? "," : "") + (k == elapsed ? "12345" : c);
    std::ofstream(killed) << text.substr(0, last) << row;
  }
  const auto rows = repro_rows(s, d.path, true);
  int seen = 0;
  for (const ReproRow& r : rows) {
    if (r.experiment->id != ids[0] && r.experiment->id != ids[1]) {
      EXPECT_EQ(r.runs, 0);  // not started
      EXPECT_TRUE(std::isnan(r.reward_median));
      EXPECT_EQ(r.verdict, "-");
      continue;
    }
    ++seen;
    EXPECT_EQ(r.runs_done, 2);
    EXPECT_GE(r.env_steps, 2048);
    ASSERT_EQ(r.reward.size(), 2u);
    // The reward of each run is the median of its episodes.csv's last 1000 segments.
    for (size_t i = 0; i < 2; ++i) {
      std::ifstream f(fs::path(d.path) / r.folders[i] / "episodes.csv");
      ASSERT_TRUE(f) << r.folders[i];
      std::string line;
      std::getline(f, line);
      std::vector<double> v;
      while (std::getline(f, line)) {
        std::stringstream ls(line);
        std::string c;
        for (int k = 0; k < 6; ++k) std::getline(ls, c, ',');  // column 6: avg_reward_per_step
        v.push_back(std::stod(c));
      }
      ASSERT_FALSE(v.empty()) << r.folders[i];
      EXPECT_EQ(r.reward[i], tail_median(v));
      // The collision column is the final evaluation's collision_rate.
      std::ifstream ej(fs::path(d.path) / r.folders[i] / "eval.json");
      ASSERT_TRUE(ej) << r.folders[i];
      EXPECT_EQ(r.collision[i], nlohmann::json::parse(ej)["collision_rate"].get<double>());
    }
    EXPECT_EQ(r.reward_min, std::min(r.reward[0], r.reward[1]));
    EXPECT_EQ(r.reward_median, 0.5 * (r.reward[0] + r.reward[1]));
    EXPECT_EQ(r.threads, 1);
    for (size_t i = 0; i < 2; ++i) {
      const bool was_killed = r.folders[i] == "fast/4x4_simple_ddpg/trials/1";
      if (was_killed) {
        EXPECT_EQ(r.wall_s[i], 12345.0);  // the trainer's elapsed_s, not the store's wall
      } else {
        EXPECT_GT(r.wall_s[i], 0.0);
        EXPECT_LT(r.wall_s[i], 1000.0);
      }
    }
  }
  EXPECT_EQ(seen, 2);
  const std::string md = write_repro_report(s, d.path, true);
  EXPECT_NE(md.find("| tb3_4x4_simple | DDPG (D2) | 8.5-9 |"), std::string::npos) << md;
  EXPECT_TRUE(fs::exists(d / "report/fast.csv"));
  EXPECT_TRUE(fs::exists(d / "report/fast.json"));
}

TEST(Repro, Seed000AndSeed002RunTheirSeedsPresets) {
  const ReproStudy& m = *find_repro_study("seed000");
  ASSERT_EQ(m.experiments.size(), 4u);
  EXPECT_EQ(m.metric_column, "length");  // Fig. 5: steps per segment
  EXPECT_FALSE(m.per_episode);
  EXPECT_EQ(m.figures, "convergence");
  for (const auto& e : m.experiments) {
    EXPECT_EQ(e.preset, "cleaning_park_" + e.id);
    EXPECT_EQ(e.world, "cleaning_park");
    EXPECT_EQ(e.budget, resolve_run_config(e.preset, "", {}).train.steps) << e.id;
    EXPECT_TRUE(e.fast_preset.empty());
  }
  const ReproStudy& d = *find_repro_study("seed002");
  ASSERT_EQ(d.experiments.size(), 3u);
  EXPECT_EQ(d.metric_column, "return");
  EXPECT_TRUE(d.per_episode);  // the seed's figures: the total reward of an episode
  for (int k = 1; k <= 3; ++k) {
    const ReproExperiment& e = d.experiments[size_t(k - 1)];
    EXPECT_EQ(e.world, "robotis_stage" + std::to_string(k));
    RunConfig c = resolve_run_config(e.preset, "", {});
    EXPECT_EQ(c.env.world, e.world);
    EXPECT_EQ(c.train.steps, e.budget);
    // Seed 002's stated choices: 14 inputs, v to 0.22 m/s, w to 1 rad/s, two heads, the
    // action joining the critic at its second layer, OU noise; eq. 5 with the code's constants.
    const std::string y = bind_run_config(c).to_yaml();
    for (const char* want :
         {"layout: \"dra14\"\n", "v_max: 0.22\n", "w_max: 1\n", "actor_hidden: \"512,512\"\n",
          "critic_join: 1\n", "coupled_head: false\n", "noise: \"ou\"\n", "arrive: 500\n",
          "collision: -550\n", "progress: 200\n", "regress: 0\n", "regress_const: -8\n",
          "collision_range: 0.16\n", "max_steps: 500\n"})
      EXPECT_NE(y.find(want), std::string::npos) << e.preset << ": " << want;
  }
}

TEST(Repro, PerEpisodeSumsEachInstancesSegmentsToTheEpisodeEnd) {
  tst::TempDir d;
  const std::string f = d / "episodes.csv";
  // Two instances, interleaved: instance 0 arrives twice, then collides (one episode: 5 + 7 - 3);
  // instance 1 times out (4); instance 0's next episode arrives once and times out (2 + 1); the
  // last one is still running at the end (6) and is not counted.
  std::ofstream(f) << "episode,env_steps,instance,length,return,avg_reward_per_step,outcome,"
                      "stage,episode_end\n"
                      "0,10,0,10,5,0.5,arrival,0,0\n"
                      "1,12,1,12,4,0.33,timeout,0,1\n"
                      "2,20,0,10,7,0.7,arrival,0,0\n"
                      "3,25,0,5,-3,-0.6,collision,0,1\n"
                      "4,30,0,5,2,0.4,arrival,0,0\n"
                      "5,31,0,1,1,1,timeout,0,1\n"
                      "6,40,0,9,6,0.66,arrival,0,0\n";
  ReproStudy s = *find_repro_study("seed002");
  EXPECT_EQ(run_metric_values(s, f), (std::vector<double>{4, 9, 3}));
  s.per_episode = false;
  EXPECT_EQ(run_metric_values(s, f), (std::vector<double>{5, 4, 7, -3, 2, 1, 6}));
  s.metric_column = "length";
  EXPECT_EQ(run_metric_values(s, f), (std::vector<double>{10, 12, 10, 5, 5, 1, 9}));
  s.metric_column = "nothing";
  EXPECT_THROW(run_metric_values(s, f), std::runtime_error);
}
