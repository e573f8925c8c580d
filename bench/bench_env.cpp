// Google Benchmark: LiDAR rays/s and step robot steps/s over worlds x rays x n_envs x threads,
// and the naive Box2D baseline on the same scenes. Counters are rates per second of wall time:
//   robot_steps   instances advanced by one control period
//   rays          rays cast
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstring>

#include "bench/bench_lib.hpp"
#include "core/box2d_bridge.hpp"
#include "core/lidar.hpp"
#include "core/parallel.hpp"
#include "core/rng.hpp"
#include "envs/env.hpp"

using namespace batchnav;

namespace {

const char* kWorlds[] = {"tb3_8x8_complex", "robotis_stage4", "bench_dense64"};

Settings scene(int world, int rays, int envs) {
  return bench_settings(kWorlds[world], rays, envs);
}

// Random poses in the free space of a world, for the LiDAR-only benchmarks.
std::vector<PoseCS> free_poses(const World& w, int n) {
  std::vector<PoseCS> out;
  CounterRng rng(stream_key(11, 0));
  const Aabb b = w.map.bounds();
  while (int(out.size()) < n) {
    const float x = rng.uniform(b.min_x, b.max_x), y = rng.uniform(b.min_y, b.max_y);
    if (w.map.squared_distance_to_nearest(x, y) < 0.04f) continue;
    const float a = rng.uniform(-kPi, kPi);
    out.push_back({x, y, a, std::cos(a), std::sin(a)});
  }
  return out;
}

void BM_Lidar(benchmark::State& st) {
  const Settings s = scene(int(st.range(0)), int(st.range(1)), 1);
  const World w = build_world(s);
  const Lidar lidar(s.sensor);
  const auto poses = free_poses(w, 1024);
  alignas(64) static float dist[kMaxRays];
  size_t k = 0;
  for (auto _ : st) {
    const PoseCS& p = poses[k++ & 1023];
    lidar.cast(w.map, {}, p.x, p.y, p.cos_yaw, p.sin_yaw, dist);
    benchmark::DoNotOptimize(dist[0]);
  }
  st.counters["rays"] =
      benchmark::Counter(double(st.iterations()) * s.sensor.n_rays, benchmark::Counter::kIsRate);
}

// The ray-major kernel the step uses on small static maps: 16 robots per call.
void BM_LidarRayMajor(benchmark::State& st) {
  const Settings s = scene(int(st.range(0)), int(st.range(1)), 1);
  const World w = build_world(s);
  const Lidar lidar(s.sensor);
  if (!lidar.casts_rays(w.map, {})) {
    st.SkipWithError("not ray-major for this world");
    return;
  }
  const auto poses = free_poses(w, 1024);
  std::vector<float> ox(16), oy(16), c(16), sn(16);
  std::vector<float> dist(size_t(16) * s.sensor.n_rays);
  size_t k = 0;
  for (auto _ : st) {
    for (int r = 0; r < 16; ++r) {
      const PoseCS& p = poses[k++ & 1023];
      ox[r] = p.x, oy[r] = p.y, c[r] = p.cos_yaw, sn[r] = p.sin_yaw;
    }
    lidar.cast_ray_major(w.map, ox.data(), oy.data(), c.data(), sn.data(), dist.data());
    benchmark::DoNotOptimize(dist[0]);
  }
  st.counters["rays"] = benchmark::Counter(double(st.iterations()) * 16 * s.sensor.n_rays,
                                           benchmark::Counter::kIsRate);
}

void BM_LidarBox2D(benchmark::State& st) {
  const Settings s = scene(int(st.range(0)), int(st.range(1)), 1);
  const World w = build_world(s);
  const Box2DScene b2(w.map);
  const Lidar lidar(s.sensor);
  const auto poses = free_poses(w, 1024);
  size_t k = 0;
  for (auto _ : st) {
    const PoseCS& p = poses[k++ & 1023];
    float acc = 0.0f;
    for (int r = 0; r < s.sensor.n_rays; ++r) {
      const float a = p.yaw + lidar.ray_angle(r);
      acc += b2.ray_cast_world(p.x, p.y, std::cos(a), std::sin(a), s.sensor.range_max);
    }
    benchmark::DoNotOptimize(acc);
  }
  st.counters["rays"] =
      benchmark::Counter(double(st.iterations()) * s.sensor.n_rays, benchmark::Counter::kIsRate);
}

void BM_Step(benchmark::State& st) {
  const int envs = int(st.range(2));
  set_thread_budget(int(st.range(3)));
  BatchEnv env(scene(int(st.range(0)), int(st.range(1)), envs));
  std::vector<float> actions(size_t(envs) * 2);
  CounterRng rng(stream_key(3, 0));
  for (size_t k = 0; k < actions.size(); k += 2)
    actions[k] = rng.uniform(), actions[k + 1] = rng.uniform(-1, 1);
  for (auto _ : st) env.step(actions);
  st.counters["robot_steps"] =
      benchmark::Counter(double(st.iterations()) * envs, benchmark::Counter::kIsRate);
  st.counters["colliders"] = env.world().map.n_colliders();
  set_thread_budget(1);
}

// The fixed cost of a parallel step: parallel_for_chunks with nothing to do, on 1 or 2 threads,
// over 2 chunks (one per thread: the start and join of the threads) or 64 (plus the claims of
// empty chunks, which the threads contend for; a real chunk takes about a microsecond).
void BM_ParallelChunks(benchmark::State& st) {
  set_thread_budget(int(st.range(0)));
  const int chunks = int(st.range(1));
  std::vector<int> touched(static_cast<size_t>(chunks));
  for (auto _ : st) {
    parallel_for_chunks(64 * chunks, 64, [&](int b, int) { touched[size_t(b / 64)] = b; });
    benchmark::DoNotOptimize(touched.data());
  }
  set_thread_budget(1);
}

void BM_StepBox2DBaseline(benchmark::State& st) {
  double rate = 0.0;
  for (auto _ : st) rate = measure_box2d_baseline(kWorlds[st.range(0)], int(st.range(1)), 64, 0.2);
  st.counters["robot_steps_per_s"] = rate;
}

}  // namespace

BENCHMARK(BM_Lidar)->ArgsProduct({{0, 1, 2}, {10, 30, 360}});
BENCHMARK(BM_ParallelChunks)->ArgsProduct({{1, 2}, {2, 64}})->UseRealTime();
BENCHMARK(BM_LidarRayMajor)->ArgsProduct({{0, 2}, {10, 30, 360}});
BENCHMARK(BM_LidarBox2D)->ArgsProduct({{0, 1, 2}, {10, 30, 360}});
BENCHMARK(BM_Step)
    ->ArgsProduct({{0, 1, 2}, {10, 30, 360}, {1, 64, 1024, 16384}, {1, 2}})
    ->UseRealTime();
BENCHMARK(BM_StepBox2DBaseline)
    ->ArgsProduct({{0, 1, 2}, {10, 30, 360}})
    ->Iterations(1)
    ->UseRealTime();
BENCHMARK_MAIN();
