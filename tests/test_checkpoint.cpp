// learners/checkpoint.hpp: a checkpoint file a manifest names is never written again (a second
// save of the same step gets a new name, resuming a finished run rewrites nothing), the files of
// interrupted writes go at the next save; loading refuses, with a message naming the value,
// transposed or reshaped weights, non-finite floats, integers out of their range (Adam's step,
// the DDPG schedule's due rounds), replay positions a ring cannot have, env-state values used
// as indices, inconsistent counters and file names outside the folder; and training runs
// SIGKILLed at random moments and at chosen points inside checkpoint writes, then resumed,
// end in the state of an uninterrupted run every time.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "learners/checkpoint.hpp"
#include "learners/safetensors.hpp"
#include "learners/trainer.hpp"
#include "test_helpers.hpp"
#include "train_helpers.hpp"

extern char** environ;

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

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) {
    path = fs::temp_directory_path() / ("batchnav_ckpt_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string operator/(const std::string& sub) const { return (path / sub).string(); }
};

RunConfig park_config(int64_t steps) {
  return resolve_run_config(
      "cleaning_park_mddpg", "",
      {"train.steps=" + std::to_string(steps), "ddpg.actor_hidden=8", "ddpg.critic_hidden=8",
       "run.n_envs=8", "ddpg.buffer=400", "ddpg.batch=16", "ddpg.update_every=16",
       "ddpg.updates_per_round=1", "ddpg.learning_starts=64", "ddpg.random_steps=64",
       "env.max_steps=60", "train.select_every=0", "train.eval_episodes=0", "train.progress_s=0"});
}

nlohmann::json manifest(const std::string& dir) {
  return nlohmann::json::parse(read_file(dir + "/checkpoint/checkpoint.json"));
}
std::string named_state(const std::string& dir) {
  return dir + "/checkpoint/" + manifest(dir)["state"].get<std::string>();
}
std::vector<std::string> files_in(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

// Rewrites the checkpoint's state file through `edit` and records its checksum in the manifest,
// so that only the edited value can be what a loader refuses.
void tamper(const std::string& dir, const std::function<void(TensorFile&)>& edit) {
  const std::string p = named_state(dir);
  TensorFile f = load_safetensors(p);
  edit(f);
  save_safetensors(p, f);
  nlohmann::ordered_json j =
      nlohmann::ordered_json::parse(read_file(dir + "/checkpoint/checkpoint.json"));
  j["sha256"] = sha256_file_hex(p);
  write_file(dir + "/checkpoint/checkpoint.json", j.dump(2) + "\n");
}

NamedTensor& tensor(TensorFile& f, const std::string& name) {
  for (NamedTensor& t : f.tensors)
    if (t.name == name) return t;
  throw std::runtime_error("no tensor " + name);
}

// Element i of an env-state column of T (raw bytes packed into floats).
template <class T>
void set_env(TensorFile& f, const std::string& column, size_t i, T value) {
  NamedTensor& t = tensor(f, "env_state." + column);
  std::memcpy(reinterpret_cast<char*>(t.data.data()) + i * sizeof(T), &value, sizeof(T));
}

// Bit for bit (NaN payloads too: env-state columns are raw bytes packed into floats).
bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const CheckpointError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a CheckpointError: ") + e.what();
  }
  return "(no error)";
}
std::string resume_error(const std::string& dir) {
  return error_of([&] { Trainer t(RunConfig{}, quiet_options(dir, true)); });
}
std::string load_error(const std::string& dir) {
  return error_of([&] { load_checkpoint(dir); });
}

// Finished tiny runs, shared by the load-check tests (each case works on a copy).
const std::string& finished_run(const std::string& algo) {
  static TempDir base("finished");
  static std::map<std::string, std::string> runs;
  auto it = runs.find(algo);
  if (it != runs.end()) return it->second;
  const std::string dir = base / algo;
  const RunConfig c = algo == "ppo"    ? ppo_config(256)
                      : algo == "ddpg" ? ddpg_config(400)
                                       : park_config(256);
  run(c, dir);
  return runs[algo] = dir;
}

