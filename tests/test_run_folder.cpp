// Run folders under faults (learners/trainer.hpp, core/folder_lock.hpp, core/stop_signal.hpp):
// a second writer is refused with the holder's PID; SIGINT stops a run with a checkpoint from
// which --resume reaches the uninterrupted run's state; a second signal ends it at once and the
// folder then says it stopped before its first checkpoint; a run whose files cannot be written
// (a per-process file size limit standing in for a full disk) fails and leaves its checkpoint
// whole; a folder that is not a run is left alone unless forced, and the --config file is never
// written; stale temporaries go on resume; --threads applies on resume; a NaN loss stops the run
// and keeps its checkpoint; a manifest whose counters are not its state's is refused.
//
// The child processes are this test program re-executed (BATCHNAV_RUN_FOLDER_CHILD), so that a
// signal or a limit hits a whole process as it would hit `batchnav train`.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/folder_lock.hpp"
#include "core/parallel.hpp"
#include "core/stop_signal.hpp"
#include "learners/safetensors.hpp"
#include "learners/trainer.hpp"
#include "test_helpers.hpp"
#include "train_helpers.hpp"

extern char** environ;

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

using tst::contains;
using tst::quiet_options;
using tst::read_file;

// 20 PPO updates of 128 env steps, every one logged, checkpoints only at the end (or on a stop).
RunConfig rf_config(std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {
      "train.steps=2560",      "ppo.hidden=16,16",   "run.n_envs=8",         "ppo.steps_per_env=16",
      "train.eval_episodes=4", "train.progress_s=0", "train.checkpoint_s=0", "train.log_every=1"};
  o.insert(o.end(), extra.begin(), extra.end());
  return resolve_run_config("tb3_4x4_simple_ppo_mlp_fast", "", o);
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// A child: BATCHNAV_RUN_FOLDER_CHILD=<dir>,<resume 0|1>,<block 0|1>. It trains rf_config() in
// <dir> with the CLI's signal handling; with block, its first report waits for the file
// <dir>.go (so that the parent can act while the child holds the folder, mid-run). It exits
// with 128 + the signal that stopped it, 0 when done, 3 on an error (printed).
class RunFolderChild : public ::testing::Environment {
 public:
  void SetUp() override {
    const char* e = std::getenv("BATCHNAV_RUN_FOLDER_CHILD");
    if (!e) return;
    std::stringstream ss(e);
    std::string dir, resume, block;
    std::getline(ss, dir, ','), std::getline(ss, resume, ','), std::getline(ss, block, ',');
    try {
      StopSignals signals;
      TrainOptions o = quiet_options(dir, resume == "1");
      o.stop_on_signals = true;
      bool waited = false;
      if (block == "1")
        o.on_report = [&](const TrainReport&) {
          if (!waited) std::ofstream(dir + ".ready") << "ready\n";
          for (int i = 0; !waited && i < 120000 && !fs::exists(dir + ".go"); ++i)
            std::this_thread::sleep_for(std::chrono::milliseconds(1));
          waited = true;
          return true;
        };
      const TrainSummary s = train(rf_config(), o);
      std::_Exit(s.signal ? 128 + s.signal : 0);
    } catch (const std::exception& ex) {
      std::fprintf(stderr, "run-folder child: %s\n", ex.what());
      std::_Exit(3);
    }
  }
};
[[maybe_unused]] ::testing::Environment* const kChild =
    ::testing::AddGlobalTestEnvironment(new RunFolderChild);

// Starts a child (above) and returns its pid; `file_limit` > 0 sets RLIMIT_FSIZE (bytes) in it,
// with SIGXFSZ ignored so that a write past it fails with EFBIG, as on a full disk.
pid_t start_child(const std::string& dir, bool resume, bool block, long file_limit = 0) {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "BATCHNAV_RUN_FOLDER_CHILD", 25) != 0) env.push_back(*e);
  env.push_back("BATCHNAV_RUN_FOLDER_CHILD=" + dir + "," + (resume ? "1" : "0") + "," +
                (block ? "1" : "0"));
  std::vector<char*> envp;
  for (std::string& s : env) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::string a0 = "batchnav_tests", a1 = "--gtest_filter=RunFolder.*";
  char* argv[] = {a0.data(), a1.data(), nullptr};
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) ::dup2(null, 1);
    if (file_limit > 0) {
      ::signal(SIGXFSZ, SIG_IGN);
      const rlimit lim{rlim_t(file_limit), rlim_t(file_limit)};
      ::setrlimit(RLIMIT_FSIZE, &lim);
    }
    ::execve("/proc/self/exe", argv, envp.data());
    std::_Exit(127);
  }
  return pid;
}

