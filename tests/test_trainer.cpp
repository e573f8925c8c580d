// learners/trainer.hpp: the run folder's files and log headers, checkpoint round trips (the
// loaded agent behaves bit-identically to the trained one), resuming an extended run gives the
// same state and logs as an uninterrupted one (PPO and DDPG), corrupted / truncated / foreign
// checkpoints are refused with a message naming the file, the thread count does not change
// the result, and a learning smoke test against untrained and random baselines.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/parallel.hpp"
#include "envs/env.hpp"
#include "learners/network.hpp"
#include "learners/safetensors.hpp"
#include "learners/state_io.hpp"
#include "learners/trainer.hpp"
#include "test_helpers.hpp"
#include "train_helpers.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

using tst::contains;
using tst::ddpg_config;
using tst::ppo_config;
using tst::quiet_options;
using tst::read_file;
using tst::run;
using tst::write_file;

const char* kEpisodesHeader =
    "episode,env_steps,instance,length,return,avg_reward_per_step,outcome,stage,episode_end";
const char* kUpdatesHeader =
    "update,env_steps,elapsed_s,env_steps_per_s,policy_loss,value_loss,entropy,noise_scale,"
    "episodes,success_rate,collision_rate,avg_reward_per_step";

// A fresh folder under the temp directory, removed when the test ends.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = fs::temp_directory_path() / ("batchnav_" + std::string(info ? info->name() : "x") + "_" +
                                        name + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string operator/(const std::string& sub) const { return (path / sub).string(); }
};

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string line;
  while (std::getline(ss, line)) out.push_back(line);
  return out;
}
std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

// The state file a checkpoint folder names.
std::string state_path(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(fs::path(dir) / "checkpoint")) {
    const std::string fn = e.path().filename().string();
    if (fn.rfind("state-", 0) == 0) return e.path().string();
  }
  return "";
}

// Replaces the JSON string value of `key` in checkpoint.json.
void set_json_field(const std::string& dir, const std::string& key, const std::string& value,
                    bool quoted = true) {
  const std::string path = (fs::path(dir) / "checkpoint" / "checkpoint.json").string();
  std::string j = read_file(path);
  const std::string k = "\"" + key + "\": ";
  const size_t a = j.find(k);
  ASSERT_NE(a, std::string::npos) << key;
  const size_t b = a + k.size();
  const size_t e = j.find_first_of(",\n}", quoted ? j.find('"', b + 1) : b);
  j = j.substr(0, b) + (quoted ? "\"" + value + "\"" : value) + j.substr(e);
  write_file(path, j);
}

// Extends a finished run to `steps` env steps the way a user would: edit train.steps in the
// checkpoint's config and record that config's new checksum in the manifest.
void extend_run(const std::string& dir, int64_t steps) {
  const std::string cpath = (fs::path(dir) / "checkpoint" / "config.yaml").string();
  std::string y = read_file(cpath);
  const size_t g = y.find("\ntrain:\n");
  ASSERT_NE(g, std::string::npos);
  const size_t s = y.find("\n  steps: ", g + 1);
  ASSERT_NE(s, std::string::npos);
  const size_t e = y.find('\n', s + 1);
  y = y.substr(0, s) + "\n  steps: " + std::to_string(steps) + y.substr(e);
  write_file(cpath, y);
  set_json_field(dir, "config_sha256", sha256_hex(y));
}

// Compares two state files tensor by tensor (bit-exact) and their metadata, except the
// wall-clock time.
void expect_same_state(const std::string& a, const std::string& b, bool skip_adam = false) {
  const TensorFile fa = load_safetensors(a), fb = load_safetensors(b);
  ASSERT_EQ(fa.tensors.size(), fb.tensors.size());
  for (size_t i = 0; i < fa.tensors.size(); ++i) {
    const NamedTensor& x = fa.tensors[i];
    if (skip_adam && x.name.find(".adam_") != std::string::npos) continue;  // gradient moments
    const NamedTensor* y = fb.find(x.name);
    ASSERT_NE(y, nullptr) << x.name;
    EXPECT_EQ(x.shape, y->shape) << x.name;
    if (x.data.size() != y->data.size()) {
      ADD_FAILURE() << x.name << ": sizes differ";
      continue;
    }
    size_t diff = 0;
    for (size_t k = 0; k < x.data.size(); ++k)
      diff += std::memcmp(&x.data[k], &y->data[k], sizeof(float)) != 0;
    EXPECT_EQ(diff, 0u) << x.name << ": " << diff << " of " << x.data.size() << " values differ";
  }
  for (const auto& [k, v] : fa.metadata) {
    if (k == "trainer.elapsed_s" || k == "trainer.row_time") continue;  // wall-clock times
    auto it = fb.metadata.find(k);
    ASSERT_NE(it, fb.metadata.end()) << k;
    EXPECT_EQ(v, it->second) << k;
  }
}