struct Copies {
  TempDir base{"cases"};
  int n = 0;
  std::string of(const std::string& algo) {
    const std::string dir = base / ("case" + std::to_string(n++));
    fs::copy(finished_run(algo), dir, fs::copy_options::recursive);
    return dir;
  }
};

}  // namespace

// ---- names ------------------------------------------------------------------------------

TEST(CheckpointWrite, ASecondSaveOfTheSameStepGetsANewNameAndTheOldGoes) {
  TempDir d("names");
  const RunConfig c = ppo_config(128);
  TensorFile f;
  f.tensors.push_back({"x", {2}, {1.0f, 2.0f}});
  write_checkpoint(d.path.string(), c, f, 100, 1);
  const std::string first = manifest(d.path.string())["state"];
  EXPECT_EQ(first, "state-000000000100.safetensors");
  const std::string first_bytes = read_file(d / ("checkpoint/" + first));
  f.tensors[0].data = {3.0f, 4.0f};
  write_checkpoint(d.path.string(), c, f, 100, 1);
  const nlohmann::json m = manifest(d.path.string());
  EXPECT_EQ(m["state"], "state-000000000100-1.safetensors");
  EXPECT_EQ(m["config"], "config.yaml") << "the same config text: the same file";
  EXPECT_EQ(m["sha256"], sha256_file_hex(named_state(d.path.string())));
  EXPECT_EQ(files_in(d / "checkpoint"),
            (std::vector<std::string>{"checkpoint.json", "config.yaml",
                                      "state-000000000100-1.safetensors"}));
  EXPECT_EQ(load_safetensors(named_state(d.path.string())).at("x").data,
            (std::vector<float>{3.0f, 4.0f}));
  // A changed config goes to a new file too; the old one goes after the manifest.
  RunConfig c2 = c;
  c2.train.steps = 256;
  write_checkpoint(d.path.string(), c2, f, 200, 2);
  EXPECT_EQ(manifest(d.path.string())["config"], "config-1.yaml");
  EXPECT_EQ(files_in(d / "checkpoint"),
            (std::vector<std::string>{"checkpoint.json", "config-1.yaml",
                                      "state-000000000200.safetensors"}));
  EXPECT_EQ(read_checkpoint(d.path.string()).config.train.steps, 256);
}

TEST(CheckpointWrite, LeftoversOfAnInterruptedWriteGoAtTheNextSaveOtherFilesStay) {
  TempDir d("leftovers");
  const RunConfig c = ppo_config(128);
  TensorFile f;
  f.tensors.push_back({"x", {1}, {1.0f}});
  write_checkpoint(d.path.string(), c, f, 8, 1);
  for (const std::string junk :
       {"state-000000000016.safetensors", "state-000000000016.safetensors.tmp",
        "config.yaml.tmp.999", "checkpoint.json.tmp.999", "notes.txt"})
    write_file(d / ("checkpoint/" + junk), "junk");
  write_checkpoint(d.path.string(), c, f, 16, 2);
  EXPECT_EQ(manifest(d.path.string())["state"], "state-000000000016-1.safetensors")
      << "a file of that name exists (an unfinished save): never written over";
  EXPECT_EQ(files_in(d / "checkpoint"),
            (std::vector<std::string>{"checkpoint.json", "config.yaml", "notes.txt",
                                      "state-000000000016-1.safetensors"}));
}