// Kills the child when the test leaves its scope early (a failed ASSERT).
struct ChildGuard {
  pid_t pid;
  ~ChildGuard() {
    if (pid > 0 && ::waitpid(pid, nullptr, WNOHANG) == 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

// Whether `sig` is pending for process `pid` (not yet taken by its handler).
bool signal_pending(pid_t pid, int sig) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("SigPnd:", 0) == 0 || line.rfind("ShdPnd:", 0) == 0)
      if ((std::stoull(line.substr(7), nullptr, 16) >> (sig - 1)) & 1) return true;
  return false;
}

int wait_child(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

// Waits until the blocked child sits in its first report (holding the folder, mid-run). False
// after a minute.
bool wait_for_first_row(const std::string& dir) {
  for (int i = 0; i < 6000; ++i) {
    if (fs::exists(dir + ".ready")) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

// What must agree between an interrupted-and-resumed run and an uninterrupted one: the logs
// (updates.csv without its wall-clock columns), eval.json (without the folder's name) and the
// final state file (every tensor and metadata value but the wall clock's).
struct Outcome {
  std::string episodes, updates, eval;
  std::vector<NamedTensor> tensors;
  std::map<std::string, std::string> metadata;
};

Outcome outcome_of(const std::string& dir) {
  Outcome o;
  o.episodes = read_file(dir + "/episodes.csv");
  std::stringstream in(read_file(dir + "/updates.csv"));
  for (std::string line; std::getline(in, line);) {
    std::stringstream ls(line);
    int k = 0;
    for (std::string x; std::getline(ls, x, ','); ++k)
      if (k != 2 && k != 3) o.updates += x + ",";
    o.updates += "\n";
  }
  nlohmann::json j = nlohmann::json::parse(read_file(dir + "/eval.json"));
  j.erase("checkpoint");
  o.eval = j.dump();
  const auto m = nlohmann::json::parse(read_file(dir + "/checkpoint/checkpoint.json"));
  TensorFile f = load_safetensors(dir + "/checkpoint/" + m["state"].get<std::string>());
  o.tensors = f.tensors;
  o.metadata = f.metadata;
  o.metadata.erase("trainer.elapsed_s");
  o.metadata.erase("trainer.row_time");
  return o;
}

void expect_same(const Outcome& a, const Outcome& b) {
  EXPECT_EQ(a.episodes, b.episodes);
  EXPECT_EQ(a.updates, b.updates);
  EXPECT_EQ(a.eval, b.eval);
  EXPECT_EQ(a.metadata, b.metadata);
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (size_t k = 0; k < a.tensors.size(); ++k) {
    EXPECT_EQ(a.tensors[k].name, b.tensors[k].name);
    EXPECT_EQ(a.tensors[k].shape, b.tensors[k].shape);
    const auto& x = a.tensors[k].data;
    const auto& y = b.tensors[k].data;
    EXPECT_TRUE(x.size() == y.size() && std::equal(x.begin(), x.end(), y.begin(),
                                                   [](float u, float v) {
                                                     return std::bit_cast<uint32_t>(u) ==
                                                            std::bit_cast<uint32_t>(v);
                                                   }))
        << "tensor " << a.tensors[k].name;
  }
}

// Trains rf_config() into `dir` until `rows` updates.csv rows are written; the stopped run
// leaves its checkpoint there.
void train_for_rows(const std::string& dir, int rows) {
  TrainOptions o = quiet_options(dir, false);
  int seen = 0;
  o.on_report = [&](const TrainReport&) { return ++seen < rows; };
  train(rf_config(), o);
}

const Outcome& uninterrupted() {
  static tst::TempDir d("batchnav_rf_ref");
  static const Outcome o = [] {
    train(rf_config(), quiet_options(d / "run", false));
    return outcome_of(d / "run");
  }();
  return o;
}

}  // namespace

TEST(RunFolder, ASecondWriterIsRefusedWithTheHoldersPid) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  const pid_t child = start_child(dir, false, true);
  ChildGuard guard{child};
  ASSERT_TRUE(wait_for_first_row(dir)) << "the child did not start";
  const std::string pid = std::to_string(child);
  struct stat before_config, before_log, after_config, after_log;
  ASSERT_EQ(::stat((dir + "/config.yaml").c_str(), &before_config), 0);
  ASSERT_EQ(::stat((dir + "/episodes.csv").c_str(), &before_log), 0);
  const std::string config_text = read_file(dir + "/config.yaml");
  const std::string fresh = error_of([&] { Trainer t(rf_config(), quiet_options(dir, false)); });
  EXPECT_TRUE(contains(fresh, "in use by process " + pid + " (a training run)")) << fresh;
  const std::string resume = error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
  EXPECT_TRUE(contains(resume, "in use by process " + pid)) << resume;
  // The second writer touched nothing: the same files (inodes), the same config text.
  ASSERT_EQ(::stat((dir + "/config.yaml").c_str(), &after_config), 0);
  ASSERT_EQ(::stat((dir + "/episodes.csv").c_str(), &after_log), 0);
  EXPECT_EQ(before_config.st_ino, after_config.st_ino);
  EXPECT_EQ(before_log.st_ino, after_log.st_ino);
  EXPECT_EQ(read_file(dir + "/config.yaml"), config_text);
  ::kill(child, SIGKILL);
  wait_child(child);
  // The holder gone, the folder is free again (it stopped before its first checkpoint).
  const std::string after = error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
  EXPECT_TRUE(contains(after, "stopped before its first checkpoint")) << after;
  EXPECT_TRUE(contains(after, "batchnav train --config " + dir + "/config.yaml --out " + dir))
      << after;
}

TEST(RunFolder, SigintStopsWithACheckpointAndResumeReachesTheUninterruptedRun) {
  for (const int sig : {SIGINT, SIGTERM}) {
    tst::TempDir d("batchnav_rf");
    const std::string dir = d / "run";
    const pid_t child = start_child(dir, false, true);
    ChildGuard guard{child};
    ASSERT_TRUE(wait_for_first_row(dir));
    ::kill(child, sig);                    // while the child waits in its first report
    std::ofstream(dir + ".go") << "go\n";  // then it goes on, sees the signal, stops
    const int status = wait_child(child);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 128 + sig)
        << StopSignals::name(sig) << ": status " << status;
    ASSERT_TRUE(has_checkpoint(dir));
    const auto m = nlohmann::json::parse(read_file(dir + "/checkpoint/checkpoint.json"));
    EXPECT_LT(m["env_steps"].get<int64_t>(), rf_config().train.steps);
    EXPECT_FALSE(fs::exists(dir + "/eval.json")) << "a stopped run is not evaluated";
    fs::remove(dir + ".go"), fs::remove(dir + ".ready");
    const TrainSummary s = train(RunConfig{}, quiet_options(dir, true));
    EXPECT_TRUE(s.evaluated);
    expect_same(outcome_of(dir), uninterrupted());
  }
}

TEST(RunFolder, ASecondSignalEndsTheRunAtOnce) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  const pid_t child = start_child(dir, false, true);
  ChildGuard guard{child};
  ASSERT_TRUE(wait_for_first_row(dir));
  ::kill(child, SIGTERM);
  // The second once the first has been taken (two pending ones would count as one).
  for (int i = 0; i < 1000 && signal_pending(child, SIGTERM); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ::kill(child, SIGTERM);  // the child still waits in its report: this one ends it
  const int status = wait_child(child);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << "status " << status;
  EXPECT_FALSE(has_checkpoint(dir));
  // It stopped before its first checkpoint: the folder says so, and starting it again as the
  // message says works (the config in the folder is the --config file, left as it is).
  const std::string msg = error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
  EXPECT_TRUE(contains(msg, "stopped before its first checkpoint")) << msg;
  fs::remove(dir + ".ready");
  const std::string config = dir + "/config.yaml", before = read_file(config);
  TrainOptions again = quiet_options(dir, false);
  again.config_file = config;
  train(resolve_run_config("", config, {}), again);
  EXPECT_EQ(read_file(config), before);
  expect_same(outcome_of(dir), uninterrupted());
}

TEST(RunFolder, AFullDiskFailsTheRunAndLeavesItsCheckpointWhole) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  // A checkpoint after 5 updates (a report stops the run there).
  train_for_rows(dir, 5);
  ASSERT_TRUE(has_checkpoint(dir));
  const std::string manifest = read_file(dir + "/checkpoint/checkpoint.json");
  const auto m = nlohmann::json::parse(manifest);
  const std::string state = dir + "/checkpoint/" + m["state"].get<std::string>();
  const long state_size = long(fs::file_size(state));
  // The resumed run cannot write a file as large as the state: its final checkpoint fails
  // (or a log before it), with the error on stderr and exit status 3.
  const int status = wait_child(start_child(dir, true, false, state_size / 2));
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 3) << "status " << status;
  EXPECT_EQ(read_file(dir + "/checkpoint/checkpoint.json"), manifest);
  EXPECT_NO_THROW(read_checkpoint(dir));
  // With room again, the run resumes from that checkpoint to the uninterrupted run's end.
  train(RunConfig{}, quiet_options(dir, true));
  expect_same(outcome_of(dir), uninterrupted());
}