// updates.csv without the wall-clock columns (elapsed_s, env_steps_per_s).
std::vector<std::string> updates_rows(const std::string& dir) {
  std::vector<std::string> out;
  for (const std::string& line : lines_of(read_file(dir + "/updates.csv"))) {
    std::vector<std::string> c = split(line);
    if (c.size() < 4) {
      out.push_back(line);
      continue;
    }
    c.erase(c.begin() + 2, c.begin() + 4);
    std::string s;
    for (const auto& x : c) s += x + ",";
    out.push_back(s);
  }
  return out;
}

// Checks a resumed run against an uninterrupted one; returns false if updates.csv differs.
void expect_resume_exact(const RunConfig& full, const RunConfig& half, int64_t total,
                         const std::string& tag, bool skip_adam = false) {
  TempDir da(tag + "_a"), db(tag + "_b");
  const TrainSummary sa = run(full, da.path.string());
  const TrainSummary s1 = run(half, db.path.string());
  ASSERT_LT(s1.env_steps, sa.env_steps);
  extend_run(db.path.string(), total);
  const TrainSummary sb = run(half /* ignored on resume */, db.path.string(), true);
  EXPECT_EQ(sb.env_steps, sa.env_steps);
  EXPECT_EQ(sb.episodes, sa.episodes);
  EXPECT_EQ(sb.updates, sa.updates);
  const std::string pa = state_path(da.path.string()), pb = state_path(db.path.string());
  EXPECT_EQ(fs::path(pa).filename(), fs::path(pb).filename());
  expect_same_state(pa, pb, skip_adam);
  EXPECT_EQ(read_file(da / "episodes.csv"), read_file(db / "episodes.csv")) << "episodes.csv";
  const auto ua = updates_rows(da.path.string()), ub = updates_rows(db.path.string());
  EXPECT_EQ(ua.size(), ub.size());
  const bool same = ua == ub;
  EXPECT_TRUE(same) << "updates.csv differs (apart from the wall-clock columns)";
  if (!same)
    for (size_t i = 0; i < std::min(ua.size(), ub.size()); ++i)
      if (ua[i] != ub[i]) {
        std::cout << "[ resume   ] " << tag << " first updates.csv difference, row " << i
                  << ":\n  uninterrupted: " << ua[i] << "\n  resumed:       " << ub[i] << "\n";
        break;
      }
}

// Uniformly random actions in the policy bounds (the "no learning" baseline).
class RandomAgent : public Agent {
 public:
  void act(const BatchState&, float*, int64_t) override {}
  void act_deterministic(const float*, int n, float* a) override {
    for (int i = 0; i < n; ++i) {
      a[2 * i] = rng_.uniform(0.0f, 1.0f);
      a[2 * i + 1] = rng_.uniform(-1.0f, 1.0f);
    }
  }
  void observe(const BatchState&, int64_t) override {}
  bool update_due() const override { return false; }
  UpdateStats update() override { return {}; }
  int64_t updates() const override { return 0; }
  void save(TensorFile&) const override {}
  void load(const TensorFile&) override {}

 private:
  CounterRng rng_{12345};
};

int obs_dim_of(const RunConfig& c) {
  RunConfig one = c;
  one.env.n_envs = 1;
  return BatchEnv(one.env).obs_dim();
}

// A finished tiny PPO run, shared by the checkpoint-corruption tests (copied per test).
const std::string& reference_run() {
  static TempDir dir("shared_reference");  // removed at exit
  static const std::string p = [] {
    run(ppo_config(256), dir.path.string());
    return dir.path.string();
  }();
  return p;
}

std::string load_error(const std::string& dir) {
  try {
    load_checkpoint(dir);
  } catch (const CheckpointError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a CheckpointError: " << e.what();
    return e.what();
  }
  return "(no error)";
}

}  // namespace

// ---- (a) the run folder
// ----------------------------------------------------------------------------

