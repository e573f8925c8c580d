// The sweep (learners/sweep/): the spec's parsing and checks, the points of grid, random and
// Sobol searches, the rung budgets, the robust statistics against hand-computed values, the
// SQLite store (identity checks, the halving decision, learning-curve cuts), and a tiny sweep
// whose trials come out bit-identical for 1 and 2 workers and 1 and 2 threads per trial.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "learners/sweep/report.hpp"
#include "learners/sweep/spec.hpp"
#include "learners/sweep/store.hpp"
#include "learners/sweep/sweep.hpp"
#include "tests/test_helpers.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

const char* kGrid = R"(base: tb3_4x4_simple_ppo_mlp_fast
set: {env.max_steps: 600}
budget: 300000
seeds: [1, 2, 3]
search: grid
params:
  reward.arrive: [80, 120, 160]
  reward.progress: {min: 100, max: 1000, log: true, num: 3}
metric: eval.success_rate
tiebreak: eval.mean_steps
halving: {eta: 3, min_budget: 33000}
)";

std::string error_of(const std::string& text) {
  try {
    parse_sweep_spec(text, "spec.yaml");
  } catch (const SpecError& e) {
    return e.what();
  }
  return "";
}

bool has(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

TEST(SweepSpec, ParsesTheIssueShape) {
  const SweepSpec s = parse_sweep_spec(kGrid, "spec.yaml");
  EXPECT_EQ(s.base, "tb3_4x4_simple_ppo_mlp_fast");
  EXPECT_FALSE(s.base_is_file);
  ASSERT_EQ(s.set.size(), 1u);
  EXPECT_EQ(s.set[0], "env.max_steps=600");
  EXPECT_EQ(s.budget, 300000);
  EXPECT_EQ(s.seeds, (std::vector<int64_t>{1, 2, 3}));
  ASSERT_EQ(s.params.size(), 2u);
  EXPECT_TRUE(s.params[1].range && s.params[1].log);
  EXPECT_TRUE(s.maximize);
  EXPECT_FALSE(s.tiebreak_maximize);
  EXPECT_TRUE(s.needs_eval());
  // Hyperband's r_i = R eta^-i down to min_budget: 300000 / 9, 300000 / 3, 300000.
  EXPECT_EQ(s.rung_budgets(), (std::vector<int64_t>{33333, 100000, 300000}));
  // Comments and layout do not change the hash; a value does.
  EXPECT_EQ(parse_sweep_spec(std::string("# a comment\n") + kGrid, "x.yaml").hash, s.hash);
  std::string other = kGrid;
  other.replace(other.find("160"), 3, "170");
  EXPECT_NE(parse_sweep_spec(other, "spec.yaml").hash, s.hash);
}

TEST(SweepSpec, GridPointsInOrderLastKeyFastest) {
  const auto pts = expand_points(parse_sweep_spec(kGrid, "spec.yaml"));
  ASSERT_EQ(pts.size(), 9u);
  EXPECT_EQ(pts[0].label(), "reward.arrive=80 reward.progress=100");
  EXPECT_EQ(pts[1].label(), "reward.arrive=80 reward.progress=316.228");  // sqrt(10) * 100
  EXPECT_EQ(pts[2].label(), "reward.arrive=80 reward.progress=1000");
  EXPECT_EQ(pts[3].label(), "reward.arrive=120 reward.progress=100");
  EXPECT_EQ(pts[8].label(), "reward.arrive=160 reward.progress=1000");
  EXPECT_EQ(pts[0].json(), R"({"reward.arrive":80,"reward.progress":100})");
}

TEST(SweepSpec, RandomPointsAreReproducibleAndInRange) {
  const std::string text = R"(base: tb3_4x4_simple_ppo_mlp_fast
budget: 1000
search: random
n: 50
params:
  reward.collision: {min: -200, max: -50}
  reward.progress: {min: 100, max: 1000, log: true}
  ppo.epochs: {min: 2, max: 9}
metric: updates.success_rate
)";
  const auto a = expand_points(parse_sweep_spec(text, "s.yaml"));
  const auto b = expand_points(parse_sweep_spec(text, "s.yaml"));
  ASSERT_EQ(a.size(), 50u);
  double lo_log = 0, n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].label(), b[i].label());
    const double c = std::stod(a[i].values[0].second), p = std::stod(a[i].values[1].second);
    const std::string e = a[i].values[2].second;
    EXPECT_GE(c, -200);
    EXPECT_LE(c, -50);
    EXPECT_GE(p, 100);
    EXPECT_LE(p, 1000);
    EXPECT_EQ(e.find('.'), std::string::npos) << "an integer key is drawn as an integer: " << e;
    EXPECT_GE(std::stoi(e), 2);
    EXPECT_LE(std::stoi(e), 9);
    lo_log += p < 316.2278 ? 1 : 0;  // log-uniform: half below the geometric mean
    n += 1;
  }
  EXPECT_GT(lo_log / n, 0.3);
  EXPECT_LT(lo_log / n, 0.7);
  std::string other = text;
  other.replace(other.find("n: 50"), 5, "n: 50\nsearch_seed: 7");
  EXPECT_NE(expand_points(parse_sweep_spec(other, "s.yaml"))[0].label(), a[0].label());
}

