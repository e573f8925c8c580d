#include "bench/time_to_target.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/bench_learners.hpp"
#include "core/parallel.hpp"
#include "learners/learner_settings.hpp"
#include "learners/progress_text.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// A fresh folder for one run, removed when the run is done (also on an exception).
struct TempRunDir {
  fs::path path;
  TempRunDir() {
    static int count = 0;
    path = fs::temp_directory_path() / ("batchnav-time-to-target-" + std::to_string(::getpid()) +
                                        "-" + std::to_string(count++));
    fs::remove_all(path);
  }
  ~TempRunDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

}  // namespace

TimeToTargetRun time_to_target(const std::string& preset, uint64_t seed, int threads,
                               const TimeToTargetOptions& o) {
  RunConfig c = resolve_run_config(
      preset, "",
      {"run.seed=" + std::to_string(seed), "run.threads=" + std::to_string(threads),
       "train.eval_episodes=" + std::to_string(o.episodes), "train.select_every=0",
       "train.checkpoint_every=0", "train.checkpoint_s=0", "train.progress_s=0"});
  TempRunDir dir;
  TrainOptions opts;
  opts.out_dir = dir.path.string();
  opts.quiet = true;
  TimeToTargetRun r;
  r.seed = seed, r.threads = threads;
  const auto t0 = Clock::now();
  {
    Trainer trainer(c, opts);
    int64_t next = o.eval_every;
    while (!trainer.done()) {
      trainer.step();
      const int64_t steps = trainer.counters().env_steps;
      if (steps < next || !trainer.agent().at_boundary()) continue;
      while (next <= steps) next += o.eval_every;
      const auto e0 = Clock::now();
      const EvalResult e = trainer.evaluate_policy();
      r.eval_s += since(e0);
      ++r.evaluations;
      r.success = e.success_rate;
      r.env_steps = steps;
      if (e.success_rate >= o.target) {
        r.reached = true;
        break;
      }
    }
    if (!r.reached) r.env_steps = trainer.counters().env_steps;
  }
  r.train_s = since(t0) - r.eval_s;
  set_thread_budget(1);
  return r;
}

std::vector<TimeToTargetRow> time_to_target_rows(
    const std::vector<std::string>& presets, const std::vector<uint64_t>& seeds,
    const std::vector<int>& threads, const TimeToTargetOptions& o,
    const std::function<void(const std::string&)>& progress) {
  std::vector<TimeToTargetRow> rows;
  for (const std::string& p : presets) {
    const RunConfig c = resolve_run_config(p, "", {});
    const size_t first = rows.size();
    for (int t : threads) {
      TimeToTargetRow row;
      row.preset = p, row.world = c.env.world, row.threads = t, row.budget = c.train.steps;
      rows.push_back(row);
    }
    for (uint64_t s : seeds)
      for (size_t k = 0; k < threads.size(); ++k) {
        const TimeToTargetRun r = time_to_target(p, s, threads[k], o);
        rows[first + k].runs.push_back(r);
        if (progress) {
          char b[256];
          std::snprintf(b, sizeof b, "%s seed %llu, %d thread(s): %s at %s env steps, %.1f s",
                        p.c_str(), (unsigned long long)s, threads[k],
                        r.reached ? "reached" : "not reached", human(double(r.env_steps)).c_str(),
                        r.train_s);
          progress(b);
        }
      }
  }
  return rows;
}