TEST(TrainerRun, FolderFilesAndLogHeaders) {
  TempDir d("run");
  const RunConfig c = ppo_config(1024);
  const auto t0 = std::chrono::steady_clock::now();
  const TrainSummary s = run(c, d.path.string());
  std::cout << "[ timing   ] ppo 1024 env steps: "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
            << " s\n";
  EXPECT_EQ(s.env_steps, 1024);
  EXPECT_EQ(s.updates, 1024 / (8 * 16));
  EXPECT_FALSE(s.evaluated);

  EXPECT_TRUE(fs::exists(d / "config.yaml"));
  EXPECT_TRUE(fs::exists(d / "checkpoint/config.yaml"));
  EXPECT_TRUE(fs::exists(d / "checkpoint/checkpoint.json"));
  EXPECT_FALSE(fs::exists(d / "eval.json")) << "train.eval_episodes=0";
  int states = 0;
  for (const auto& e : fs::directory_iterator(d.path / "checkpoint"))
    states += e.path().filename().string().rfind("state-", 0) == 0;
  EXPECT_EQ(states, 1) << "older states are removed";
  EXPECT_EQ(fs::path(state_path(d.path.string())).filename().string(),
            "state-000000001024.safetensors");
  const std::string manifest = read_file(d / "checkpoint/checkpoint.json");
  EXPECT_TRUE(
      contains(manifest, "\"sha256\": \"" + sha256_file_hex(state_path(d.path.string())) + "\""));
  EXPECT_TRUE(contains(manifest, "\"env_steps\": 1024"));
  EXPECT_TRUE(contains(manifest, "\"algo\": \"ppo\""));
  EXPECT_TRUE(contains(manifest, "\"preset\": \"tb3_4x4_simple_ppo_mlp_fast\""));
  EXPECT_TRUE(contains(manifest, "\"updates\": 8"));
  // The config folder copy is the resolved config and reproduces it.
  EXPECT_EQ(read_file(d / "config.yaml"), read_file(d / "checkpoint/config.yaml"));
  const RunConfig back = resolve_run_config("", d / "config.yaml", {});
  EXPECT_EQ(back.train.steps, 1024);
  EXPECT_EQ(back.train.ppo.hidden, "16,16");
  EXPECT_EQ(back.env.n_envs, 8);

  const auto ep = lines_of(read_file(d / "episodes.csv"));
  ASSERT_GE(ep.size(), 1u);
  EXPECT_EQ(ep[0], kEpisodesHeader);
  int64_t last_steps = 0;
  for (size_t i = 1; i < ep.size(); ++i) {
    const auto c7 = split(ep[i]);
    ASSERT_EQ(c7.size(), 9u) << ep[i];
    EXPECT_EQ(c7[7], "0") << "one target per episode: stage 0";
    EXPECT_EQ(c7[8], c7[6] == "arrival" ? "0" : "1") << "only an arrival continues the episode";
    EXPECT_EQ(std::stoll(c7[0]), int64_t(i - 1)) << "episode numbers count up";
    const int64_t st = std::stoll(c7[1]);
    EXPECT_GE(st, last_steps);
    EXPECT_LE(st, 1024);
    last_steps = st;
    const int inst = std::stoi(c7[2]), len = std::stoi(c7[3]);
    EXPECT_GE(inst, 0);
    EXPECT_LT(inst, 8);
    EXPECT_GE(len, 1);
    EXPECT_LE(len, int(st / 8));
    EXPECT_NEAR(std::stod(c7[5]), std::stod(c7[4]) / len, 1e-4 * (1 + std::fabs(std::stod(c7[4]))));
    EXPECT_TRUE(c7[6] == "arrival" || c7[6] == "collision" || c7[6] == "timeout") << c7[6];
  }
  EXPECT_EQ(int64_t(ep.size() - 1), s.episodes);

  const auto up = lines_of(read_file(d / "updates.csv"));
  ASSERT_EQ(up.size(), 1u + 8u);
  EXPECT_EQ(up[0], kUpdatesHeader);
  for (size_t i = 1; i < up.size(); ++i) {
    const auto c12 = split(up[i]);
    ASSERT_EQ(c12.size(), 12u) << up[i];
    EXPECT_EQ(std::stoll(c12[0]), int64_t(i));
    EXPECT_EQ(std::stoll(c12[1]), int64_t(i) * 128);
    EXPECT_FALSE(c12[4].empty()) << "policy loss";
    EXPECT_FALSE(c12[5].empty()) << "value loss";
  }
}

TEST(TrainerRun, LogEveryAndEvalJson) {
  TempDir d("logevery");
  const TrainSummary s =
      run(ppo_config(1024, {"train.log_every=3", "train.eval_episodes=16"}), d.path.string());
  const auto up = lines_of(read_file(d / "updates.csv"));
  ASSERT_EQ(up.size(), 1u + 2u) << "8 updates, a row per 3";
  EXPECT_EQ(split(up[1])[0], "3");
  EXPECT_EQ(split(up[2])[0], "6");
  ASSERT_TRUE(s.evaluated);
  EXPECT_EQ(s.eval.episodes, 16);
  EXPECT_EQ(s.eval.arrivals + s.eval.collisions + s.eval.timeouts, 16);
  const std::string j = read_file(d / "eval.json");
  EXPECT_TRUE(contains(j, "\"episodes\": 16"));
  EXPECT_TRUE(contains(j, "\"world\": \"tb3_4x4_simple\""));
}