TEST(SweepSpec, SobolPointsAreTheSobolSequence) {
  // The unscrambled 2-D Sobol sequence is (0, 0), (1/2, 1/2), (3/4, 1/4), (1/4, 3/4),
  // (3/8, 3/8), (7/8, 7/8), ...; the sweep skips the first point (every range's min).
  const auto pts = expand_points(parse_sweep_spec(R"(base: tb3_4x4_simple_ppo_mlp_fast
budget: 1000
search: sobol
n: 5
params:
  reward.arrive: {min: 0, max: 800}
  reward.collision: {min: -800, max: 0}
metric: eval.success_rate
)",
                                                  "s.yaml"));
  ASSERT_EQ(pts.size(), 5u);
  const double want[5][2] = {
      {0.5, 0.5}, {0.75, 0.25}, {0.25, 0.75}, {0.375, 0.375}, {0.875, 0.875}};
  for (int i = 0; i < 5; ++i) {
    EXPECT_DOUBLE_EQ(std::stod(pts[size_t(i)].values[0].second), 800 * want[i][0]) << i;
    EXPECT_DOUBLE_EQ(std::stod(pts[size_t(i)].values[1].second), -800 + 800 * want[i][1]) << i;
  }
}

TEST(SweepSpec, BadSpecsNameTheLineKeyAndValue) {
  const std::string head = "base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 1000\n";
  const std::string metric = "metric: eval.success_rate\n";
  struct Case {
    std::string text, want;
  } cases[] = {
      {head + "bogus: 1\nparams: {reward.arrive: [1]}\n" + metric,
       "spec.yaml:3: unknown key 'bogus'"},
      {head + "params:\n  reward.nope: [1]\n" + metric,
       "spec.yaml:4: unknown config key 'reward.nope'"},
      {head + "params:\n  train.steps: [1]\n" + metric, "train.steps: set by the sweep"},
      {head + "set: {run.seed: 3}\nparams: {reward.arrive: [1]}\n" + metric,
       "run.seed: set by the sweep"},
      {head + "search: random\nn: 3\nparams:\n  reward.arrive: {min: 5, max: 5}\n" + metric,
       "spec.yaml:6: params.reward.arrive: min (5) must be below max (5)"},
      {head + "search: random\nn: 3\nparams:\n  reward.progress: {min: 0, max: 5, log: true}\n" +
           metric,
       "a log range needs min > 0"},
      {head + "params:\n  reward.arrive: {min: 1, max: 5}\n" + metric, "needs num:"},
      {head + "search: random\nparams: {reward.arrive: [1]}\n" + metric, "needs n:"},
      {head + "params: {reward.arrive: [1]}\nmetric: eval.nope\n", "unknown metric 'eval.nope'"},
      {head + "params: {reward.arrive: [1]}\n" + metric + "halving: {eta: 3, min_budget: 500}\n",
       "leaves a single rung"},
      {head + "params: {reward.arrive: [1, 1]}\n" + metric, "'1' is listed twice"},
      {"base: nope\nbudget: 5\nparams: {reward.arrive: [1]}\n" + metric,
       "spec.yaml:1: base: 'nope' is neither a training preset nor a config file"},
      {head + "params: {reward.arrive: [1\n" + metric, "spec.yaml:"},
  };
  for (const Case& c : cases) {
    const std::string e = error_of(c.text);
    EXPECT_TRUE(has(e, c.want)) << "spec:\n"
                                << c.text << "\nerror: " << e << "\nwanted: " << c.want;
  }
}

