#include "learners/trainer.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "core/atomic_file.hpp"
#include "core/parallel.hpp"
#include "learners/ddpg.hpp"
#include "learners/mddpg.hpp"
#include "learners/ppo.hpp"
#include "learners/state_io.hpp"

namespace fs = std::filesystem;

namespace batchnav {

namespace {

constexpr int kCheckpointVersion = 1;
const char* kEpisodesHeader =
    "episode,env_steps,instance,length,return,avg_reward_per_step,outcome,stage,episode_end";
const char* kUpdatesHeader =
    "update,env_steps,elapsed_s,env_steps_per_s,policy_loss,value_loss,entropy,noise_scale,"
    "episodes,success_rate,collision_rate,avg_reward_per_step";

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::string num(double v) {
  if (!std::isfinite(v)) return "";
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

std::string human(double v) {
  char b[32];
  if (v >= 1e6)
    std::snprintf(b, sizeof b, "%.2fM", v / 1e6);
  else if (v >= 1e3)
    std::snprintf(b, sizeof b, "%.1fk", v / 1e3);
  else
    std::snprintf(b, sizeof b, "%.0f", v);
  return b;
}

std::string clock_text(double s) {
  char b[32];
  if (!std::isfinite(s) || s < 0) return "?";
  const int t = int(s + 0.5);
  if (t >= 3600)
    std::snprintf(b, sizeof b, "%dh%02dm", t / 3600, (t / 60) % 60);
  else
    std::snprintf(b, sizeof b, "%dm%02ds", t / 60, t % 60);
  return b;
}

const char* outcome_name(uint8_t o) {
  return o == kArrival      ? "arrival"
         : o == kCollision  ? "collision"
         : o == kImpassable ? "impassable"
                            : "timeout";
}

// Keeps the header and the data rows whose env_steps column (index 1) is <= limit.
std::string cut_log(const std::string& path, int64_t limit) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read the log to resume");
  std::string line, out;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    const size_t a = line.find(','), b = line.find(',', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    if (std::stoll(line.substr(a + 1, b - a - 1)) <= limit) out += line + "\n";
  }
  return out;
}

}  // namespace

std::unique_ptr<Agent> make_agent(const RunConfig& c, int obs_dim) {
  const uint64_t seed = stream_key(uint64_t(c.env.seed), 0x4C45524Eull);  // "LERN"
  if (c.train.algo == "mddpg")
    return std::make_unique<Mddpg>(c.train.ddpg, c.train.mddpg, c.env.n_envs, obs_dim, seed);
  if (c.train.algo == "ddpg")
    return std::make_unique<Ddpg>(c.train.ddpg, c.env.n_envs, obs_dim, seed);
  return std::make_unique<Ppo>(c.train.ppo, c.env.n_envs, obs_dim, seed);
}

// ---- evaluation -------------------------------------------------------------------------

EvalResult evaluate(Agent& agent, Settings s, int episodes, uint64_t seed,
                    std::vector<std::vector<Vec2>>* paths, std::vector<Vec2>* targets) {
  const auto t0 = Clock::now();
  EvalResult r;
  if (episodes <= 0) return r;
  s.n_envs = episodes;
  if (s.test_arrival_radius > 0.0f) s.arrival_radius = s.test_arrival_radius;
  r.arrival_radius_m = s.arrival_radius;
  r.targets_per_episode = std::max(1, s.target_count);
  BatchEnv env(s);
  env.reset(stream_key(seed, 0x4556414Cull));  // "EVAL": streams apart from training
  const BatchState& st = env.state();
  std::vector<uint8_t> done(size_t(episodes), 0);
  std::vector<double> length(size_t(episodes), 0.0);
  if (paths) {
    paths->assign(size_t(episodes), {});
    for (int i = 0; i < episodes; ++i) (*paths)[size_t(i)].push_back({st.x[i], st.y[i]});
  }
  if (targets) {  // every target of each episode (a multi-stage tour's K, in order)
    targets->clear();
    for (int i = 0; i < episodes; ++i)
      if (st.n_stages > 0)
        for (int k = 0; k < st.n_stages; ++k)
          targets->push_back(
              {st.stage_x[size_t(i) * st.n_stages + k], st.stage_y[size_t(i) * st.n_stages + k]});
      else
        targets->push_back({st.target_x[i], st.target_y[i]});
  }
  std::vector<float> px(static_cast<size_t>(episodes)), py(static_cast<size_t>(episodes));
  int remaining = episodes;
  double steps_ok = 0, steps_all = 0, len_ok = 0, collected = 0;
  // A multi-stage episode ends with its last target (or earlier); otherwise at the first
  // segment end.
  const bool stages = s.target_count > 0;
  const int64_t max_t = int64_t(s.max_steps) * std::max(1, s.target_count) + 1;
  for (int64_t t = 0; remaining > 0 && t <= max_t; ++t) {
    for (int i = 0; i < episodes; ++i) px[size_t(i)] = st.x[i], py[size_t(i)] = st.y[i];
    agent.act_deterministic(st.obs.data(), episodes, env.action_block());
    env.step();
    for (int i = 0; i < episodes; ++i) {
      if (done[size_t(i)]) continue;
      const bool end = st.terminated[i] || st.truncated[i];
      // Arrival keeps the pose, so the last move is exact; a reset moves the robot away.
      const bool last = end && (!stages || st.episode_end[i]);
      if (!end || st.outcome[i] == kArrival) {
        // Where the step ended (a reset may have moved the robot back to the start since).
        const float x = end ? st.end_x[i] : st.x[i], y = end ? st.end_y[i] : st.y[i];
        length[size_t(i)] += std::hypot(double(x - px[size_t(i)]), double(y - py[size_t(i)]));
        if (paths) (*paths)[size_t(i)].push_back({x, y});
      }
      if (end && st.outcome[i] == kArrival) collected += 1;
      if (!last) continue;
      done[size_t(i)] = 1;
      --remaining;
      steps_all += t + 1;
      if (st.outcome[i] == kArrival) {
        ++r.arrivals;
        steps_ok += t + 1;
        len_ok += length[size_t(i)];
      } else if (st.outcome[i] == kCollision) {
        ++r.collisions;
      } else if (st.outcome[i] == kImpassable) {
        ++r.impassables;
      } else {
        ++r.timeouts;
      }
    }
  }
  r.impassable_rate = double(r.impassables) / episodes;
  r.mean_targets_collected = collected / episodes;
  r.episodes = episodes;
  r.success_rate = double(r.arrivals) / episodes;
  r.collision_rate = double(r.collisions) / episodes;
  r.timeout_rate = double(r.timeouts) / episodes;
  if (r.arrivals > 0) {
    r.mean_steps = steps_ok / r.arrivals;
    r.mean_path_length_m = len_ok / r.arrivals;
    r.mean_time_to_target_s = r.mean_steps * s.dt;
  }
  r.mean_steps_all = steps_all / episodes;
  r.wall_s = seconds_since(t0);
  return r;
}

std::string eval_json(const EvalResult& r, const std::string& world, const std::string& source) {
  std::ostringstream o;
  o << "{\n  \"world\": \"" << world << "\",\n  \"checkpoint\": \"" << source << "\",\n"
    << "  \"arrival_radius_m\": " << num(r.arrival_radius_m) << ",\n"
    << "  \"episodes\": " << r.episodes << ",\n  \"success_rate\": " << num(r.success_rate)
    << ",\n  \"collision_rate\": " << num(r.collision_rate)
    << ",\n  \"timeout_rate\": " << num(r.timeout_rate)
    << ",\n  \"impassable_rate\": " << num(r.impassable_rate)
    << ",\n  \"targets_per_episode\": " << r.targets_per_episode
    << ",\n  \"mean_targets_collected\": " << num(r.mean_targets_collected)
    << ",\n  \"mean_path_length_m\": " << num(r.mean_path_length_m)
    << ",\n  \"mean_steps\": " << num(r.mean_steps)
    << ",\n  \"mean_time_to_target_s\": " << num(r.mean_time_to_target_s)
    << ",\n  \"mean_steps_all\": " << num(r.mean_steps_all)
    << ",\n  \"note\": \"mean_path_length_m, mean_steps and mean_time_to_target_s are over "
       "successful episodes\"\n}\n";
  return o.str();
}

// ---- checkpoints ------------------------------------------------------------------------

namespace {

struct TrainerCounters {
  int64_t env_steps = 0, step = 0, episodes = 0, rollouts = 0;
  double elapsed_s = 0;
  // The updates.csv row in progress, so that a resumed run writes the same rows.
  int64_t steps_at_row = 0, row_episodes = 0, row_arrivals = 0, row_collisions = 0, acc_n = 0;
  double row_time = 0, row_avg_sum = 0, acc_policy = 0, acc_value = 0, acc_entropy = 0,
         acc_noise = 0;
};

void save_checkpoint(const std::string& dir, const RunConfig& c, const Agent& agent, BatchEnv& env,
                     const TrainerCounters& k, const std::vector<float>& seg_len,
                     const std::vector<float>& seg_ret) {
  const fs::path cdir = fs::path(dir) / "checkpoint";
  fs::create_directories(cdir);
  TensorFile f;
  agent.save(f);
  for (auto& [name, bytes] : env.save_state()) {  // raw bytes, packed 4 per float
    std::vector<float> packed((bytes.size() + 3) / 4, 0.0f);
    if (!bytes.empty()) std::memcpy(packed.data(), bytes.data(), bytes.size());
    f.tensors.push_back({"env_state." + name, {int64_t(packed.size())}, std::move(packed)});
    put_int(f, "env_state." + name + ".bytes", int64_t(bytes.size()));
  }
  put_vector(f, "trainer.segment_length", seg_len);
  put_vector(f, "trainer.segment_return", seg_ret);
  put_int(f, "trainer.env_steps", k.env_steps);
  put_int(f, "trainer.step", k.step);
  put_int(f, "trainer.episodes", k.episodes);
  put_int(f, "trainer.rollouts", k.rollouts);
  put_int(f, "trainer.steps_at_row", k.steps_at_row);
  put_int(f, "trainer.row_episodes", k.row_episodes);
  put_int(f, "trainer.row_arrivals", k.row_arrivals);
  put_int(f, "trainer.row_collisions", k.row_collisions);
  put_int(f, "trainer.acc_n", k.acc_n);
  put_float(f, "trainer.row_time", k.row_time);
  put_float(f, "trainer.row_avg_sum", k.row_avg_sum);
  put_float(f, "trainer.acc_policy", k.acc_policy);
  put_float(f, "trainer.acc_value", k.acc_value);
  put_float(f, "trainer.acc_entropy", k.acc_entropy);
  put_float(f, "trainer.acc_noise", k.acc_noise);
  put_float(f, "trainer.elapsed_s", k.elapsed_s);
  put_int(f, "env.seed", int64_t(env.seed()));
  f.metadata["format"] = "batchnav-checkpoint";
  f.metadata["version"] = std::to_string(kCheckpointVersion);
  f.metadata["algo"] = c.train.algo;

  char name[64];
  std::snprintf(name, sizeof name, "state-%012lld.safetensors", (long long)k.env_steps);
  const fs::path state = cdir / name;
  save_safetensors(state.string(), f);
  const std::string yaml = bind_run_config(const_cast<RunConfig&>(c)).to_yaml();
  write_file_atomic((cdir / "config.yaml").string(), yaml);
  std::ostringstream j;
  j << "{\n  \"format\": \"batchnav-checkpoint\",\n  \"version\": " << kCheckpointVersion
    << ",\n  \"state\": \"" << name << "\",\n  \"sha256\": \"" << sha256_file_hex(state.string())
    << "\",\n  \"config\": \"config.yaml\",\n  \"config_sha256\": \"" << sha256_hex(yaml)
    << "\",\n  \"preset\": \"" << c.preset << "\",\n  \"algo\": \"" << c.train.algo
    << "\",\n  \"env_steps\": " << k.env_steps << ",\n  \"updates\": " << agent.updates()
    << "\n}\n";
  write_file_atomic((cdir / "checkpoint.json").string(), j.str());
  for (const auto& e : fs::directory_iterator(cdir)) {  // older states are no longer named
    const std::string fn = e.path().filename().string();
    if (fn.rfind("state-", 0) == 0 && fn != name) fs::remove(e.path());
  }
}

struct CheckpointFiles {
  RunConfig config;
  TensorFile state;
};

CheckpointFiles read_checkpoint(const std::string& dir) {
  const fs::path cdir = fs::path(dir) / "checkpoint";
  const std::string jpath = (cdir / "checkpoint.json").string();
  if (!fs::exists(jpath))
    throw CheckpointError(jpath + ": no checkpoint here (expected the folder of a training run)");
  YAML::Node j;
  try {
    j = YAML::LoadFile(jpath);
  } catch (const std::exception& e) {
    throw CheckpointError(jpath + ": unreadable: " + e.what());
  }
  auto field = [&](const char* k) {
    if (!j.IsMap() || !j[k]) throw CheckpointError(jpath + ": missing field '" + k + "'");
    return j[k].as<std::string>();
  };
  if (field("format") != "batchnav-checkpoint")
    throw CheckpointError(jpath + ": not a batchnav checkpoint");
  if (field("version") != std::to_string(kCheckpointVersion))
    throw CheckpointError(jpath + ": checkpoint version " + field("version") +
                          ", this build reads version " + std::to_string(kCheckpointVersion));
  const std::string state = (cdir / field("state")).string();
  const std::string config = (cdir / field("config")).string();
  if (!fs::exists(state)) throw CheckpointError(state + ": missing (named by " + jpath + ")");
  const std::string sum = sha256_file_hex(state);
  if (sum != field("sha256"))
    throw CheckpointError(state + ": checksum mismatch (file sha256 " + sum + ", " + jpath +
                          " says " + field("sha256") + "): the file is corrupted");
  std::ifstream cin(config, std::ios::binary);
  if (!cin) throw CheckpointError(config + ": missing (named by " + jpath + ")");
  std::stringstream cs;
  cs << cin.rdbuf();
  if (sha256_hex(cs.str()) != field("config_sha256"))
    throw CheckpointError(config + ": checksum mismatch: the config was changed or corrupted");
  CheckpointFiles out;
  out.config = resolve_run_config("", config, {});
  out.config.preset = field("preset");
  out.state = load_safetensors(state);
  return out;
}

void restore_env(BatchEnv& env, const TensorFile& f) {
  std::vector<std::pair<std::string, std::string>> cols;
  for (const auto& t : f.tensors) {
    if (t.name.rfind("env_state.", 0) != 0) continue;
    const std::string name = t.name.substr(10);
    const int64_t bytes = get_int(f, t.name + ".bytes");
    if (bytes < 0 || bytes > int64_t(t.data.size()) * 4)
      throw CheckpointError(f.path + ": env state column '" + name + "' is inconsistent");
    std::string raw(size_t(bytes), '\0');
    if (bytes) std::memcpy(raw.data(), t.data.data(), size_t(bytes));
    cols.emplace_back(name, std::move(raw));
  }
  try {
    env.restore_state(uint64_t(get_int(f, "env.seed")), cols);
  } catch (const std::invalid_argument& e) {
    throw CheckpointError(f.path + ": " + e.what());
  }
}

}  // namespace

LoadedCheckpoint load_checkpoint(const std::string& dir) {
  CheckpointFiles cf = read_checkpoint(dir);
  LoadedCheckpoint out;
  out.config = cf.config;
  const Settings& s = out.config.env;
  out.agent = make_agent(out.config, observation_dim(s));
  out.agent->load(cf.state);
  out.env_steps = get_int(cf.state, "trainer.env_steps");
  return out;
}

// ---- the loop ---------------------------------------------------------------------------

TrainSummary train(const RunConfig& config_in, const TrainOptions& opts) {
  if (opts.out_dir.empty()) throw std::runtime_error("train: an output folder is needed (--out)");
  RunConfig c = config_in;
  CheckpointFiles resume_from;
  if (opts.resume) {
    resume_from = read_checkpoint(opts.out_dir);
    c = resume_from.config;
  }
  const fs::path dir(opts.out_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    throw std::runtime_error(opts.out_dir + ": cannot create the run folder: " + ec.message());
  set_thread_budget(c.env.threads);

  BatchEnv env(c.env);
  const int n = env.n_envs();
  std::unique_ptr<Agent> agent = make_agent(c, env.obs_dim());
  TrainerCounters k;
  std::vector<float> seg_len(size_t(n), 0.0f), seg_ret(size_t(n), 0.0f);
  std::string episodes_csv, updates_csv;
  const std::string ep_path = (dir / "episodes.csv").string();
  const std::string up_path = (dir / "updates.csv").string();
  const uint64_t seed = uint64_t(c.env.seed);
  if (opts.resume) {
    const TensorFile& f = resume_from.state;
    agent->load(f);
    restore_env(env, f);
    get_vector(f, "trainer.segment_length", seg_len);
    get_vector(f, "trainer.segment_return", seg_ret);
    k.env_steps = get_int(f, "trainer.env_steps");
    k.step = get_int(f, "trainer.step");
    k.episodes = get_int(f, "trainer.episodes");
    k.rollouts = get_int(f, "trainer.rollouts");
    k.steps_at_row = get_int(f, "trainer.steps_at_row");
    k.row_episodes = get_int(f, "trainer.row_episodes");
    k.row_arrivals = get_int(f, "trainer.row_arrivals");
    k.row_collisions = get_int(f, "trainer.row_collisions");
    k.acc_n = get_int(f, "trainer.acc_n");
    k.row_time = get_float(f, "trainer.row_time");
    k.row_avg_sum = get_float(f, "trainer.row_avg_sum");
    k.acc_policy = get_float(f, "trainer.acc_policy");
    k.acc_value = get_float(f, "trainer.acc_value");
    k.acc_entropy = get_float(f, "trainer.acc_entropy");
    k.acc_noise = get_float(f, "trainer.acc_noise");
    k.elapsed_s = get_float(f, "trainer.elapsed_s");
    episodes_csv = cut_log(ep_path, k.env_steps);
    updates_csv = cut_log(up_path, k.env_steps);
  } else {
    env.reset(seed);
    write_file_atomic((dir / "config.yaml").string(), bind_run_config(c).to_yaml());
  }
  // Policy selection: every train.select_every env steps the deterministic policy is
  // evaluated on targets drawn apart from the final evaluation's; the best so far (success
  // rate, then fewer steps) is kept as a full checkpoint in DIR/best.
  const std::string sel_path = (dir / "selection.csv").string();
  std::string selection_csv;
  double best_success = -1.0, best_steps = 0.0;
  if (opts.resume && fs::exists(sel_path)) {
    selection_csv = cut_log(sel_path, k.env_steps);
    std::istringstream in(selection_csv);
    std::string line;
    while (std::getline(in, line)) {  // index,env_steps,success,collision,timeout,mean_steps,best
      std::vector<std::string> f;
      std::stringstream ls(line);
      for (std::string x; std::getline(ls, x, ',');) f.push_back(x);
      if (f.size() >= 7 && f[6] == "1")
        best_success = std::stod(f[2]), best_steps = std::stod(f[5]);
    }
  }
  auto flush_logs = [&] {
    write_file_atomic(ep_path, std::string(kEpisodesHeader) + "\n" + episodes_csv);
    write_file_atomic(up_path, std::string(kUpdatesHeader) + "\n" + updates_csv);
    if (c.train.select_every > 0)
      write_file_atomic(sel_path,
                        "selection,env_steps,success_rate,collision_rate,timeout_rate,mean_steps,"
                        "best\n" +
                            selection_csv);
  };
  flush_logs();

  const TrainSettings& ts = c.train;
  const BatchState& st = env.state();
  const auto t0 = Clock::now();
  const double elapsed0 = k.elapsed_s;
  auto last_print = t0, last_flush = t0, last_checkpoint = t0;
  // Statistics since the last updates.csv row (kept in checkpoints), and since the last
  // progress line.
  struct Window {
    int64_t episodes = 0, arrivals = 0, collisions = 0;
    double avg_sum = 0.0;
  } row, line;
  int64_t steps_at_row = opts.resume ? k.steps_at_row : k.env_steps;
  double row_time = k.row_time;
  row.episodes = k.row_episodes, row.arrivals = k.row_arrivals, row.collisions = k.row_collisions;
  row.avg_sum = k.row_avg_sum;
  UpdateStats acc{k.acc_policy, k.acc_value, k.acc_entropy, k.acc_noise};
  int acc_n = int(k.acc_n);
  auto sync = [&] {  // before each checkpoint
    k.elapsed_s = elapsed0 + seconds_since(t0);
    k.steps_at_row = steps_at_row, k.row_time = row_time;
    k.row_episodes = row.episodes, k.row_arrivals = row.arrivals;
    k.row_collisions = row.collisions, k.row_avg_sum = row.avg_sum;
    k.acc_policy = acc.policy_loss, k.acc_value = acc.value_loss;
    k.acc_entropy = acc.entropy, k.acc_noise = acc.noise_scale, k.acc_n = acc_n;
  };
  if (!opts.quiet)
    std::printf("train: %s%s on %s, %d instances, %s, %lld env steps -> %s\n",
                c.preset.empty() ? "" : (c.preset + ": ").c_str(), ts.algo.c_str(),
                c.env.world.c_str(), n, (std::to_string(thread_budget()) + " thread(s)").c_str(),
                (long long)ts.steps, opts.out_dir.c_str());

  // Runs to train.steps, then on to the end of a rollout in progress (PPO), so that the final
  // checkpoint sits on an update boundary.
  while (k.env_steps < ts.steps || !agent->at_boundary()) {
    if (agent->wants_env_reset()) {  // the reference PPO: every rollout starts from reset()
      env.reset(stream_key(seed, 0x524F4C4Cull /* "ROLL" */, uint64_t(k.rollouts)));
      std::fill(seg_len.begin(), seg_len.end(), 0.0f);
      std::fill(seg_ret.begin(), seg_ret.end(), 0.0f);
    }
    agent->act(st, env.action_block(), k.step);
    env.step();
    ++k.step;
    k.env_steps += n;
    agent->observe(st, k.env_steps);
    for (int i = 0; i < n; ++i) {
      seg_len[size_t(i)] += 1.0f;
      seg_ret[size_t(i)] += st.reward[i];
      if (!st.terminated[i] && !st.truncated[i]) continue;
      const double len = seg_len[size_t(i)], ret = seg_ret[size_t(i)];
      const double avg = ret / len;
      char b[192];
      std::snprintf(b, sizeof b, "%lld,%lld,%d,%d,%s,%s,%s,%d,%d\n", (long long)k.episodes,
                    (long long)k.env_steps, i, int(len), num(ret).c_str(), num(avg).c_str(),
                    outcome_name(st.outcome[i]), int(st.ended_stage[i]), int(st.episode_end[i]));
      episodes_csv += b;
      ++k.episodes;
      for (Window* w : {&row, &line}) {
        ++w->episodes;
        w->arrivals += st.outcome[i] == kArrival;
        w->collisions += st.outcome[i] == kCollision;
        w->avg_sum += avg;
      }
      seg_len[size_t(i)] = seg_ret[size_t(i)] = 0.0f;
    }
    bool updated = false;
    while (agent->update_due()) {
      const UpdateStats u = agent->update();
      updated = true;
      if (dynamic_cast<Ppo*>(agent.get())) ++k.rollouts;
      acc.policy_loss += u.policy_loss, acc.value_loss += u.value_loss;
      acc.entropy = u.entropy, acc.noise_scale = u.noise_scale;
      ++acc_n;
      if (acc_n < std::max(1, ts.log_every)) continue;
      const double now = elapsed0 + seconds_since(t0);
      const double dt = now - row_time;
      char b[512];
      std::snprintf(b, sizeof b, "%lld,%lld,%.3f,%s,%s,%s,%s,%s,%lld,%s,%s,%s\n",
                    (long long)agent->updates(), (long long)k.env_steps, now,
                    num(dt > 0 ? double(k.env_steps - steps_at_row) / dt : NAN).c_str(),
                    num(acc.policy_loss / acc_n).c_str(), num(acc.value_loss / acc_n).c_str(),
                    num(acc.entropy).c_str(), num(acc.noise_scale).c_str(), (long long)row.episodes,
                    num(row.episodes ? double(row.arrivals) / row.episodes : NAN).c_str(),
                    num(row.episodes ? double(row.collisions) / row.episodes : NAN).c_str(),
                    num(row.episodes ? row.avg_sum / row.episodes : NAN).c_str());
      updates_csv += b;
      row = Window{};
      acc = UpdateStats{0, 0, 0, 0};
      acc_n = 0;
      row_time = now;
      steps_at_row = k.env_steps;
    }
    if (ts.select_every > 0 && agent->at_boundary() &&
        k.env_steps / ts.select_every > (k.env_steps - n) / ts.select_every) {
      const int64_t index = k.env_steps / ts.select_every;
      const EvalResult r = evaluate(*agent, c.env, ts.select_episodes,
                                    stream_key(seed, 0x53454C45ull /* "SELE" */, uint64_t(index)));
      const bool best = r.success_rate > best_success ||
                        (r.success_rate == best_success && r.mean_steps < best_steps);
      char b[256];
      std::snprintf(b, sizeof b, "%lld,%lld,%s,%s,%s,%s,%d\n", (long long)index,
                    (long long)k.env_steps, num(r.success_rate).c_str(),
                    num(r.collision_rate).c_str(), num(r.timeout_rate).c_str(),
                    num(r.mean_steps).c_str(), best ? 1 : 0);
      selection_csv += b;
      if (best) {
        best_success = r.success_rate, best_steps = r.mean_steps;
        sync();
        save_checkpoint((dir / "best").string(), c, *agent, env, k, seg_len, seg_ret);
      }
      if (!opts.quiet)
        std::printf("select: %s env steps: success %.3f collision %.3f%s\n",
                    human(double(k.env_steps)).c_str(), r.success_rate, r.collision_rate,
                    best ? "  (best so far: kept in best/)" : "");
    }
    const bool by_count = ts.checkpoint_every > 0 && agent->updates() % ts.checkpoint_every == 0;
    const bool by_time = ts.checkpoint_s > 0 && seconds_since(last_checkpoint) >= ts.checkpoint_s;
    if (updated && (by_count || by_time) && !agent->update_due() && agent->at_boundary()) {
      sync();
      flush_logs();
      save_checkpoint(opts.out_dir, c, *agent, env, k, seg_len, seg_ret);
      last_checkpoint = Clock::now();
      last_flush = Clock::now();
    } else if (seconds_since(last_flush) > 30.0) {
      flush_logs();
      last_flush = Clock::now();
    }
    if (!opts.quiet && ts.progress_s > 0 && seconds_since(last_print) >= ts.progress_s) {
      const double el = seconds_since(t0);
      const double rate = double(k.env_steps) / std::max(1e-9, el + elapsed0);
      const double eta = double(ts.steps - k.env_steps) / std::max(1e-9, rate);
      std::printf(
          "[%s] %s/%s steps (%.0f%%)  %s steps/s  updates %lld  episodes %lld  success %s  "
          "collision %s  reward/step %s  eta %s\n",
          clock_text(el + elapsed0).c_str(), human(double(k.env_steps)).c_str(),
          human(double(ts.steps)).c_str(), 100.0 * double(k.env_steps) / double(ts.steps),
          human(rate).c_str(), (long long)agent->updates(), (long long)k.episodes,
          line.episodes ? num(double(line.arrivals) / line.episodes).c_str() : "-",
          line.episodes ? num(double(line.collisions) / line.episodes).c_str() : "-",
          line.episodes ? num(line.avg_sum / line.episodes).c_str() : "-", clock_text(eta).c_str());
      std::fflush(stdout);
      line = Window{};
      last_print = Clock::now();
    }
  }
  TrainSummary sum;
  sync();
  flush_logs();
  save_checkpoint(opts.out_dir, c, *agent, env, k, seg_len, seg_ret);
  sum.env_steps = k.env_steps;
  sum.episodes = k.episodes;
  sum.updates = agent->updates();
  sum.wall_s = k.elapsed_s;
  sum.env_steps_per_s = double(k.env_steps) / std::max(1e-9, k.elapsed_s);
  if (!opts.quiet)
    std::printf("train: done: %s env steps, %lld episodes, %lld updates in %s (%s steps/s)\n",
                human(double(k.env_steps)).c_str(), (long long)k.episodes, (long long)sum.updates,
                clock_text(sum.wall_s).c_str(), human(sum.env_steps_per_s).c_str());
  if (ts.eval_episodes > 0) {
    // With selection on, the final evaluation is of the kept policy (DIR/best).
    const bool use_best = ts.select_every > 0 && fs::exists(dir / "best" / "checkpoint");
    std::unique_ptr<Agent> best;
    if (use_best) best = load_checkpoint((dir / "best").string()).agent;
    sum.eval = evaluate(use_best ? *best : *agent, c.env, ts.eval_episodes, seed);
    sum.evaluated = true;
    write_file_atomic((dir / "eval.json").string(),
                      eval_json(sum.eval, c.env.world,
                                (dir / (use_best ? "best/checkpoint" : "checkpoint")).string()));
    if (!opts.quiet)
      std::printf(
          "eval: %d episodes: success %.3f  collision %.3f  timeout %.3f  impassable %.3f  "
          "targets %.2f/%d  path %.2f m  steps %.1f -> %s\n",
          sum.eval.episodes, sum.eval.success_rate, sum.eval.collision_rate, sum.eval.timeout_rate,
          sum.eval.impassable_rate, sum.eval.mean_targets_collected, sum.eval.targets_per_episode,
          sum.eval.mean_path_length_m, sum.eval.mean_steps, (dir / "eval.json").c_str());
  }
  return sum;
}

}  // namespace batchnav