TEST(CheckpointWrite, ResumingAFinishedRunRewritesNothing) {
  TempDir d("finished_resume");
  const RunConfig c = ppo_config(256, {"train.checkpoint_every=1"});
  run(c, d.path.string());
  const std::string state = named_state(d.path.string());
  const std::string manifest_bytes = read_file(d / "checkpoint/checkpoint.json");
  const std::string state_bytes = read_file(state);
  struct stat before {};
  ASSERT_EQ(::stat(state.c_str(), &before), 0);
  const TrainSummary s = run(c, d.path.string(), true);
  EXPECT_EQ(s.env_steps, 256);
  struct stat after {};
  ASSERT_EQ(::stat(state.c_str(), &after), 0);
  EXPECT_EQ(after.st_ino, before.st_ino);
  EXPECT_EQ(read_file(state), state_bytes);
  EXPECT_EQ(read_file(d / "checkpoint/checkpoint.json"), manifest_bytes);
}

// ---- load checks ------------------------------------------------------------------------

TEST(CheckpointLoad, ShapesNotOnlyCounts) {
  Copies copies;
  {  // a weight stored transposed, as a y = x W layer keeps it: the same count
    const std::string dir = copies.of("ddpg");
    tamper(dir, [](TensorFile& f) {
      NamedTensor& t = tensor(f, "critic.layer0.weight");  // 16 x (obs + 2)
      const int64_t r = t.shape[0], c = t.shape[1];
      std::vector<float> tr(t.data.size());
      for (int64_t i = 0; i < r; ++i)
        for (int64_t j = 0; j < c; ++j) tr[size_t(j * r + i)] = t.data[size_t(i * c + j)];
      t.shape = {c, r};
      t.data = tr;
    });
    for (const std::string& e : {load_error(dir), resume_error(dir)}) {
      EXPECT_TRUE(contains(e, "critic.layer0.weight")) << e;
      EXPECT_TRUE(contains(e, "transposed")) << e;
    }
  }
  {  // flattened
    const std::string dir = copies.of("ppo");
    tamper(dir, [](TensorFile& f) {
      NamedTensor& t = tensor(f, "critic.layer0.weight");
      t.shape = {int64_t(t.data.size())};
    });
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, "critic.layer0.weight")) << e;
    EXPECT_TRUE(contains(e, "shape")) << e;
  }
  {  // a vector as a matrix
    const std::string dir = copies.of("ppo");
    tamper(dir, [](TensorFile& f) {
      NamedTensor& t = tensor(f, "actor.adam_m");
      t.shape = {1, int64_t(t.data.size())};
    });
    EXPECT_TRUE(contains(load_error(dir), "actor.adam_m")) << load_error(dir);
  }
}

TEST(CheckpointLoad, NonFiniteFloatsAndNegativeSecondMoments) {
  Copies copies;
  const std::vector<std::pair<std::string, std::function<void(TensorFile&)>>> cases = {
      {"critic.layer1.bias", [](TensorFile& f) { tensor(f, "critic.layer1.bias").data[0] = NAN; }},
      {"actor.adam_m", [](TensorFile& f) { tensor(f, "actor.adam_m").data[3] = INFINITY; }},
      {"critic.adam_v", [](TensorFile& f) { tensor(f, "critic.adam_v").data[1] = -1.0f; }},
      {"ppo.var", [](TensorFile& f) { f.metadata["ppo.var"] = "nan"; }},
      {"ppo.var", [](TensorFile& f) { f.metadata["ppo.var"] = "-0x1p-1"; }},
      {"log_std", [](TensorFile& f) { tensor(f, "log_std").data[0] = -INFINITY; }},
  };
  for (const auto& [what, edit] : cases) {
    const std::string dir = copies.of("ppo");
    tamper(dir, edit);
    const std::string e = load_error(dir);
    EXPECT_TRUE(contains(e, what)) << what << ": " << e;
    EXPECT_TRUE(contains(e, fs::path(named_state(dir)).filename().string())) << e;
  }
  const std::string dir = copies.of("ppo");  // the trainer's own
  tamper(dir, [](TensorFile& f) { tensor(f, "trainer.segment_return").data[2] = NAN; });
  EXPECT_TRUE(contains(resume_error(dir), "trainer.segment_return")) << resume_error(dir);
}