TEST(SweepSpec, AValueTheKeyRejectsFailsBeforeTraining) {
  // trial_config checks a whole point (here one that parse_sweep_spec let through: the value is
  // checked again with the others).
  SweepSpec s = parse_sweep_spec(
      "base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 1000\nparams:\n  reward.arrive: [80, 90]\n"
      "metric: eval.success_rate\n",
      "spec.yaml");
  s.params[0].values[1] = "abc";
  const auto pts = expand_points(s);
  EXPECT_NO_THROW(trial_config(s, pts[0], 1, 1));
  try {
    trial_config(s, pts[1], 1, 1);
    FAIL() << "abc accepted";
  } catch (const SpecError& e) {
    EXPECT_TRUE(has(e.what(), "point reward.arrive=abc")) << e.what();
    EXPECT_TRUE(has(e.what(), "reward.arrive")) << e.what();
  }
  // Loading already names the line of a value the key rejects.
  const std::string e = error_of(
      "base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 1000\nparams:\n  reward.arrive: [80]\n"
      "  ppo.epochs: [3, 0]\nmetric: eval.success_rate\n");
  EXPECT_TRUE(has(e, "spec.yaml:5: invalid value '0' for ppo.epochs")) << e;
}

TEST(SweepStats, InterquartileMeanAndBootstrapByHand) {
  // n = 8: two values cut from each end, the mean of 3, 4, 5, 6.
  EXPECT_DOUBLE_EQ(interquartile_mean({7, 1, 100, 3, 4, 5, 6, 2}), 4.5);
  // n = 3: floor(3 / 4) = 0 cut, the mean (scipy.stats.trim_mean(x, 0.25) agrees).
  EXPECT_DOUBLE_EQ(interquartile_mean({1, 2, 9}), 4.0);
  EXPECT_TRUE(std::isnan(interquartile_mean({})));
  const SeedStats c = seed_stats({0.5, 0.5, 0.5}, 1);
  EXPECT_DOUBLE_EQ(c.mean, 0.5);
  EXPECT_DOUBLE_EQ(c.std, 0.0);
  EXPECT_DOUBLE_EQ(c.ci_low, 0.5);
  EXPECT_DOUBLE_EQ(c.ci_high, 0.5);
  const SeedStats s = seed_stats({0.2, 0.4, 0.9}, 7);
  EXPECT_DOUBLE_EQ(s.mean, 0.5);
  EXPECT_NEAR(s.std, std::sqrt((0.09 + 0.01 + 0.16) / 2), 1e-12);
  EXPECT_LE(s.ci_low, s.iqm);
  EXPECT_GE(s.ci_high, s.iqm);
  EXPECT_GE(s.ci_low, 0.2);  // a resample's mean lies between the smallest and largest value
  EXPECT_LE(s.ci_high, 0.9);
  EXPECT_LT(s.ci_low, s.ci_high);
  const SeedStats again = seed_stats({0.2, 0.4, 0.9}, 7);
  EXPECT_EQ(again.ci_low, s.ci_low);
  EXPECT_TRUE(std::isnan(seed_stats({0.3}, 1).std));
}

TEST(SweepStore, RefusesForeignAndCorruptedFiles) {
  tst::TempDir d;
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open((d / "foreign.sqlite").c_str(), &db), SQLITE_OK);
    sqlite3_exec(db, "CREATE TABLE t(x)", nullptr, nullptr, nullptr);
    sqlite3_close(db);
  }
  try {
    SweepStore s(d / "foreign.sqlite", true);
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_TRUE(has(e.what(), "foreign.sqlite: an SQLite file that is not a batchnav sweep store"))
        << e.what();
  }
  d.write("garbage.sqlite", std::string(4096, 'x'));
  try {
    SweepStore s(d / "garbage.sqlite", true);
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_TRUE(has(e.what(), "garbage.sqlite: not a readable SQLite file")) << e.what();
  }
  EXPECT_THROW(SweepStore(d / "missing.sqlite", false), StoreError);
}