TEST(RunFolder, AFolderThatIsNotARunIsLeftAloneUnlessForced) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "mine";
  fs::create_directories(dir);
  std::ofstream(dir + "/notes.txt") << "my notes\n";
  std::ofstream(dir + "/eval.json") << "{\"mine\": true}\n";
  const std::string msg = error_of([&] { Trainer t(rf_config(), quiet_options(dir, false)); });
  EXPECT_TRUE(contains(msg, "is not empty and holds no batchnav run")) << msg;
  EXPECT_TRUE(contains(msg, "--force")) << msg;
  EXPECT_EQ(read_file(dir + "/eval.json"), "{\"mine\": true}\n");
  EXPECT_FALSE(fs::exists(dir + "/" + FolderLock::kFileName)) << "nothing written there";
  EXPECT_FALSE(fs::exists(dir + "/config.yaml"));
  // A file, not a folder.
  const std::string file_msg =
      error_of([&] { Trainer t(rf_config(), quiet_options(dir + "/notes.txt", false)); });
  EXPECT_TRUE(contains(file_msg, "is not a folder")) << file_msg;
  // Forced: the run starts there; the user's other files stay.
  TrainOptions forced = quiet_options(dir, false);
  forced.force = true;
  train(rf_config(), forced);
  EXPECT_TRUE(has_checkpoint(dir));
  EXPECT_EQ(read_file(dir + "/notes.txt"), "my notes\n");
  // Now it holds a run: a fresh start there is refused even forced.
  const std::string again = error_of([&] { Trainer t(rf_config(), forced); });
  EXPECT_TRUE(contains(again, "already holds a run: continue it with --resume")) << again;
}