TEST(CheckpointLoad, IntegersOutOfTheirRangeNoSaturation) {
  Copies copies;
  struct Case {
    std::string algo, key, value;
  };
  const std::vector<Case> cases = {
      {"ppo", "actor.adam_t", "9223372036854775807"},   // INT64_MAX: ++t would overflow
      {"ppo", "actor.adam_t", "99999999999999999999"},  // past int64: strtoll saturates
      {"ppo", "critic.adam_t", "-1"},
      {"ppo", "ppo.updates", "-3"},
      {"ppo", "ppo.updates", "9223372036854775807"},  // ++ at the next update would overflow
      {"ppo", "ppo.rollout_t", "5"},
      {"ddpg", "ddpg.rounds", "9223372036854775807"},
      {"ddpg", "ddpg.gradient_steps", "9223372036854775807"},
      {"ddpg", "ddpg.env_steps", "-1"},
      {"ddpg", "ddpg.rounds_due", "1000000000"},  // resume would run 10^9 rounds
      {"ddpg", "ddpg.steps_since_round", "16"},   // update_every = 16
      {"ddpg", "ddpg.gradient_steps", "-1"},
      {"ddpg", "replay.size", "1501"},  // ddpg.buffer = 1500
      {"ppo", "trainer.episodes", "-1"},
  };
  for (const Case& c : cases) {
    const std::string dir = copies.of(c.algo);
    tamper(dir, [&](TensorFile& f) {
      ASSERT_TRUE(f.metadata.count(c.key)) << c.key;
      f.metadata[c.key] = c.value;
    });
    const std::string e = resume_error(dir);
    EXPECT_TRUE(contains(e, c.key)) << c.key << " = " << c.value << ": " << e;
    EXPECT_TRUE(contains(e, c.value) || contains(e, "range")) << e;
  }
}

TEST(CheckpointLoad, ReplayPositionsARingCannotHave) {
  Copies copies;
  {  // not yet full (400 env steps < 1500): the next slot is the size
    const std::string dir = copies.of("ddpg");
    tamper(dir, [](TensorFile& f) {
      f.metadata["replay.next"] = std::to_string(std::stoll(f.metadata["replay.size"]) - 1);
    });
    EXPECT_TRUE(contains(resume_error(dir), "replay.next")) << resume_error(dir);
  }
  {
    const std::string dir = copies.of("ddpg");
    tamper(dir, [](TensorFile& f) { tensor(f, "replay.done").data[5] = 0.5f; });
    EXPECT_TRUE(contains(load_error(dir), "replay.done")) << load_error(dir);
  }
  {  // the size says more than the tensors hold
    const std::string dir = copies.of("ddpg");
    tamper(dir, [](TensorFile& f) {
      const int64_t m = std::stoll(f.metadata["replay.size"]);
      f.metadata["replay.size"] = std::to_string(m + 1);
      f.metadata["replay.next"] = std::to_string(m + 1);
    });
    EXPECT_TRUE(contains(load_error(dir), "replay.obs")) << load_error(dir);
  }
}

TEST(CheckpointLoad, EnvStateValuesUsedAsIndices) {
  Copies copies;
  struct Case {
    std::string algo, column;
    std::function<void(TensorFile&)> edit;
  };
  const std::vector<Case> cases = {
      {"park", "'stage'", [](TensorFile& f) { set_env<int32_t>(f, "stage", 3, 5); }},  // 5 targets
      {"park", "'stage'", [](TensorFile& f) { set_env<int32_t>(f, "stage", 0, -1); }},
      {"park", "'ended_stage'", [](TensorFile& f) { set_env<int32_t>(f, "ended_stage", 2, 9); }},
      {"ppo", "'stage'", [](TensorFile& f) { set_env<int32_t>(f, "stage", 1, 1); }},  // none
      {"ppo", "'step_count'", [](TensorFile& f) { set_env<int32_t>(f, "step_count", 4, 100000); }},
      {"ppo", "'step_count'", [](TensorFile& f) { set_env<int32_t>(f, "step_count", 4, -2); }},
      {"ppo", "'target_index'", [](TensorFile& f) { set_env<int32_t>(f, "target_index", 0, -5); }},
      {"ppo", "'outcome'", [](TensorFile& f) { set_env<uint8_t>(f, "outcome", 7, 9); }},
      {"ppo", "'terminated'", [](TensorFile& f) { set_env<uint8_t>(f, "terminated", 1, 2); }},
      {"ppo", "'obs'", [](TensorFile& f) { set_env<float>(f, "obs", 11, NAN); }},
      {"ppo", "'x'", [](TensorFile& f) { set_env<float>(f, "x", 0, INFINITY); }},
      {"ppo", "'x'", [](TensorFile& f) { f.metadata["env_state.x.bytes"] = "3"; }},
  };
  for (const Case& c : cases) {
    const std::string dir = copies.of(c.algo);
    tamper(dir, c.edit);
    const std::string e = resume_error(dir);
    EXPECT_TRUE(contains(e, "env state column " + c.column)) << c.column << ": " << e;
  }
}

