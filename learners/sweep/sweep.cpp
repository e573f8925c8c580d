#include "learners/sweep/sweep.hpp"

#include <tbb/task_arena.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <thread>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/folder_lock.hpp"
#include "core/parallel.hpp"
#include "core/stop_signal.hpp"
#include "learners/progress_text.hpp"
#include "learners/sweep/mpi.hpp"
#include "learners/sweep/report.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace fs = std::filesystem;

namespace {

SweepPoint point_of(const TrialRow& t) {
  SweepPoint p;
  for (const auto& o : t.overrides) {
    const size_t eq = o.find('=');
    p.values.emplace_back(o.substr(0, eq), o.substr(eq + 1));
  }
  return p;
}

double value_of(const Fields& f, const std::string& name) {
  for (const auto& [k, v] : f)
    if (k == name) return v;
  return std::nan("");
}

}  // namespace

std::string host_name() {
  char b[256] = {0};
  if (gethostname(b, sizeof b - 1) != 0) return "?";
  return b;
}

UnitResult run_unit(const SweepSpec& spec, const std::string& dir, const TrialRow& t, int threads,
                    TrialSink& sink, const std::atomic<bool>& stop) {
  const auto t0 = std::chrono::steady_clock::now();
  UnitResult res;
  auto wall = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  try {
    const std::vector<int64_t> rungs = spec.rung_budgets();
    if (t.rung < 0 || t.rung >= int(rungs.size()))
      throw std::runtime_error("rung " + std::to_string(t.rung) + " is not one of the spec's");
    const int64_t target = rungs[size_t(t.rung)];
    const bool partial = target < spec.budget;
    const RunConfig c = trial_config(spec, point_of(t), t.seed, threads);
    const fs::path folder = fs::path(dir) / t.folder;
    std::error_code ec;
    fs::create_directories(folder, ec);
    TrainOptions o;
    o.out_dir = folder.string();
    o.quiet = true;
    o.stop_on_signals = true;
    o.resume = has_checkpoint(o.out_dir);
    if (o.resume) o.threads = threads;
    if (!o.resume && t.rung > 0)
      std::fprintf(stderr,
                   "sweep: trial %lld: %s has no checkpoint (deleted?): it starts again from "
                   "scratch, to the same result\n",
                   (long long)t.id, folder.c_str());
    o.on_report = [&](const TrainReport& r) {
      if (r.row) sink.record(t.id, r.row->env_steps, update_fields(*r.row));
      if (r.selection) {
        Fields f;
        for (const auto& [k, v] : eval_fields(*r.selection))
          f.emplace_back("selection." + k.substr(5), v);
        sink.record(t.id, r.env_steps, f);
      }
      if (stop.load(std::memory_order_relaxed)) return false;
      return !(partial && r.env_steps >= target);
    };
    Trainer tr(c, o);
    sink.cut(t.id, tr.counters().env_steps);
    if (partial && tr.counters().env_steps >= target) {
      // Killed after the rung's checkpoint, before its result was stored: evaluate it as the
      // uninterrupted sweep did (finish() would take it for the end of the run).
      res.kind = UnitResult::kRung;
      res.env_steps = tr.counters().env_steps;
      if (spec.needs_eval()) res.eval = eval_fields(tr.evaluate_policy());
      res.wall_s = wall();
      return res;
    }
    while (!tr.done()) tr.step();
    const TrainSummary sum = tr.finish();
    res.env_steps = sum.env_steps;
    if (sum.signal || (sum.stopped && sum.env_steps < target)) {
      res.kind = UnitResult::kInterrupted;
    } else {
      res.kind = UnitResult::kRung;
      if (sum.evaluated)
        res.eval = eval_fields(sum.eval);
      else if (spec.needs_eval())
        res.eval = eval_fields(tr.evaluate_policy());
    }
  } catch (const std::exception& e) {
    res.kind = UnitResult::kFailed;
    res.message = e.what();
  }
  std::error_code ec;
  const fs::path folder = fs::path(dir) / t.folder;
  if (res.kind != UnitResult::kFailed && !fs::exists(folder / "config.yaml", ec))
    std::fprintf(stderr,
                 "sweep: trial %lld: %s was deleted while it ran: the store keeps the trial's "
                 "results and curves; the folder holds only what was written after\n",
                 (long long)t.id, folder.c_str());
  res.wall_s = wall();
  return res;
}

