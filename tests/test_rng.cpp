// core/rng.hpp: CounterRng, noise_normal, stream_key.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <set>
#include <vector>

#include "core/rng.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

struct Moments {
  double mean = 0, var = 0, lo = 1e300, hi = -1e300;
};

template <class F>
Moments moments(int n, F&& draw) {
  double s = 0, s2 = 0;
  Moments m;
  for (int i = 0; i < n; ++i) {
    const double v = draw(i);
    s += v;
    s2 += v * v;
    m.lo = std::min(m.lo, v);
    m.hi = std::max(m.hi, v);
  }
  m.mean = s / n;
  m.var = s2 / n - m.mean * m.mean;
  return m;
}

}  // namespace

TEST(CounterRng, UniformInUnitIntervalWithMeanHalf) {
  CounterRng rng(stream_key(7, 11));
  const int n = 400000;
  const Moments m = moments(n, [&](int) {
    const float u = rng.uniform();
    EXPECT_GE(u, 0.0f);
    EXPECT_LT(u, 1.0f);
    return double(u);
  });
  // Standard error of the mean: sqrt(1/12 / n) = 4.6e-4.
  EXPECT_NEAR(m.mean, 0.5, 2.5e-3);
  EXPECT_NEAR(m.var, 1.0 / 12.0, 1.0 / 12.0 * 0.01);
  EXPECT_LT(m.lo, 1e-4);
  EXPECT_GT(m.hi, 1.0 - 1e-4);
}

TEST(CounterRng, UniformRangeAndHistogram) {
  CounterRng rng(stream_key(3, 5, 8));
  const int n = 200000, bins = 20;
  std::vector<int> h(bins, 0);
  for (int i = 0; i < n; ++i) {
    const float u = rng.uniform(-3.6f, 3.6f);
    ASSERT_GE(u, -3.6f);
    ASSERT_LE(u, 3.6f);
    ++h[std::min(bins - 1, int((u + 3.6f) / 7.2f * bins))];
  }
  // Chi-square with 19 degrees of freedom: 99.99th percentile is about 50.
  double chi2 = 0;
  const double e = double(n) / bins;
  for (int c : h) chi2 += (c - e) * (c - e) / e;
  EXPECT_LT(chi2, 50.0);
}

TEST(CounterRng, BelowStaysInRangeAndCoversIt) {
  for (uint32_t n : {1u, 2u, 3u, 7u, 13u, 1000u, 0x80000001u, 0xFFFFFFFFu}) {
    CounterRng rng(stream_key(n, 99));
    std::set<uint32_t> seen;
    for (int i = 0; i < 20000; ++i) {
      const uint32_t k = rng.below(n);
      ASSERT_LT(k, n) << "n = " << n;
      if (seen.size() < 2000) seen.insert(k);
    }
    if (n <= 13) {
      EXPECT_EQ(seen.size(), n) << "every value of below(" << n << ") should appear";
    }
  }
  // Frequencies for n = 13 (the stage 4 goal list): chi-square with 12 dof, 99.99% ~ 36.
  CounterRng rng(stream_key(13, 1));
  std::vector<int> h(13, 0);
  const int n = 130000;
  for (int i = 0; i < n; ++i) ++h[rng.below(13)];
  double chi2 = 0;
  for (int c : h) chi2 += (c - 10000.0) * (c - 10000.0) / 10000.0;
  EXPECT_LT(chi2, 36.0);
}

TEST(CounterRng, NormalHasMeanZeroStdOne) {
  CounterRng rng(stream_key(42, 43));
  const int n = 400000;
  const Moments m = moments(n, [&](int) { return rng.normal(); });
  EXPECT_NEAR(m.mean, 0.0, 0.006);  // 4 sigma of the mean
  EXPECT_NEAR(std::sqrt(m.var), 1.0, 0.005);
  EXPECT_LT(m.lo, -4.0);  // genuine Gaussian tails (Box-Muller)
  EXPECT_GT(m.hi, 4.0);
}

