// `batchnav sweep report`: the points ranked by the metric with robust statistics over seeds,
// the CSV export of trials, rungs and learning curves, and the figures (scripts/sweep_plots.py).
//
// Statistics over a point's seeds (at the highest rung the point reached): mean, sample standard
// deviation, the interquartile mean (the mean of the middle 50 %: floor(n / 4) values cut from
// each end, as scipy.stats.trim_mean(x, 0.25) and rliable do) and a 95 % bootstrap interval of
// the IQM (2000 resamples of the seeds with replacement, percentile interval, a fixed RNG seed:
// the same table every time). rliable's stratified bootstrap resamples within each task; a
// sweep's trials are all of one task, so its strata are the one set of seeds.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "learners/sweep/store.hpp"

namespace batchnav {

struct SeedStats {
  double mean = 0, std = 0, iqm = 0, ci_low = 0, ci_high = 0;  // NaN where undefined
};
double interquartile_mean(std::vector<double> v);
SeedStats seed_stats(const std::vector<double>& v, uint64_t rng_seed);

struct PointSummary {
  int64_t point = 0;
  std::string label, params;
  int rung = -1;               // highest rung finished by one of its trials (-1: none)
  int seeds = 0;               // trials with a finite metric at that rung
  std::vector<double> values;  // those metrics, by seed
  SeedStats stats;
  double tiebreak_mean = 0;
  std::string status;  // finalist | pruned | failed | running
};

// Best first: the highest rung reached, then the mean metric (the spec's goal), then the mean
// tiebreak, then the point's id.
std::vector<PointSummary> rank_points(const SweepRow& sweep, const std::vector<TrialRow>& trials,
                                      const std::vector<RungRow>& rungs);

// Writes into out_dir (created): report.md (the ranked table), report.json, points.csv,
// trials.csv, rungs.csv and metrics.csv; each atomically. Returns report.md's text.
std::string write_report(const SweepStore& store, const std::string& out_dir);

}  // namespace batchnav
