// `batchnav repro`: the seed studies (learners/sweep/repro.hpp) in one command. `repro --list`
// shows them; `repro STUDY --out DIR` runs or resumes one, experiment by experiment, each a
// sweep over seeds in DIR/<table>/<experiment>; `repro report DIR` writes the table again.
// docs/REPRO.md has the studies and the measured tables.
#include "learners/sweep/repro.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "app/common.hpp"
#include "core/atomic_file.hpp"
#include "core/stop_signal.hpp"
#include "learners/sweep/mpi.hpp"
#include "learners/sweep/sweep.hpp"

namespace batchnav {

namespace {

namespace fs = std::filesystem;

struct ReproArgs {
  std::string study, out, dir;
  std::vector<std::string> only;
  int seeds = 3, workers = 0, threads = 1;
  int64_t budget = 0;  // env steps per run instead of the study's (0: the study's)
  double progress_s = 60;
  bool list = false, fast = false, quiet = false, no_figures = false;
};

int list_studies() {
  for (const ReproStudy& s : repro_studies()) {
    std::printf("%s: %s\n  metric: %s\n", s.name.c_str(), s.title.c_str(), s.metric_text.c_str());
    for (const ReproExperiment& e : s.experiments) {
      char band[64] = "no band";
      if (e.has_band) std::snprintf(band, sizeof band, "band %.3g-%.3g", e.band_lo, e.band_hi);
      std::printf("  %-28s %-34s %-30s %8lld steps  %-16s %s (%s)\n", e.id.c_str(),
                  e.algorithm.c_str(), (e.preset + (e.set.empty() ? "" : " +set")).c_str(),
                  (long long)e.budget, e.fast_preset.empty() ? "(no fast preset)" : "+ fast", band,
                  e.published.c_str());
    }
  }
  return 0;
}

// DIR/repro.json: the study, the seeds and the --budget a folder was started with.
void check_or_mark(const std::string& dir, const ReproArgs& a) {
  const fs::path mark = fs::path(dir) / "repro.json";
  std::error_code ec;
  if (fs::exists(mark, ec)) {
    std::ifstream f(mark);
    nlohmann::json j;
    try {
      f >> j;
    } catch (const std::exception& e) {
      throw std::runtime_error(mark.string() + ": not a repro folder's mark (" + e.what() + ")");
    }
    const std::string study = j.value("study", "");
    const int seeds = j.value("seeds", 0);
    const int64_t budget = j.value("budget", int64_t(0));
    auto what = [](const std::string& st, int n, int64_t b) {
      return st + " with " + std::to_string(n) + " seeds" +
             (b ? " and --budget " + std::to_string(b) : std::string());
    };
    if (study != a.study || seeds != a.seeds || budget != a.budget)
      throw std::runtime_error(dir + " holds study " + what(study, seeds, budget) +
                               "; this asks for " + what(a.study, a.seeds, a.budget) +
                               ": use another --out, or the same --seeds and --budget");
    return;
  }
  create_directories_durable(dir);
  write_file_atomic(
      mark.string(),
      nlohmann::json{{"study", a.study}, {"seeds", a.seeds}, {"budget", a.budget}}.dump(2) + "\n");
}

int report(const ReproStudy& study, const std::string& dir, bool no_figures) {
  int rc = 0;
  bool any = false;
  for (bool fast : {false, true}) {
    std::error_code ec;
    if (!fs::is_directory(fs::path(dir) / (fast ? "fast" : "reference"), ec)) continue;
    any = true;
    std::printf("%s\n", write_repro_report(study, dir, fast).c_str());
    const std::string table = fast ? "fast" : "reference";
    std::printf("repro report: wrote %s/report/%s.{md,csv,json}\n", dir.c_str(), table.c_str());
    if (!no_figures)
      rc |= run_figures_script("repro report", "repro_plots.py", "BATCHNAV_REPRO_PLOTS",
                               {(fs::path(dir) / "report" / (table + ".json")).string()});
  }
  if (!any) throw std::runtime_error(dir + ": no repro tables here yet (reference/, fast/)");
  return rc;
}

const ReproStudy& study_of(const std::string& name) {
  const ReproStudy* s = find_repro_study(name);
  if (!s) {
    std::string known;
    for (const auto& x : repro_studies()) known += (known.empty() ? "" : ", ") + x.name;
    throw std::runtime_error("repro: unknown study '" + name + "' (known: " + known + ")");
  }
  return *s;
}

int run_study(const ReproArgs& a) {
  if (a.list) return list_studies();
  if (a.study.empty())
    throw std::runtime_error(
        "repro: give a study (repro --list) and --out DIR, or `repro report DIR`");
  const ReproStudy& study = study_of(a.study);
  if (a.out.empty()) throw std::runtime_error("repro: --out DIR is required");
  if (mpi_requested())
    throw std::runtime_error(
        "repro: not under mpirun yet; run each experiment's sweep with `mpirun ... batchnav sweep "
        "DIR/<table>/<experiment>.yaml --out DIR/<table>/<experiment>` (the spec files repro "
        "writes)");
  const std::vector<const ReproExperiment*> todo = select_experiments(study, a.fast, a.only);
  if (todo.empty()) throw std::runtime_error("repro: --only selects no experiment (repro --list)");
  // Every spec is checked before anything runs.
  std::vector<SweepSpec> specs;
  const fs::path table = fs::path(a.out) / (a.fast ? "fast" : "reference");
  for (const ReproExperiment* e : todo) {
    const std::string path = (table / (e->id + ".yaml")).string();
    specs.push_back(parse_sweep_spec(repro_spec_text(*e, a.seeds, a.fast, a.budget), path));
    for (int64_t seed : specs.back().seeds)
      trial_config(specs.back(), SweepPoint{}, seed, a.threads);
  }
  check_or_mark(a.out, a);
  create_directories_durable(table.string());
  StopSignals signals;
  int failed = 0;
  for (size_t i = 0; i < todo.size(); ++i) {
    const ReproExperiment& e = *todo[i];
    write_file_atomic(specs[i].path, specs[i].text);
    if (!a.quiet) {
      std::printf("repro: experiment %zu/%zu: %s: %s in %s, %lld env steps x %d seeds\n", i + 1,
                  todo.size(), e.id.c_str(), e.algorithm.c_str(), e.world.c_str(),
                  (long long)specs[i].budget, a.seeds);
      std::fflush(stdout);
    }
    SweepOptions o;
    o.out_dir = (table / e.id).string();
    o.workers = a.workers;
    o.threads_per_run = a.threads;
    o.quiet = a.quiet;
    o.progress_s = a.progress_s;
    const SweepOutcome r = run_sweep(specs[i], o);
    if (r.signal) {
      if (!a.quiet)
        std::printf("repro: stopped by %s; run the same command again to resume\n",
                    StopSignals::name(r.signal));
      return 128 + r.signal;
    }
    failed += r.counts.at("failed");
  }
  const int rc = report(study, a.out, a.no_figures);
  if (failed) {
    std::printf("repro: done, with %d failed runs (`batchnav sweep status %s/<experiment>`)\n",
                failed, table.c_str());
    return 3;
  }
  if (!a.quiet) std::printf("repro: done\n");
  return rc;
}

}  // namespace

Command add_repro(CLI::App& app) {
  auto a = std::make_shared<ReproArgs>();
  CLI::App* cmd = app.add_subcommand(
      "repro",
      "reproduce a seed study against its published bands (repro --list; repro report DIR)");
  cmd->require_subcommand(0, 1);
  cmd->add_option("study", a->study, "the study (repro --list)");
  cmd->add_flag("--list", a->list, "the studies, their experiments and bands");
  cmd->add_option("--out", a->out, "the study folder");
  cmd->add_option("--seeds", a->seeds, "runs per experiment (seeds 1..N)")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--budget", a->budget,
                  "env steps per run instead of the study's (a quick look; the bands then mean "
                  "little)")
      ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
  cmd->add_flag("--fast", a->fast, "the _fast presets (a second table) instead of the reference");
  cmd->add_option("--only", a->only,
                  "only these experiments: an id, or a part of ids (repro --list)");
  cmd->add_option("--workers", a->workers, "concurrent runs (default: cores / threads-per-run)")
      ->check(CLI::Range(1, 4096));
  cmd->add_option("--threads-per-run", a->threads, "each run's thread budget")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--progress", a->progress_s, "seconds between progress lines (0: none)")
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_flag("--quiet", a->quiet, "no progress lines");
  cmd->add_flag("--no-figures", a->no_figures, "the tables only");
  CLI::App* rep = cmd->add_subcommand("report", "the tables and figures of a study folder again");
  rep->add_option("dir", a->dir, "the study folder")->required();
  rep->add_flag("--no-figures", a->no_figures, "the tables only");
  return {cmd, [a, rep] {
            if (!rep->parsed()) return run_study(*a);
            std::ifstream f(fs::path(a->dir) / "repro.json");
            if (!f) throw std::runtime_error(a->dir + ": not a repro folder (no repro.json)");
            nlohmann::json j;
            try {
              f >> j;
            } catch (const std::exception& e) {
              throw std::runtime_error(a->dir + "/repro.json: " + e.what());
            }
            return report(study_of(j.value("study", "")), a->dir, a->no_figures);
          }};
}

}  // namespace batchnav
