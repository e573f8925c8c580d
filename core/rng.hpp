// Counter-based random numbers: every draw is a pure function of (seed, instance, episode,
// purpose, counter), so no generator state is shared between threads and the result of a run
// does not depend on how instances are split across threads.
//
// Two generators:
//  - CounterRng: 64-bit SplitMix-style mixing of a key and a counter, for the cold paths
//    (target sampling, start poses). Exact Box-Muller normals.
//  - hash32 / noise_normal: a 32-bit integer hash (Wellons' "lowbias32") that vectorises with
//    16 lanes, used for per-ray sensor noise. The normal variate is the Irwin-Hall sum of four
//    8-bit uniforms, rescaled to mean 0 and variance 1: exact first two moments, tails cut at
//    +-3.45 sigma (3.5 cm at the default sigma of 1 cm) and a grain of 0.0068 sigma (0.07 mm,
//    far below the LiDAR's 1.5 cm resolution); one hash per ray instead of a log and a cos.
#pragma once

#include <cmath>
#include <cstdint>

namespace batchnav {

enum class RngPurpose : uint64_t {
  kSensorNoise = 1,
  kTarget = 2,
  kStartPose = 3,
  kDetector = 4,
  kPolicy = 5,
};

inline constexpr uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Key of a stream: the words are mixed in order, so (a, b) and (b, a) differ.
inline constexpr uint64_t stream_key(uint64_t a, uint64_t b, uint64_t c = 0, uint64_t d = 0) {
  return mix64(mix64(mix64(mix64(a) ^ b) ^ c) ^ d);
}

class CounterRng {
 public:
  constexpr CounterRng(uint64_t key, uint64_t counter = 0) : key_(key), counter_(counter) {}
  uint64_t next_u64() { return mix64(key_ ^ mix64(counter_++)); }
  // Uniform in [0, 1) with 24 bits.
  float uniform() { return float(next_u64() >> 40) * 0x1.0p-24f; }
  float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }
  // Uniform integer in [0, n).
  uint32_t below(uint32_t n) { return uint32_t(((next_u64() >> 32) * uint64_t(n)) >> 32); }
  double normal() {
    const double u1 = (double(next_u64() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = double(next_u64() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  uint64_t counter() const { return counter_; }

 private:
  uint64_t key_;
  uint64_t counter_;
};

inline constexpr uint32_t hash32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

// Approximately standard normal from a 32-bit seed word (see the note at the top): the four
// bytes of one hash are four uniforms on {0..255}; their sum has mean 510 and variance
// 4 (256^2 - 1) / 12, rescaled to 0 and 1. The result takes 1021 values 0.0068 apart.
inline float noise_normal(uint32_t seed_word) {
  const uint32_t h = hash32(seed_word);
  // The byte sum in integers (pairs of bytes side by side), then one conversion: exact.
  const uint32_t pairs = (h & 0x00FF00FFu) + ((h >> 8) & 0x00FF00FFu);
  const float sum = float((pairs & 0xFFFFu) + (pairs >> 16));
  constexpr float kInvStd = 0.006765875086793228f;  // 1 / sqrt(4 * (256^2 - 1) / 12)
  return (sum - 510.0f) * kInvStd;
}

}  // namespace batchnav
