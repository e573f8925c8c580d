#include "learners/sweep/repro.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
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

  // Seed 000: DDPG against MDDPG on the multi-stage cleaning task, and the two ablations
  // (docs/MDDPG.md). The seed's Fig. 5 plots the steps from the robot to the next item per
  // segment; it reports the points of convergence, not a band.
  ReproStudy m;
  m.name = "seed000";
  m.title = "seed 000: DDPG, MDDPG and its ablations on the cleaning task (cleaning_park)";
  m.metric_text =
      "median over the last 1000 segments of the steps per segment, one leg from the robot to "
      "the next item (the y-axis of the seed's Fig. 5)";
  m.metric_column = "length";
  m.metric_label = "steps/segment";
  m.figures = "convergence";
  m.time_label = "seed's time";
  const std::string park = "cleaning_park", none = "not reported";
  m.experiments = {
      exp("ddpg", park, "DDPG (one replay ring)", park + "_ddpg", "", {}, 300000, 0, 0,
          "Fig. 5: converges at about 470 episodes, at about 220 steps per segment", none),
      exp("mddpg", park, "MDDPG (4 actors, outcome-split replay)", park + "_mddpg", "", {}, 300000,
          0, 0, "Fig. 5: converges at about 190 episodes, at about 110 steps per segment", none),
      exp("mddpg_actors", park, "ablation: 4 actors, one ring each", park + "_mddpg_actors", "", {},
          300000, 0, 0, "none published", none),
      exp("mddpg_split", park, "ablation: 1 actor, outcome-split replay", park + "_mddpg_split", "",
          {}, 300000, 0, 0, "none published", none)};

  // Seed 002: DDPG on the ROBOTIS stages 1-3 (the robotis_stage*_ddpg presets). Its figures
  // plot the total reward of an episode (a reset to a collision or the step cap; an arrival
  // draws the next target); the only number it gives is stage 3's "average reward below two
  // thousand".
  ReproStudy d;
  d.name = "seed002";
  d.title = "seed 002: DDPG on the ROBOTIS stages 1, 2 and 3 (moving obstacles)";
  d.metric_text =
      "median over the last 1000 episodes of the episode's total reward (the y-axis of the "
      "seed's Fig. 6-11)";
  d.metric_column = "return";
  d.metric_label = "return/episode";
  d.per_episode = true;
  d.time_label = "seed's time";
  for (int k = 1; k <= 3; ++k) {
    const std::string stage = "robotis_stage" + std::to_string(k);
    d.experiments.push_back(
        exp("stage" + std::to_string(k) + "_ddpg", stage, "DDPG (seed 002)", stage + "_ddpg", "",
            {}, 150000, 0, 0,
            k == 1   ? "Fig. 6-7: negative early, a fall at episode 400, then high (no numbers)"
            : k == 2 ? "Fig. 8-9: needs more episodes than stage 1 (no numbers)"
                     : "Fig. 10-11: an average reward below 2000; collisions with the moving "
                       "obstacles near the target",
            none));
  }
  return {m, s, d};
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

// Columns of episodes.csv (one value per segment each), by name.
std::vector<std::vector<double>> segment_columns(const fs::path& file,
                                                 const std::vector<std::string>& names) {
  std::ifstream f(file);
  if (!f) throw std::runtime_error(file.string() + ": cannot read it");
  std::string line;
  std::vector<std::vector<double>> out(names.size());
  if (!std::getline(f, line)) return out;
  std::vector<int> col(names.size(), -1);
  int ncol = 0;
  std::stringstream hs(line);
  for (std::string h; std::getline(hs, h, ','); ++ncol)
    for (size_t k = 0; k < names.size(); ++k)
      if (h == names[k]) col[k] = ncol;
  for (size_t k = 0; k < names.size(); ++k)
    if (col[k] < 0) throw std::runtime_error(file.string() + ": no " + names[k] + " column");
  int lineno = 1;
  std::vector<std::string> cells;
  while (std::getline(f, line)) {
    ++lineno;
    cells.clear();
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    for (size_t k = 0; k < names.size(); ++k) {
      const std::string cell = size_t(col[k]) < cells.size() ? cells[size_t(col[k])] : "";
      char* end = nullptr;
      const double v = std::strtod(cell.c_str(), &end);
      if (cell.empty() || *end != '\0')
        throw std::runtime_error(file.string() + ":" + std::to_string(lineno) + ": " + names[k] +
                                 " '" + cell + "' is not a number");
      out[k].push_back(v);
    }
  }
  return out;
}

// The final evaluation's collision rate (eval.json); NaN when the file or the field is missing.
double eval_collision_rate(const fs::path& file) {
  std::ifstream f(file);
  if (!f) return kNaN;
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    return j.contains("collision_rate") ? j["collision_rate"].get<double>() : kNaN;
  } catch (const std::exception& e) {
    throw std::runtime_error(file.string() + ": " + e.what());
  }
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

