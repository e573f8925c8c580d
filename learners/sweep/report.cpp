#include "learners/sweep/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/atomic_file.hpp"

namespace batchnav {

namespace fs = std::filesystem;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string num(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

std::string csv(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
  return o + "\"";
}

std::string param_value(const TrialRow& t, const std::string& key) {
  for (const auto& o : t.overrides)
    if (o.size() > key.size() && o.compare(0, key.size(), key) == 0 && o[key.size()] == '=')
      return o.substr(key.size() + 1);
  return "";
}

}  // namespace

double interquartile_mean(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const size_t cut = v.size() / 4;
  double s = 0;
  for (size_t i = cut; i < v.size() - cut; ++i) s += v[i];
  return s / double(v.size() - 2 * cut);
}

SeedStats seed_stats(const std::vector<double>& v, uint64_t rng_seed) {
  SeedStats st{kNaN, kNaN, kNaN, kNaN, kNaN};
  const size_t n = v.size();
  if (n == 0) return st;
  double s = 0;
  for (double x : v) s += x;
  st.mean = s / double(n);
  if (n > 1) {
    double q = 0;
    for (double x : v) q += (x - st.mean) * (x - st.mean);
    st.std = std::sqrt(q / double(n - 1));
  }
  st.iqm = interquartile_mean(v);
  constexpr int kResamples = 2000;
  std::mt19937_64 g(rng_seed);
  std::vector<double> boot(kResamples), r(n);
  for (int b = 0; b < kResamples; ++b) {
    for (size_t i = 0; i < n; ++i) r[i] = v[size_t(g() % n)];
    boot[size_t(b)] = interquartile_mean(r);
  }
  std::sort(boot.begin(), boot.end());
  st.ci_low = boot[size_t(0.025 * (kResamples - 1))];
  st.ci_high = boot[size_t(std::ceil(0.975 * (kResamples - 1)))];
  return st;
}

std::vector<PointSummary> rank_points(const SweepRow& sw, const std::vector<TrialRow>& trials,
                                      const std::vector<RungRow>& rungs) {
  std::map<int64_t, PointSummary> by;
  std::map<int64_t, std::vector<const TrialRow*>> members;
  for (const TrialRow& t : trials) {
    PointSummary& p = by[t.point];
    p.point = t.point, p.label = t.label, p.params = t.params;
    members[t.point].push_back(&t);
  }
  for (const RungRow& r : rungs) by[r.point].rung = std::max(by[r.point].rung, r.rung);
  std::map<int64_t, double> tie_sum;
  std::map<int64_t, int> tie_n;
  for (const RungRow& r : rungs) {
    PointSummary& p = by[r.point];
    if (r.rung != p.rung || !std::isfinite(r.metric)) continue;
    p.values.push_back(r.metric);
    if (std::isfinite(r.tiebreak)) tie_sum[r.point] += r.tiebreak, ++tie_n[r.point];
  }
  std::vector<PointSummary> out;
  const int last = int(sw.rung_budgets.size()) - 1;
  for (auto& [id, p] : by) {
    p.seeds = int(p.values.size());
    p.stats = seed_stats(p.values, uint64_t(id));
    p.tiebreak_mean = tie_n[id] ? tie_sum[id] / tie_n[id] : kNaN;
    bool live = false, all_failed = true, pruned = false;
    for (const TrialRow* t : members[id]) {
      live = live || t->status == "queued" || t->status == "running" || t->status == "waiting";
      all_failed = all_failed && t->status == "failed";
      pruned = pruned || t->status == "pruned";
    }
    p.status = all_failed       ? "failed"
               : live           ? "running"
               : pruned         ? "pruned"
               : p.rung == last ? "finalist"
                                : "failed";
    out.push_back(p);
  }
  auto better = [&](const PointSummary& a, const PointSummary& b) {
    if (a.rung != b.rung) return a.rung > b.rung;
    const bool fa = std::isfinite(a.stats.mean), fb = std::isfinite(b.stats.mean);
    if (fa != fb) return fa;
    if (fa && a.stats.mean != b.stats.mean)
      return sw.maximize ? a.stats.mean > b.stats.mean : a.stats.mean < b.stats.mean;
    const bool ta = std::isfinite(a.tiebreak_mean), tb = std::isfinite(b.tiebreak_mean);
    if (ta != tb) return ta;
    if (ta && a.tiebreak_mean != b.tiebreak_mean)
      return sw.tiebreak_maximize ? a.tiebreak_mean > b.tiebreak_mean
                                  : a.tiebreak_mean < b.tiebreak_mean;
    return a.point < b.point;
  };
  std::sort(out.begin(), out.end(), better);
  return out;
}

std::string write_report(const SweepStore& store, const std::string& out_dir) {
  const auto swo = store.sweep();
  if (!swo) throw StoreError(store.file() + ": the sweep store holds no sweep yet");
  const SweepRow& sw = *swo;
  const std::vector<TrialRow> trials = store.trials();
  const std::vector<RungRow> rungs = store.rungs();
  const std::vector<PointSummary> ranked = rank_points(sw, trials, rungs);
  create_directories_durable(out_dir);
  const fs::path out(out_dir);
  std::map<int64_t, const TrialRow*> trial_by_id;
  for (const TrialRow& t : trials) trial_by_id[t.id] = &t;

  // points.csv
  std::ostringstream pc;
  pc << "rank,point";
  for (const auto& k : sw.params) pc << "," << csv(k);
  pc << ",rung,seeds,mean,std,iqm,ci_low,ci_high,tiebreak_mean,status\n";
  std::map<int64_t, const TrialRow*> first_trial;
  for (const TrialRow& t : trials) first_trial.emplace(t.point, &t);
  for (size_t i = 0; i < ranked.size(); ++i) {
    const PointSummary& p = ranked[i];
    pc << i + 1 << "," << p.point;
    for (const auto& k : sw.params) pc << "," << csv(param_value(*first_trial[p.point], k));
    pc << "," << p.rung << "," << p.seeds << "," << num(p.stats.mean) << "," << num(p.stats.std)
       << "," << num(p.stats.iqm) << "," << num(p.stats.ci_low) << "," << num(p.stats.ci_high)
       << "," << num(p.tiebreak_mean) << "," << p.status << "\n";
  }
  write_file_atomic((out / "points.csv").string(), pc.str());

  // trials.csv
  std::ostringstream tc;
  tc << "trial,point,seed";
  for (const auto& k : sw.params) tc << "," << csv(k);
  tc << ",status,rung,env_steps,metric,tiebreak,folder,worker,host,started,ended,wall_s,message\n";
  for (const TrialRow& t : trials) {
    tc << t.id << "," << t.point << "," << t.seed;
    for (const auto& k : sw.params) tc << "," << csv(param_value(t, k));
    char times[96];
    std::snprintf(times, sizeof times, "%.3f,%.3f,%.3f", std::isfinite(t.started) ? t.started : 0,
                  std::isfinite(t.ended) ? t.ended : 0, t.wall_s);
    tc << "," << t.status << "," << t.rung << "," << t.env_steps << "," << num(t.metric) << ","
       << num(t.tiebreak) << "," << csv(t.folder) << "," << csv(t.worker) << "," << csv(t.host)
       << "," << times << "," << csv(t.message) << "\n";
  }
  write_file_atomic((out / "trials.csv").string(), tc.str());

  // rungs.csv and metrics.csv
  std::ostringstream rc;
  rc << "trial,point,seed,rung,env_steps,metric,tiebreak,decision\n";
  for (const RungRow& r : rungs)
    rc << r.trial << "," << r.point << "," << trial_by_id[r.trial]->seed << "," << r.rung << ","
       << r.env_steps << "," << num(r.metric) << "," << num(r.tiebreak) << "," << r.decision
       << "\n";
  write_file_atomic((out / "rungs.csv").string(), rc.str());
  std::ostringstream mc;
  mc << "trial,point,seed,env_steps,name,value\n";
  for (const auto& m : store.metrics()) {
    const TrialRow* t = trial_by_id[m.trial];
    mc << m.trial << "," << (t ? t->point : 0) << "," << (t ? t->seed : 0) << "," << m.env_steps
       << "," << csv(m.name) << "," << num(m.value) << "\n";
  }
  write_file_atomic((out / "metrics.csv").string(), mc.str());

  // report.json: what the figures need to know.
  nlohmann::ordered_json j;
  j["metric"] = sw.metric;
  j["goal"] = sw.maximize ? "max" : "min";
  j["tiebreak"] =
      sw.tiebreak.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(sw.tiebreak);
  j["params"] = sw.params;
  j["log_params"] = sw.log_params;
  j["curve"] =
      sw.metric.rfind("updates.", 0) == 0 ? sw.metric : std::string("updates.success_rate");
  j["halving"] = sw.halving;
  j["rung_budgets"] = sw.rung_budgets;
  j["spec_path"] = sw.spec_path;
  write_file_atomic((out / "report.json").string(), j.dump(2) + "\n");

  // report.md
  const auto counts = store.counts();
  std::ostringstream md;
  md << "# Sweep report\n\n";
  md << "Spec: `" << sw.spec_path << "`. Metric: `" << sw.metric << "` ("
     << (sw.maximize ? "higher" : "lower") << " is better)";
  if (!sw.tiebreak.empty())
    md << ", ties broken by `" << sw.tiebreak << "` ("
       << (sw.tiebreak_maximize ? "higher" : "lower") << " is better)";
  md << ". Rungs (env steps):";
  for (int64_t b : sw.rung_budgets) md << " " << b;
  md << ".\n\nTrials:";
  for (const auto& [k, n] : counts)
    if (n) md << " " << n << " " << k << ";";
  md << "\n\nStatistics over seeds at the highest rung each point reached: mean, standard "
        "deviation, interquartile mean (IQM) and a 95 % bootstrap interval of the IQM.\n\n";
  md << "| rank | point |";
  for (const auto& k : sw.params) md << " " << k << " |";
  md << " rung | seeds | mean | std | IQM | 95 % CI | "
     << (sw.tiebreak.empty() ? "" : sw.tiebreak + " | ") << "status |\n|---|---|";
  for (size_t i = 0; i < sw.params.size(); ++i) md << "---|";
  md << "---|---|---|---|---|---|" << (sw.tiebreak.empty() ? "" : "---|") << "---|\n";
  for (size_t i = 0; i < ranked.size(); ++i) {
    const PointSummary& p = ranked[i];
    md << "| " << i + 1 << " | " << p.point << " |";
    for (const auto& k : sw.params) md << " " << param_value(*first_trial[p.point], k) << " |";
    md << " " << p.rung << " | " << p.seeds << " | " << num(p.stats.mean) << " | "
       << num(p.stats.std) << " | " << num(p.stats.iqm) << " | [" << num(p.stats.ci_low) << ", "
       << num(p.stats.ci_high) << "] | ";
    if (!sw.tiebreak.empty()) md << num(p.tiebreak_mean) << " | ";
    md << p.status << " |\n";
  }
  bool any_failed = false;
  for (const TrialRow& t : trials)
    if (t.status == "failed") {
      if (!any_failed) md << "\nFailed trials:\n\n";
      any_failed = true;
      md << "- trial " << t.id << " (" << t.label << ", seed " << t.seed << "): " << t.message
         << "\n";
    }
  write_file_atomic((out / "report.md").string(), md.str());
  return md.str();
}

}  // namespace batchnav
