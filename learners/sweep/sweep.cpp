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

std::string clock_text(double s) {
  char b[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60)
    std::snprintf(b, sizeof b, "%.0fs", s);
  else if (s < 3600)
    std::snprintf(b, sizeof b, "%dm%02ds", int(s) / 60, int(s) % 60);
  else
    std::snprintf(b, sizeof b, "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  return b;
}

std::string human(double v) {
  char b[32];
  if (v >= 1e6)
    std::snprintf(b, sizeof b, "%.2fM", v / 1e6);
  else if (v >= 1e3)
    std::snprintf(b, sizeof b, "%.1fk", v / 1e3);
  else
    std::snprintf(b, sizeof b, "%.0f", v);
  return b;
}

std::string hostname() {
  char b[256] = {0};
  if (gethostname(b, sizeof b - 1) != 0) return "?";
  return b;
}

// The store behind a mutex: the local workers share one connection.
class LockedStore final : public TrialSink {
 public:
  explicit LockedStore(SweepStore& s) : s_(s) {}
  void cut(int64_t trial, int64_t env_steps) override {
    std::lock_guard<std::mutex> l(m_);
    s_.cut(trial, env_steps);
  }
  void record(int64_t trial, int64_t env_steps, const Fields& fields) override {
    std::lock_guard<std::mutex> l(m_);
    s_.record(trial, env_steps, fields);
  }
  std::mutex& mutex() { return m_; }
  SweepStore& store() { return s_; }

 private:
  SweepStore& s_;
  std::mutex m_;
};

}  // namespace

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
    if (!(partial && tr.counters().env_steps >= target))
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
  double done_steps = 0, wall = 0, left = 0;
  const auto& b = sw.rung_budgets;
  for (const TrialRow& t : trials) {
    done_steps += double(t.env_steps);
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
  const double rate = wall > 0 ? done_steps / wall : 0;  // env steps per second of one worker
  const int running = std::max(1, counts.at("running"));
  s += " | " + human(done_steps) + " env steps";
  if (rate > 0 && left > 0) s += ", ETA " + clock_text(left / (rate * running));
  return s;
}