namespace {
// The trainer's own wall time at its last update row (updates.csv's elapsed_s, which a resumed
// run carries on from its checkpoint), 0 without one. The store's wall_s counts only the
// attempts that ended in the store: a run killed (kill -9, a lost machine) and resumed from its
// checkpoint would otherwise show the time since the resume.
double trainer_elapsed(const fs::path& updates_csv) {
  std::error_code ec;
  if (!fs::exists(updates_csv, ec)) return 0.0;
  const std::vector<double> e = segment_columns(updates_csv, {"elapsed_s"})[0];
  return e.empty() ? 0.0 : e.back();
}
}  // namespace

std::vector<double> run_metric_values(const ReproStudy& study, const std::string& episodes_csv) {
  if (!study.per_episode) return segment_columns(episodes_csv, {study.metric_column})[0];
  const auto c = segment_columns(episodes_csv, {study.metric_column, "instance", "episode_end"});
  std::map<int64_t, double> open;  // by instance: the sum of its running episode's segments
  std::vector<double> out;
  for (size_t i = 0; i < c[0].size(); ++i) {
    double& sum = open[int64_t(c[1][i])];
    sum += c[0][i];
    if (c[2][i] != 0) {
      out.push_back(sum);
      sum = 0;
    }
  }
  return out;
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
        r.reward.push_back(
            tail_median(run_metric_values(study, (folder / "episodes.csv").string())));
        r.success.push_back(t.metric);
        r.collision.push_back(eval_collision_rate(folder / "eval.json"));
        r.wall_s.push_back(std::max(t.wall_s, trainer_elapsed(folder / "updates.csv")));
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
    r.collision_median = median_of(r.collision);
    min_max(r.collision, r.collision_min, r.collision_max);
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
  md << study.metric_label << ": " << study.metric_text
     << "; median over seeds, [min, max]. Success and collision: the deterministic policy's "
     << "rates at the test radius (train's final evaluation).\n\n";
  md << "| world | algorithm | published | " << study.metric_label
     << " | in band | success | collision | runs | env steps | wall per run | threads | "
     << study.time_label << " |\n";
  md << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  csv << "experiment,world,algorithm,preset,band_lo,band_hi,runs_done,runs,reward_median,"
         "reward_min,reward_max,in_band,success_median,success_min,success_max,"
         "collision_median,collision_min,collision_max,env_steps,wall_s_median,threads,"
         "seed_wall_time\n";
  nlohmann::json j;
  j["study"] = study.name;
  j["table"] = name;
  j["metric"] = study.metric_text;
  j["metric_column"] = study.metric_column;
  j["metric_label"] = study.metric_label;
  j["per_episode"] = study.per_episode;
  j["figures"] = study.figures;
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
       << num(r.success_max, "%.3f") << "] | " << num(r.collision_median, "%.3f") << " ["
       << num(r.collision_min, "%.3f") << ", " << num(r.collision_max, "%.3f") << "] | "
       << r.runs_done << "/" << r.runs << " | " << r.env_steps << " | "
       << (std::isfinite(r.wall_median) ? clock_text(r.wall_median) : "-") << " | " << r.threads
       << " | " << e.gazebo_time << " |\n";
    csv << e.id << "," << e.world << ",\"" << e.algorithm << "\","
        << (fast ? e.fast_preset : e.preset) << "," << (e.has_band ? num(e.band_lo, "%.17g") : "")
        << "," << (e.has_band ? num(e.band_hi, "%.17g") : "") << "," << r.runs_done << "," << r.runs
        << "," << num(r.reward_median, "%.17g") << "," << num(r.reward_min, "%.17g") << ","
        << num(r.reward_max, "%.17g") << "," << r.verdict << "," << num(r.success_median, "%.17g")
        << "," << num(r.success_min, "%.17g") << "," << num(r.success_max, "%.17g") << ","
        << num(r.collision_median, "%.17g") << "," << num(r.collision_min, "%.17g") << ","
        << num(r.collision_max, "%.17g") << "," << r.env_steps << "," << num(r.wall_median, "%.17g")
        << "," << r.threads << ",\"" << e.gazebo_time << "\"\n";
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
           {"collision",
            std::isfinite(r.collision[i]) ? nlohmann::json(r.collision[i]) : nlohmann::json()},
           {"wall_s", r.wall_s[i]}});
    x["in_band"] = r.verdict;
    j["experiments"].push_back(x);
  }
  const bool banded = std::any_of(rows.begin(), rows.end(),
                                  [](const ReproRow& r) { return r.experiment->has_band; });
  if (banded) {
    md << "\n"
       << in_band << " of the " << with_band
       << " experiments with a published band and a finished run are in band.\n";
    md << "\nBands: ";
    for (const ReproRow& r : rows)
      if (r.experiment->has_band)
        md << r.experiment->world << " " << r.experiment->algorithm << ": "
           << r.experiment->published << ". ";
    md << "\n";
  } else {
    md << "\nThe seed publishes no band for this table; what it reports: ";
    for (const ReproRow& r : rows)
      md << r.experiment->world << " " << r.experiment->algorithm << ": " << r.experiment->published
         << ". ";
    md << "\n";
  }
  write_file_atomic((out / (name + ".md")).string(), md.str());
  write_file_atomic((out / (name + ".csv")).string(), csv.str());
  write_file_atomic((out / (name + ".json")).string(), j.dump(2) + "\n");
  return md.str();
}

}  // namespace batchnav