TEST(SweepStore, HalvingKeepsTheTopPointsAndPrunesTheRest) {
  tst::TempDir d;
  const SweepSpec spec = parse_sweep_spec(R"(base: tb3_4x4_simple_ppo_mlp_fast
budget: 9000
seeds: [1, 2]
params:
  reward.arrive: [10, 20, 30, 40, 50]
metric: eval.success_rate
tiebreak: eval.mean_steps
halving: {eta: 2, min_budget: 2000}
)",
                                          "s.yaml");
  EXPECT_EQ(spec.rung_budgets(), (std::vector<int64_t>{2250, 4500, 9000}));
  SweepStore st(d / "sweep.sqlite", true);
  st.init(spec, expand_points(spec));
  EXPECT_EQ(st.counts().at("queued"), 10);
  // Per point, the two seeds' metrics; point 4 ties point 2 on the metric and wins the tiebreak.
  const double metric[5] = {0.1, 0.6, 0.3, 0.6, 0.9};
  const double steps[5] = {50, 80, 50, 70, 60};
  EXPECT_FALSE(st.decide_rung(2, true, false));  // trials still queued
  while (auto t = st.claim("w", "h")) {
    EXPECT_EQ(t->rung, 0);
    const double m = metric[t->point - 1] + (t->seed == 1 ? 0.05 : -0.05);
    st.finish_rung(t->id, 0, 2250, m, steps[t->point - 1], {}, false, 1.0);
  }
  EXPECT_EQ(st.counts().at("waiting"), 10);
  ASSERT_TRUE(st.decide_rung(2, true, false));
  // floor(5 / 2) = 2 points go on: 5 (0.9) and 4 (0.6, fewer steps than 2).
  for (const TrialRow& t : st.trials()) {
    const bool kept = t.point == 5 || t.point == 4;
    EXPECT_EQ(t.status, kept ? "queued" : "pruned") << t.label;
    EXPECT_EQ(t.rung, kept ? 1 : 0) << t.label;
  }
  for (const RungRow& r : st.rungs())
    EXPECT_EQ(r.decision, (r.point == 5 || r.point == 4) ? "promoted" : "pruned");
  // Rung 1: one point goes on to the last rung.
  while (auto t = st.claim("w", "h"))
    st.finish_rung(t->id, 1, 4500, t->point == 4 ? 0.95 : 0.5, 1, {}, false, 1.0);
  ASSERT_TRUE(st.decide_rung(2, true, false));
  int queued = 0;
  for (const TrialRow& t : st.trials())
    if (t.status == "queued") queued += t.point == 4 && t.rung == 2;
  EXPECT_EQ(queued, 2);
  while (auto t = st.claim("w", "h")) st.finish_rung(t->id, 2, 9000, 0.97, 1, {}, true, 1.0);
  EXPECT_FALSE(st.decide_rung(2, true, false));
  EXPECT_EQ(st.counts().at("done"), 2);
  EXPECT_EQ(st.counts().at("pruned"), 8);
  const SweepRow row = *st.sweep();
  const auto ranked = rank_points(row, st.trials(), st.rungs());
  EXPECT_EQ(ranked[0].point, 4);
  EXPECT_EQ(ranked[0].status, "finalist");
  EXPECT_EQ(ranked[1].point, 5);  // rung 1
  EXPECT_EQ(ranked[1].status, "pruned");
}