void complete_unit(SweepStore& store, const SweepSpec& spec, const TrialRow& t,
                   const UnitResult& r) {
  if (r.kind == UnitResult::kInterrupted) return store.requeue(t.id, r.wall_s);
  if (r.kind == UnitResult::kFailed) return store.fail(t.id, r.message, r.wall_s);
  auto metric_of = [&](const std::string& name) {
    if (name.empty()) return std::nan("");
    return is_eval_metric(name) ? value_of(r.eval, name)
                                : store.last_value(t.id, name, r.env_steps);
  };
  const bool last = t.rung + 1 >= int(spec.rung_budgets().size());
  store.finish_rung(t.id, t.rung, r.env_steps, metric_of(spec.metric), metric_of(spec.tiebreak),
                    r.eval, last, r.wall_s);
}

std::string progress_line(const SweepStore& store, const SweepRow& sw) {
  const auto counts = store.counts();
  const std::vector<TrialRow> trials = store.trials();
  int total = 0;
  for (const auto& [k, n] : counts) total += n;
  // Env steps still to run: each live trial to its rung's end, and for halving the survivors'
  // expected steps in later rungs (1 / eta of the points go on from each rung).
  double done_steps = 0, timed_steps = 0, wall = 0, left = 0;
  const auto& b = sw.rung_budgets;
  for (const TrialRow& t : trials) {
    done_steps += double(t.env_steps);
    if (t.status != "running") timed_steps += double(t.env_steps);  // wall_s counts these
    wall += t.wall_s;
    if (t.status == "queued" || t.status == "running" || t.status == "waiting") {
      if (t.status != "waiting")
        left += double(b[size_t(t.rung)] - std::min(t.env_steps, b[size_t(t.rung)]));
      double share = 1.0;
      for (size_t k = size_t(t.rung) + 1; k < b.size(); ++k) {
        share *= double(b[k - 1]) / double(b[k]);  // 1 / eta
        left += share * double(b[k] - b[k - 1]);
      }
    }
  }
  char line[512];
  std::snprintf(line, sizeof line, "%d/%d done, %d running, %d queued", counts.at("done"), total,
                counts.at("running"), counts.at("queued"));
  std::string s = line;
  if (counts.at("waiting")) s += ", " + std::to_string(counts.at("waiting")) + " waiting";
  if (counts.at("pruned")) s += ", " + std::to_string(counts.at("pruned")) + " pruned";
  if (counts.at("failed")) s += ", " + std::to_string(counts.at("failed")) + " failed";
  const auto ranked = rank_points(sw, trials, store.rungs());
  if (!ranked.empty() && ranked[0].seeds > 0) {
    const PointSummary& p = ranked[0];
    std::snprintf(line, sizeof line, " | best: %s: %s %.4g (%d seed%s, rung %d)", p.label.c_str(),
                  sw.metric.c_str(), p.stats.mean, p.seeds, p.seeds == 1 ? "" : "s", p.rung);
    s += line;
  }
  const double rate = wall > 0 ? timed_steps / wall : 0;  // env steps per second of one worker
  const int running = std::max(1, counts.at("running"));
  s += " | " + human(done_steps) + " env steps";
  if (rate > 0 && left > 0) s += ", ETA " + clock_text(left / (rate * running));
  return s;
}

Coordinator::Coordinator(SweepStore& store, const SweepSpec& spec, bool quiet, std::string tag)
    : store_(store), spec_(spec), row_(*store.sweep()), quiet_(quiet), tag_(std::move(tag)) {
  store_.set_claim_order_highest_rung_first(spec.halving && spec.async);
}