namespace {

struct RowFigures {
  int reached = 0;
  std::vector<double> steps, train_s;
};

RowFigures figures(const TimeToTargetRow& row) {
  RowFigures f;
  for (const auto& r : row.runs)
    if (r.reached) {
      ++f.reached;
      f.steps.push_back(double(r.env_steps));
      f.train_s.push_back(r.train_s);
    }
  return f;
}

// The 1-thread row of the same preset (nullptr if none).
const TimeToTargetRow* one_thread_row(const std::vector<TimeToTargetRow>& rows,
                                      const TimeToTargetRow& row) {
  for (const auto& r : rows)
    if (r.preset == row.preset && r.threads == 1) return &r;
  return nullptr;
}

// Per seed, 1-thread wall time over this row's (seeds that reached the target on both).
std::vector<double> speedups(const TimeToTargetRow& one, const TimeToTargetRow& row) {
  std::vector<double> out;
  for (size_t k = 0; k < row.runs.size() && k < one.runs.size(); ++k)
    if (row.runs[k].reached && one.runs[k].reached && row.runs[k].train_s > 0)
      out.push_back(one.runs[k].train_s / row.runs[k].train_s);
  return out;
}

bool steps_agree(const TimeToTargetRow& one, const TimeToTargetRow& row) {
  for (size_t k = 0; k < row.runs.size() && k < one.runs.size(); ++k)
    if (row.runs[k].env_steps != one.runs[k].env_steps ||
        row.runs[k].reached != one.runs[k].reached)
      return false;
  return true;
}

std::string with_range(const std::vector<double>& v, const char* fmt) {
  if (v.empty()) return "-";
  char a[32], lo[32], hi[32];
  std::snprintf(a, sizeof a, fmt, median_of(v));
  std::snprintf(lo, sizeof lo, fmt, *std::min_element(v.begin(), v.end()));
  std::snprintf(hi, sizeof hi, fmt, *std::max_element(v.begin(), v.end()));
  return std::string(a) + " [" + lo + ", " + hi + "]";
}

}  // namespace

std::string time_to_target_table(const std::vector<TimeToTargetRow>& rows,
                                 const TimeToTargetOptions& o) {
  std::ostringstream os;
  char b[512];
  std::snprintf(b, sizeof b, "%-30s %7s %7s %28s %28s %20s %s\n", "preset", "threads", "reached",
                "env steps to target", "wall s to target", "x 1 thread", "steps as 1 thread");
  os << b;
  for (const auto& row : rows) {
    const RowFigures f = figures(row);
    const TimeToTargetRow* one = one_thread_row(rows, row);
    std::string x = "-", agree = "-";
    if (one && one != &row) {
      x = with_range(speedups(*one, row), "%.2f");
      agree = steps_agree(*one, row) ? "yes" : "NO";
    }
    const std::string reached = std::to_string(f.reached) + "/" + std::to_string(row.runs.size());
    std::snprintf(b, sizeof b, "%-30s %7d %7s %28s %28s %20s %s\n", row.preset.c_str(), row.threads,
                  reached.c_str(), with_range(f.steps, "%.0f").c_str(),
                  with_range(f.train_s, "%.1f").c_str(), x.c_str(), agree.c_str());
    os << b;
  }
  std::snprintf(b, sizeof b,
                "(median [range] over the seeds that reached %.0f %% deterministic success in "
                "%d episodes, evaluated every %lld env steps at the next update boundary, within "
                "the preset's train.steps; wall time without the evaluations)\n",
                100.0 * o.target, o.episodes, (long long)o.eval_every);
  os << b;
  return os.str();
}

nlohmann::ordered_json time_to_target_json(const std::vector<TimeToTargetRow>& rows,
                                           const TimeToTargetOptions& o) {
  nlohmann::ordered_json out;
  out["target_success"] = o.target;
  out["episodes"] = o.episodes;
  out["eval_every"] = o.eval_every;
  out["rows"] = nlohmann::ordered_json::array();
  for (const auto& row : rows) {
    nlohmann::ordered_json j;
    j["preset"] = row.preset;
    j["world"] = row.world;
    j["threads"] = row.threads;
    j["budget"] = row.budget;
    const RowFigures f = figures(row);
    j["reached"] = f.reached;
    j["median_env_steps"] =
        f.steps.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(median_of(f.steps));
    j["median_train_s"] =
        f.train_s.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(median_of(f.train_s));
    j["runs"] = nlohmann::ordered_json::array();
    for (const auto& r : row.runs)
      j["runs"].push_back({{"seed", r.seed},
                           {"reached", r.reached},
                           {"env_steps", r.env_steps},
                           {"train_s", r.train_s},
                           {"eval_s", r.eval_s},
                           {"evaluations", r.evaluations},
                           {"success", r.success}});
    out["rows"].push_back(j);
  }
  return out;
}

}  // namespace batchnav
