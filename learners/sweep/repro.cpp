#include "learners/sweep/repro.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "core/atomic_file.hpp"
#include "learners/progress_text.hpp"
#include "learners/sweep/store.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace {

namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// NAV-early's variance schedule (the tb3_8x8_*_ppo_res_early presets) on a preset without one.
const std::vector<std::string> kEarlySchedule = {"ppo.var_init=0.5", "ppo.var_decay=0.95",
                                                 "ppo.var_decay_after=30000",
                                                 "ppo.var_decay_every=50"};

ReproExperiment exp(std::string id, std::string world, std::string algorithm, std::string preset,
                    std::string fast, std::vector<std::string> set, int64_t budget, double lo,
                    double hi, std::string published, std::string gazebo) {
  ReproExperiment e;
  e.id = std::move(id);
  e.world = std::move(world);
  e.algorithm = std::move(algorithm);
  e.preset = std::move(preset);
  e.fast_preset = std::move(fast);
  e.set = std::move(set);
  e.budget = budget;
  e.has_band = lo < hi;
  e.band_lo = lo;
  e.band_hi = hi;
  e.published = std::move(published);
  e.gazebo_time = std::move(gazebo);
  return e;
}

std::vector<ReproStudy> make_studies() {
  ReproStudy s;
  s.name = "seed001";
  s.title =
      "seed 001: proposed PPO, vanilla PPO and DDPG in the 4x4 and 8x8 worlds, simple and complex";
  s.metric_text =
      "median over the last 1000 segments of the per-segment average reward per step "
      "(the published figures' y-axis)";
  const std::string d8 = "3-4 days (spec 6)", d4s = "about 6.8 h (LILI)", d4c = "about 16 h (LILI)";
  auto& x = s.experiments;
  for (const char* w : {"simple", "complex"}) {
    const bool simple = std::string(w) == "simple";
    const std::string world = std::string("tb3_8x8_") + w, p = world + "_";
    x.push_back(exp("8x8_" + std::string(w) + "_ppo_res", world, "proposed PPO (final schedule)",
                    p + "ppo_res", p + "ppo_res_fast", {}, 1000000, simple ? 18 : 8,
                    simple ? 20 : 10,
                    simple ? "Fig. 5: ~18-20 by 7000-8700 episodes" : "Fig. 6: ~8-10", d8));
    x.push_back(exp("8x8_" + std::string(w) + "_ppo_res_early", world,
                    "proposed PPO (early schedule)", p + "ppo_res_early", "", {}, 1000000,
                    simple ? 18 : 0, simple ? 20 : 0,
                    simple ? "NAV-early's logger: median 18.3-19.2 from episode 7500 (spec 6)"
                           : "none published",
                    d8));
    x.push_back(exp("8x8_" + std::string(w) + "_ppo_mlp", world, "vanilla PPO (400-300 MLP)",
                    p + "ppo_mlp", p + "ppo_mlp_fast", {}, 1000000, simple ? 9 : 0, simple ? 10 : 0,
                    simple ? "Fig. 5: ~9-10, the noisiest" : "none published", d8));
    x.push_back(exp("8x8_" + std::string(w) + "_ddpg", world, "DDPG (D1)", p + "ddpg",
                    p + "ddpg_fast", {}, 1000000, simple ? 12 : 10, simple ? 13 : 12,
                    simple ? "Fig. 5: flat at ~12-13" : "Fig. 6: ~10-12", d8));
  }
  for (const char* w : {"simple", "complex"}) {
    const bool simple = std::string(w) == "simple";
    const std::string world = std::string("tb3_4x4_") + w, p = world + "_";
    const int64_t budget = simple ? 120000 : 280000;
    const std::string gz = simple ? d4s : d4c;
    x.push_back(exp("4x4_" + std::string(w) + "_ppo_res", world, "proposed PPO (final schedule)",
                    p + "ppo_res", p + "ppo_res_fast", {}, budget, simple ? 8.5 : 3.5,
                    simple ? 9.5 : 4,
                    simple ? "LILI ppo.txt: last 200 mean 9.4, median ~8.5"
                           : "LILI ppo.txt: median ~3.5-4 late",
                    gz));
    x.push_back(exp("4x4_" + std::string(w) + "_ppo_res_early", world,
                    "proposed PPO (early schedule)", p + "ppo_res", "", kEarlySchedule, budget, 0,
                    0, "none published", gz));
    x.push_back(exp("4x4_" + std::string(w) + "_ppo_mlp", world, "vanilla PPO (400-300 MLP)",
                    p + "ppo_mlp", p + "ppo_mlp_fast", {}, budget, 0, 0, "none published", gz));
    x.push_back(exp("4x4_" + std::string(w) + "_ddpg", world, "DDPG (D2)", p + "ddpg",
                    p + "ddpg_fast", {}, budget, simple ? 8.5 : 4, simple ? 9 : 6,
                    simple ? "Fig. 8: ~8.5-9 from episode 50" : "Fig. 9: ~4-6", gz));
  }
  return {s};
}

