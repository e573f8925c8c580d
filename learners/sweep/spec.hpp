// A sweep's specification (SPEC.yaml): the base training config, fixed overrides, the budget,
// the seeds, the swept keys and how their points are drawn (grid, random, Sobol), the metric
// that ranks them, and optional successive halving. docs/SWEEPS.md has the format.
//
// Loading checks everything a sweep could trip over later: unknown or reserved keys, bad ranges,
// and every point's full training config (resolve_run_config, the same checks as `train`), so
// that a bad value is an error naming the spec file, its line, the key and the value before
// anything runs.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "learners/learner_settings.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

class SpecError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SweepParam {
  std::string key;
  int line = 0;                     // in the spec file
  std::vector<std::string> values;  // a list: the values as text (a grid's axis, or choices)
  bool range = false;               // {min, max[, log][, num]}
  double min = 0, max = 0;
  bool log = false;
  int num = 0;           // a range's grid points (grid search only)
  bool integer = false;  // the key is an integer: drawn values are rounded
};

// One point: a value (as text) for each swept key, in the spec's order.
struct SweepPoint {
  std::vector<std::pair<std::string, std::string>> values;
  std::string json() const;   // {"reward.arrive": 120, ...}: numbers as numbers
  std::string label() const;  // reward.arrive=120 reward.collision=-100
};

struct SweepSpec {
  // The file, its text, the SHA-256 of what it asks for (comments and layout aside; the base as
  // its resolved config), and of all that but the points (search, n, search_seed, the params'
  // values): what --extend must keep.
  std::string path, text, hash, frame_hash;
  std::string base;  // a training preset, or a config file (resolved path)
  bool base_is_file = false;
  std::vector<std::string> set;  // key=value for every trial
  int64_t budget = 0;            // env steps of a full trial (train.steps)
  std::vector<int64_t> seeds;
  std::string search = "grid";  // grid | random | sobol
  int n = 0;                    // points of random and sobol
  uint64_t search_seed = 0;     // random and sobol's draws
  std::vector<SweepParam> params;
  std::string metric, tiebreak;  // eval.<field> or updates.<column>; tiebreak may be empty
  bool maximize = true, tiebreak_maximize = false;
  bool halving = false;
  bool async = false;  // halving.mode: async (ASHA) instead of sync
  double eta = 3;
  int64_t min_budget = 0;

  // Env steps each rung ends at, the last one `budget`: budget / eta^k for k = K .. 0 with the
  // first not below min_budget (Hyperband's r_i = R eta^-i); {budget} without halving.
  std::vector<int64_t> rung_budgets() const;
  bool needs_eval() const;  // the metric or the tiebreak is an eval.* field
};

// Reads and checks SPEC.yaml (not the points: expand_points and trial_config do).
SweepSpec load_sweep_spec(const std::string& path);
// Parses a spec from text; `path` names it in messages and anchors a relative config file.
SweepSpec parse_sweep_spec(const std::string& text, const std::string& path);

// The points, in a fixed order (a grid's last key varies fastest; random and Sobol in draw
// order), duplicates dropped.
std::vector<SweepPoint> expand_points(const SweepSpec& spec);

// The training config of one trial: base, then `set`, the point, train.steps = budget,
// run.seed = seed, run.threads = threads. Throws SpecError naming the spec, the point and the
// problem.
RunConfig trial_config(const SweepSpec& spec, const SweepPoint& point, int64_t seed, int threads);

// The numbers a trial reports, by metric name: eval.<field> (every number of eval.json, at full
// precision) and updates.<column> (an updates.csv row's statistics).
using Fields = std::vector<std::pair<std::string, double>>;
Fields eval_fields(const EvalResult& r);
Fields update_fields(const UpdateRow& r);
bool is_eval_metric(const std::string& name);

}  // namespace batchnav
