#include "learners/checkpoint.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <type_traits>

#include "core/atomic_file.hpp"
#include "learners/make_agent.hpp"
#include "learners/state_io.hpp"

namespace fs = std::filesystem;

namespace batchnav {

namespace {

constexpr int64_t kMaxInt = std::numeric_limits<int64_t>::max();

// ---- the state file ---------------------------------------------------------------------

void put_env_state(TensorFile& f, BatchEnv& env) {
  for (auto& [name, bytes] : env.save_state()) {  // raw bytes, packed 4 per float
    std::vector<float> packed((bytes.size() + 3) / 4, 0.0f);
    if (!bytes.empty()) std::memcpy(packed.data(), bytes.data(), bytes.size());
    f.tensors.push_back({"env_state." + name, {int64_t(packed.size())}, std::move(packed)});
    put_int(f, "env_state." + name + ".bytes", int64_t(bytes.size()));
  }
  put_int(f, "env.seed", int64_t(env.seed()));
}

void restore_env_state(const TensorFile& f, BatchEnv& env) {
  std::vector<std::pair<std::string, std::string>> cols;
  for (const auto& t : f.tensors) {
    if (t.name.rfind("env_state.", 0) != 0) continue;
    const std::string name = t.name.substr(10);
    const int64_t words = int64_t(t.data.size());
    const int64_t bytes = get_int(f, t.name + ".bytes", 0, 4 * words);
    if (t.shape != std::vector<int64_t>{words} || (bytes + 3) / 4 != words)
      checkpoint_fail(f, "env state column '" + name + "' is inconsistent (" +
                             std::to_string(bytes) + " bytes in " + std::to_string(words) +
                             " floats)");
    std::string raw(size_t(bytes), '\0');
    if (bytes) std::memcpy(raw.data(), t.data.data(), size_t(bytes));
    cols.emplace_back(name, std::move(raw));
  }
  try {
    env.restore_state(uint64_t(get_int(f, "env.seed")), cols);
  } catch (const std::invalid_argument& e) {
    checkpoint_fail(f, e.what());
  }
}

void check_counters(const TensorFile& f, const TrainerCounters& k, int n_envs) {
  auto fail_if = [&](bool bad, const std::string& what) {
    if (bad) checkpoint_fail(f, "trainer counters are inconsistent: " + what);
  };
  fail_if(k.env_steps != k.step * n_envs, "env_steps " + std::to_string(k.env_steps) + " != step " +
                                              std::to_string(k.step) + " x run.n_envs " +
                                              std::to_string(n_envs));
  fail_if(k.episodes > k.env_steps, "more episodes than env steps");
  fail_if(k.steps_at_row > k.env_steps, "steps_at_row past env_steps");
  fail_if(k.row_episodes > k.episodes || k.row_arrivals + k.row_collisions > k.row_episodes,
          "the row's episode counts");
  fail_if(!std::isfinite(k.row_avg_sum), "row_avg_sum is not finite");
  fail_if(!std::isfinite(k.elapsed_s) || k.elapsed_s < 0 || !std::isfinite(k.row_time) ||
              k.row_time < 0,
          "the wall-clock times");
}

}  // namespace

TensorFile checkpoint_state(const RunConfig& c, const Agent& agent, BatchEnv& env,
                            const TrainerState& t) {
  TensorFile f;
  agent.save(f);
  // Loading refuses a non-finite tensor: a state that could not be resumed is not written.
  for (const NamedTensor& x : f.tensors)
    for (size_t i = 0; i < x.data.size(); ++i)
      if (!std::isfinite(x.data[i]))
        throw NonFiniteError("cannot write a checkpoint: tensor '" + x.name + "' holds " +
                             std::to_string(x.data[i]) + " at element " + std::to_string(i) +
                             " (the training diverged); the last checkpoint stays as it was");
  put_env_state(f, env);
  put_vector(f, "trainer.segment_length", t.segment_length);
  put_vector(f, "trainer.segment_return", t.segment_return);
  TrainerCounters::for_each(t.k, [&](const char* key, const auto& v) {
    if constexpr (std::is_same_v<std::decay_t<decltype(v)>, int64_t>)
      put_int(f, key, v);
    else
      put_float(f, key, v);
  });
  put_float(f, "trainer.best_success", t.best_success);
  put_float(f, "trainer.best_steps", t.best_steps);
  f.metadata["format"] = "batchnav-checkpoint";
  f.metadata["version"] = std::to_string(kCheckpointVersion);
  f.metadata["algo"] = c.train.algo;
  return f;
}

void restore_checkpoint_state(const TensorFile& f, Agent& agent, BatchEnv& env, TrainerState& t) {
  agent.load(f);
  restore_env_state(f, env);  // BatchEnv checks the values it uses as indices, counts, flags
  get_vector(f, "trainer.segment_length", t.segment_length);
  get_vector(f, "trainer.segment_return", t.segment_return);
  for (float len : t.segment_length)
    if (len < 0 || len != std::floor(len))
      checkpoint_fail(f, "tensor 'trainer.segment_length' holds " + std::to_string(len) +
                             " (a count of steps)");
  TrainerCounters::for_each(t.k, [&](const char* key, auto& v) {
    if constexpr (std::is_same_v<std::decay_t<decltype(v)>, int64_t>)
      v = get_int(f, key, 0, kMaxInt);
    else
      v = get_float(f, key);  // the sums of losses may be NaN (DDPG has no entropy)
  });
  check_counters(f, t.k, env.n_envs());
  t.best_known = f.metadata.count("trainer.best_success") > 0;
  if (t.best_known) {
    t.best_success = get_finite(f, "trainer.best_success", -1.0, 1.0);
    t.best_steps = get_finite(f, "trainer.best_steps", 0.0);
  }
  if (t.k.rollouts != agent.rollouts())
    checkpoint_fail(f, "trainer.rollouts = " + std::to_string(t.k.rollouts) +
                           " but the agent has completed " + std::to_string(agent.rollouts()));
}

// ---- writing ----------------------------------------------------------------------------

namespace {

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// `stem` + `ext`, or `stem`-k + `ext` with the smallest k >= 1 that no file in `dir` has.
std::string unused_name(const fs::path& dir, const std::string& stem, const std::string& ext) {
  std::string name = stem + ext;
  for (int k = 1; fs::exists(dir / name); ++k) name = stem + "-" + std::to_string(k) + ext;
  return name;
}

// A file name in the folder itself: no separator, not "." or "..".
bool plain_name(const std::string& s, const std::string& prefix, const std::string& ext) {
  return s.size() >= prefix.size() + ext.size() && s.rfind(prefix, 0) == 0 &&
         s.compare(s.size() - ext.size(), ext.size(), ext) == 0 &&
         s.find('/') == std::string::npos && s.find('\0') == std::string::npos;
}

// The config file the current manifest names ("" if none or unreadable).
std::string named_config(const fs::path& cdir) {
  try {
    const auto j = nlohmann::json::parse(read_bytes(cdir / "checkpoint.json"));
    const std::string c = j.at("config").get<std::string>();
    return plain_name(c, "config", ".yaml") ? c : "";
  } catch (const std::exception&) {
    return "";
  }
}

// Removes what the manifest no longer names: older states and configs, and temporary files of
// writes a kill interrupted.
void remove_unnamed(const fs::path& cdir, const std::string& state, const std::string& config) {
  for (const auto& e : fs::directory_iterator(cdir)) {
    const std::string fn = e.path().filename().string();
    if (fn == "checkpoint.json" || fn == state || fn == config) continue;
    const bool ours = fn.rfind("state-", 0) == 0 || fn.rfind("config", 0) == 0 ||
                      fn.rfind("checkpoint.json.tmp", 0) == 0;
    if (ours) fs::remove(e.path());
  }
  sync_folder(cdir.string());
}

}  // namespace

void write_checkpoint(const std::string& run_dir, const RunConfig& c, const TensorFile& state,
                      int64_t env_steps, int64_t updates) {
  const fs::path cdir = fs::path(run_dir) / "checkpoint";
  create_directories_durable(cdir.string());
  char stem[64];
  std::snprintf(stem, sizeof stem, "state-%012lld", (long long)env_steps);
  // 1. The state, under a name no file has.
  const std::string state_name = unused_name(cdir, stem, ".safetensors");
  save_safetensors((cdir / state_name).string(), state, "checkpoint.state_written");
  kill_point("checkpoint.state_renamed");
  // 2. The config: the file the manifest names if it holds this text, else a new file.
  RunConfig bound = c;
  const std::string yaml = bind_run_config(bound).to_yaml();
  std::string config_name = named_config(cdir);
  if (config_name.empty() || read_bytes(cdir / config_name) != yaml) {
    config_name = unused_name(cdir, "config", ".yaml");
    write_file_atomic((cdir / config_name).string(), yaml, "checkpoint.config_synced");
  }
  kill_point("checkpoint.config_written");
  // 3. The manifest: from its rename on, the checkpoint is the new one.
  nlohmann::ordered_json j;
  j["format"] = "batchnav-checkpoint";
  j["version"] = kCheckpointVersion;
  j["state"] = state_name;
  j["sha256"] = sha256_file_hex((cdir / state_name).string());
  j["config"] = config_name;
  j["config_sha256"] = sha256_hex(yaml);
  j["preset"] = c.preset;
  j["algo"] = c.train.algo;
  j["env_steps"] = env_steps;
  j["updates"] = updates;
  write_file_atomic((cdir / "checkpoint.json").string(),
                    j.dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace) + "\n",
                    "checkpoint.manifest_synced");
  kill_point("checkpoint.manifest_written");
  // 4. Then the files it no longer names.
  remove_unnamed(cdir, state_name, config_name);
  kill_point("checkpoint.cleaned");
}