TEST(CheckpointLoad, CountersAgainstEachOtherAndTheLogs) {
  Copies copies;
  {
    const std::string dir = copies.of("ppo");
    tamper(dir, [](TensorFile& f) { f.metadata["trainer.env_steps"] = "264"; });
    EXPECT_TRUE(contains(resume_error(dir), "step")) << resume_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    tamper(dir, [](TensorFile& f) { f.metadata["trainer.rollouts"] = "1"; });
    EXPECT_TRUE(contains(resume_error(dir), "trainer.rollouts")) << resume_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    tamper(dir, [](TensorFile& f) { tensor(f, "trainer.segment_length").data[0] = 2.5f; });
    EXPECT_TRUE(contains(resume_error(dir), "trainer.segment_length")) << resume_error(dir);
  }
  {  // a log that lost rows the checkpoint counts
    const std::string dir = copies.of("ppo");
    std::string ep = read_file(dir + "/episodes.csv");
    ASSERT_GE(std::count(ep.begin(), ep.end(), '\n'), 2) << "an episode to lose";
    ep.erase(ep.find('\n') + 1, ep.find('\n', ep.find('\n') + 1) - ep.find('\n'));
    write_file(dir + "/episodes.csv", ep);
    const std::string e = resume_error(dir);
    EXPECT_TRUE(contains(e, "episodes.csv")) << e;
  }
}

TEST(CheckpointLoad, ManifestNamesOutsideTheFolderAndBadFields) {
  Copies copies;
  auto edit = [](const std::string& dir, const std::function<void(nlohmann::ordered_json&)>& f) {
    const std::string p = dir + "/checkpoint/checkpoint.json";
    nlohmann::ordered_json j = nlohmann::ordered_json::parse(read_file(p));
    f(j);
    write_file(p, j.dump(2) + "\n");
  };
  {
    const std::string dir = copies.of("ppo");
    edit(dir,
         [](nlohmann::ordered_json& j) { j["state"] = "../" + j["state"].get<std::string>(); });
    EXPECT_TRUE(contains(load_error(dir), "field 'state'")) << load_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    edit(dir, [](nlohmann::ordered_json& j) { j["config"] = "/etc/passwd"; });
    EXPECT_TRUE(contains(load_error(dir), "field 'config'")) << load_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    edit(dir, [](nlohmann::ordered_json& j) { j["version"] = "1"; });
    EXPECT_TRUE(contains(load_error(dir), "version")) << load_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    edit(dir, [](nlohmann::ordered_json& j) { j["sha256"] = 7; });
    EXPECT_TRUE(contains(load_error(dir), "sha256")) << load_error(dir);
  }
  {
    const std::string dir = copies.of("ppo");
    write_file(dir + "/checkpoint/checkpoint.json", "[1, 2]");
    EXPECT_TRUE(contains(load_error(dir), "checkpoint.json")) << load_error(dir);
  }
}

// ---- kill at any moment -----------------------------------------------------------------