TEST(RunFolder, TheConfigFileIsNeverWritten) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  fs::create_directories(dir);
  // The config file is the folder's config.yaml, with a comment the resolved text lacks.
  const std::string config = dir + "/config.yaml";
  RunConfig c = rf_config();
  const std::string text = bind_run_config(c).to_yaml() + "# my note\n";
  std::ofstream(config) << text;
  TrainOptions o = quiet_options(dir, false);
  o.force = true, o.config_file = config;
  const std::string msg = error_of([&] { train(resolve_run_config("", config, {}), o); });
  EXPECT_TRUE(contains(msg, "the --config file " + config)) << msg;
  EXPECT_EQ(read_file(config), text);
  // Nor as another file of the run (here a file under its checkpoint folder).
  tst::TempDir e("batchnav_rf");
  fs::create_directories(e / "run/checkpoint");
  const std::string inner = e / "run/checkpoint/config.yaml";
  std::ofstream(inner) << bind_run_config(c).to_yaml();
  TrainOptions p = quiet_options(e / "run", false);
  p.force = true, p.config_file = inner;
  const std::string msg2 = error_of([&] { train(resolve_run_config("", inner, {}), p); });
  EXPECT_TRUE(contains(msg2, "which the run writes")) << msg2;
}

TEST(RunFolder, ResumeRemovesStaleTemporariesAndAppliesThreads) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  train_for_rows(dir, 3);
  // What writers killed mid-write leave (a pid that no longer runs), and a user's file.
  const pid_t gone = ::fork();
  if (gone == 0) std::_Exit(0);
  ::waitpid(gone, nullptr, 0);
  const std::string dead = std::to_string(gone);
  const std::vector<std::string> stale = {
      dir + "/episodes.csv.tmp." + dead + ".1",
      dir + "/checkpoint/checkpoint.json.tmp." + dead + ".7",
      dir + "/checkpoint/state-000000000384.safetensors.tmp." + dead + ".2"};
  for (const std::string& f : stale) std::ofstream(f) << "partial";
  std::ofstream(dir + "/results.tmp.2024.csv") << "mine";
  TrainOptions o = quiet_options(dir, true);
  o.threads = 2;
  {
    tst::BudgetGuard back_to_one(1);
    Trainer t(RunConfig{}, o);
    EXPECT_EQ(t.config().env.threads, 2);
    EXPECT_EQ(thread_budget(), 2);
    t.run();
  }
  for (const std::string& f : stale) EXPECT_FALSE(fs::exists(f)) << f;
  EXPECT_TRUE(fs::exists(dir + "/results.tmp.2024.csv"));
  expect_same(outcome_of(dir), uninterrupted());  // the thread count changes nothing
}