SweepOutcome run_sweep(const SweepSpec& spec, const SweepOptions& opts) {
  // Every point and seed is checked before anything is created.
  const std::vector<SweepPoint> points = expand_points(spec);
  const int T = std::max(1, opts.threads_per_run);
  for (const SweepPoint& p : points)
    for (int64_t seed : spec.seeds) trial_config(spec, p, seed, T);
  if (opts.out_dir.empty()) throw std::runtime_error("sweep: --out DIR is required");
  create_directories_durable(opts.out_dir);
  check_writable((fs::path(opts.out_dir) / "sweep.sqlite").string());
  FolderLock lock(opts.out_dir, "a sweep");
  SweepStore store((fs::path(opts.out_dir) / "sweep.sqlite").string(), true);
  const auto have = store.sweep();
  if (!have) {
    store.init(spec, points);
  } else if (have->spec_hash != spec.hash) {
    std::vector<std::string> keys;
    for (const auto& p : spec.params) keys.push_back(p.key);
    const bool same_frame = have->metric == spec.metric && have->tiebreak == spec.tiebreak &&
                            have->rung_budgets == spec.rung_budgets() && have->params == keys &&
                            have->seeds == int64_t(spec.seeds.size()) && !spec.halving;
    if (!opts.extend)
      throw std::runtime_error(
          opts.out_dir + " holds a sweep of another spec (" + have->spec_path +
          "; the spec's points, budget, seeds or metric differ): use another --out, or "
          "--extend to add the new spec's points to it");
    if (!same_frame)
      throw std::runtime_error(
          "--extend adds points to a sweep without halving whose swept keys, seeds, budget and "
          "metric stay the same; " +
          spec.path + " changes more than the points");
    const int added = store.extend(spec, points);
    if (!opts.quiet) std::printf("sweep: --extend: %d new points\n", added);
  }
  const SweepRow sw = *store.sweep();
  const int requeued = store.requeue_running();
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const int workers = opts.workers > 0 ? opts.workers : std::max(1, int(hw) / T);
  if (!opts.quiet) {
    const auto c = store.counts();
    std::printf("sweep: %s: %zu points x %zu seeds, %s search, rungs", opts.out_dir.c_str(),
                points.size(), spec.seeds.size(), spec.search.c_str());
    for (int64_t b : sw.rung_budgets) std::printf(" %s", human(double(b)).c_str());
    std::printf(" env steps; %d workers x %d threads\n", workers, T);
    if (have)
      std::printf(
          "sweep: resuming: %d done, %d pruned, %d failed; %d were running and resume "
          "from their checkpoints\n",
          c.at("done"), c.at("pruned"), c.at("failed"), requeued);
    std::fflush(stdout);
  }
  set_thread_budget(workers * T);

  LockedStore locked(store);
  std::atomic<bool> stop{false};
  std::mutex m;
  std::condition_variable cv;
  int running = 0, exited = 0;
  const std::string host = hostname();

  // The next trial for a worker; none when the sweep is over (or stopping).
  auto next = [&]() -> std::optional<TrialRow> {
    std::unique_lock<std::mutex> l(m);
    for (;;) {
      if (stop.load()) return std::nullopt;
      {
        std::lock_guard<std::mutex> sl(locked.mutex());
        if (auto t = store.claim("local", host)) {
          ++running;
          return t;
        }
        if (running == 0 && spec.halving &&
            store.decide_rung(spec.eta, spec.maximize, spec.tiebreak_maximize))
          continue;
      }
      if (running == 0) return std::nullopt;
      cv.wait(l);
    }
  };
  auto worker = [&](int w) {
    ScopedThreadBudget budget(T);
    tbb::task_arena arena(T);
    while (auto t = next()) {
      UnitResult r;
      arena.execute([&] { r = run_unit(spec, opts.out_dir, *t, T, locked, stop); });
      {
        std::lock_guard<std::mutex> sl(locked.mutex());
        complete_unit(store, spec, *t, r);
        if (!opts.quiet && r.kind != UnitResult::kInterrupted) {
          char b[256];
          if (r.kind == UnitResult::kFailed)
            std::snprintf(b, sizeof b, "failed: %.200s", r.message.c_str());
          else
            std::snprintf(b, sizeof b, "rung %d at %s env steps in %s", t->rung,
                          human(double(r.env_steps)).c_str(), clock_text(r.wall_s).c_str());
          std::printf("sweep: worker %d: trial %lld (%s, seed %lld) %s\n", w, (long long)t->id,
                      t->label.c_str(), (long long)t->seed, b);
          std::fflush(stdout);
        }
      }
      std::lock_guard<std::mutex> l(m);
      --running;
      cv.notify_all();
    }
    std::lock_guard<std::mutex> l(m);
    ++exited;
    cv.notify_all();
  };
  std::vector<std::thread> pool;
  for (int w = 0; w < workers; ++w) pool.emplace_back(worker, w);
  auto last = std::chrono::steady_clock::now();
  SweepOutcome out;
  {
    std::unique_lock<std::mutex> l(m);
    while (exited < workers) {
      cv.wait_for(l, std::chrono::milliseconds(200));
      if (!out.signal && StopSignals::received()) {
        out.signal = StopSignals::received();
        stop.store(true);
        cv.notify_all();
        if (!opts.quiet)
          std::printf("sweep: %s: stopping the running trials with checkpoints (again: at once)\n",
                      StopSignals::name(out.signal));
      }
      const auto now = std::chrono::steady_clock::now();
      if (!opts.quiet && opts.progress_s > 0 &&
          std::chrono::duration<double>(now - last).count() >= opts.progress_s) {
        last = now;
        l.unlock();
        {
          std::lock_guard<std::mutex> sl(locked.mutex());
          std::printf("sweep: %s\n", progress_line(store, sw).c_str());
        }
        std::fflush(stdout);
        l.lock();
      }
    }
  }
  for (auto& th : pool) th.join();
  out.counts = store.counts();
  if (!opts.quiet) std::printf("sweep: %s\n", progress_line(store, sw).c_str());
  return out;
}

}  // namespace batchnav