// ---- (b) checkpoint round trip
// ---------------------------------------------------------------------

TEST(CheckpointRoundTrip, LoadedAgentActsBitIdentically) {
  TempDir d("roundtrip");
  const RunConfig c = ppo_config(1024, {"train.eval_episodes=24"});
  const TrainSummary s = run(c, d.path.string());
  ASSERT_TRUE(s.evaluated);
  LoadedCheckpoint a = load_checkpoint(d.path.string());
  LoadedCheckpoint b = load_checkpoint(d.path.string());
  EXPECT_EQ(a.env_steps, 1024);
  EXPECT_EQ(a.config.train.steps, 1024);
  EXPECT_EQ(a.config.preset, "tb3_4x4_simple_ppo_mlp_fast");
  EXPECT_EQ(a.agent->updates(), 8);

  // The trained, in-memory agent's evaluation (train's own) equals the loaded agent's.
  const EvalResult e = evaluate(*a.agent, a.config.env, 24, uint64_t(c.env.seed));
  EXPECT_EQ(e.arrivals, s.eval.arrivals);
  EXPECT_EQ(e.collisions, s.eval.collisions);
  EXPECT_EQ(e.timeouts, s.eval.timeouts);
  EXPECT_EQ(e.mean_steps_all, s.eval.mean_steps_all);
  EXPECT_EQ(e.mean_path_length_m, s.eval.mean_path_length_m);

  // The loaded policy is the actor stored in the file: an independent network built from the
  // stored tensors gives the same actions, bit for bit.
  const int obs = obs_dim_of(c);
  MlpSpec spec;
  spec.hidden = {16, 16};
  Network actor = make_mlp_actor(obs, spec);
  const TensorFile f = load_safetensors(state_path(d.path.string()));
  get_network(f, "actor", actor);
  tst::Rng g(5);
  const int n = 33;
  std::vector<float> o(size_t(n * obs));
  for (float& x : o) x = float(g.u(-1, 1.5));
  std::vector<float> x1(size_t(2 * n)), x2(size_t(2 * n));
  a.agent->act_deterministic(o.data(), n, x1.data());
  b.agent->act_deterministic(o.data(), n, x2.data());
  EXPECT_EQ(x1, x2);
  Workspace ws;
  ConstMatrixMap om(o.data(), obs, n);
  const Matrix& m = actor.forward(ws, &om);
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(x1[size_t(2 * i)], std::clamp(m(0, i), 0.0f, 1.0f));
    EXPECT_EQ(x1[size_t(2 * i + 1)], std::clamp(m(1, i), -1.0f, 1.0f));
  }
  // Saving the loaded agent reproduces every stored learner tensor bit for bit.
  TensorFile again;
  a.agent->save(again);
  for (const NamedTensor& t : again.tensors) {
    const NamedTensor* u = f.find(t.name);
    ASSERT_NE(u, nullptr) << t.name;
    EXPECT_EQ(t.shape, u->shape) << t.name;
    EXPECT_EQ(0, std::memcmp(t.data.data(), u->data.data(), t.data.size() * sizeof(float)))
        << t.name;
  }
  for (const auto& [k, v] : again.metadata) EXPECT_EQ(f.metadata.at(k), v) << k;
}

// ---- (c) resume
// --------------------------------------------------------------------------------------

TEST(CheckpointResume, PpoExtendedRunEqualsUninterrupted) {
  const int64_t S = 512;
  expect_resume_exact(ppo_config(2 * S), ppo_config(S), 2 * S, "ppo");
}

TEST(CheckpointResume, PpoWithPeriodicCheckpointsAndReferenceResets) {
  // The reference PPO resets the env at every rollout start and uses Monte-Carlo returns.
  const std::vector<std::string> ref = {
      "ppo.reset_each_rollout=true", "ppo.bootstrap=false",   "ppo.lambda=1",
      "train.checkpoint_every=2",    "ppo.learned_std=false", "ppo.var_decay_after=100"};
  expect_resume_exact(ppo_config(768, ref), ppo_config(384, ref), 768, "ppo_ref");
}