std::string yaml_quote(const std::string& s) {
  YAML::Emitter e;
  e << YAML::DoubleQuoted << s;
  return e.c_str();
}

double median_of(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void min_max(const std::vector<double>& v, double& lo, double& hi) {
  lo = kNaN;
  hi = kNaN;
  for (double x : v) {
    if (!std::isfinite(x)) continue;
    lo = std::isnan(lo) ? x : std::min(lo, x);
    hi = std::isnan(hi) ? x : std::max(hi, x);
  }
}

// episodes.csv's avg_reward_per_step column.
std::vector<double> segment_rewards(const fs::path& file) {
  std::ifstream f(file);
  if (!f) throw std::runtime_error(file.string() + ": cannot read it");
  std::string line;
  if (!std::getline(f, line)) return {};
  int col = -1, i = 0;
  std::stringstream hs(line);
  for (std::string h; std::getline(hs, h, ','); ++i)
    if (h == "avg_reward_per_step") col = i;
  if (col < 0) throw std::runtime_error(file.string() + ": no avg_reward_per_step column");
  std::vector<double> out;
  int lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    std::stringstream ls(line);
    std::string cell;
    for (int c = 0; c <= col; ++c)
      if (!std::getline(ls, cell, ',')) {
        cell.clear();
        break;
      }
    char* end = nullptr;
    const double v = std::strtod(cell.c_str(), &end);
    if (cell.empty() || *end != '\0')
      throw std::runtime_error(file.string() + ":" + std::to_string(lineno) +
                               ": avg_reward_per_step '" + cell + "' is not a number");
    out.push_back(v);
  }
  return out;
}

std::string num(double v, const char* fmt = "%.2f") {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}

std::string table_name(bool fast) {
  return fast ? "fast" : "reference";
}

}  // namespace

const std::vector<ReproStudy>& repro_studies() {
  static const std::vector<ReproStudy> studies = make_studies();
  return studies;
}

const ReproStudy* find_repro_study(const std::string& name) {
  for (const auto& s : repro_studies())
    if (s.name == name) return &s;
  return nullptr;
}

std::vector<const ReproExperiment*> table_experiments(const ReproStudy& study, bool fast) {
  std::vector<const ReproExperiment*> out;
  for (const auto& e : study.experiments)
    if (!fast || !e.fast_preset.empty()) out.push_back(&e);
  return out;
}

std::vector<const ReproExperiment*> select_experiments(const ReproStudy& study, bool fast,
                                                       const std::vector<std::string>& only) {
  std::vector<const ReproExperiment*> out;
  for (const ReproExperiment* e : table_experiments(study, fast)) {
    bool take = only.empty();
    for (const auto& o : only) {
      bool exact = false;
      for (const auto& x : study.experiments) exact = exact || x.id == o;
      take = take || (exact ? e->id == o : e->id.find(o) != std::string::npos);
    }
    if (take) out.push_back(e);
  }
  return out;
}

