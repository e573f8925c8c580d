// BatchState: everything that changes during simulation, one column per quantity, for n
// instances (MuJoCo's mjData to the step model's mjModel). Every column is listed once, in
// BATCHNAV_STATE_COLUMNS below, with its element type, its width per instance and its flags;
// resize, repart, the state hash, checkpoint save and restore (for_each_column) and any export
// list are generated from that table, so a new column is one new line.
//
// Columns are 64-byte aligned. Per-instance blocks are row-major: obs is (n x obs_dim), action
// (n x 2), ranges (n x ranges_stride), moving_x / moving_y (n x n_moving), stage_x (n x
// n_stages).
//
// The exported blocks (obs, final_obs, action, reward, terminated, truncated, outcome) are what
// learners read and write in place: plain contiguous Columns. Every other column is a
// SplitColumn, stored in parts of part_rows instances (one per thread share of the step, with a
// gap after each; core/split_column.hpp). Index either kind with [] or row(); a stage working
// on the instances of one part takes view(column, range), a pointer p with p[i] = element i for
// every i of that part, whichever kind the column is.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>

#include "core/aligned.hpp"
#include "core/split_column.hpp"

namespace batchnav {

// Instances [begin, end) of the step, all in part `part` of the split columns.
struct Range {
  int begin = 0, end = 0, part = 0;
  int size() const { return end - begin; }
};

// Column flags.
inline constexpr unsigned kExported = 1;  // a plain Column that learners read or write in place
inline constexpr unsigned kHashed = 2;    // part of BatchState::hash() (the simulated state)
inline constexpr unsigned kSaved = 4;     // written to checkpoints
inline constexpr unsigned kOptional = 8;  // may be missing on restore (a per-instance parameter,
                                          // set when the env is built: an older checkpoint
                                          // keeps the configured value; a counter added
                                          // since, its value after reset)

// Elements per instance of a column.
enum class Width : uint8_t {
  kOne,     // 1
  kAct,     // kActDim
  kObs,     // obs_dim
  kRanges,  // ranges_stride
  kZones,   // ranges_stride where zone_rows, else 0
  kMoving,  // n_moving
  kStages,  // n_stages
  // The view blocks (below): their width where BatchState::views asks for them, else 0.
  kPoseView,      // 3
  kTargetView,    // 2
  kReadingsView,  // n_readings
};

// BatchState::views: which view blocks the step keeps current.
inline constexpr unsigned kViewPose = 1;    // pose_view (n x 3): x, y, yaw
inline constexpr unsigned kViewTarget = 2;  // target_view (n x 2): target_x, target_y
inline constexpr unsigned kViewRanges = 4;  // ranges_view (n x n_readings): the readings

// The table: X(name, element type, width, flags). Hashed columns come first, in the order the
// hash has always used (determinism hashes stay comparable across versions).
#define BATCHNAV_STATE_COLUMNS(X)                                                          \
  /* pose of the robot centre; yaw in [-pi, pi) */                                         \
  X(x, float, kOne, kHashed | kSaved)                                                      \
  X(y, float, kOne, kHashed | kSaved)                                                      \
  X(yaw, float, kOne, kHashed | kSaved)                                                    \
  X(cos_yaw, float, kOne, kHashed | kSaved)                                                \
  X(sin_yaw, float, kOne, kHashed | kSaved)                                                \
  /* body velocities applied in the last step; wheel speeds (rad/s, differential drive) */ \
  X(v, float, kOne, kHashed | kSaved)                                                      \
  X(w, float, kOne, kHashed | kSaved)                                                      \
  X(wheel_l, float, kOne, kHashed | kSaved)                                                \
  X(wheel_r, float, kOne, kHashed | kSaved)                                                \
  /* last clamped action (policy units) */                                                 \
  X(prev_a0, float, kOne, kHashed | kSaved)                                                \
  X(prev_a1, float, kOne, kHashed | kSaved)                                                \
  /* the segment: target, distance to it at the last step, return so far, episode time */  \
  X(target_x, float, kOne, kHashed | kSaved)                                               \
  X(target_y, float, kOne, kHashed | kSaved)                                               \
  X(prev_dist, float, kOne, kHashed | kSaved)                                              \
  X(segment_return, float, kOne, kHashed | kSaved)                                         \
  X(time, float, kOne, kHashed | kSaved)                                                   \
  /* moving obstacles: centre and rotation */                                              \
  X(moving_x, float, kMoving, kHashed | kSaved)                                            \
  X(moving_y, float, kMoving, kHashed | kSaved)                                            \
  X(moving_a, float, kMoving, kHashed | kSaved)                                            \
  /* sensor readings (m): a row's first n_readings floats, then no_return padding */       \
  X(ranges, float, kRanges, kHashed | kSaved)                                              \
  /* after the step (and any auto-reset); final_obs valid where terminated or truncated */ \
  X(obs, float, kObs, kExported | kHashed | kSaved)                                        \
  X(final_obs, float, kObs, kExported | kHashed | kSaved)                                  \
  X(reward, float, kOne, kExported | kHashed | kSaved)                                     \
  /* multi-stage episodes: the targets in visiting order, the target as observed */        \
  X(stage_x, float, kStages, kHashed | kSaved)                                             \
  X(stage_y, float, kStages, kHashed | kSaved)                                             \
  X(seen_x, float, kOne, kHashed | kSaved)                                                 \
  X(seen_y, float, kOne, kHashed | kSaved)                                                 \
  /* readings of the impassable zones (obs.zone_readings) */                               \
  X(zone_ranges, float, kZones, kHashed | kSaved)                                          \
  /* where a segment ended this step: the robot's position then */                         \
  X(end_x, float, kOne, kHashed | kSaved)                                                  \
  X(end_y, float, kOne, kHashed | kSaved)                                                  \
  /* the current stage; the stage of a segment that ended this step; episode ended too */  \
  X(stage, int32_t, kOne, kHashed | kSaved)                                                \
  X(ended_stage, int32_t, kOne, kHashed | kSaved)                                          \
  X(episode_end, uint8_t, kOne, kHashed | kSaved)                                          \
  /* steps in the segment; the goal-list index of the target (-1: none) */                 \
  X(step_count, int32_t, kOne, kHashed | kSaved)                                           \
  /* steps in the episode, across its arrivals (env.max_episode_steps) */                  \
  X(episode_steps, int32_t, kOne, kHashed | kSaved | kOptional)                            \
  X(target_index, int32_t, kOne, kHashed | kSaved)                                         \
  /* episodes and segments ended so far; scans taken (keys the sensor noise) */            \
  X(episode, uint32_t, kOne, kHashed | kSaved)                                             \
  X(segment, uint32_t, kOne, kHashed | kSaved)                                             \
  X(rng_counter, uint64_t, kOne, kHashed | kSaved)                                         \
  /* 1 where the segment ended this step: arrival, collision or zone / timeout */          \
  X(terminated, uint8_t, kOne, kExported | kHashed | kSaved)                               \
  X(truncated, uint8_t, kOne, kExported | kHashed | kSaved)                                \
  /* 0 none, 1 arrival, 2 collision, 3 timeout, 4 impassable */                            \
  X(outcome, uint8_t, kOne, kExported | kHashed | kSaved)                                  \
  /* written by the caller before step() */                                                \
  X(action, float, kAct, kExported | kSaved)                                               \
  /* reward weights (envs/settings.hpp RewardWeights): one batch can hold many */          \
  X(w_arrive, float, kOne, kSaved | kOptional)                                             \
  X(w_collision, float, kOne, kSaved | kOptional)                                          \
  X(w_progress, float, kOne, kSaved | kOptional)                                           \
  X(w_regress, float, kOne, kSaved | kOptional)                                            \
  X(w_regress_const, float, kOne, kSaved | kOptional)                                      \
  X(w_g_dis, float, kOne, kSaved | kOptional)                                              \
  X(w_distance, float, kOne, kSaved | kOptional)                                           \
  X(w_obstacle, float, kOne, kSaved | kOptional)                                           \
  X(w_obstacle_gamma, float, kOne, kSaved | kOptional)                                     \
  X(w_step, float, kOne, kSaved | kOptional)                                               \
  X(w_impassable, float, kOne, kSaved | kOptional)                                         \
  /* the key of each instance's sensor-noise stream, derived from the seed at reset */     \
  X(noise_key, uint64_t, kOne, 0)                                                          \
  /* views for callers outside (Python): contiguous copies of split columns, written by */ \
  /* the step for its rows after everything else, empty unless `views` asks for them */    \
  X(pose_view, float, kPoseView, kExported)                                                \
  X(target_view, float, kTargetView, kExported)                                            \
  X(ranges_view, float, kReadingsView, kExported)

template <class T, unsigned Flags>
using StateColumn = std::conditional_t<(Flags & kExported) != 0, Column<T>, SplitColumn<T>>;

// A column's rows in `r`'s part: p[i] is element i for every i of the part.
template <class T>
T* view(SplitColumn<T>& c, const Range& r) {
  return c.part_data(size_t(r.part));
}
template <class T>
const T* view(const SplitColumn<T>& c, const Range& r) {
  return c.part_data(size_t(r.part));
}
template <class T>
T* view(Column<T>& c, const Range&) {
  return c.data();
}
template <class T>
const T* view(const Column<T>& c, const Range&) {
  return c.data();
}

// What for_each_column passes along with each column.
struct ColumnInfo {
  const char* name;
  unsigned flags;
  Width width;
  std::size_t element_size;  // bytes per element
};

// f(ColumnInfo, column) for one row of the table (for_each_column below).
#define BATCHNAV_VISIT_COLUMN(name, type, width, flags) \
  f(ColumnInfo{#name, flags, Width::width, sizeof(type)}, name);

struct BatchState {
  int n = 0;               // instances
  int obs_dim = 0;         // observation width
  int n_readings = 0;      // LiDAR readings per instance (after pooling)
  int n_moving = 0;        // moving obstacles per instance
  int ranges_stride = 0;   // floats per row of `ranges` (n_readings rounded up to 16)
  int n_stages = 0;        // targets per episode (multi-stage episodes; 0: endless)
  bool zone_rows = false;  // `zone_ranges` holds readings of the impassable zones
  uint64_t seed = 0;       // the seed of the last reset (keys every random stream)
  unsigned views = 0;      // kViewPose | kViewTarget | kViewRanges: the view blocks kept
  static constexpr int kActDim = 2;

#define BATCHNAV_DECLARE_COLUMN(name, type, width, flags) StateColumn<type, flags> name;
  BATCHNAV_STATE_COLUMNS(BATCHNAV_DECLARE_COLUMN)
#undef BATCHNAV_DECLARE_COLUMN

  // Instances per part of the split columns (n: one part).
  int part_rows = 0;

  void resize(int n_instances, int obs_width, int readings, int moving, int stages = 0,
              bool zones = false, int rows_per_part = 0);
  // The same contents in parts of rows_per_part instances (0: one part).
  void repart(int rows_per_part);
  // Allocates the view blocks in `mask` that are not there yet (zeroed; write_views fills
  // them) and frees those not in it; a block that stays is not moved.
  void set_views(unsigned mask);
  int part_of(int i) const {
    return i / part_rows;
  }
  // The range of one instance.
  Range one(int i) const {
    return {i, i + 1, part_of(i)};
  }
  const float* ranges_of(int i) const {
    return ranges.row(size_t(i));
  }
  int width(Width w) const;
  // Bytes of every column for one instance, at the shapes above (set by resize first, so that
  // a resize that cannot allocate can say what it needed).
  std::size_t bytes_per_instance() const;

  // FNV-1a over the bytes of every kHashed column, in table order and index order (the same
  // for any parts; determinism tests).
  uint64_t hash() const;

  // Calls f(info, column) for every column in table order (a column is a Column or a
  // SplitColumn: column_bytes and set_column_bytes take either).
  template <class F>
  void for_each_column(F&& f) {
    BATCHNAV_STATE_COLUMNS(BATCHNAV_VISIT_COLUMN)
  }
  template <class F>
  void for_each_column(F&& f) const {
    BATCHNAV_STATE_COLUMNS(BATCHNAV_VISIT_COLUMN)
  }
};
#undef BATCHNAV_VISIT_COLUMN

// Learners read and write the exported blocks whole, in place: they must be plain columns.
static_assert(std::is_same_v<decltype(BatchState::obs), Column<float>> &&
              std::is_same_v<decltype(BatchState::final_obs), Column<float>> &&
              std::is_same_v<decltype(BatchState::action), Column<float>> &&
              std::is_same_v<decltype(BatchState::reward), Column<float>> &&
              std::is_same_v<decltype(BatchState::terminated), Column<uint8_t>> &&
              std::is_same_v<decltype(BatchState::truncated), Column<uint8_t>> &&
              std::is_same_v<decltype(BatchState::outcome), Column<uint8_t>>);

// A column's elements as raw bytes, in index order, and back (checkpoints). set_column_bytes
// returns false when the sizes differ.
template <class T>
std::string column_bytes(const Column<T>& c) {
  return std::string(reinterpret_cast<const char*>(c.data()), c.size() * sizeof(T));
}
template <class T>
std::string column_bytes(const SplitColumn<T>& c) {
  std::string out(c.size() * sizeof(T), '\0');
  if (!c.empty()) c.copy_to(out.data());
  return out;
}
template <class T>
bool set_column_bytes(Column<T>& c, const std::string& bytes) {
  if (bytes.size() != c.size() * sizeof(T)) return false;
  if (!bytes.empty()) std::memcpy(c.data(), bytes.data(), bytes.size());
  return true;
}
template <class T>
bool set_column_bytes(SplitColumn<T>& c, const std::string& bytes) {
  if (bytes.size() != c.size() * sizeof(T)) return false;
  if (!bytes.empty()) c.copy_from(bytes.data());
  return true;
}

}  // namespace batchnav