TEST(SweepStore, AsyncHalvingPromotesOnceEnoughPointsFinished) {
  tst::TempDir d;
  const SweepSpec spec = parse_sweep_spec(R"(base: tb3_4x4_simple_ppo_mlp_fast
budget: 9000
params:
  reward.arrive: [10, 20, 30, 40, 50, 60]
metric: eval.success_rate
halving: {eta: 3, min_budget: 1000, mode: async}
)",
                                          "s.yaml");
  ASSERT_TRUE(spec.async);
  SweepStore st(d / "sweep.sqlite", true);
  st.init(spec, expand_points(spec));
  st.set_claim_order_highest_rung_first(true);
  auto finish = [&](double metric) {
    auto t = st.claim("w", "h");
    EXPECT_TRUE(t);
    st.finish_rung(t->id, t->rung, 1000, metric, 0, {}, false, 1.0);
    return t->point;
  };
  finish(0.5);
  finish(0.9);
  EXPECT_FALSE(st.promote_async(3, true, false));  // floor(2 / 3) = 0 go on
  finish(0.1);
  EXPECT_TRUE(st.promote_async(3, true, false));  // floor(3 / 3) = 1: point 2 (0.9)
  auto next = st.claim("w", "h");                 // the promotion first
  ASSERT_TRUE(next);
  EXPECT_EQ(next->point, 2);
  EXPECT_EQ(next->rung, 1);
  st.finish_rung(next->id, 1, 3000, 0.95, 0, {}, false, 1.0);
  finish(0.2), finish(0.3), finish(0.8);  // points 4-6: 6 finished, top 2: points 2 and 6
  EXPECT_TRUE(st.promote_async(3, true, false));
  std::map<int64_t, std::string> status;
  for (const TrialRow& t : st.trials()) status[t.point] = t.status + std::to_string(t.rung);
  EXPECT_EQ(status[6], "queued1");
  EXPECT_EQ(status[1], "waiting0");
  EXPECT_EQ(status[2], "waiting1");
  EXPECT_FALSE(st.promote_async(3, true, false));
  EXPECT_EQ(st.prune_waiting(), 5);
}

TEST(SweepStore, CurvesAreCutBackOnResumeAndRunningTrialsRequeued) {
  tst::TempDir d;
  const SweepSpec spec = parse_sweep_spec(
      "base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 100\nparams: {reward.arrive: [1]}\n"
      "metric: updates.success_rate\n",
      "s.yaml");
  SweepStore st(d / "sweep.sqlite", true);
  st.init(spec, expand_points(spec));
  auto t = st.claim("w", "h");
  ASSERT_TRUE(t);
  st.record(t->id, 10, {{"updates.success_rate", 0.1}});
  st.record(t->id, 20, {{"updates.success_rate", std::nan("")}});
  st.record(t->id, 30, {{"updates.success_rate", 0.3}});
  EXPECT_DOUBLE_EQ(st.last_value(t->id, "updates.success_rate", 25), 0.1);  // NaN skipped
  EXPECT_DOUBLE_EQ(st.last_value(t->id, "updates.success_rate", 30), 0.3);
  st.cut(t->id, 20);
  EXPECT_EQ(st.metrics().size(), 2u);
  EXPECT_DOUBLE_EQ(st.last_value(t->id, "updates.success_rate", 100), 0.1);
  EXPECT_EQ(st.requeue_running(), 1);
  EXPECT_EQ(st.counts().at("queued"), 1);
}

