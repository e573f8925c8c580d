// `batchnav sweep`: runs or resumes a sweep (learners/sweep/sweep.hpp); `sweep status DIR` shows
// where one stands, from any terminal while it runs; `sweep report DIR` writes its tables and
// figures. docs/SWEEPS.md has the spec format and the measured figures.
#include "learners/sweep/sweep.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>

#include "app/common.hpp"
#include "core/folder_lock.hpp"
#include "core/stop_signal.hpp"
#include "learners/sweep/mpi.hpp"
#include "learners/sweep/report.hpp"

namespace batchnav {

namespace {

namespace fs = std::filesystem;

struct SweepArgs {
  std::string spec, out, dir, report_out;
  int workers = 0, threads = 1;
  double progress_s = 10;
  bool extend = false, retry_failed = false, quiet = false, no_figures = false;
};

std::string store_path(const std::string& dir) {
  return (fs::path(dir) / "sweep.sqlite").string();
}

// The PID in DIR's lock file while a sweep holds the lock (flock: a shared lock would have to
// wait), else 0.
int sweep_pid(const std::string& dir) {
  const std::string path = (fs::path(dir) / FolderLock::kFileName).string();
  const int fd = open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return 0;
  const bool held = flock(fd, LOCK_SH | LOCK_NB) != 0 && errno == EWOULDBLOCK;
  close(fd);  // (releases the shared lock, if it was taken)
  if (!held) return 0;
  std::ifstream f(path);
  long pid = 0;
  return (f >> pid) && pid > 0 ? int(pid) : -1;
}

int run_status(const SweepArgs& a) {
  SweepStore store(store_path(a.dir), false, true);
  const auto sw = store.sweep();
  if (!sw) throw std::runtime_error(a.dir + ": the sweep store holds no sweep yet");
  std::printf("sweep %s (spec %s, metric %s)\n", a.dir.c_str(), sw->spec_path.c_str(),
              sw->metric.c_str());
  std::printf("%s\n", progress_line(store, *sw).c_str());
  const auto trials = store.trials();
  const std::time_t now = std::time(nullptr);
  const int pid = sweep_pid(a.dir);
  if (pid != 0)
    std::printf("  the sweep runs in process %d\n", pid);
  else if (store.counts().at("running") > 0)
    std::printf(
        "  no sweep is running: the trials below were running when it stopped, and "
        "resume from their checkpoints when it runs again\n");
  for (const TrialRow& t : trials) {
    if (t.status != "running") continue;
    const int64_t target = sw->rung_budgets[size_t(t.rung)];
    std::printf(
        "  running: trial %lld (%s, seed %lld) rung %d: %lld/%lld env steps, %s on %s, "
        "started %.0f s ago\n",
        (long long)t.id, t.label.c_str(), (long long)t.seed, t.rung, (long long)t.env_steps,
        (long long)target, t.worker.c_str(), t.host.c_str(),
        std::isfinite(t.started) ? double(now) - t.started : 0.0);
  }
  for (const TrialRow& t : trials)
    if (t.status == "failed")
      std::printf("  failed: trial %lld (%s, seed %lld): %s\n", (long long)t.id, t.label.c_str(),
                  (long long)t.seed, t.message.c_str());
  return 0;
}

int run_report(const SweepArgs& a) {
  SweepStore store(store_path(a.dir), false, true);
  const std::string out =
      a.report_out.empty() ? (fs::path(a.dir) / "report").string() : a.report_out;
  const std::string md = write_report(store, out);
  std::printf("%s", md.c_str());
  std::printf(
      "\nsweep report: wrote %s/{report.md,report.json,points.csv,trials.csv,rungs.csv,"
      "metrics.csv}\n",
      out.c_str());
  if (a.no_figures) return 0;
  return run_figures_script("sweep report", "sweep_plots.py", "BATCHNAV_SWEEP_PLOTS", {out});
}

int run_sweep_command(const SweepArgs& a) {
  if (a.spec.empty())
    throw std::runtime_error(
        "sweep: give SPEC.yaml --out DIR, or `sweep status DIR` / "
        "`sweep report DIR`");
  const SweepSpec spec = load_sweep_spec(a.spec);
  SweepOptions o;
  o.out_dir = a.out;
  o.workers = a.workers;
  o.threads_per_run = a.threads;
  o.extend = a.extend;
  o.retry_failed = a.retry_failed;
  o.quiet = a.quiet;
  o.progress_s = a.progress_s;
  StopSignals signals;
  std::unique_ptr<MpiSession> mpi;
  if (mpi_requested()) {
    mpi = std::make_unique<MpiSession>();
    o.mpi_rank = mpi->rank();
    o.mpi_size = mpi->size();
  }
  SweepOutcome r;
  try {
    r = run_sweep(spec, o);
  } catch (const std::exception& e) {
    if (!mpi) throw;
    std::fprintf(stderr, "batchnav: error: rank %d: %s\n", mpi->rank(), e.what());
    mpi_abort(1);  // the other ranks would wait for this one
  }
  if (o.mpi_rank > 0) return StopSignals::received() ? 128 + StopSignals::received() : 0;
  if (r.signal) {
    if (!a.quiet)
      std::printf("sweep: stopped by %s; run the same command again to resume\n",
                  StopSignals::name(r.signal));
    return 128 + r.signal;
  }
  const int failed = r.counts.at("failed");
  if (!a.quiet && failed)
    std::printf(
        "sweep: done, with %d failed trial%s (`batchnav sweep status %s` lists them; "
        "--retry-failed runs them again); `batchnav sweep report %s` for the tables and "
        "figures\n",
        failed, failed == 1 ? "" : "s", a.out.c_str(), a.out.c_str());
  else if (!a.quiet)
    std::printf("sweep: done: `batchnav sweep report %s` for the tables and figures\n",
                a.out.c_str());
  return failed > 0 ? 3 : 0;
}

}  // namespace

Command add_sweep(CLI::App& app) {
  auto a = std::make_shared<SweepArgs>();
  CLI::App* cmd = app.add_subcommand(
      "sweep", "run or resume a sweep over config keys (also: sweep status DIR, sweep report DIR)");
  cmd->require_subcommand(0, 1);
  cmd->add_option("spec", a->spec, "the sweep spec (docs/SWEEPS.md)")->check(CLI::ExistingFile);
  cmd->add_option("--out", a->out, "the sweep folder (sweep.sqlite, trials/)");
  cmd->add_option("--workers", a->workers, "concurrent trials (default: cores / threads-per-run)")
      ->check(CLI::Range(1, 4096));
  cmd->add_option("--threads-per-run", a->threads, "each trial's thread budget")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--progress", a->progress_s, "seconds between progress lines (0: none)")
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_flag("--extend", a->extend,
                "a changed spec adds its new points to the sweep (same keys, seeds, budget)");
  cmd->add_flag("--retry-failed", a->retry_failed,
                "run the failed trials again (from their checkpoints, if any)");
  cmd->add_flag("--quiet", a->quiet, "no progress lines");
  CLI::App* status = cmd->add_subcommand("status", "counts, running trials, the best point, ETA");
  status->add_option("dir", a->dir, "the sweep folder")->required();
  CLI::App* report = cmd->add_subcommand("report", "the ranked table, CSV files and figures");
  report->add_option("dir", a->dir, "the sweep folder")->required();
  report->add_option("--out", a->report_out, "where to write (default DIR/report)");
  report->add_flag("--no-figures", a->no_figures, "tables and CSV only");
  return {cmd, [a, status, report] {
            if (status->parsed()) return run_status(*a);
            if (report->parsed()) return run_report(*a);
            return run_sweep_command(*a);
          }};
}

}  // namespace batchnav