TEST(CounterRng, CounterBasedAndReproducible) {
  CounterRng a(123), b(123), c(124), skip(123, 5);
  std::vector<uint64_t> va, vb, vc;
  for (int i = 0; i < 10; ++i) {
    va.push_back(a.next_u64());
    vb.push_back(b.next_u64());
    vc.push_back(c.next_u64());
  }
  EXPECT_EQ(va, vb);
  EXPECT_NE(va, vc);
  EXPECT_EQ(a.counter(), 10u);
  // A generator started at counter 5 continues the same sequence.
  EXPECT_EQ(skip.next_u64(), va[5]);
  // Each draw is a pure function of (key, counter).
  EXPECT_EQ(CounterRng(123, 7).next_u64(), va[7]);
}

TEST(NoiseNormal, MeanZeroStdOneBounded) {
  const int n = 1000000;
  const Moments seq = moments(n, [](int i) { return double(noise_normal(uint32_t(i))); });
  EXPECT_NEAR(seq.mean, 0.0, 0.01);
  EXPECT_NEAR(std::sqrt(seq.var), 1.0, 0.01);
  EXPECT_LE(std::max(-seq.lo, seq.hi), 3.47);
  // Seed words as the LiDAR forms them: a scan word plus k * golden-ratio increment.
  const Moments lidar = moments(n, [](int i) {
    const uint32_t word = uint32_t(mix64(uint64_t(i / 16)));
    return double(noise_normal(word + uint32_t(i % 16) * 0x9E3779B9u));
  });
  EXPECT_NEAR(lidar.mean, 0.0, 0.01);
  EXPECT_NEAR(std::sqrt(lidar.var), 1.0, 0.01);
  EXPECT_LE(std::max(-lidar.lo, lidar.hi), 3.47);
  // The tails reach well past 2.5 sigma (it is not a narrow distribution).
  EXPECT_GT(std::max(-lidar.lo, lidar.hi), 2.5);
}

TEST(NoiseNormal, IrwinHallShape) {
  // The rescaled sum of four uniforms (rng.hpp): P(|z| < a) = F(2 + a/sqrt3) - F(2 - a/sqrt3)
  // with F the Irwin-Hall(4) CDF, i.e. 0.66928, 0.95745, 0.99957 for a = 1, 2, 3 (a standard
  // normal would give 0.6827, 0.9545, 0.9973).
  const int n = 400000;
  int in1 = 0, in2 = 0, in3 = 0;
  for (int i = 0; i < n; ++i) {
    const float z = noise_normal(uint32_t(mix64(uint64_t(i))));
    in1 += std::fabs(z) < 1.0f;
    in2 += std::fabs(z) < 2.0f;
    in3 += std::fabs(z) < 3.0f;
  }
  // Standard errors: 7.4e-4, 3.2e-4, 3.3e-5.
  EXPECT_NEAR(double(in1) / n, 0.66928, 0.004);
  EXPECT_NEAR(double(in2) / n, 0.95745, 0.002);
  EXPECT_NEAR(double(in3) / n, 0.99957, 0.0003);
}

TEST(StreamKey, OrderSensitiveAndDistinct) {
  EXPECT_NE(stream_key(1, 2), stream_key(2, 1));
  EXPECT_NE(stream_key(1, 2, 3), stream_key(1, 3, 2));
  EXPECT_NE(stream_key(1, 2, 3, 4), stream_key(1, 2, 4, 3));
  EXPECT_NE(stream_key(0, 0, 1), stream_key(0, 1, 0));
  EXPECT_NE(stream_key(0, 0), stream_key(0, 0, 0, 1));
  EXPECT_EQ(stream_key(5, 6, 7, 8), stream_key(5, 6, 7, 8));
  // No collisions over a small grid of (seed, instance, purpose, counter).
  std::set<uint64_t> keys;
  int count = 0;
  for (uint64_t a = 0; a < 8; ++a)
    for (uint64_t b = 0; b < 16; ++b)
      for (uint64_t c = 1; c <= 5; ++c)
        for (uint64_t d = 0; d < 8; ++d, ++count) keys.insert(stream_key(a, b, c, d));
  EXPECT_EQ(int(keys.size()), count);
}

TEST(Hash32, KnownProperties) {
  // lowbias32 maps 0 to 0 and is a bijection: no collisions over a range.
  EXPECT_EQ(hash32(0u), 0u);
  std::set<uint32_t> seen;
  for (uint32_t i = 0; i < 50000; ++i) seen.insert(hash32(i));
  EXPECT_EQ(seen.size(), 50000u);
}