TEST(CheckpointResume, DdpgExtendedRunEqualsUninterrupted) {
  // 8 instances: the buffer (1500) wraps, random_steps and learning_starts end in the first half.
  const int64_t S = 1024;
  expect_resume_exact(ddpg_config(2 * S, {"ddpg.noise=ou"}), ddpg_config(S, {"ddpg.noise=ou"}),
                      2 * S, "ddpg");
}

TEST(CheckpointResume, DdpgPerEpisodeScheduleState) {
  // Rounds at episode ends: the learner's state must match after resuming from a checkpoint
  // taken between update rounds.
  const std::vector<std::string> ep = {"ddpg.update_every=0", "ddpg.updates_per_round=4",
                                       "ddpg.learning_starts=64", "ddpg.random_steps=64"};
  expect_resume_exact(ddpg_config(1200, ep), ddpg_config(600, ep), 1200, "ddpg_ep");
}

// MDDPG on the multi-stage park: 4 actors, the outcome-split replay (rings wrap), the
// recent-return ranking and the env's stage columns must all come back after a resume.
RunConfig mddpg_park_config(int64_t steps) {
  return resolve_run_config(
      "cleaning_park_mddpg", "",
      {"train.steps=" + std::to_string(steps), "ddpg.actor_hidden=16", "ddpg.critic_hidden=16,16",
       "run.n_envs=8", "ddpg.buffer=1200", "ddpg.batch=32", "ddpg.update_every=16",
       "ddpg.updates_per_round=2", "ddpg.learning_starts=200", "ddpg.random_steps=200",
       "env.max_steps=60", "train.select_every=0", "train.log_every=1", "train.eval_episodes=0",
       "train.progress_s=0"});
}

TEST(CheckpointResume, MddpgOnTheParkEqualsUninterrupted) {
  expect_resume_exact(mddpg_park_config(2048), mddpg_park_config(1024), 2048, "mddpg_park");
}

TEST(TrainerRun, MultiStageEvalCountsWholeTours) {
  TempDir d("park_eval");
  RunConfig c = mddpg_park_config(512);
  c.train.eval_episodes = 6;
  const TrainSummary s = run(c, d.path.string());
  ASSERT_TRUE(s.evaluated);
  EXPECT_EQ(s.eval.episodes, 6);
  EXPECT_EQ(s.eval.targets_per_episode, 5);
  EXPECT_EQ(s.eval.arrivals + s.eval.collisions + s.eval.timeouts + s.eval.impassables, 6);
  EXPECT_GE(s.eval.mean_targets_collected, double(s.eval.arrivals) * 5 / 6 - 1e-9)
      << "a successful tour collects all 5";
  EXPECT_LE(s.eval.mean_targets_collected, 5.0);
  const std::string json = read_file(d / "eval.json");
  EXPECT_TRUE(contains(json, "\"targets_per_episode\": 5")) << json;
  EXPECT_TRUE(contains(json, "\"impassable_rate\"")) << json;
}

// With learning rates 0 the weights never change: whatever the learning arithmetic does, the
// env state, the random streams, the replay memory, the counters, the schedule and both logs
// must come back exactly after a resume.
TEST(CheckpointResume, FrozenPpoResumesExactly) {
  const std::vector<std::string> o = {"ppo.lr_actor=0", "ppo.lr_critic=0", "ppo.learned_std=false",
                                      "ppo.var_decay_after=0", "ppo.var_decay=0.99"};
  expect_resume_exact(ppo_config(1024, o), ppo_config(512, o), 1024, "ppo_frozen", true);
}

TEST(CheckpointResume, FrozenDdpgResumesExactly) {
  for (const std::string every : {"16", "0"}) {
    SCOPED_TRACE("update_every " + every);
    const std::vector<std::string> o = {"ddpg.lr_actor=0",       "ddpg.lr_critic=0",
                                        "ddpg.noise=ou",         "ddpg.update_every=" + every,
                                        "ddpg.noise_decay=0.99", "ddpg.learning_starts=64",
                                        "ddpg.random_steps=64"};
    expect_resume_exact(ddpg_config(2048, o), ddpg_config(1000, o), 2048, "ddpg_frozen_" + every,
                        true);
  }
}

TEST(CheckpointResume, UpdatesLogWindowSurvivesResume) {
  // The updates.csv row in progress (loss sums, episode window, steps and time of the last
  // row) is part of the checkpoint: with train.log_every = 3 and a checkpoint between rows, the
  // resumed run must write the same rows as the uninterrupted one. Learning rates 0 isolate
  // this from the learning arithmetic.
  const std::vector<std::string> o = {"train.log_every=3", "ppo.lr_actor=0", "ppo.lr_critic=0"};
  expect_resume_exact(ppo_config(1024, o), ppo_config(512, o), 1024, "ppo_log3", true);
}