TEST(RunFolder, ANonFiniteLossStopsTheRunAndKeepsItsCheckpoint) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  // Learning rates of 10 make the first updates diverge; a checkpoint every update.
  const RunConfig c =
      rf_config({"ppo.lr_actor=10", "ppo.lr_critic=10", "train.checkpoint_every=1"});
  std::string msg;
  try {
    train(c, quiet_options(dir, false));
  } catch (const NonFiniteError& e) {
    msg = e.what();
  }
  ASSERT_FALSE(msg.empty()) << "no NaN: the test needs a diverging config";
  EXPECT_TRUE(contains(msg, "update ")) << msg;
  EXPECT_TRUE(contains(msg, "NaN") || contains(msg, "infinite")) << msg;
  EXPECT_TRUE(contains(msg, "train.on_nonfinite=continue")) << msg;
  if (has_checkpoint(dir)) {
    EXPECT_TRUE(contains(msg, "last good checkpoint")) << msg;
    EXPECT_NO_THROW(read_checkpoint(dir));  // loadable: every tensor finite
  }
  // train.on_nonfinite=continue goes on past that update (a state with a non-finite
  // parameter is still never written: such a run then fails at its checkpoint instead).
  const int64_t stopped_at = std::stoll(msg.substr(msg.find("update ") + 7));
  tst::TempDir e("batchnav_rf");
  RunConfig go_on = c;
  go_on.train.on_nonfinite = "continue";
  TrainOptions o = quiet_options(e / "run", false);
  int64_t last = 0;
  o.on_report = [&](const TrainReport& r) {
    last = r.updates;
    return true;
  };
  std::string err;
  try {
    train(go_on, o);
  } catch (const NonFiniteError& x) {
    err = x.what();
  }
  EXPECT_GT(last, stopped_at) << "continue stopped at the same update";
  EXPECT_TRUE(err.empty() || contains(err, "cannot write a checkpoint")) << err;
  if (err.empty()) {
    EXPECT_NO_THROW(read_checkpoint(e / "run"));
  }
}

TEST(RunFolder, AFolderThatIsNotARunGetsNoLockFileFromResumeOrEval) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "exp";
  fs::create_directories(dir);
  std::ofstream(dir + "/config.yaml") << "world: tb3_4x4_simple\n";
  const std::string msg = error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
  EXPECT_TRUE(contains(msg, "no checkpoint here")) << msg;
  EXPECT_FALSE(fs::exists(dir + "/" + FolderLock::kFileName));
  // So it still counts as a foreign folder: a fresh run there needs --force.
  const std::string fresh = error_of([&] { Trainer t(rf_config(), quiet_options(dir, false)); });
  EXPECT_TRUE(contains(fresh, "holds no batchnav run")) << fresh;
  EXPECT_EQ(read_file(dir + "/config.yaml"), "world: tb3_4x4_simple\n");
}

TEST(RunFolder, AManifestWhoseCountersAreNotItsStatesIsRefused) {
  tst::TempDir d("batchnav_rf");
  const std::string dir = d / "run";
  train_for_rows(dir, 3);
  for (const char* field : {"env_steps", "updates"}) {
    const std::string path = dir + "/checkpoint/checkpoint.json";
    const std::string good = read_file(path);
    auto m = nlohmann::json::parse(good);
    m[field] = m[field].get<int64_t>() + 128;
    std::ofstream(path, std::ios::trunc) << m.dump(2);
    const std::string msg = error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
    EXPECT_TRUE(contains(msg, "the manifest is not this state's")) << field << ": " << msg;
    const std::string eval = error_of([&] { load_checkpoint(dir); });
    EXPECT_TRUE(contains(eval, "the manifest is not this state's")) << field << ": " << eval;
    std::ofstream(path, std::ios::trunc) << good;
  }
  EXPECT_NO_THROW(load_checkpoint(dir));
}
