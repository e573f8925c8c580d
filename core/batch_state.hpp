// BatchState: everything that changes during simulation, one column per quantity, for n
// instances (MuJoCo's mjData to the Map's mjModel). Columns are 64-byte aligned. Per-instance
// blocks are row-major: obs is (n x obs_dim), action (n x 2), ranges (n x ranges_stride),
// moving_x / moving_y (n x n_moving).
//
// The exported blocks (obs, action, reward, terminated, truncated, final_obs, outcome) are what
// learners read and write in place: plain contiguous Columns. Every other column is a
// SplitColumn, stored in parts of part_rows instances (one per thread share of the step, with a
// gap after each; core/split_column.hpp): index them with [] or row(), or, in a loop over the
// instances of one part, through part_data(part).
#pragma once

#include <cstdint>
#include <cstring>
#include <string>

#include "core/aligned.hpp"
#include "core/split_column.hpp"

namespace batchnav {

struct BatchState {
  int n = 0;               // instances
  int obs_dim = 0;         // observation width
  int n_readings = 0;      // LiDAR readings per instance (after pooling)
  int n_moving = 0;        // moving obstacles per instance
  int ranges_stride = 0;   // floats per row of `ranges` (n_readings rounded up to 16)
  int n_stages = 0;        // targets per episode (multi-stage episodes; 0: endless)
  bool zone_rows = false;  // `zone_ranges` holds readings of the impassable zones
  static constexpr int kActDim = 2;

  // Hot, per step (n).
  SplitColumn<float> x, y, yaw, cos_yaw, sin_yaw;  // pose of the robot centre; yaw in [-pi, pi)
  SplitColumn<float> v, w;                         // body velocities applied in the last step
  SplitColumn<float> wheel_l, wheel_r;             // wheel speeds (rad/s), differential drive only
  SplitColumn<float> prev_a0, prev_a1;             // last clamped action (policy units)

  // Per segment / episode (n). A segment ends at arrival, collision or timeout; an episode
  // ends at collision or timeout (the robot goes back to the start pose).
  SplitColumn<float> target_x, target_y, prev_dist, segment_return, time;
  SplitColumn<int32_t> step_count, target_index;
  SplitColumn<uint32_t> episode, segment;
  SplitColumn<uint64_t> rng_counter;  // scans taken by this instance (keys its sensor noise)
  // Multi-stage episodes: the episode's targets in visiting order (n x n_stages), the index of
  // the current one, and the target as the observation sees it (detector error included).
  SplitColumn<float> stage_x, stage_y, seen_x, seen_y;
  SplitColumn<int32_t> stage;
  // Set where a segment ended this step: the stage index of that segment, and whether the
  // episode ended with it (the robot went back to the start pose).
  SplitColumn<int32_t> ended_stage;
  SplitColumn<float> end_x, end_y;  // the robot's position at the end of that segment
  SplitColumn<uint8_t> episode_end;

  // Moving obstacles (n x n_moving): centre and rotation.
  SplitColumn<float> moving_x, moving_y, moving_a;

  // Sensor (n x ranges_stride), metres: row i's first n_readings floats are its readings.
  SplitColumn<float> ranges;
  SplitColumn<float> zone_ranges;  // (n x ranges_stride) when zone_rows, else empty

  // Exported blocks.
  Column<float> obs;        // (n x obs_dim), after the step (and after any auto-reset)
  Column<float> final_obs;  // (n x obs_dim), valid where terminated or truncated
  Column<float> action;     // (n x 2), written by the caller before step()
  Column<float> reward;     // (n)
  Column<uint8_t> terminated, truncated;  // (n)
  Column<uint8_t> outcome;  // (n) 0 none, 1 arrival, 2 collision, 3 timeout, 4 impassable

  // Instances per part of the split columns (n: one part).
  int part_rows = 0;

  void resize(int n_instances, int obs_width, int readings, int moving, int stages = 0,
              bool zones = false, int rows_per_part = 0);
  // The same contents in parts of rows_per_part instances (0: one part).
  void repart(int rows_per_part);
  int part_of(int i) const { return i / part_rows; }
  const float* ranges_of(int i) const { return ranges.row(size_t(i)); }

  // FNV-1a over every column's bytes, in index order (the same for any parts; determinism
  // tests).
  uint64_t hash() const;

  // Calls f(name, column) for every column (checkpoints save and restore them all; a column is
  // a Column or a SplitColumn: column_bytes and set_column_bytes take either).
  template <class F>
  void for_each_column(F&& f) {
    f("x", x), f("y", y), f("yaw", yaw), f("cos_yaw", cos_yaw), f("sin_yaw", sin_yaw);
    f("v", v), f("w", w), f("wheel_l", wheel_l), f("wheel_r", wheel_r);
    f("prev_a0", prev_a0), f("prev_a1", prev_a1), f("target_x", target_x);
    f("target_y", target_y), f("prev_dist", prev_dist), f("segment_return", segment_return);
    f("time", time), f("step_count", step_count), f("target_index", target_index);
    f("episode", episode), f("segment", segment), f("rng_counter", rng_counter);
    f("moving_x", moving_x), f("moving_y", moving_y), f("moving_a", moving_a);
    f("ranges", ranges), f("obs", obs), f("final_obs", final_obs), f("action", action);
    f("reward", reward), f("terminated", terminated), f("truncated", truncated);
    f("outcome", outcome), f("stage_x", stage_x), f("stage_y", stage_y), f("seen_x", seen_x);
    f("seen_y", seen_y), f("stage", stage), f("ended_stage", ended_stage);
    f("episode_end", episode_end), f("zone_ranges", zone_ranges), f("end_x", end_x);
    f("end_y", end_y);
  }
};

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