// ---- (d) bad checkpoints
// -----------------------------------------------------------------------------

TEST(CheckpointErrors, CorruptedTruncatedMissingAndForeign) {
  const std::string& ref = reference_run();
  ASSERT_EQ(load_error(ref), "(no error)");
  TempDir base("errors");
  int case_no = 0;
  auto fresh = [&] {
    const std::string dir = base / ("case" + std::to_string(case_no++));
    fs::copy(ref, dir, fs::copy_options::recursive);
    return dir;
  };
  {  // a flipped byte in the state file
    const std::string dir = fresh();
    const std::string p = state_path(dir);
    std::string bytes = read_file(p);
    bytes[bytes.size() / 2] ^= 0x01;
    write_file(p, bytes);
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "checksum")) << e;
    EXPECT_TRUE(contains(e, fs::path(p).filename().string())) << e;
    EXPECT_THROW(train(ppo_config(512), quiet_options(dir, true)), CheckpointError);
  }
  {  // truncated state file
    const std::string dir = fresh();
    const std::string p = state_path(dir);
    const std::string bytes = read_file(p);
    write_file(p, bytes.substr(0, bytes.size() - 100));
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "checksum")) << e;
    // ... and with the manifest's checksum fixed up, the reader itself rejects it.
    set_json_field(dir, "sha256", sha256_file_hex(p));
    const std::string e2 = load_error(dir);
    EXPECT_NE(e2, "(no error)");
    EXPECT_TRUE(contains(e2, fs::path(p).filename().string())) << e2;
  }
  {  // missing manifest
    const std::string dir = fresh();
    fs::remove(fs::path(dir) / "checkpoint" / "checkpoint.json");
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "checkpoint.json")) << e;
  }
  {  // not a run folder at all
    const std::string e = load_error(base / "nowhere");
    EXPECT_TRUE(contains(e, "checkpoint.json")) << e;
  }
  {  // wrong version
    const std::string dir = fresh();
    set_json_field(dir, "version", "2", false);
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "version 2")) << e;
  }
  {  // wrong format tag
    const std::string dir = fresh();
    set_json_field(dir, "format", "something-else");
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "not a batchnav checkpoint")) << e;
  }
  {  // manifest naming a missing state file
    const std::string dir = fresh();
    fs::remove(state_path(dir));
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "missing")) << e;
  }
  {  // config edited without updating its checksum
    const std::string dir = fresh();
    const std::string cp = dir + "/checkpoint/config.yaml";
    write_file(cp, read_file(cp) + "\n");
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "config.yaml")) << e;
    EXPECT_TRUE(contains(e, "checksum")) << e;
  }
  {  // garbage manifest
    const std::string dir = fresh();
    write_file(dir + "/checkpoint/checkpoint.json", "{ not json ::: [");
    EXPECT_NE(load_error(dir), "(no error)");
  }
  {  // a manifest without the sha256 field
    const std::string dir = fresh();
    const std::string jp = dir + "/checkpoint/checkpoint.json";
    std::string j = read_file(jp);
    const size_t a = j.find("\"sha256\"");
    ASSERT_NE(a, std::string::npos);
    j.replace(a, 8, "\"sha255\"");
    write_file(jp, j);
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "sha256")) << e;
  }
  {  // a state file of another architecture (checksums consistent): refused, naming the tensor
    const std::string dir = fresh();
    TempDir other("other_arch");
    run(ppo_config(256, {"ppo.hidden=8,8"}), other.path.string());
    const std::string p = state_path(dir);
    fs::copy_file(state_path(other.path.string()), p, fs::copy_options::overwrite_existing);
    set_json_field(dir, "sha256", sha256_file_hex(p));
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "actor.layer0.weight")) << e;
  }
}

// ---- (e) threads
// -------------------------------------------------------------------------------------

