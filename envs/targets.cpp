// Targets: where each segment's target is drawn (uniform over a region, a grid, or a goal
// list), the rejection zones of the reference worlds, multi-stage episodes' K targets and their
// visiting order, and the detector's error on the target the observation sees.
//
// Every draw comes from a counter-based stream keyed by (seed, instance, purpose, segment or
// episode), so a target never depends on the thread count or on the other instances.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/collision.hpp"
#include "envs/pipeline.hpp"

namespace batchnav {

namespace {

constexpr int kMaxTargetAttempts = 10000;

// NAV's rejection boxes around the four bars (spec 1.4): (lo, hi, half-width) differ between
// the first target of an episode and a respawn after arrival.
bool in_nav_bar_box(float x, float y, bool respawn) {
  const float lo = respawn ? 1.6f : 1.7f, hi = respawn ? 2.4f : 2.3f, c = respawn ? 1.4f : 1.2f;
  const auto band = [&](float v) { return std::fabs(v) >= lo && std::fabs(v) <= hi; };
  return (band(x) && std::fabs(y) <= c) || (std::fabs(x) <= c && band(y));
}

Vec2 target_candidate(const StepModel& m, CounterRng& rng) {
  if (m.target_mode == TargetMode::kGrid) {
    // Grid points inside the region only (floor, with a little slack for decimal steps).
    const int nx = int(std::floor((m.target_x_max - m.target_x_min) / m.target_grid + 1e-4f)) + 1;
    const int ny = int(std::floor((m.target_y_max - m.target_y_min) / m.target_grid + 1e-4f)) + 1;
    return {m.target_x_min + m.target_grid * float(rng.below(uint32_t(nx))),
            m.target_y_min + m.target_grid * float(rng.below(uint32_t(ny)))};
  }
  return {rng.uniform(m.target_x_min, m.target_x_max), rng.uniform(m.target_y_min, m.target_y_max)};
}

// Rejection zones (docs/ENVS.md): NAV's bar boxes, the ROBOTIS 0.4 m boxes around obstacles and
// the origin plus "not within 1 m in both x and y of the previous goal", and target.clearance.
bool target_acceptable(const StepModel& m, Vec2 p, bool respawn, Vec2 prev) {
  if (m.target_reject == TargetReject::kNavBars && in_nav_bar_box(p.x, p.y, respawn)) return false;
  if (m.target_reject == TargetReject::kRobotis) {
    // RML compares decimal grid values in double; 1e-4 absorbs the float grid's rounding so
    // that a point exactly 0.4 from a centre is rejected as there.
    constexpr float kBox = 0.4f + 1e-4f;
    for (const Vec2& c : m.world.exclusion)
      if (std::fabs(p.x - c.x) <= kBox && std::fabs(p.y - c.y) <= kBox) return false;
    if (std::fabs(p.x - prev.x) < 1.0f - 1e-4f && std::fabs(p.y - prev.y) < 1.0f - 1e-4f)
      return false;
  }
  const float c = m.target_clearance;
  if (m.has_zones && circle_hits_map(m.world.zones, p.x, p.y, std::max(c, m.radius)))
    return false;  // no target in (or at the edge of) an impassable zone
  // A map file's obstacles are anywhere: no target where the robot would overlap one.
  if (m.world.map_source && circle_hits_map(m.world.map, p.x, p.y, std::max(c, m.radius)))
    return false;
  return !(c > 0.0f && m.world.map.squared_distance_to_nearest(p.x, p.y) < c * c);
}

inline float dist2(Vec2 a, Vec2 b) {
  return (a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y);
}

// K targets by the target rules, each at least two arrival radii from the start and from the
// earlier ones. Returns false when one found no such point in kMaxTargetAttempts tries; it is
// then the last candidate the rules accept (closer than that to another), or, if none, the last
// one drawn.
bool draw_stage_set(const StepModel& m, CounterRng& rng, Vec2* pts) {
  const float sep2 = 4.0f * m.arrival_radius * m.arrival_radius;
  const Vec2 start{m.start_x, m.start_y};
  Vec2 prev{1e9f, 1e9f};
  bool all = true;
  for (int k = 0; k < m.n_stages; ++k) {
    Vec2 p{}, fallback{};
    bool acceptable = false, found = false;
    for (int attempt = 0; attempt < kMaxTargetAttempts && !found; ++attempt) {
      p = target_candidate(m, rng);
      if (!target_acceptable(m, p, false, prev)) continue;
      fallback = p, acceptable = true;
      found = dist2(p, start) >= sep2;
      for (int j = 0; j < k && found; ++j) found = dist2(p, pts[j]) >= sep2;
    }
    pts[k] = prev = found ? p : (acceptable ? fallback : p);
    all = all && found;
  }
  return all;
}

// "nearest": the targets reordered greedily, each the nearest of the rest to the one before
// (the first to the start).
void order_nearest(Vec2 start, Vec2* pts, int n) {
  Vec2 at = start;
  for (int k = 0; k < n; ++k) {
    int best = k;
    float best_d = 3.4e38f;
    for (int j = k; j < n; ++j) {
      const float d = dist2(pts[j], at);
      if (d < best_d) best_d = d, best = j;
    }
    std::swap(pts[k], pts[best]);
    at = pts[k];
  }
}

}  // namespace

// A multi-stage episode's K targets (draw_stage_set), in the configured order.
void draw_stages(const StepModel& m, BatchState& st, int i) {
  const int K = m.n_stages;
  CounterRng rng(stream_key(st.seed, uint64_t(i), uint64_t(RngPurpose::kTarget),
                            (uint64_t(1) << 40) + st.episode[i]));
  Vec2 pts[kMaxStages];
  draw_stage_set(m, rng, pts);  // make_step_model checked that the rules leave room
  if (m.target_order == TargetOrder::kNearest) order_nearest({m.start_x, m.start_y}, pts, K);
  for (int k = 0; k < K; ++k) {
    st.stage_x[size_t(i) * K + k] = pts[k].x;
    st.stage_y[size_t(i) * K + k] = pts[k].y;
  }
  st.stage[i] = 0;
}

// The target as the observation sees it: exact, or with the detector's Gaussian error drawn
// afresh for each scan (target.noise).
void see_target(const StepModel& m, BatchState& st, int i) {
  const float sigma = m.target_noise;
  if (sigma == 0.0f) {
    st.seen_x[i] = st.target_x[i];
    st.seen_y[i] = st.target_y[i];
    return;
  }
  CounterRng rng(stream_key(st.seed, uint64_t(i), uint64_t(RngPurpose::kDetector), st.segment[i]),
                 st.rng_counter[i] * 2u);
  const float u1 = (float(rng.next_u64() >> 40) + 0.5f) * 0x1.0p-24f;
  const float u2 = float(rng.next_u64() >> 40) * 0x1.0p-24f;
  const float rad = sigma * std::sqrt(-2.0f * std::log(u1));
  st.seen_x[i] = st.target_x[i] + rad * std::cos(2.0f * kPi * u2);
  st.seen_y[i] = st.target_y[i] + rad * std::sin(2.0f * kPi * u2);
}

// The target of robot i's next segment (respawn: after an arrival, from where it arrived).
Vec2 draw_target(const StepModel& m, BatchState& st, int i, bool respawn) {
  const bool first = st.episode[i] == 0 && st.segment[i] == 0;
  if (first && m.first_goal) {
    st.target_index[i] = 0;
    return m.world.first_goal;
  }
  CounterRng rng(stream_key(st.seed, uint64_t(i), uint64_t(RngPurpose::kTarget), st.segment[i]));
  if (m.target_mode == TargetMode::kList) {
    const int n = int(m.world.goal_list.size());
    int k = int(rng.below(uint32_t(n)));
    const int prev = st.target_index[i];
    if (n > 1 && prev >= 0) {  // never the same goal twice in a row
      k = int(rng.below(uint32_t(n - 1)));
      if (k >= prev) ++k;
    }
    st.target_index[i] = k;
    return m.world.goal_list[size_t(k)];
  }
  const Vec2 prev{st.target_x[i], st.target_y[i]};
  Vec2 p{};
  for (int attempt = 0; attempt < kMaxTargetAttempts; ++attempt) {
    p = target_candidate(m, rng);
    if (target_acceptable(m, p, respawn, prev)) return p;
  }
  return p;  // the region rejects nearly everything; make_step_model checks that it does not
}

namespace {

std::string region_text(const Settings& s) {
  std::ostringstream os;
  os << "the region target.x_min..x_max = " << s.target_x_min << ".." << s.target_x_max
     << ", target.y_min..y_max = " << s.target_y_min << ".." << s.target_y_max;
  return os.str();
}

}  // namespace

void check_target_region(const StepModel& m, const Settings& s) {
  if (m.target_mode == TargetMode::kList) return;
  const uint64_t seed = uint64_t(s.seed);
  if (m.n_stages > 0) {  // K separated targets, for a few episodes' worth of draws
    CounterRng rng(stream_key(seed, uint64_t(RngPurpose::kTarget), 0x57a6e5));
    Vec2 pts[kMaxStages];
    for (int e = 0; e < 8; ++e)
      if (!draw_stage_set(m, rng, pts)) {
        std::ostringstream os;
        os << "target.count = " << s.target_count << " targets, each at least 2 x "
           << "env.arrival_radius = " << 2.0f * s.arrival_radius
           << " m from the start and from each other, do not fit in " << region_text(s)
           << " (with target.reject = " << s.target_reject
           << ", target.clearance = " << s.target_clearance << " and the impassable zones)";
        throw ConfigError(os.str());
      }
  }
  // Draw a chain of targets as the episodes will (each after the previous, first and respawn
  // rules alternating); fail if one cannot be found in as many tries as a real draw gets.
  CounterRng rng(stream_key(seed, uint64_t(RngPurpose::kTarget), 0xc0ffee));
  Vec2 prev{1e9f, 1e9f};
  for (int k = 0; k < 64; ++k) {
    bool found = false;
    for (int attempt = 0; attempt < kMaxTargetAttempts && !found; ++attempt) {
      const Vec2 p = target_candidate(m, rng);
      if (target_acceptable(m, p, k % 2 == 1, prev)) prev = p, found = true;
    }
    if (found) continue;
    std::ostringstream os;
    os << "no target can be drawn: " << region_text(s)
       << " with target.reject = " << s.target_reject
       << " and target.clearance = " << s.target_clearance << " rejects every point tried";
    throw ConfigError(os.str());
  }
}

}  // namespace batchnav