std::string repro_spec_text(const ReproExperiment& e, int seeds, bool fast,
                            int64_t budget_override) {
  if (fast && e.fast_preset.empty()) throw std::invalid_argument(e.id + " has no fast preset");
  const std::string preset = fast ? e.fast_preset : e.preset;
  // A fast run keeps its preset's own budget.
  const int64_t budget = budget_override > 0 ? budget_override
                         : fast              ? resolve_run_config(preset, "", {}).train.steps
                                             : e.budget;
  std::ostringstream o;
  o << "# batchnav repro: " << e.algorithm << " in " << e.world << " ("
    << (fast ? "fast" : "reference") << " settings)\n";
  o << "base: " << preset << "\n";
  if (!e.set.empty()) {
    o << "set: {";
    for (size_t i = 0; i < e.set.size(); ++i) {
      const size_t eq = e.set[i].find('=');
      o << (i ? ", " : "") << e.set[i].substr(0, eq) << ": " << yaml_quote(e.set[i].substr(eq + 1));
    }
    o << "}\n";
  }
  o << "budget: " << budget << "\n";
  o << "seeds: " << seeds << "\n";
  o << "search: grid\n";
  o << "metric: eval.success_rate\n";
  return o.str();
}

double tail_median(const std::vector<double>& v, size_t last) {
  if (v.empty()) return kNaN;
  const size_t from = v.size() > last ? v.size() - last : 0;
  return median_of(std::vector<double>(v.begin() + std::ptrdiff_t(from), v.end()));
}

std::string band_verdict(double v, bool has_band, double lo, double hi) {
  if (!std::isfinite(v)) return "-";
  if (!has_band) return "n/a";
  if (v < lo) return "below";
  if (v > hi) return "above";
  return "yes";
}

std::vector<ReproRow> repro_rows(const ReproStudy& study, const std::string& dir, bool fast) {
  std::vector<ReproRow> rows;
  for (const ReproExperiment* e : table_experiments(study, fast)) {
    ReproRow r;
    r.experiment = e;
    const fs::path sd = fs::path(dir) / table_name(fast) / e->id;
    const fs::path db = sd / "sweep.sqlite";
    std::error_code ec;
    if (fs::exists(db, ec)) {
      SweepStore store(db.string(), false, true);
      for (const TrialRow& t : store.trials()) {
        ++r.runs;
        if (t.status != "done") continue;
        ++r.runs_done;
        r.seeds.push_back(t.seed);
        const fs::path folder = sd / t.folder;
        r.folders.push_back(fs::relative(folder, dir, ec).string());
        r.reward.push_back(tail_median(segment_rewards(folder / "episodes.csv")));
        r.success.push_back(t.metric);
        r.wall_s.push_back(t.wall_s);
        r.env_steps = std::max(r.env_steps, t.env_steps);
        try {
          const YAML::Node c = YAML::LoadFile((folder / "config.yaml").string());
          r.threads = c["run"]["threads"].as<int>();
        } catch (const std::exception&) {
          throw std::runtime_error((folder / "config.yaml").string() +
                                   ": cannot read run.threads from it");
        }
      }
    }
    r.reward_median = median_of(r.reward);
    min_max(r.reward, r.reward_min, r.reward_max);
    r.success_median = median_of(r.success);
    min_max(r.success, r.success_min, r.success_max);
    r.wall_median = median_of(r.wall_s);
    r.verdict = band_verdict(r.reward_median, e->has_band, e->band_lo, e->band_hi);
    rows.push_back(std::move(r));
  }
  return rows;
}