TEST(TrainerDeterminism, SameSeedSameCheckpointForOneTwoAndThreeThreads) {
  // Batches of several chunks, so that the learners' gradients run on several threads too:
  // PPO 512 x 4 = 2048 samples (4 chunks of 512), DDPG minibatches of 256 (4 chunks of 64),
  // MDDPG 512 (8 chunks; each of its 4 actors' shares 2). The checkpoint (weights, Adam
  // moments, replay, env state) must be the same bytes for 1, 2 and 3 threads.
  const std::vector<std::string> ppo = {"run.n_envs=512", "ppo.steps_per_env=4"};
  const std::vector<std::string> ddpg = {"run.n_envs=512",           "ddpg.update_every=512",
                                         "ddpg.learning_starts=512", "ddpg.random_steps=512",
                                         "ddpg.batch=256",           "ddpg.buffer=4096"};
  struct Case {
    std::string name;
    std::function<RunConfig(const std::string&)> config;
  };
  auto with = [](std::vector<std::string> base, std::vector<std::string> more) {
    base.insert(base.end(), more.begin(), more.end());
    return base;
  };
  const std::vector<Case> cases = {
      {"ppo_mlp", [&](const std::string& t) { return ppo_config(4096, with(ppo, {t})); }},
      {"ppo_residual",
       [&](const std::string& t) {
         return ppo_config(4096, with(ppo, {t, "ppo.network=residual", "ppo.hidden=16"}));
       }},
      {"ddpg", [&](const std::string& t) { return ddpg_config(4096, with(ddpg, {t})); }},
      {"mddpg", [&](const std::string& t) {
         return resolve_run_config(
             "cleaning_park_mddpg", "",
             {"train.steps=1536", "ddpg.actor_hidden=16", "ddpg.critic_hidden=16,16",
              "run.n_envs=8", "ddpg.buffer=1200", "ddpg.batch=512", "ddpg.update_every=256",
              "ddpg.updates_per_round=2", "ddpg.learning_starts=512", "ddpg.random_steps=512",
              "env.max_steps=60", "train.select_every=0", "train.eval_episodes=0",
              "train.log_every=1", "train.progress_s=0", t});
       }}};
  for (const Case& k : cases) {
    SCOPED_TRACE(k.name);
    TempDir d1(k.name + "1"), d2(k.name + "2"), d3(k.name + "3");
    run(k.config("run.threads=1"), d1.path.string());
    run(k.config("run.threads=2"), d2.path.string());
    run(k.config("run.threads=3"), d3.path.string());
    set_thread_budget(1);
    expect_same_state(state_path(d1.path.string()), state_path(d2.path.string()));
    expect_same_state(state_path(d1.path.string()), state_path(d3.path.string()));
    EXPECT_EQ(read_file(d1 / "episodes.csv"), read_file(d2 / "episodes.csv"));
    EXPECT_EQ(updates_rows(d1.path.string()), updates_rows(d2.path.string()));
    EXPECT_EQ(updates_rows(d1.path.string()), updates_rows(d3.path.string()));
    EXPECT_GT(updates_rows(d1.path.string()).size(), 2u) << "the learner hardly updated";
  }
  // Another seed gives other weights.
  TempDir d1("t1"), d3("seed");
  run(ppo_config(4096, with(ppo, {"run.threads=1"})), d1.path.string());
  run(ppo_config(4096, with(ppo, {"run.threads=1", "run.seed=1"})), d3.path.string());
  const TensorFile a = load_safetensors(state_path(d1.path.string()));
  const TensorFile b = load_safetensors(state_path(d3.path.string()));
  EXPECT_NE(a.at("actor.layer0.weight").data, b.at("actor.layer0.weight").data);
}

TEST(TrainerDeterminism, FrozenLearnersGiveTheSameRunForOneAndTwoThreads) {
  // Weights never change: env steps, actions, noise, replay, logs and losses must not depend
  // on the thread count.
  TempDir p1("p1"), p2("p2"), q1("q1"), q2("q2");
  const std::vector<std::string> po = {"run.n_envs=512", "ppo.steps_per_env=4", "ppo.lr_actor=0",
                                       "ppo.lr_critic=0"};
  auto pw = [&](const std::string& t) {
    std::vector<std::string> x = po;
    x.push_back(t);
    return ppo_config(4096, x);
  };
  run(pw("run.threads=1"), p1.path.string());
  run(pw("run.threads=2"), p2.path.string());
  set_thread_budget(1);
  expect_same_state(state_path(p1.path.string()), state_path(p2.path.string()), true);
  EXPECT_EQ(read_file(p1 / "episodes.csv"), read_file(p2 / "episodes.csv"));
  EXPECT_EQ(updates_rows(p1.path.string()), updates_rows(p2.path.string()));
  const std::vector<std::string> qo = {"run.n_envs=512",           "ddpg.update_every=512",
                                       "ddpg.learning_starts=512", "ddpg.random_steps=512",
                                       "ddpg.lr_actor=0",          "ddpg.lr_critic=0"};
  auto qw = [&](const std::string& t) {
    std::vector<std::string> x = qo;
    x.push_back(t);
    return ddpg_config(4096, x);
  };
  run(qw("run.threads=1"), q1.path.string());
  run(qw("run.threads=2"), q2.path.string());
  set_thread_budget(1);
  expect_same_state(state_path(q1.path.string()), state_path(q2.path.string()), true);
  EXPECT_EQ(read_file(q1 / "episodes.csv"), read_file(q2 / "episodes.csv"));
  EXPECT_EQ(updates_rows(q1.path.string()), updates_rows(q2.path.string()));
}