Coordinator::Claim Coordinator::try_claim(const std::string& worker, const std::string& host) {
  std::lock_guard<std::mutex> l(m_);
  Claim c;
  for (;;) {
    if (stop_.load()) return c;  // kDone
    if (spec_.halving && spec_.async)
      store_.promote_async(spec_.eta, spec_.maximize, spec_.tiebreak_maximize);
    if (auto t = store_.claim(worker, host)) {
      ++running_;
      c.kind = Claim::kTrial;
      c.trial = std::move(*t);
      return c;
    }
    if (running_ > 0) {
      c.kind = Claim::kWait;
      return c;
    }
    if (spec_.halving && spec_.async) {
      if (store_.prune_waiting() == 0) return c;  // kDone; else say so, then done
      if (!quiet_) std::printf("%s: the trials never among the top are pruned\n", tag_.c_str());
      continue;
    }
    if (!(spec_.halving && store_.decide_rung(spec_.eta, spec_.maximize, spec_.tiebreak_maximize)))
      return c;  // kDone
    if (!quiet_) {
      std::printf("%s: rung decided: %s\n", tag_.c_str(), progress_line(store_, row_).c_str());
      std::fflush(stdout);
    }
  }
}

Coordinator::Claim Coordinator::claim(const std::string& worker, const std::string& host) {
  for (;;) {
    Claim c = try_claim(worker, host);
    if (c.kind != Claim::kWait) return c;
    std::unique_lock<std::mutex> l(m_);
    cv_.wait_for(l, std::chrono::milliseconds(500));
  }
}

void Coordinator::complete(const TrialRow& t, const UnitResult& r, const std::string& who) {
  {
    std::lock_guard<std::mutex> l(m_);
    complete_unit(store_, spec_, t, r);
    --running_;
    if (!quiet_ && r.kind != UnitResult::kInterrupted) {
      char b[320];
      if (r.kind == UnitResult::kFailed)
        std::snprintf(b, sizeof b, "failed: %.280s", r.message.c_str());
      else
        std::snprintf(b, sizeof b, "rung %d at %s env steps in %s", t.rung,
                      human(double(r.env_steps)).c_str(), clock_text(r.wall_s).c_str());
      std::printf("%s: %s: trial %lld (%s, seed %lld) %s\n", tag_.c_str(), who.c_str(),
                  (long long)t.id, t.label.c_str(), (long long)t.seed, b);
      std::fflush(stdout);
    }
  }
  cv_.notify_all();
}

void Coordinator::stop() {
  stop_.store(true);
  cv_.notify_all();
}

std::string Coordinator::progress() {
  std::lock_guard<std::mutex> l(m_);
  return progress_line(store_, row_);
}

std::map<std::string, int> Coordinator::counts() {
  std::lock_guard<std::mutex> l(m_);
  return store_.counts();
}

void Coordinator::cut(int64_t trial, int64_t env_steps) {
  std::lock_guard<std::mutex> l(m_);
  store_.cut(trial, env_steps);
}

void Coordinator::record(int64_t trial, int64_t env_steps, const Fields& fields) {
  std::lock_guard<std::mutex> l(m_);
  store_.record(trial, env_steps, fields);
}

int default_sweep_workers(int threads_per_run) {
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  return std::max(1, int(hw) / std::max(1, threads_per_run));
}

