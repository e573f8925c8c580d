#include "learners/trainer.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "core/stop_signal.hpp"
#include "learners/progress_text.hpp"

namespace fs = std::filesystem;

namespace batchnav {

namespace {

const char* kEpisodesHeader =
    "episode,env_steps,instance,length,return,avg_reward_per_step,outcome,stage,episode_end";
const char* kUpdatesHeader =
    "update,env_steps,elapsed_s,env_steps_per_s,policy_loss,value_loss,entropy,noise_scale,"
    "episodes,success_rate,collision_rate,avg_reward_per_step";
const char* kSelectionHeader =
    "selection,env_steps,success_rate,collision_rate,timeout_rate,mean_steps,best";

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::string num(double v) {
  if (!std::isfinite(v)) return "";
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

const char* outcome_name(uint8_t o) {
  return o == kArrival      ? "arrival"
         : o == kCollision  ? "collision"
         : o == kImpassable ? "impassable"
                            : "timeout";
}

// A best=1 row of selection.csv (index,env_steps,success,collision,timeout,mean_steps,best):
// its success rate and mean steps, for a checkpoint that does not hold them.
bool best_of_row(const std::string& row, double& success, double& steps) {
  std::vector<std::string> f;
  size_t a = 0;
  for (size_t b; (b = row.find(',', a)) != std::string::npos; a = b + 1)
    f.push_back(row.substr(a, b - a));
  f.push_back(row.substr(a));
  if (f.size() < 7 || f[6] != "1") return false;
  char *e1 = nullptr, *e2 = nullptr;
  success = std::strtod(f[2].c_str(), &e1);
  steps = std::strtod(f[5].c_str(), &e2);
  return !f[2].empty() && !f[5].empty() && *e1 == '\0' && *e2 == '\0';
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

constexpr const char* kLockPurpose = "a training run";

// A folder a run started in that holds no checkpoint yet: a training run's lock file (written
// before anything else, and not by users) and nothing but the files a run writes, or their
// temporaries (a run killed before its first checkpoint).
bool stopped_before_first_checkpoint(const std::string& dir) {
  const fs::path d(dir);
  std::error_code ec;
  if (has_checkpoint(dir)) return false;
  std::ifstream lock(d / FolderLock::kFileName);
  std::string line;
  const std::string purpose = std::string(" ") + kLockPurpose;
  if (!std::getline(lock, line) || line.size() < purpose.size() ||
      line.compare(line.size() - purpose.size(), purpose.size(), purpose) != 0)
    return false;
  fs::directory_iterator it(d, ec);
  if (ec) return false;
  for (const auto& e : it) {
    const std::string name = e.path().filename().string();
    bool ours = false;
    for (const char* f : {FolderLock::kFileName, "config.yaml", "episodes.csv", "updates.csv",
                          "selection.csv", "eval.json", "checkpoint", "best"})
      ours = ours || name == f || name.rfind(std::string(f) + ".tmp.", 0) == 0;
    if (!ours) return false;
  }
  return true;
}

}  // namespace

// ---- starting and resuming --------------------------------------------------------------

Trainer::Trainer(const RunConfig& config, const TrainOptions& opts)
    : c_(config), opts_(opts), dir_(opts.out_dir) {
  if (dir_.empty()) throw std::runtime_error("train: an output folder is needed (--out)");
  CheckpointFiles cf;
  if (opts.resume) {
    std::error_code ec;
    if (!fs::is_directory(dir_, ec))
      throw std::runtime_error(dir_ + ": no such folder (--resume takes the folder of a run)");
    const fs::path d(dir_);
    // Nothing is written (not even the lock file) into a folder that is not a run.
    if (!has_checkpoint(dir_) && !fs::exists(d / FolderLock::kFileName, ec))
      throw CheckpointError((d / "checkpoint" / "checkpoint.json").string() +
                            ": no checkpoint here (expected the folder of a training run)");
    lock_ = std::make_unique<FolderLock>(dir_, kLockPurpose);
    // What writers killed mid-write left behind (the lock says no writer is at work here).
    for (const fs::path& sub : {d, d / "checkpoint", d / "best", d / "best" / "checkpoint"})
      remove_stale_temporaries(sub.string(), true);
    if (!has_checkpoint(dir_) && stopped_before_first_checkpoint(dir_)) {
      const std::string config = (d / "config.yaml").string();
      throw CheckpointError(
          dir_ +
          ": this run stopped before its first checkpoint (one is written every "
          "train.checkpoint_every updates, train.checkpoint_s seconds, on Ctrl-C and at "
          "the end), so there is nothing to resume: start it again with " +
          (fs::exists(config, ec) ? "`batchnav train --config " + config + " --out " + dir_ + "`"
                                  : "the `batchnav train` command that started it"));
    }
    cf = read_checkpoint(dir_);
    c_ = cf.config;
    if (opts.threads >= 0) c_.env.threads = opts.threads;
  } else {
    prepare_fresh_folder();
  }
  continue_nonfinite_ = c_.train.on_nonfinite == "continue";
  set_thread_budget(c_.env.threads);
  seed_ = uint64_t(c_.env.seed);
  env_ = std::make_unique<BatchEnv>(c_.env);
  agent_ = make_agent(c_, env_->obs_dim());
  t_.segment_length.assign(size_t(env_->n_envs()), 0.0f);
  t_.segment_return.assign(size_t(env_->n_envs()), 0.0f);
  if (opts.resume)
    start_resumed(cf);
  else
    start_fresh();
  elapsed0_ = t_.k.elapsed_s;
  t0_ = last_print_ = last_flush_ = last_checkpoint_ = Clock::now();
  if (!opts_.quiet) print_start();
}

Trainer::~Trainer() = default;

// A fresh run's folder, created and locked: new or empty (but for a lock file), a run that
// stopped before its first checkpoint, or with opts_.force anything but a run with one.
void Trainer::prepare_fresh_folder() {
  const fs::path d(dir_);
  std::error_code ec;
  const bool exists = fs::exists(d, ec);
  if (exists && !fs::is_directory(d, ec))
    throw std::runtime_error(dir_ + ": exists and is not a folder (--out names the run's folder)");
  auto holds_run = [&] {
    if (has_checkpoint(dir_))
      throw std::runtime_error(dir_ + " already holds a run: continue it with --resume " + dir_ +
                               ", or choose another --out");
  };
  bool restart = false;  // a run of ours that stopped before its first checkpoint
  if (exists) {
    holds_run();
    bool empty = true;
    fs::directory_iterator it(d, ec);
    if (ec) throw std::runtime_error(dir_ + ": cannot read the folder: " + ec.message());
    for (const auto& e : it)
      if (e.path().filename() != FolderLock::kFileName) empty = false;
    restart = !empty && stopped_before_first_checkpoint(dir_);
    if (!empty && !opts_.force && !restart)
      throw std::runtime_error(
          dir_ +
          " is not empty and holds no batchnav run: its files could be replaced "
          "(config.yaml, episodes.csv, updates.csv, eval.json, ...); choose another "
          "--out, or pass --force to start the run there");
  }
  // The config file is never written: not as config.yaml (which must then hold this config
  // already), nor as any other file of the run.
  if (!opts_.config_file.empty()) {
    for (const char* name : {"config.yaml", "episodes.csv", "updates.csv", "selection.csv",
                             "eval.json", "checkpoint", "best"}) {
      const fs::path ours = d / name;
      const fs::path given = fs::weakly_canonical(opts_.config_file, ec);
      const fs::path canon = fs::weakly_canonical(ours, ec);
      const bool same = fs::exists(ours, ec) && fs::equivalent(opts_.config_file, ours, ec);
      const auto rel = given.lexically_relative(canon);
      const bool inside = !rel.empty() && *rel.begin() != ".." && rel != ".";
      if (same && std::string(name) == "config.yaml") {
        // It must already hold the resolved config, which the run would write there.
        RunConfig bound = c_;
        if (read_text(opts_.config_file) != bind_run_config(bound).to_yaml())
          throw std::runtime_error(
              "the --config file " + opts_.config_file + " is " + ours.string() +
              ", where the run writes its resolved config, and its text differs (comments, key "
              "order, overrides): copy it elsewhere or choose another --out");
        continue;
      }
      if (same || inside)
        throw std::runtime_error("the --config file " + opts_.config_file + " is " + ours.string() +
                                 (inside ? "/..." : "") +
                                 ", which the run writes: copy it elsewhere or choose another "
                                 "--out");
    }
  }
  create_directories_durable(dir_);
  lock_ = std::make_unique<FolderLock>(dir_, kLockPurpose);
  holds_run();  // again under the lock: another process may have started one meanwhile
  // A run that stopped before its first checkpoint starts again from nothing: its policy
  // selection (best/) and its writers' temporaries go.
  if (restart) {
    fs::remove_all(d / "best", ec);
    for (const fs::path& sub : {d, d / "checkpoint"}) remove_stale_temporaries(sub.string(), true);
  }
}

void Trainer::start_fresh() {
  env_->reset(seed_);
  RunConfig bound = c_;
  const std::string yaml = bind_run_config(bound).to_yaml();
  const fs::path config = fs::path(dir_) / "config.yaml";
  std::error_code ec;
  // The --config file itself holds this text already (prepare_fresh_folder): not rewritten.
  if (opts_.config_file.empty() || !fs::exists(config, ec) ||
      !fs::equivalent(opts_.config_file, config, ec))
    write_file_atomic(config.string(), yaml);
  open_logs(false);
}

void Trainer::start_resumed(CheckpointFiles& cf) {
  restore_checkpoint_state(cf.state, *agent_, *env_, t_);
  check_manifest_counters(cf, t_.k.env_steps, agent_->updates());
  saved_at_ = t_.k.env_steps;
  open_logs(true);
}

// Fresh: the logs with their headers. Resumed: cut back to the checkpoint, the episode count
// checked against the checkpoint's, and the selection's best read back if the checkpoint
// does not hold it.
void Trainer::open_logs(bool resume) {
  const fs::path d(dir_);
  const std::string ep = (d / "episodes.csv").string(), up = (d / "updates.csv").string(),
                    sel = (d / "selection.csv").string();
  const bool selecting = c_.train.select_every > 0;
  if (!resume) {
    episodes_log_.create(ep, kEpisodesHeader);
    updates_log_.create(up, kUpdatesHeader);
    if (selecting) selection_log_.create(sel, kSelectionHeader);
  } else {
    const int64_t S = t_.k.env_steps;
    const int64_t rows = episodes_log_.resume(ep, kEpisodesHeader, S);
    if (rows != t_.k.episodes)
      throw CheckpointError(ep + ": " + std::to_string(rows) + " episodes up to env step " +
                            std::to_string(S) + ", the checkpoint counts " +
                            std::to_string(t_.k.episodes) + ": the log was lost or edited");
    updates_log_.resume(up, kUpdatesHeader, S);
    if (selecting && fs::exists(sel)) {
      double success = 0, steps = 0;
      const bool read_best = !t_.best_known;
      selection_log_.resume(sel, kSelectionHeader, S, [&](const std::string& row) {
        if (read_best && best_of_row(row, success, steps))
          t_.best_success = success, t_.best_steps = steps;
      });
    } else if (selecting) {
      selection_log_.create(sel, kSelectionHeader);
    }
  }
  for (RunLog* log : {&episodes_log_, &updates_log_, &selection_log_})
    if (log->is_open()) log->flush();
}

void Trainer::print_start() const {
  std::printf("train: %s%s on %s, %d instances, %s, %lld env steps -> %s\n",
              c_.preset.empty() ? "" : (c_.preset + ": ").c_str(), c_.train.algo.c_str(),
              c_.env.world.c_str(), env_->n_envs(),
              (std::to_string(thread_budget()) + " thread(s)").c_str(), (long long)c_.train.steps,
              dir_.c_str());
}

double Trainer::elapsed() const {
  return elapsed0_ + seconds_since(t0_);
}

// ---- the step ---------------------------------------------------------------------------

bool Trainer::done() const {
  return (t_.k.env_steps >= c_.train.steps || stop_) && agent_->at_boundary();
}

void Trainer::step() {
  BatchEnv& env = *env_;
  if (agent_->wants_env_reset()) {  // the reference PPO: every rollout starts from reset()
    env.reset(stream_key(seed_, 0x524F4C4Cull /* "ROLL" */, uint64_t(t_.k.rollouts)));
    std::fill(t_.segment_length.begin(), t_.segment_length.end(), 0.0f);
    std::fill(t_.segment_return.begin(), t_.segment_return.end(), 0.0f);
  }
  agent_->act(env.state(), env.action_block(), t_.k.step);
  env.step();
  ++t_.k.step;
  t_.k.env_steps += env.n_envs();
  agent_->observe(env.state(), t_.k.env_steps);
  log_segment_ends();
  const bool updated = run_due_updates();
  maybe_select();
  maybe_checkpoint(updated);
  if (opts_.stop_on_signals) poll_signals();
  const float every = c_.train.progress_s;
  if (!opts_.quiet && every > 0 && seconds_since(last_print_) >= every) print_progress();
}

// One episodes.csv row per segment that ended in this step.
void Trainer::log_segment_ends() {
  const BatchState& st = env_->state();
  TrainerCounters& k = t_.k;
  for (int i = 0; i < st.n; ++i) {
    float& seg_len = t_.segment_length[size_t(i)];
    float& seg_ret = t_.segment_return[size_t(i)];
    seg_len += 1.0f;
    seg_ret += st.reward[i];
    if (!st.terminated[i] && !st.truncated[i]) continue;
    const double len = seg_len, ret = seg_ret;
    const double avg = ret / len;
    char b[192];
    std::snprintf(b, sizeof b, "%lld,%lld,%d,%d,%s,%s,%s,%d,%d", (long long)k.episodes,
                  (long long)k.env_steps, i, int(len), num(ret).c_str(), num(avg).c_str(),
                  outcome_name(st.outcome[i]), int(st.ended_stage[i]), int(st.episode_end[i]));
    episodes_log_.append(b);
    ++k.episodes;
    ++k.row_episodes, ++line_.episodes;
    k.row_arrivals += st.outcome[i] == kArrival, line_.arrivals += st.outcome[i] == kArrival;
    k.row_collisions += st.outcome[i] == kCollision;
    line_.collisions += st.outcome[i] == kCollision;
    k.row_avg_sum += avg, line_.avg_sum += avg;
    seg_len = seg_ret = 0.0f;
  }
}

// Every update round due; an updates.csv row each train.log_every. Returns whether one ran.
bool Trainer::run_due_updates() {
  TrainerCounters& k = t_.k;
  bool updated = false;
  while (agent_->update_due()) {
    const UpdateStats u = agent_->update();
    check_finite(u);
    updated = true;
    k.rollouts = agent_->rollouts();
    k.acc_policy += u.policy_loss, k.acc_value += u.value_loss;
    k.acc_entropy = u.entropy, k.acc_noise = u.noise_scale;
    ++k.acc_n;
    if (k.acc_n >= std::max(1, c_.train.log_every)) write_update_row();
  }
  return updated;
}

// A NaN or infinite loss: stop (the checkpoint on disk is the last good one) or, with
// train.on_nonfinite=continue, count it and go on (a checkpoint is still refused while a
// parameter is not finite: it could not be resumed).
void Trainer::check_finite(const UpdateStats& u) {
  if (std::isfinite(u.policy_loss) && std::isfinite(u.value_loss)) return;
  const bool policy_bad = !std::isfinite(u.policy_loss);
  const double v = policy_bad ? u.policy_loss : u.value_loss;
  const std::string what = std::string(policy_bad ? "the policy loss" : "the value loss") + " is " +
                           (std::isnan(v) ? "NaN" : "infinite");
  if (continue_nonfinite_) {
    if (nonfinite_updates_++ == 0)  // once, on stderr even with --quiet
      std::fprintf(stderr, "train: warning: update %lld: %s (train.on_nonfinite=continue)\n",
                   (long long)agent_->updates(), what.c_str());
    return;
  }
  throw NonFiniteError(
      "update " + std::to_string(agent_->updates()) + " (env step " +
      std::to_string(t_.k.env_steps) + "): " + what + ": the run stopped; " +
      (saved_at_ >= 0 ? "its last good checkpoint (env step " + std::to_string(saved_at_) +
                            ") is in " + (fs::path(dir_) / "checkpoint").string() + " as it was"
                      : std::string("no checkpoint had been written yet")) +
      " (lower the learning rates, or train.on_nonfinite=continue to go on past such updates)");
}

// The first SIGINT or SIGTERM: stop at the next update boundary, with a checkpoint.
void Trainer::poll_signals() {
  if (signal_ || !StopSignals::received()) return;
  signal_ = StopSignals::received();
  stop_ = true;
  if (!opts_.quiet) {
    std::printf(
        "train: %s: stopping at the next update boundary with a checkpoint (again: "
        "stop at once)\n",
        StopSignals::name(signal_));
    std::fflush(stdout);
  }
}

void Trainer::write_update_row() {
  TrainerCounters& k = t_.k;
  UpdateRow r;
  r.update = agent_->updates();
  r.env_steps = k.env_steps;
  r.elapsed_s = elapsed();
  const double dt = r.elapsed_s - k.row_time;
  r.env_steps_per_s = dt > 0 ? double(k.env_steps - k.steps_at_row) / dt : NAN;
  r.policy_loss = k.acc_policy / double(k.acc_n);
  r.value_loss = k.acc_value / double(k.acc_n);
  r.entropy = k.acc_entropy, r.noise_scale = k.acc_noise;
  r.episodes = k.row_episodes;
  const double e = double(k.row_episodes);
  r.success_rate = k.row_episodes ? double(k.row_arrivals) / e : NAN;
  r.collision_rate = k.row_episodes ? double(k.row_collisions) / e : NAN;
  r.avg_reward_per_step = k.row_episodes ? k.row_avg_sum / e : NAN;
  char b[512];
  std::snprintf(b, sizeof b, "%lld,%lld,%.3f,%s,%s,%s,%s,%s,%lld,%s,%s,%s", (long long)r.update,
                (long long)r.env_steps, r.elapsed_s, num(r.env_steps_per_s).c_str(),
                num(r.policy_loss).c_str(), num(r.value_loss).c_str(), num(r.entropy).c_str(),
                num(r.noise_scale).c_str(), (long long)r.episodes, num(r.success_rate).c_str(),
                num(r.collision_rate).c_str(), num(r.avg_reward_per_step).c_str());
  updates_log_.append(b);
  k.row_episodes = k.row_arrivals = k.row_collisions = 0;
  k.row_avg_sum = 0.0;
  k.acc_policy = k.acc_value = k.acc_entropy = k.acc_noise = 0.0;
  k.acc_n = 0;
  k.row_time = r.elapsed_s;
  k.steps_at_row = k.env_steps;
  report(TrainReport{k.env_steps, k.episodes, agent_->updates(), &r, nullptr});
}

// Policy selection: every train.select_every env steps (at an update boundary) the
// deterministic policy is evaluated on targets drawn apart from the final evaluation's; the
// best so far (success rate, then fewer steps) is kept as a full checkpoint in DIR/best.
void Trainer::maybe_select() {
  const TrainSettings& ts = c_.train;
  const int64_t steps = t_.k.env_steps, n = env_->n_envs();
  if (ts.select_every <= 0 || !agent_->at_boundary() ||
      steps / ts.select_every <= (steps - n) / ts.select_every)
    return;
  const int64_t index = steps / ts.select_every;
  const EvalResult r = evaluate(*agent_, c_.env, ts.select_episodes,
                                stream_key(seed_, 0x53454C45ull /* "SELE" */, uint64_t(index)));
  const bool best = r.success_rate > t_.best_success ||
                    (r.success_rate == t_.best_success && r.mean_steps < t_.best_steps);
  char b[256];
  std::snprintf(b, sizeof b, "%lld,%lld,%s,%s,%s,%s,%d", (long long)index, (long long)steps,
                num(r.success_rate).c_str(), num(r.collision_rate).c_str(),
                num(r.timeout_rate).c_str(), num(r.mean_steps).c_str(), best ? 1 : 0);
  selection_log_.append(b);
  if (best) {
    t_.best_success = r.success_rate, t_.best_steps = r.mean_steps;
    save((fs::path(dir_) / "best").string());
  }
  if (!opts_.quiet)
    std::printf("select: %s env steps: success %.3f collision %.3f%s\n",
                human(double(steps)).c_str(), r.success_rate, r.collision_rate,
                best ? "  (best so far: kept in best/)" : "");
  report(TrainReport{steps, t_.k.episodes, agent_->updates(), nullptr, &r});
}

// Every train.checkpoint_every updates, or train.checkpoint_s seconds, once the due updates
// are done and at an update boundary; the logs reach the OS every 30 s in between.
void Trainer::maybe_checkpoint(bool updated) {
  const TrainSettings& ts = c_.train;
  const bool by_count = ts.checkpoint_every > 0 && agent_->updates() % ts.checkpoint_every == 0;
  const bool by_time = ts.checkpoint_s > 0 && seconds_since(last_checkpoint_) >= ts.checkpoint_s;
  if (updated && (by_count || by_time) && !agent_->update_due() && agent_->at_boundary()) {
    save(dir_);
    last_checkpoint_ = last_flush_ = Clock::now();
  } else if (seconds_since(last_flush_) > 30.0) {
    for (RunLog* log : {&episodes_log_, &updates_log_, &selection_log_})
      if (log->is_open()) log->flush();
    last_flush_ = Clock::now();
  }
}

// A checkpoint of the run into run_dir. The run's own (run_dir == DIR) first puts its logs on
// disk: the checkpoint counts their rows.
void Trainer::save(const std::string& run_dir) {
  t_.k.elapsed_s = elapsed();
  const bool main = run_dir == dir_;
  if (main)
    for (RunLog* log : {&episodes_log_, &updates_log_, &selection_log_})
      if (log->is_open()) log->sync();
  write_checkpoint(run_dir, c_, checkpoint_state(c_, *agent_, *env_, t_), t_.k.env_steps,
                   agent_->updates());
  if (main) saved_at_ = t_.k.env_steps;
}

void Trainer::report(const TrainReport& r) {
  if (opts_.on_report && !opts_.on_report(r)) stop_ = true;
}

void Trainer::print_progress() {
  const TrainerCounters& k = t_.k;
  const double el = elapsed();
  const double rate = double(k.env_steps) / std::max(1e-9, el);
  const double eta = double(c_.train.steps - k.env_steps) / std::max(1e-9, rate);
  const double e = double(line_.episodes);
  std::printf(
      "[%s] %s/%s steps (%.0f%%)  %s steps/s  updates %lld  episodes %lld  success %s  "
      "collision %s  reward/step %s  eta %s\n",
      clock_text(el).c_str(), human(double(k.env_steps)).c_str(),
      human(double(c_.train.steps)).c_str(), 100.0 * double(k.env_steps) / double(c_.train.steps),
      human(rate).c_str(), (long long)agent_->updates(), (long long)k.episodes,
      line_.episodes ? num(double(line_.arrivals) / e).c_str() : "-",
      line_.episodes ? num(double(line_.collisions) / e).c_str() : "-",
      line_.episodes ? num(line_.avg_sum / e).c_str() : "-", clock_text(eta).c_str());
  std::fflush(stdout);
  line_ = Window{};
  last_print_ = Clock::now();
}

// ---- the end ----------------------------------------------------------------------------

TrainSummary Trainer::finish() {
  const TrainerCounters& k = t_.k;
  if (saved_at_ != k.env_steps) save(dir_);  // else the checkpoint on disk is of this state
  for (RunLog* log : {&episodes_log_, &updates_log_, &selection_log_})
    if (log->is_open()) log->sync();
  TrainSummary sum;
  sum.env_steps = k.env_steps;
  sum.episodes = k.episodes;
  sum.updates = agent_->updates();
  sum.wall_s = elapsed();
  sum.env_steps_per_s = double(k.env_steps) / std::max(1e-9, sum.wall_s);
  sum.stopped = stop_ && k.env_steps < c_.train.steps;
  sum.signal = sum.stopped ? signal_ : 0;
  if (!opts_.quiet)
    std::printf("train: %s: %s env steps, %lld episodes, %lld updates in %s (%s steps/s)\n",
                sum.stopped ? "stopped" : "done", human(double(k.env_steps)).c_str(),
                (long long)k.episodes, (long long)sum.updates, clock_text(sum.wall_s).c_str(),
                human(sum.env_steps_per_s).c_str());
  if (sum.stopped && !opts_.quiet)
    std::printf(
        "train: the checkpoint at %lld env steps is in %s: continue with `batchnav train "
        "--resume %s`\n",
        (long long)k.env_steps, (fs::path(dir_) / "checkpoint").c_str(), dir_.c_str());
  const TrainSettings& ts = c_.train;
  if (ts.eval_episodes <= 0 || sum.stopped) return sum;
  std::string source;
  sum.eval = evaluate_policy(&source);
  sum.evaluated = true;
  const fs::path dir(dir_);
  write_file_atomic((dir / "eval.json").string(), eval_json(sum.eval, c_.env.world, source));
  if (!opts_.quiet)
    std::printf(
        "eval: %d episodes: success %.3f  collision %.3f  timeout %.3f  impassable %.3f  "
        "targets %.2f/%d  path %.2f m  steps %.1f -> %s\n",
        sum.eval.episodes, sum.eval.success_rate, sum.eval.collision_rate, sum.eval.timeout_rate,
        sum.eval.impassable_rate, sum.eval.mean_targets_collected, sum.eval.targets_per_episode,
        sum.eval.mean_path_length_m, sum.eval.mean_steps, (dir / "eval.json").c_str());
  return sum;
}

EvalResult Trainer::evaluate_policy(std::string* source) {
  // With selection on, the evaluation is of the kept policy (DIR/best).
  const fs::path dir(dir_);
  const bool use_best = c_.train.select_every > 0 && has_checkpoint((dir / "best").string());
  std::unique_ptr<Agent> best;
  if (use_best) best = load_checkpoint((dir / "best").string()).agent;
  if (source) *source = (dir / (use_best ? "best/checkpoint" : "checkpoint")).string();
  return evaluate(use_best ? *best : *agent_, c_.env, std::max(1, c_.train.eval_episodes), seed_);
}

TrainSummary Trainer::run() {
  while (!done()) step();
  return finish();
}

TrainSummary train(const RunConfig& config, const TrainOptions& opts) {
  return Trainer(config, opts).run();
}

}  // namespace batchnav