std::string write_repro_report(const ReproStudy& study, const std::string& dir, bool fast) {
  const std::vector<ReproRow> rows = repro_rows(study, dir, fast);
  const fs::path out = fs::path(dir) / "report";
  create_directories_durable(out.string());
  const std::string name = table_name(fast);

  std::ostringstream md, csv;
  md << "# " << study.title << " (" << name << " settings)\n\n";
  md << "Reward: " << study.metric_text << "; median over seeds, [min, max]. Success: the "
     << "deterministic policy's success rate at the test radius (train's final evaluation).\n\n";
  md << "| world | algorithm | published | reward/step | in band | success | runs | env steps "
        "| wall per run | threads | Gazebo |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  csv << "experiment,world,algorithm,preset,band_lo,band_hi,runs_done,runs,reward_median,"
         "reward_min,reward_max,in_band,success_median,success_min,success_max,env_steps,"
         "wall_s_median,threads,gazebo\n";
  nlohmann::json j;
  j["study"] = study.name;
  j["table"] = name;
  j["metric"] = study.metric_text;
  j["experiments"] = nlohmann::json::array();
  int in_band = 0, with_band = 0;
  for (const ReproRow& r : rows) {
    const ReproExperiment& e = *r.experiment;
    const std::string band =
        e.has_band ? num(e.band_lo, "%.3g") + "-" + num(e.band_hi, "%.3g") : std::string("-");
    if (e.has_band && r.runs_done > 0) {
      ++with_band;
      in_band += r.verdict == "yes";
    }
    md << "| " << e.world << " | " << e.algorithm << " | " << band << " | " << num(r.reward_median)
       << " [" << num(r.reward_min) << ", " << num(r.reward_max) << "] | " << r.verdict << " | "
       << num(r.success_median, "%.3f") << " [" << num(r.success_min, "%.3f") << ", "
       << num(r.success_max, "%.3f") << "] | " << r.runs_done << "/" << r.runs << " | "
       << r.env_steps << " | " << (std::isfinite(r.wall_median) ? clock_text(r.wall_median) : "-")
       << " | " << r.threads << " | " << e.gazebo_time << " |\n";
    csv << e.id << "," << e.world << ",\"" << e.algorithm << "\","
        << (fast ? e.fast_preset : e.preset) << "," << (e.has_band ? num(e.band_lo, "%.17g") : "")
        << "," << (e.has_band ? num(e.band_hi, "%.17g") : "") << "," << r.runs_done << "," << r.runs
        << "," << num(r.reward_median, "%.17g") << "," << num(r.reward_min, "%.17g") << ","
        << num(r.reward_max, "%.17g") << "," << r.verdict << "," << num(r.success_median, "%.17g")
        << "," << num(r.success_min, "%.17g") << "," << num(r.success_max, "%.17g") << ","
        << r.env_steps << "," << num(r.wall_median, "%.17g") << "," << r.threads << ",\""
        << e.gazebo_time << "\"\n";
    nlohmann::json x;
    x["id"] = e.id;
    x["world"] = e.world;
    x["algorithm"] = e.algorithm;
    x["preset"] = fast ? e.fast_preset : e.preset;
    x["band"] = e.has_band ? nlohmann::json::array({e.band_lo, e.band_hi}) : nlohmann::json();
    x["published"] = e.published;
    x["runs"] = nlohmann::json::array();
    for (size_t i = 0; i < r.folders.size(); ++i)
      x["runs"].push_back(
          {{"seed", r.seeds[i]},
           {"folder", r.folders[i]},
           {"reward", std::isfinite(r.reward[i]) ? nlohmann::json(r.reward[i]) : nlohmann::json()},
           {"success", r.success[i]},
           {"wall_s", r.wall_s[i]}});
    x["in_band"] = r.verdict;
    j["experiments"].push_back(x);
  }
  md << "\n"
     << in_band << " of the " << with_band
     << " experiments with a published band and a finished run are in band.\n";
  md << "\nBands: ";
  for (const ReproRow& r : rows)
    if (r.experiment->has_band)
      md << r.experiment->world << " " << r.experiment->algorithm << ": " << r.experiment->published
         << ". ";
  md << "\n";
  write_file_atomic((out / (name + ".md")).string(), md.str());
  write_file_atomic((out / (name + ".csv")).string(), csv.str());
  write_file_atomic((out / (name + ".json")).string(), j.dump(2) + "\n");
  return md.str();
}

}  // namespace batchnav