// ---- (f) learning smoke test
// -------------------------------------------------------------------------

TEST(TrainerLearning, PpoReachesTargetsInTheEmptyRoom) {
  // 32768 steps already reach 1.0 for seeds 0-3 (measured); the sanitized build uses that.
  const int64_t steps = tst::sanitized() ? 32768 : 98304;
  TempDir d("learn");
  const RunConfig c = resolve_run_config(
      "tb3_4x4_simple_ppo_mlp_fast", "",
      {"train.steps=" + std::to_string(steps), "ppo.hidden=64,64", "run.n_envs=32",
       "ppo.steps_per_env=64", "train.eval_episodes=0", "train.progress_s=0"});
  const int episodes = 200;
  const uint64_t eval_seed = 777;
  const int obs = obs_dim_of(c);
  // Baselines: the untrained policy of this config, and uniformly random actions.
  std::unique_ptr<Agent> untrained = make_agent(c, obs);
  const EvalResult e0 = evaluate(*untrained, c.env, episodes, eval_seed);
  RandomAgent rnd;
  const EvalResult er = evaluate(rnd, c.env, episodes, eval_seed);

  const auto t0 = std::chrono::steady_clock::now();
  run(c, d.path.string());
  const double train_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  LoadedCheckpoint lc = load_checkpoint(d.path.string());
  const EvalResult et = evaluate(*lc.agent, lc.config.env, episodes, eval_seed);
  std::cout << "[ learning ] tb3_4x4_simple, PPO mlp 64-64, " << steps << " env steps in "
            << train_s << " s: success " << et.success_rate << " (collision " << et.collision_rate
            << ", mean steps " << et.mean_steps << ", eval arrival radius " << et.arrival_radius_m
            << " m); untrained " << e0.success_rate << "; random actions " << er.success_rate
            << "\n";
  RecordProperty("env_steps", std::to_string(steps));
  RecordProperty("train_s", std::to_string(train_s));
  RecordProperty("success_trained", std::to_string(et.success_rate));
  RecordProperty("success_untrained", std::to_string(e0.success_rate));
  RecordProperty("success_random", std::to_string(er.success_rate));
  EXPECT_EQ(et.episodes, episodes);
  EXPECT_EQ(et.arrivals + et.collisions + et.timeouts, episodes);
  const double baseline = std::max(e0.success_rate, er.success_rate);
  EXPECT_GE(et.success_rate, 0.5);
  EXPECT_GT(et.success_rate, baseline + 0.3);
}

// The reference proposed-PPO presets: the final code's variance schedule (spec 5.1) and
// NAV-early's, otherwise the same run.
TEST(TrainPresets, ProposedPpoFinalAndNavEarlySchedules) {
  for (const std::string world : {"tb3_8x8_simple", "tb3_8x8_complex"}) {
    const RunConfig f = resolve_run_config(world + "_ppo_res", "", {});
    const RunConfig e = resolve_run_config(world + "_ppo_res_early", "", {});
    for (const RunConfig* c : {&f, &e}) {
      EXPECT_EQ(c->env.world, world);
      EXPECT_EQ(c->env.n_envs, 1);
      EXPECT_EQ(c->train.ppo.network, "residual");
      EXPECT_EQ(c->train.ppo.steps_per_env, 8000);
      EXPECT_EQ(c->train.ppo.epochs, 50);
      EXPECT_FLOAT_EQ(c->train.ppo.lr_actor, 3e-4f);
      EXPECT_FALSE(c->train.ppo.learned_std);
      EXPECT_FLOAT_EQ(c->train.ppo.var_min, 0.1f);
    }
    EXPECT_FLOAT_EQ(f.train.ppo.var_init, 0.8f);
    EXPECT_FLOAT_EQ(f.train.ppo.var_decay, 0.995f);
    EXPECT_EQ(f.train.ppo.var_decay_every, 0) << "per segment end";
    EXPECT_EQ(f.train.ppo.var_decay_after, 50000);
    EXPECT_FLOAT_EQ(e.train.ppo.var_init, 0.5f);
    EXPECT_FLOAT_EQ(e.train.ppo.var_decay, 0.95f);
    EXPECT_EQ(e.train.ppo.var_decay_every, 50);
    EXPECT_EQ(e.train.ppo.var_decay_after, 30000);
  }
}