SweepOutcome run_sweep(const SweepSpec& spec, const SweepOptions& opts) {
  // Every point and seed is checked before anything is created.
  const std::vector<SweepPoint> points = expand_points(spec);
  const int T = std::max(1, opts.threads_per_run);
  for (const SweepPoint& p : points)
    for (int64_t seed : spec.seeds) trial_config(spec, p, seed, T);
  if (opts.out_dir.empty()) throw std::runtime_error("sweep: --out DIR is required");
  if (opts.mpi_rank > 0) {  // rank 0 owns DIR; this rank runs the trials it hands out
    mpi_worker(spec, opts, opts.mpi_rank);
    return {};
  }
  create_directories_durable(opts.out_dir);
  check_writable((fs::path(opts.out_dir) / "sweep.sqlite").string());
  FolderLock lock(opts.out_dir, "a sweep");
  SweepStore store((fs::path(opts.out_dir) / "sweep.sqlite").string(), true);
  const auto have = store.sweep();
  if (!have) {
    store.init(spec, points);
  } else if (have->spec_hash != spec.hash) {
    const bool same_frame = have->frame_hash == spec.frame_hash && !spec.halving;
    if (!opts.extend && have->spec_text == spec.text)
      throw std::runtime_error(
          opts.out_dir + " holds a sweep of the same spec text (" + have->spec_path +
          "), but its base resolves to another training config: this build's config keys or "
          "preset values differ from those of the build that started the sweep. Resume with "
          "that build, or start the sweep again in another --out");
    if (!opts.extend)
      throw std::runtime_error(
          opts.out_dir + " holds a sweep of another spec (" + have->spec_path +
          "; the spec's points, budget, seeds or metric differ): use another --out, or "
          "--extend to add the new spec's points to it");
    if (!same_frame)
      throw std::runtime_error(
          "--extend adds points to a sweep without halving whose base config, set:, swept keys, "
          "seeds, budget and metric stay the same; " +
          spec.path + " changes more than the points");
    const int added = store.extend(spec, points);
    if (!opts.quiet) std::printf("sweep: --extend: %d new points\n", added);
  }
  const SweepRow sw = *store.sweep();
  const std::string tag = opts.label.empty() ? std::string("sweep") : "sweep " + opts.label;
  const int requeued = store.requeue_running();
  const int retried = opts.retry_failed ? store.requeue_failed() : 0;
  const int workers = opts.workers > 0    ? opts.workers
                      : opts.mpi_size > 1 ? 1  // each rank runs one trial; rank 0 too
                                          : default_sweep_workers(T);
  if (!opts.quiet) {
    const auto c = store.counts();
    std::printf("%s: %s: %zu points x %zu seeds, %s search, rungs", tag.c_str(),
                opts.out_dir.c_str(), points.size(), spec.seeds.size(), spec.search.c_str());
    for (int64_t b : sw.rung_budgets) std::printf(" %s", human(double(b)).c_str());
    std::printf(" env steps; %d workers x %d threads", workers, T);
    if (opts.mpi_size > 1) std::printf(" here, and %d more ranks", opts.mpi_size - 1);
    std::printf("\n");
    if (have)
      std::printf(
          "%s: resuming: %d done, %d pruned, %d failed; %d were running and resume "
          "from their checkpoints\n",
          tag.c_str(), c.at("done"), c.at("pruned"), c.at("failed"), requeued);
    if (retried) std::printf("sweep: --retry-failed: %d failed trials run again\n", retried);
    std::fflush(stdout);
  }
  set_thread_budget(workers * T);
  Coordinator coord(store, spec, opts.quiet, tag);
  const std::string host = host_name();
  std::atomic<int> exited{0};
  auto worker = [&](int w) {
    ScopedThreadBudget budget(T);
    tbb::task_arena arena(T);
    const std::string name = "worker " + std::to_string(w);
    for (;;) {
      Coordinator::Claim c = coord.claim(name, host);
      if (c.kind != Coordinator::Claim::kTrial) break;
      UnitResult r;
      arena.execute(
          [&] { r = run_unit(spec, opts.out_dir, c.trial, T, coord, coord.stop_flag()); });
      coord.complete(c.trial, r, name);
    }
    exited.fetch_add(1);
  };
  std::vector<std::thread> pool;
  for (int w = 0; w < workers; ++w) pool.emplace_back(worker, w);
  SweepOutcome out;
  auto last = std::chrono::steady_clock::now();
  std::unique_ptr<MpiServer> server;
  if (opts.mpi_size > 1) server = std::make_unique<MpiServer>(coord, spec, opts.mpi_size);
  bool serving = bool(server);
  while (exited.load() < workers || serving) {
    if (server) {
      serving = server->poll();
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!out.signal && StopSignals::received()) {
      out.signal = StopSignals::received();
      coord.stop();
      if (!opts.quiet)
        std::printf("%s: %s: stopping the running trials with checkpoints (again: at once)\n",
                    tag.c_str(), StopSignals::name(out.signal));
    }
    const auto now = std::chrono::steady_clock::now();
    if (!opts.quiet && opts.progress_s > 0 &&
        std::chrono::duration<double>(now - last).count() >= opts.progress_s) {
      last = now;
      std::printf("%s: %s\n", tag.c_str(), coord.progress().c_str());
      std::fflush(stdout);
    }
  }
  for (auto& th : pool) th.join();
  out.counts = coord.counts();
  if (!opts.quiet) std::printf("%s: %s\n", tag.c_str(), coord.progress().c_str());
  return out;
}

}  // namespace batchnav
