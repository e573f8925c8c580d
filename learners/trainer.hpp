// The in-process trainer: one BatchEnv, one Agent, and the loop between them. Each batched step
// (Trainer::step) the agent writes the actions of every instance into the env's action block,
// the env steps, the agent reads reward / terminated / truncated / final_obs in place, and then
// whatever is due runs: update rounds, a selection evaluation, a checkpoint, a progress line.
// Nothing is copied between the simulator and the learner except into the learner's own
// buffers. A report callback sees every updates.csv row and selection result, and may stop the
// run (the sweeps' early stopping).
//
// A run folder holds: config.yaml (the resolved config), episodes.csv (one row per segment),
// updates.csv (one row per `train.log_every` updates), selection.csv and best/ (with
// train.select_every), checkpoint/ (learners/checkpoint.hpp), and eval.json after the final
// evaluation. The logs are append-only (learners/run_log.hpp) and checkpoints kill-safe, so a
// run killed at any moment resumes from its last checkpoint (`--resume DIR`): the logs are cut
// back to it and the run goes on exactly as an uninterrupted one would.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include "core/folder_lock.hpp"
#include "envs/env.hpp"
#include "learners/agent.hpp"
#include "learners/checkpoint.hpp"
#include "learners/evaluate.hpp"
#include "learners/learner_settings.hpp"
#include "learners/make_agent.hpp"
#include "learners/run_log.hpp"

namespace batchnav {

// One updates.csv row: the statistics of train.log_every updates and of the segments that
// ended since the previous row (NaN where undefined: no segment ended, DDPG's entropy).
struct UpdateRow {
  int64_t update = 0, env_steps = 0;
  double elapsed_s = 0, env_steps_per_s = 0;  // wall clock
  double policy_loss = 0, value_loss = 0, entropy = 0, noise_scale = 0;
  int64_t episodes = 0;
  double success_rate = 0, collision_rate = 0, avg_reward_per_step = 0;
};

// What a report callback sees: the run's counts, and the updates.csv row or the selection
// evaluation that was just made (one of the two is set).
struct TrainReport {
  int64_t env_steps = 0, episodes = 0, updates = 0;
  const UpdateRow* row = nullptr;
  const EvalResult* selection = nullptr;
};
// Returns false to stop the run: it ends at the next update boundary with a checkpoint (so
// `--resume` can take it on to train.steps) and without the final evaluation.
using ReportFn = std::function<bool(const TrainReport&)>;

// The run folder: a fresh run starts only in a new or empty folder, in the folder of a run that
// stopped before its first checkpoint, or (force) in any other folder that holds no run with
// a checkpoint; it never overwrites the file its config was read from. The folder is locked
// (core/folder_lock.hpp) while the Trainer lives: a second process gets an error naming this
// one's PID.
struct TrainOptions {
  std::string out_dir;
  bool resume = false;      // continue the run in out_dir from its checkpoint
  bool force = false;       // start in a non-empty folder that is not a run (files may be replaced)
  std::string config_file;  // the file the config was read from, if any: never written
  int threads = -1;    // with resume: the thread budget (>= 0; the results do not depend on it)
  bool quiet = false;  // no progress lines
  // SIGINT or SIGTERM (core/stop_signal.hpp, installed by the caller) stops the run at the next
  // update boundary with a checkpoint and without the final evaluation.
  bool stop_on_signals = false;
  ReportFn on_report;  // optional
};

struct TrainSummary {
  int64_t env_steps = 0, episodes = 0, updates = 0;
  double wall_s = 0, env_steps_per_s = 0;
  EvalResult eval;
  bool evaluated = false;
  bool stopped = false;  // a report callback or a signal stopped the run before train.steps
  int signal = 0;        // the signal that stopped it (0: none)
};

class Trainer {
 public:
  // Starts a run in opts.out_dir (created if needed), or with opts.resume continues the run
  // there from its checkpoint (the config is then the checkpoint's and `config` is ignored).
  // Throws ConfigError / CheckpointError / std::runtime_error naming the file and the problem.
  Trainer(const RunConfig& config, const TrainOptions& opts);
  ~Trainer();
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  // True once train.steps are done (or a report asked to stop) at an update boundary (PPO
  // runs on to the end of a rollout in progress).
  bool done() const;
  // One batched step: act, env step, observe, log the segments that ended, then each update
  // round due, a selection evaluation, a checkpoint and a progress line when they fall due.
  void step();
  // The final checkpoint (unless the last step wrote one), then the evaluation.
  TrainSummary finish();
  // The evaluation finish() makes, of the policy as it is now (DIR/best's with selection on):
  // train.eval_episodes episodes (at least 1) with the run's seed. It changes nothing the run
  // goes on with. `source`, if given, receives the checkpoint folder it names. (The sweep's
  // rungs evaluate the trials they stop this way.)
  EvalResult evaluate_policy(std::string* source = nullptr);
  // while (!done()) step(); return finish();
  TrainSummary run();

  const RunConfig& config() const { return c_; }
  const Agent& agent() const { return *agent_; }
  const BatchEnv& env() const { return *env_; }
  const TrainerCounters& counters() const { return t_.k; }

 private:
  using Clock = std::chrono::steady_clock;
  struct Window {  // segments since the last progress line
    int64_t episodes = 0, arrivals = 0, collisions = 0;
    double avg_sum = 0.0;
  };

  void prepare_fresh_folder();
  void start_fresh();
  void start_resumed(CheckpointFiles& cf);
  void check_finite(const UpdateStats& u);
  void poll_signals();
  void open_logs(bool resume);
  double elapsed() const;
  void log_segment_ends();
  bool run_due_updates();
  void write_update_row();
  void maybe_select();
  void maybe_checkpoint(bool updated);
  void save(const std::string& run_dir);
  void print_progress();
  void print_start() const;
  void report(const TrainReport& r);

  RunConfig c_;
  TrainOptions opts_;
  std::string dir_;
  uint64_t seed_ = 0;
  std::unique_ptr<FolderLock> lock_;
  std::unique_ptr<BatchEnv> env_;
  std::unique_ptr<Agent> agent_;
  TrainerState t_;
  RunLog episodes_log_, updates_log_, selection_log_;
  double best_success_ = -1.0, best_steps_ = 0.0;  // the selection's best so far
  int64_t saved_at_ = -1;  // env steps of the checkpoint on disk (-1: none yet)
  bool stop_ = false;
  int signal_ = 0;                   // the signal that asked to stop
  bool continue_nonfinite_ = false;  // train.on_nonfinite=continue
  int64_t nonfinite_updates_ = 0;    // updates with a non-finite loss (continue)
  Window line_;
  double elapsed0_ = 0;  // run time before this process (a resumed run)
  Clock::time_point t0_, last_print_, last_flush_, last_checkpoint_;
};

// Trains per `config` into opts.out_dir: Trainer(config, opts).run().
TrainSummary train(const RunConfig& config, const TrainOptions& opts);

}  // namespace batchnav