namespace {

// The runs the kill test interrupts: every update a checkpoint, every row logged, DDPG with
// selection (best/ and selection.csv), both with a final evaluation.
RunConfig kill_config(const std::string& algo) {
  if (algo == "ppo") return ppo_config(768, {"train.checkpoint_every=1", "train.eval_episodes=8"});
  return ddpg_config(768, {"train.checkpoint_every=1", "train.eval_episodes=8", "ddpg.buffer=500",
                           "train.select_every=192", "train.select_episodes=4"});
}

// A child process (tests/test_checkpoint.cpp re-executes itself): with
// BATCHNAV_KILL_CHILD=<algo>,<dir>,<resume> it trains that run and exits, before any test.
class KillChild : public ::testing::Environment {
 public:
  void SetUp() override {
    const char* e = std::getenv("BATCHNAV_KILL_CHILD");
    if (!e) return;
    std::stringstream ss(e);
    std::string algo, dir, resume;
    std::getline(ss, algo, ','), std::getline(ss, dir, ','), std::getline(ss, resume, ',');
    try {
      train(kill_config(algo), quiet_options(dir, resume == "1"));
    } catch (const std::exception& ex) {
      std::fprintf(stderr, "kill child: %s\n", ex.what());
      std::_Exit(3);
    }
    std::_Exit(0);
  }
};
[[maybe_unused]] ::testing::Environment* const kKillChild =
    ::testing::AddGlobalTestEnvironment(new KillChild);

// Runs a child training `algo` into dir; kills it after `delay_s` (< 0: lets it run, e.g. to a
// BATCHNAV_KILL_AT point). Returns the wait status.
int run_child(const std::string& algo, const std::string& dir, bool resume, double delay_s,
              const std::string& kill_at = "") {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "BATCHNAV_KILL_", 14) != 0) env.push_back(*e);
  env.push_back("BATCHNAV_KILL_CHILD=" + algo + "," + dir + "," + (resume ? "1" : "0"));
  if (!kill_at.empty()) env.push_back("BATCHNAV_KILL_AT=" + kill_at);
  std::vector<char*> envp;
  for (std::string& s : env) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::string a0 = "batchnav_tests", a1 = "--gtest_filter=CheckpointKill.*";
  char* argv[] = {a0.data(), a1.data(), nullptr};
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) ::dup2(null, 1);  // gtest's banner; errors still go to stderr
    ::execve("/proc/self/exe", argv, envp.data());
    std::_Exit(127);
  }
  if (pid < 0) return -1;
  if (delay_s >= 0) {
    std::this_thread::sleep_for(std::chrono::duration<double>(delay_s));
    ::kill(pid, SIGKILL);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

bool killed_by_us(int status) {  // SIGKILL (an ASan abort is SIGABRT: a failure)
  return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
}
bool exited_ok(int status) {
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

// The final state of a run: its checkpoint (every tensor, every metadata value but the wall
// clock), the trainer's in-memory state (the env's state hash, the agent's tensors), the logs
// (updates.csv without its wall-clock columns) and eval.json.
struct FinalState {
  std::vector<NamedTensor> tensors;
  std::map<std::string, std::string> metadata;
  uint64_t env_hash = 0, agent_hash = 0;
  std::string episodes, updates, selection, eval;
};

uint64_t fnv(uint64_t h, const void* p, size_t n) {
  const auto* b = static_cast<const unsigned char*>(p);
  for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 0x100000001b3ull;
  return h;
}

std::string without_wall_columns(const std::string& csv) {
  std::stringstream in(csv);
  std::string out, line;
  while (std::getline(in, line)) {
    std::vector<std::string> c;
    std::stringstream ls(line);
    for (std::string x; std::getline(ls, x, ',');) c.push_back(x);
    for (size_t k = 0; k < c.size(); ++k)
      if (k != 2 && k != 3) out += c[k] + ",";
    out += "\n";
  }
  return out;
}

FinalState outcome_of(const std::string& dir, const Trainer& t) {
  FinalState o;
  const TensorFile f = load_safetensors(named_state(dir));
  o.tensors = f.tensors;
  o.metadata = f.metadata;
  o.metadata.erase("trainer.elapsed_s");
  o.metadata.erase("trainer.row_time");
  o.env_hash = t.env().state().hash();
  TensorFile a;
  t.agent().save(a);
  o.agent_hash = 0xcbf29ce484222325ull;
  for (const NamedTensor& x : a.tensors) {
    o.agent_hash = fnv(o.agent_hash, x.name.data(), x.name.size());
    o.agent_hash = fnv(o.agent_hash, x.data.data(), x.data.size() * sizeof(float));
  }
  for (const auto& [k, v] : a.metadata)
    o.agent_hash = fnv(fnv(o.agent_hash, k.data(), k.size()), v.data(), v.size());
  o.episodes = read_file(dir + "/episodes.csv");
  o.updates = without_wall_columns(read_file(dir + "/updates.csv"));
  o.selection = read_file(dir + "/selection.csv");
  if (fs::exists(dir + "/eval.json")) {
    nlohmann::json j = nlohmann::json::parse(read_file(dir + "/eval.json"));
    j.erase("checkpoint");  // names the folder
    o.eval = j.dump();
  }
  return o;
}

// Finishes a run the way a user would: --resume where a checkpoint exists, else a new start.
FinalState finish_in_process(const std::string& algo, const std::string& dir) {
  const bool resume = has_checkpoint(dir);
  Trainer t(kill_config(algo), quiet_options(dir, resume));
  t.run();
  return outcome_of(dir, t);
}

void expect_same(const FinalState& a, const FinalState& b, const std::string& what) {
  ASSERT_EQ(a.tensors.size(), b.tensors.size()) << what;
  for (size_t k = 0; k < a.tensors.size(); ++k) {
    EXPECT_EQ(a.tensors[k].name, b.tensors[k].name) << what;
    EXPECT_EQ(a.tensors[k].shape, b.tensors[k].shape) << what << " " << a.tensors[k].name;
    EXPECT_TRUE(same_bits(a.tensors[k].data, b.tensors[k].data))
        << what << ": tensor " << a.tensors[k].name << " differs";
  }
  EXPECT_EQ(a.metadata, b.metadata) << what;
  EXPECT_EQ(a.env_hash, b.env_hash) << what << ": env state";
  EXPECT_EQ(a.agent_hash, b.agent_hash) << what << ": agent";
  EXPECT_EQ(a.episodes, b.episodes) << what << ": episodes.csv";
  EXPECT_EQ(a.updates, b.updates) << what << ": updates.csv";
  EXPECT_EQ(a.selection, b.selection) << what << ": selection.csv";
  EXPECT_EQ(a.eval, b.eval) << what << ": eval.json";
}

}  // namespace

TEST(CheckpointKill, KilledRunsResumeToTheUninterruptedState) {
  const bool quick = tst::sanitized();
  const int random_trials = quick ? 6 : 8, hook_trials = quick ? 4 : 7;
  const std::vector<std::string> points = {
      "checkpoint.state_written",   "checkpoint.state_renamed",    "checkpoint.config_written",
      "checkpoint.manifest_synced", "checkpoint.manifest_written", "checkpoint.cleaned",
      "checkpoint.config_synced"};
  std::mt19937_64 rng(20261216);
  int trials = 0, killed = 0;
  for (const std::string algo : {"ppo", "ddpg"}) {
    SCOPED_TRACE(algo);
    TempDir base("kill_" + algo);
    // The uninterrupted run, in a child (its wall time sets the kill delays) and in process.
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_EQ(run_child(algo, base / "child_ref", false, -1), 0);
    const double full_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cout << "[ kill     ] " << algo << ": an uninterrupted child takes " << full_s << " s\n";
    const FinalState ref = finish_in_process(algo, base / "ref");
    expect_same(ref, finish_in_process(algo, base / "child_ref"), "uninterrupted child");
    std::uniform_real_distribution<double> delay(0.0, 0.9 * full_s);
    for (int k = 0; k < random_trials + hook_trials; ++k) {
      const std::string dir = base / ("trial" + std::to_string(k));
      std::string what;
      int status;
      if (k < random_trials) {
        double d = delay(rng);
        status = run_child(algo, dir, false, d);
        // It finished first (a faster run than the one measured): again, earlier.
        for (int retry = 0; retry < 3 && exited_ok(status); ++retry) {
          fs::remove_all(dir);
          d *= 0.5;
          status = run_child(algo, dir, false, d);
        }
        what = "killed after " + std::to_string(d) + " s";
        if (k % 3 == 2 && has_checkpoint(dir)) {  // and the resumed run killed too
          const double d2 = delay(rng);
          what += ", resumed and killed after " + std::to_string(d2) + " s";
          const int s2 = run_child(algo, dir, true, d2);
          ASSERT_TRUE(killed_by_us(s2) || exited_ok(s2)) << what << ": status " << s2;
        }
      } else {
        const std::string& point = points[size_t(k - random_trials) % points.size()];
        const int n = point == "checkpoint.config_synced" ? 1 : 1 + int(rng() % 6);
        what = "killed at " + point + ":" + std::to_string(n);
        status = run_child(algo, dir, false, -1, point + ":" + std::to_string(n));
        EXPECT_TRUE(killed_by_us(status)) << what;
      }
      ASSERT_TRUE(killed_by_us(status) || exited_ok(status))
          << what << ": the child failed (status " << status << ")";
      killed += killed_by_us(status);
      ++trials;
      expect_same(ref, finish_in_process(algo, dir), what);
      fs::remove_all(dir);
    }
  }
  std::cout << "[ kill     ] " << trials << " runs, " << killed << " killed, each resumed\n";
  EXPECT_GE(trials, 20);
  EXPECT_GE(killed, 20);
}

// ---- stopping from the report callback --------------------------------------------------

TEST(TrainerReportStop, AStoppedRunIsCheckpointedAndResumesToTheUninterruptedState) {
  TempDir a("stop_a"), b("stop_b");
  const RunConfig c = ddpg_config(800, {"train.eval_episodes=4"});
  const TrainSummary full = run(c, a.path.string());
  int rows = 0;
  TrainOptions o = quiet_options(b.path.string(), false);
  o.on_report = [&](const TrainReport& r) {
    EXPECT_NE(r.row, nullptr);
    EXPECT_EQ(r.row->env_steps, r.env_steps);
    return ++rows < 10;
  };
  const TrainSummary stopped = train(c, o);
  EXPECT_TRUE(stopped.stopped);
  EXPECT_FALSE(stopped.evaluated);
  EXPECT_EQ(rows, 10);
  EXPECT_LT(stopped.env_steps, full.env_steps);
  EXPECT_EQ(stopped.updates, 10);
  EXPECT_FALSE(fs::exists(b / "eval.json"));
  const TrainSummary resumed = run(c, b.path.string(), true);
  EXPECT_FALSE(resumed.stopped);
  EXPECT_TRUE(resumed.evaluated);
  EXPECT_EQ(resumed.env_steps, full.env_steps);
  EXPECT_EQ(resumed.updates, full.updates);
  EXPECT_EQ(read_file(a / "episodes.csv"), read_file(b / "episodes.csv"));
  EXPECT_EQ(without_wall_columns(read_file(a / "updates.csv")),
            without_wall_columns(read_file(b / "updates.csv")));
  const TensorFile fa = load_safetensors(named_state(a.path.string()));
  const TensorFile fb = load_safetensors(named_state(b.path.string()));
  for (const NamedTensor& t : fa.tensors) {
    const NamedTensor& u = fb.at(t.name);
    EXPECT_TRUE(same_bits(t.data, u.data)) << t.name;
  }
}