TEST(Sweep, TrialsAreTheSameForAnyWorkersAndThreads) {
  tst::TempDir d;
  const std::string path = d.write("spec.yaml", R"(base: tb3_4x4_simple_ppo_mlp_fast
set: {train.eval_episodes: 10, run.n_envs: 16, ppo.steps_per_env: 32, ppo.hidden: "16,16"}
budget: 1024
seeds: [1, 2]
params:
  reward.arrive: [80, 160]
metric: eval.success_rate
tiebreak: updates.policy_loss
)");
  const SweepSpec spec = load_sweep_spec(path);
  auto run = [&](const std::string& name, int workers, int threads) {
    SweepOptions o;
    o.out_dir = d / name;
    o.workers = workers;
    o.threads_per_run = threads;
    o.quiet = true;
    const SweepOutcome r = run_sweep(spec, o);
    EXPECT_EQ(r.counts.at("done"), 4);
    SweepStore st(o.out_dir + "/sweep.sqlite", false);
    return std::make_pair(st.trials(), st.metrics());
  };
  const auto a = run("a", 1, 1), b = run("b", 2, 1), c = run("c", 2, 2);
  for (const auto* x : {&b, &c}) {
    ASSERT_EQ(a.first.size(), x->first.size());
    for (size_t i = 0; i < a.first.size(); ++i) {
      EXPECT_EQ(a.first[i].env_steps, x->first[i].env_steps);
      EXPECT_EQ(a.first[i].metric, x->first[i].metric);  // bit for bit
      EXPECT_EQ(a.first[i].tiebreak, x->first[i].tiebreak);
      EXPECT_TRUE(std::isfinite(a.first[i].tiebreak));
    }
    ASSERT_EQ(a.second.size(), x->second.size());
    for (size_t i = 0; i < a.second.size(); ++i) {
      EXPECT_EQ(a.second[i].name, x->second[i].name);
      EXPECT_TRUE(a.second[i].value == x->second[i].value ||
                  (std::isnan(a.second[i].value) && std::isnan(x->second[i].value)))
          << a.second[i].name;
    }
  }
  // Each trial is an ordinary run folder.
  EXPECT_TRUE(fs::exists(d / "a/trials/1/checkpoint/checkpoint.json"));
  EXPECT_TRUE(fs::exists(d / "a/trials/4/eval.json"));
  // The same command again runs nothing; another spec on the folder is refused.
  const auto again = run("a", 1, 1);
  EXPECT_EQ(again.first[0].wall_s, a.first[0].wall_s);
  const SweepSpec other = parse_sweep_spec(spec.text + "search_seed: 3\n", path);
  SweepOptions o;
  o.out_dir = d / "a";
  o.quiet = true;
  try {
    run_sweep(other, o);
    FAIL() << "a changed spec was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(has(e.what(), "--extend")) << e.what();
  }
  // --extend adds new points; it refuses a spec that changes more than the points (here the
  // seeds' values, at the same count).
  o.extend = true;
  const SweepSpec more = parse_sweep_spec(
      std::string(spec.text).replace(spec.text.find("[80, 160]"), 9, "[80, 160, 240]"), path);
  const SweepOutcome r = run_sweep(more, o);
  EXPECT_EQ(r.counts.at("done"), 6);
  const SweepSpec seeds =
      parse_sweep_spec(std::string(more.text).replace(more.text.find("[1, 2]"), 6, "[3, 4]"), path);
  try {
    run_sweep(seeds, o);
    FAIL() << "--extend accepted other seeds";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(has(e.what(), "changes more than the points")) << e.what();
  }
}

// A trial whose loss goes non-finite (learning rates of 10, as tests/test_run_folder.cpp's
// diverging run) is marked failed with the trainer's message; the other trials finish.
TEST(Sweep, ANonFiniteLossFailsItsTrialAndTheSweepGoesOn) {
  tst::TempDir d;
  const std::string path = d.write("spec.yaml", R"(base: tb3_4x4_simple_ppo_mlp_fast
set: {ppo.hidden: "16,16", run.n_envs: 8, ppo.steps_per_env: 16, train.log_every: 1}
budget: 2560
seeds: [1]
params:
  ppo.lr_actor: [0.0003, 10]
  ppo.lr_critic: [0.001, 10]
metric: updates.value_loss
)");
  SweepOptions o;
  o.out_dir = d / "sw";
  o.workers = 2;
  o.quiet = true;
  const SweepOutcome r = run_sweep(load_sweep_spec(path), o);
  EXPECT_EQ(r.counts.at("done") + r.counts.at("failed"), 4);
  SweepStore st(o.out_dir + "/sweep.sqlite", false, true);
  const auto trials = st.trials();
  ASSERT_EQ(trials.size(), 4u);
  // The point with the default rates learns; the one with both rates at 10 diverges.
  EXPECT_EQ(trials[0].label, "ppo.lr_actor=0.0003 ppo.lr_critic=0.001");
  EXPECT_EQ(trials[0].status, "done") << trials[0].message;
  EXPECT_TRUE(std::isfinite(trials[0].metric));
  EXPECT_EQ(trials[3].label, "ppo.lr_actor=10 ppo.lr_critic=10");
  EXPECT_EQ(trials[3].status, "failed");
  EXPECT_TRUE(has(trials[3].message, "NaN") || has(trials[3].message, "infinite"))
      << trials[3].message;
  EXPECT_TRUE(has(trials[3].message, "train.on_nonfinite=continue")) << trials[3].message;
}
