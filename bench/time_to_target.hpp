// Time to target: how many env steps, and how much wall time, a training preset takes until its
// deterministic policy reaches a success rate (`batchnav bench --time-to-target`).
//
// What is counted: a `batchnav train` run of the preset (learners/trainer.hpp, in a temporary
// folder that is removed afterwards), stopped at the first update boundary after every
// `eval_every` env steps for an evaluation of `episodes` deterministic episodes (the run's final
// evaluation: train.eval_episodes' targets, drawn from the run's seed). The run stops at the
// first evaluation whose success rate is at least `target`, or at the preset's train.steps.
// `train_s` is the run's wall time without the evaluations (they are timed apart, in `eval_s`).
// A run's env steps do not depend on its thread count (the learners' results do not), so the
// 1- and 2-thread rows of one seed differ in wall time only; the table says whether they agree.
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace batchnav {

struct TimeToTargetOptions {
  double target = 0.9;        // success rate at the test radius
  int episodes = 200;         // deterministic episodes per evaluation
  int64_t eval_every = 4096;  // env steps between evaluations (at the next update boundary)
};

struct TimeToTargetRun {
  uint64_t seed = 0;
  int threads = 1;
  bool reached = false;
  int64_t env_steps = 0;  // at the evaluation that reached the target (or at the budget)
  double train_s = 0;     // wall time of training, evaluations excluded
  double eval_s = 0;      // wall time of the evaluations
  int evaluations = 0;
  double success = 0;  // the last evaluation's success rate
};

// One preset, one seed, one thread budget.
TimeToTargetRun time_to_target(const std::string& preset, uint64_t seed, int threads,
                               const TimeToTargetOptions& o);

struct TimeToTargetRow {
  std::string preset, world;
  int threads = 1;
  int64_t budget = 0;                 // the preset's train.steps
  std::vector<TimeToTargetRun> runs;  // one per seed
};

// Every preset x seed, the thread counts in turn for each seed (1, 2, 1, 2, ...), so that they
// see the same machine. `progress`, if given, gets a line after each run.
std::vector<TimeToTargetRow> time_to_target_rows(
    const std::vector<std::string>& presets, const std::vector<uint64_t>& seeds,
    const std::vector<int>& threads, const TimeToTargetOptions& o,
    const std::function<void(const std::string&)>& progress = {});

// The table: per preset and thread count, the median env steps and wall time over the seeds
// that reached the target (with their ranges), how many did, and the 2-thread wall time's
// speedup over 1 thread per seed (median); whether each seed's env steps agree across threads.
std::string time_to_target_table(const std::vector<TimeToTargetRow>& rows,
                                 const TimeToTargetOptions& o);
nlohmann::ordered_json time_to_target_json(const std::vector<TimeToTargetRow>& rows,
                                           const TimeToTargetOptions& o);

}  // namespace batchnav
