// The sweep's store: one SQLite file (DIR/sweep.sqlite) that holds the spec, the points, every
// trial's state, the learning curves and the evaluations. WAL mode, so `sweep status` and
// `sweep report` read it while the sweep writes; every state change is one transaction, and the
// file survives a kill -9 at any moment (SQLite's journal; synchronous=FULL).
//
// Tables (schema version kSchemaVersion, PRAGMA user_version; PRAGMA application_id marks the
// file as a batchnav sweep):
//   sweep    the spec text, its hash, the metric and the rung budgets (one row)
//   points   id, label (key=value ...), params (JSON), overrides (JSON list of key=value)
//   trials   id, point, seed, status (queued | running | waiting | done | failed | pruned),
//            rung, env_steps, wall_s, worker, host, started, ended, folder, message, metric,
//            tiebreak; `waiting`: its rung is finished and the halving decision is pending
//   rungs    trial, rung, env_steps, metric, tiebreak, decision (pending | promoted | pruned |
//            final)
//   metrics  trial, env_steps, name, value: every updates.csv row's statistics (updates.*) and
//            selection evaluation (selection.*), the learning curves
//   evals    trial, rung, env_steps, name, value: every number of the evaluation at each rung
// A NaN is stored as NULL.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "learners/sweep/spec.hpp"

struct sqlite3;

namespace batchnav {

class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct TrialRow {
  int64_t id = 0, point = 0, seed = 0;
  std::string status;
  int rung = 0;
  int64_t env_steps = 0;
  double wall_s = 0, started = 0, ended = 0;  // unix seconds (0: not yet)
  std::string worker, host, folder, message;
  double metric = 0, tiebreak = 0;  // at the last finished rung (NaN: none)
  std::string label, params;        // the point's
  std::vector<std::string> overrides;
};

struct RungRow {
  int64_t trial = 0, point = 0;
  int rung = 0;
  int64_t env_steps = 0;
  double metric = 0, tiebreak = 0;
  std::string decision;
};

struct SweepRow {
  std::string spec_path, spec_text, spec_hash, frame_hash, metric, tiebreak;
  bool maximize = true, tiebreak_maximize = false, halving = false;
  std::vector<int64_t> rung_budgets;
  std::vector<std::string> params;      // the swept keys
  std::vector<std::string> log_params;  // those drawn on a log scale
  int64_t seeds = 0;
  double created = 0;
};

class SweepStore {
 public:
  static constexpr int kSchemaVersion = 2;
  static constexpr int kApplicationId = 0x424E5357;  // "BNSW"

  // Opens `file`; with create, makes it if it does not exist. Throws StoreError naming the file
  // when it is not a batchnav sweep store, is of another schema version, or is corrupted.
  SweepStore(const std::string& file, bool create, bool readonly = false);
  ~SweepStore();
  SweepStore(const SweepStore&) = delete;
  SweepStore& operator=(const SweepStore&) = delete;

  const std::string& file() const { return file_; }
  std::optional<SweepRow> sweep() const;  // none: a new store
  // Writes the sweep row, the points and their trials (queued at rung 0, folder trials/<id>).
  void init(const SweepSpec& spec, const std::vector<SweepPoint>& points);
  // Adds the points not yet in the store (and their trials); replaces the spec text and hash.
  int extend(const SweepSpec& spec, const std::vector<SweepPoint>& points);

  int requeue_running();
  int requeue_failed();  // --retry-failed: failed trials queued again at their rung  // trials left
                         // `running` by a process that died: back to queued
  // The queued trial of the lowest (rung, id), now running on `worker` at `host`.
  std::optional<TrialRow> claim(const std::string& worker, const std::string& host);
  void requeue(int64_t trial, double wall_s);  // interrupted: queued again, resumes later
  void fail(int64_t trial, const std::string& message, double wall_s);
  // A rung finished: the rung row, its evaluation, the trial's metric; the trial is `done` at
  // the last rung, else `waiting` for the halving decision.
  void finish_rung(int64_t trial, int rung, int64_t env_steps, double metric, double tiebreak,
                   const Fields& eval, bool last, double wall_s);
  // Successive halving: when no trial is queued or running, the lowest rung with waiting trials
  // is decided: the points (mean over their seeds' metric, then tiebreak, then point id) in the
  // top max(1, floor(n / eta)) go on to the next rung, the others are pruned. Returns false when
  // there is nothing to decide.
  bool decide_rung(double eta, bool maximize, bool tiebreak_maximize);

  // Asynchronous successive halving (ASHA): every point that has finished rung r with all of its
  // seeds and is in the top floor(n_r / eta) of the n_r points that have finished rung r so far
  // goes on to rung r + 1 at once. Returns whether one did. prune_waiting() ends the sweep:
  // the trials still waiting (never among the top) are pruned.
  bool promote_async(double eta, bool maximize, bool tiebreak_maximize);
  int prune_waiting();
  // claim() hands out the highest rung first (ASHA's promotions before new trials).
  void set_claim_order_highest_rung_first(bool on) { highest_first_ = on; }

  // Learning curves. record() replaces a row at the same env steps; cut() drops the rows after
  // env_steps (a trial resumed from its checkpoint reports them again).
  void record(int64_t trial, int64_t env_steps, const Fields& fields);
  void cut(int64_t trial, int64_t env_steps);
  // The last non-NaN value of `name` at or before env_steps (NaN: none).
  double last_value(int64_t trial, const std::string& name, int64_t env_steps) const;

  std::vector<TrialRow> trials() const;
  std::vector<RungRow> rungs() const;
  // (trial, env_steps, name, value) of every learning-curve row, in order.
  struct MetricRow {
    int64_t trial, env_steps;
    std::string name;
    double value;
  };
  std::vector<MetricRow> metrics() const;
  std::map<std::string, int> counts() const;  // by status

 private:
  void exec(const char* sql) const;
  void check_identity(bool fresh);
  std::string file_;
  sqlite3* db_ = nullptr;
  bool readonly_ = false;
  bool highest_first_ = false;
};

}  // namespace batchnav
