// LiDAR: analytic ray casting against the map's colliders and per-instance moving circles.
//
// Layout: one robot at a time, all of its rays in flat arrays padded to a multiple of 16 floats,
// so every inner loop is a straight run over rays that the compiler turns into AVX-512 (or AVX2)
// code. The outer loop runs over colliders, and a collider whose bounding box lies beyond the
// maximum range from the sensor is skipped for all rays at once. Axis-aligned boxes (every wall
// of the TurtleBot3 worlds) share one pair of reciprocal ray directions: a slab test is four
// multiplies, six min/max and a select per ray.
//
// Readings (what a ROS LaserScan would carry, in metres): a hit at distance d reports
// clamp(d + sigma * n, range_min, range_max) with n ~ N(0, 1); no hit within range_max reports
// `no_return` (range_max by default, as the reference code maps inf). A hit nearer than range_min
// (including a sensor origin inside a collider) reports range_min. Pooling takes the minimum over
// consecutive groups of `pool` rays.
#pragma once

#include <cstdint>
#include <vector>

#include "core/map.hpp"

namespace batchnav {

inline constexpr int kMaxRays = 2048;

struct LidarSpec {
  int n_rays = 10;            // physical rays
  float fov_deg = 180.0f;     // field of view; 360 = full circle
  int pool = 1;               // min-pool groups of this many rays (n_rays % pool == 0)
  float range_min = 0.12f;    // m
  float range_max = 3.5f;     // m
  float no_return = 3.5f;     // reading reported when nothing is hit
  float noise_sigma = 0.01f;  // m, Gaussian; 0 = exact
  float offset_x = -0.032f;   // sensor position ahead of the robot centre along its heading, m
};

// Moving obstacles of one instance, n of them; may be empty. Obstacle j is centred at
// (cx[j], cy[j]); it is a box of half extents (hx[j], hy[j]) rotated by angle[j] when hx is given
// and hx[j] > 0, else a circle of radius r[j].
struct MovingSpan {
  const float* cx = nullptr;
  const float* cy = nullptr;
  const float* r = nullptr;
  int n = 0;
  const float* angle = nullptr;
  const float* hx = nullptr;
  const float* hy = nullptr;
  bool is_box(int j) const { return hx != nullptr && hx[j] > 0.0f; }
};

class Lidar {
 public:
  explicit Lidar(const LidarSpec& spec);  // throws std::invalid_argument on a bad spec

  const LidarSpec& spec() const { return spec_; }
  int n_rays() const { return spec_.n_rays; }
  int n_readings() const { return spec_.n_rays / spec_.pool; }
  int padded() const { return padded_; }
  // Ray angle k relative to the heading (rad). fov < 360: from -fov/2 to +fov/2 inclusive;
  // fov = 360: k * 360/n starting straight ahead.
  float ray_angle(int k) const { return angle_[k]; }

  // Distance along each ray to the first collider surface (+inf where none within range_max).
  // (ox, oy) is the sensor origin, (c, s) the cosine and sine of the heading. `dist` must hold
  // padded() floats.
  void cast(const Map& map, const MovingSpan& moving, float ox, float oy, float c, float s,
            float* dist) const;

  // Ray-major casting, on small static maps (casts_rays() tells: no moving obstacles, no
  // broad-phase, few colliders), any ray count: 16 robots per call (ox, oy, c, s hold 16 each;
  // pad a short group by repeating a robot), robot g's ray k distance at dist[16 * k + g],
  // bit-identical to what cast() gives that robot. dist holds 16 * n_rays floats.
  bool casts_rays(const Map& map, const MovingSpan& moving) const;
  void cast_ray_major(const Map& map, const float* ox, const float* oy, const float* c,
                      const float* s, float* dist) const;
  // Readings of a cast_ray_major() result, ray-major too: robot g's reading j at
  // out[16 * j + g], with noise word words[g] (16 of them), the same values as
  // to_readings_padded() gives each robot. out holds 16 * n_readings() floats.
  void readings_ray_major(const float* dist, const uint32_t* words, float* out) const;

  // Turns distances into readings: noise, range limits, no-return value, pooling.
  // `out` holds n_readings() floats. `noise_word` seeds this scan's noise. `dist` holds padded()
  // floats; those past n_rays are ignored.
  void to_readings(const float* dist, uint32_t noise_word, float* out) const;
  // The same readings written as whole 16-lane vectors: `out` holds readings_stride() floats,
  // of which the first n_readings() are the readings (the rest is padding). The step uses this
  // form, with rows of this stride, so no partial vector is ever stored.
  void to_readings_padded(const float* dist, uint32_t noise_word, float* out) const;
  int readings_stride() const { return (n_readings() + 15) / 16 * 16; }

 private:
  LidarSpec spec_;
  int padded_ = 16;
  std::vector<float> angle_, ray_c_, ray_s_;
};

// rows[g * stride + k] = cols[16 * k + g] for g < count, k < ncols: a ray-major block of 16
// robots back into per-robot rows (16 x 16 tiles transposed in registers).
void transpose_to_rows(const float* cols, int ncols, int count, float* rows, size_t stride);

// Brute-force scalar reference in double precision (a test oracle): distance from (ox, oy)
// along the unit direction (dx, dy) to the first collider surface, +inf if none within max_range.
double cast_ray_reference(const Map& map, const MovingSpan& moving, double ox, double oy, double dx,
                          double dy, double max_range);

}  // namespace batchnav