// ---- reading ----------------------------------------------------------------------------

bool has_checkpoint(const std::string& run_dir) {
  return fs::exists(fs::path(run_dir) / "checkpoint" / "checkpoint.json");
}

namespace {

nlohmann::json read_manifest(const std::string& jpath) {
  if (!fs::exists(jpath))
    throw CheckpointError(jpath + ": no checkpoint here (expected the folder of a training run)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_bytes(jpath));
  } catch (const std::exception& e) {
    throw CheckpointError(jpath + ": unreadable: " + e.what());
  }
  if (!j.is_object()) throw CheckpointError(jpath + ": not a JSON object");
  return j;
}

}  // namespace

CheckpointFiles read_checkpoint(const std::string& run_dir) {
  const fs::path cdir = fs::path(run_dir) / "checkpoint";
  const std::string jpath = (cdir / "checkpoint.json").string();
  const nlohmann::json j = read_manifest(jpath);
  auto field = [&](const char* k) {
    if (!j.contains(k)) throw CheckpointError(jpath + ": missing field '" + k + "'");
    if (!j[k].is_string()) throw CheckpointError(jpath + ": field '" + k + "' is not a string");
    return j[k].get<std::string>();
  };
  if (field("format") != "batchnav-checkpoint")
    throw CheckpointError(jpath + ": not a batchnav checkpoint");
  if (!j.contains("version") || !j["version"].is_number_integer())
    throw CheckpointError(jpath + ": missing or non-integer field 'version'");
  if (j["version"].get<int64_t>() != kCheckpointVersion)
    throw CheckpointError(jpath + ": checkpoint version " + j["version"].dump() +
                          ", this build reads version " + std::to_string(kCheckpointVersion));
  const std::string state_name = field("state"), config_name = field("config");
  if (!plain_name(state_name, "state-", ".safetensors"))
    throw CheckpointError(jpath + ": field 'state' = '" + state_name +
                          "' is not a state-*.safetensors file in " + cdir.string());
  if (!plain_name(config_name, "config", ".yaml"))
    throw CheckpointError(jpath + ": field 'config' = '" + config_name +
                          "' is not a config*.yaml file in " + cdir.string());
  const std::string state = (cdir / state_name).string(), config = (cdir / config_name).string();
  if (!fs::exists(state)) throw CheckpointError(state + ": missing (named by " + jpath + ")");
  const std::string sum = sha256_file_hex(state);
  if (sum != field("sha256"))
    throw CheckpointError(state + ": checksum mismatch (file sha256 " + sum + ", " + jpath +
                          " says " + field("sha256") +
                          "): the file is not the one the manifest names (changed or damaged "
                          "after it was written)");
  if (!fs::exists(config)) throw CheckpointError(config + ": missing (named by " + jpath + ")");
  if (sha256_hex(read_bytes(config)) != field("config_sha256"))
    throw CheckpointError(config + ": checksum mismatch with " + jpath +
                          ": the config is not the one the manifest names (edited or damaged "
                          "after it was written)");
  auto counter = [&](const char* k) {
    if (!j.contains(k) || !j[k].is_number_integer() || j[k].get<int64_t>() < 0)
      throw CheckpointError(jpath + ": field '" + k + "' is missing or not a count");
    return j[k].get<int64_t>();
  };
  CheckpointFiles out;
  out.env_steps = counter("env_steps");
  out.updates = counter("updates");
  out.config = resolve_run_config("", config, {});
  out.config.preset = field("preset");
  out.state = load_safetensors(state);
  return out;
}

void check_manifest_counters(const CheckpointFiles& cf, int64_t env_steps, int64_t updates) {
  if (cf.env_steps != env_steps || cf.updates != updates)
    checkpoint_fail(cf.state, "checkpoint.json says " + std::to_string(cf.env_steps) +
                                  " env steps and " + std::to_string(cf.updates) +
                                  " updates, the state holds " + std::to_string(env_steps) +
                                  " and " + std::to_string(updates) +
                                  ": the manifest is not this state's");
}

LoadedCheckpoint load_checkpoint(const std::string& run_dir) {
  CheckpointFiles cf = read_checkpoint(run_dir);
  LoadedCheckpoint out;
  out.config = cf.config;
  out.agent = make_agent(out.config, observation_dim(out.config.env));
  out.agent->load(cf.state);
  out.env_steps = get_int(cf.state, "trainer.env_steps", 0, kMaxInt);
  check_manifest_counters(cf, out.env_steps, out.agent->updates());
  return out;
}

}  // namespace batchnav
