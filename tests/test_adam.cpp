// learners/adam.hpp: Adam against torch.optim.Adam's update written out by hand in double
// (bias corrections, eps outside the corrected root, L2 weight decay added to the gradient), and
// gradient clipping with torch.nn.utils.clip_grad_norm_'s semantics.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "learners/adam.hpp"
#include "learners/data_parallel.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

// The float hyper-parameters as the optimiser sees them (1 - 0.999f is not 0.001).
const double kB1 = double(0.9f), kB2 = double(0.999f);

// torch.optim.Adam (amsgrad=False, maximize=False), one step, in double.
struct RefAdam {
  double lr, b1, b2, eps, wd;
  std::vector<double> m, v;
  int t = 0;
  void step(std::vector<double>& p, std::vector<double> g) {
    ++t;
    for (size_t i = 0; i < p.size(); ++i) {
      if (wd != 0) g[i] += wd * p[i];
      m[i] = b1 * m[i] + (1 - b1) * g[i];
      v[i] = b2 * v[i] + (1 - b2) * g[i] * g[i];
      const double bc1 = 1 - std::pow(b1, t), bc2 = 1 - std::pow(b2, t);
      const double denom = std::sqrt(v[i]) / std::sqrt(bc2) + eps;
      p[i] -= lr / bc1 * m[i] / denom;
    }
  }
};

// clip_grad_norm_: total 2-norm, scale by max_norm / (norm + 1e-6) when that is below 1.
double ref_clip(std::vector<double>& g, double max_norm) {
  double s = 0;
  for (double x : g) s += x * x;
  const double norm = std::sqrt(s);
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1)
    for (double& x : g) x *= coef;
  return norm;
}

std::vector<float> to_f(const std::vector<double>& v) {
  return std::vector<float>(v.begin(), v.end());
}

void expect_close(const std::vector<float>& got, const std::vector<double>& want, double rel,
                  const char* what) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i)
    EXPECT_NEAR(got[i], want[i], rel * (std::fabs(want[i]) + 1e-6)) << what << " [" << i << "]";
}

}  // namespace

TEST(AdamStep, ThreeStepsMatchTorchByHand) {
  AdamSettings s;
  s.lr = 0.1f;
  s.beta1 = 0.9f;
  s.beta2 = 0.999f;
  s.eps = 1e-8f;
  const std::vector<std::vector<double>> grads = {
      {0.5, -1.0, 2.0}, {0.25, 0.5, -1.0}, {-0.1, -2.0, 0.3}};
  std::vector<double> p = {1.0, -0.5, 0.25};
  // First step by hand: m = 0.1 g, v = 0.001 g^2, m_hat = g, v_hat = g^2: p -= lr * sign(g).
  {
    Adam opt(3, s);
    std::vector<float> pf = to_f(p), gf = to_f(grads[0]);
    opt.step(pf, gf);
    EXPECT_NEAR(pf[0], 1.0 - 0.1, 1e-6);
    EXPECT_NEAR(pf[1], -0.5 + 0.1, 1e-6);
    EXPECT_NEAR(pf[2], 0.25 - 0.1, 1e-6);
    EXPECT_EQ(opt.t, 1);
  }
  Adam opt(3, s);
  RefAdam ref{double(0.1f), kB1, kB2, double(1e-8f), 0.0, {0, 0, 0}, {0, 0, 0}};
  std::vector<float> pf = to_f(p);
  for (int k = 0; k < 3; ++k) {
    std::vector<float> gf = to_f(grads[size_t(k)]);
    EXPECT_EQ(opt.step(pf, gf), 0.0f);  // clipping off: no norm computed
    EXPECT_EQ(gf, to_f(grads[size_t(k)])) << "grads must be left as they are without clipping";
    ref.step(p, grads[size_t(k)]);
    expect_close(pf, p, 1e-5, "params");
    expect_close(opt.m, ref.m, 1e-5, "m");
    expect_close(opt.v, ref.v, 1e-5, "v");
  }
  EXPECT_EQ(opt.t, 3);
  // Step 2 of parameter 0 written out: m = 0.9*0.05 + 0.1*0.25 = 0.07, v = 0.999*0.00025 +
  // 0.001*0.0625 = 0.00031225; m_hat = 0.07/0.19, v_hat = 0.00031225/0.001999.
  {
    Adam o2(1, s);
    std::vector<float> q = {1.0f}, g = {0.5f};
    o2.step(q, g);
    g = {0.25f};
    o2.step(q, g);
    const double want = 0.9 - 0.1 * (0.07 / 0.19) / (std::sqrt(0.00031225 / 0.001999) + 1e-8);
    EXPECT_NEAR(q[0], want, 1e-6);
  }
}

TEST(AdamStep, EpsIsAddedAfterTheBiasCorrection) {
  // With a large eps and small gradients, torch's denom sqrt(v)/sqrt(bc2) + eps differs clearly
  // from sqrt(v_hat + eps) or (sqrt(v) + eps)/sqrt(bc2).
  AdamSettings s;
  s.lr = 1.0f;
  s.eps = 1e-2f;
  Adam opt(2, s);
  RefAdam ref{1.0, kB1, kB2, double(1e-2f), 0.0, {0, 0}, {0, 0}};
  std::vector<double> p = {0.0, 0.0};
  std::vector<float> pf = to_f(p);
  for (int k = 0; k < 3; ++k) {
    const std::vector<double> g = {1e-2 * (k + 1), -3e-3};
    std::vector<float> gf = to_f(g);
    opt.step(pf, gf);
    ref.step(p, g);
    expect_close(pf, p, 1e-5, "params");
  }
  // Step 1 by hand: p = -1 * g / (|g| + eps) = -0.01 / 0.02 = -0.5 for parameter 0.
  Adam one(1, s);
  std::vector<float> q = {0.0f}, g = {1e-2f};
  one.step(q, g);
  EXPECT_NEAR(q[0], -0.5, 1e-5);
}

TEST(AdamStep, WeightDecayIsAddedToTheGradient) {
  AdamSettings s;
  s.lr = 0.05f;
  s.weight_decay = 0.1f;
  Adam opt(3, s);
  RefAdam ref{double(0.05f), kB1, kB2, double(1e-8f), double(0.1f), {0, 0, 0}, {0, 0, 0}};
  std::vector<double> p = {2.0, -3.0, 0.5};
  std::vector<float> pf = to_f(p);
  const std::vector<std::vector<double>> grads = {
      {0.0, 0.1, -0.03}, {0.2, -0.3, 0.0}, {0.0, 0.0, 0.0}};
  for (const auto& g : grads) {
    std::vector<float> gf = to_f(g);
    opt.step(pf, gf);
    ref.step(p, g);
    expect_close(pf, p, 1e-5, "params");
  }
  // A zero gradient still moves a parameter toward 0 through the decay term.
  Adam d(1, s);
  std::vector<float> q = {2.0f}, z = {0.0f};
  d.step(q, z);
  EXPECT_NEAR(q[0], 2.0 - 0.05, 1e-6);  // g = 0.2 > 0: first step is -lr
}

TEST(AdamClip, ClipGradNormSemantics) {
  AdamSettings s;
  s.lr = 0.1f;
  s.max_grad_norm = 1.0f;
  {  // norm 5 > 1: grads scaled by 1 / (5 + 1e-6), the norm before clipping returned
    Adam opt(2, s);
    std::vector<float> p = {0.0f, 0.0f}, g = {3.0f, 4.0f};
    EXPECT_NEAR(opt.step(p, g), 5.0, 1e-6);
    EXPECT_NEAR(g[0], 3.0 / (5.0 + 1e-6), 1e-7);
    EXPECT_NEAR(g[1], 4.0 / (5.0 + 1e-6), 1e-7);
    EXPECT_NEAR(opt.m[0], (1 - kB1) * 3.0 / 5.0, 1e-7);  // the moments see the clipped gradient
    EXPECT_NEAR(opt.v[1], (1 - kB2) * 16.0 / 25.0, 1e-9);
  }
  {  // norm below max_norm: untouched
    s.max_grad_norm = 10.0f;
    Adam opt(2, s);
    std::vector<float> p = {0.0f, 0.0f}, g = {3.0f, 4.0f};
    EXPECT_NEAR(opt.step(p, g), 5.0, 1e-6);
    EXPECT_EQ(g[0], 3.0f);
    EXPECT_EQ(g[1], 4.0f);
  }
  {  // norm equal to max_norm: coef = 5 / (5 + 1e-6) < 1 scales (as torch does)
    s.max_grad_norm = 5.0f;
    Adam opt(2, s);
    std::vector<float> p = {0.0f, 0.0f}, g = {3.0f, 4.0f};
    opt.step(p, g);
    EXPECT_LT(g[0], 3.0f);
    EXPECT_NEAR(g[0], 3.0 * 5.0 / (5.0 + 1e-6), 1e-6);
  }
  // Several steps with clipping against the reference: the clip changes the ratio of the
  // gradients across steps, so Adam's trajectory depends on it from step 2 on.
  s.max_grad_norm = 0.5f;
  Adam opt(3, s);
  RefAdam ref{double(0.1f), kB1, kB2, double(1e-8f), 0.0, {0, 0, 0}, {0, 0, 0}};
  std::vector<double> p = {1.0, 2.0, 3.0};
  std::vector<float> pf = to_f(p);
  const std::vector<std::vector<double>> grads = {
      {2.0, -1.0, 0.5}, {0.1, 0.1, -0.1}, {-4.0, 3.0, 0.0}};
  for (const auto& g0 : grads) {
    std::vector<double> g = g0;
    const double norm = ref_clip(g, 0.5);
    std::vector<float> gf = to_f(g0);
    EXPECT_NEAR(opt.step(pf, gf), norm, 1e-5 * norm);
    ref.step(p, g);
    expect_close(gf, g, 1e-5, "clipped grads");
    expect_close(pf, p, 1e-5, "params");
  }
}

TEST(AdamMisc, GradNormResetAndSizeCheck) {
  EXPECT_NEAR(grad_norm({3.0f, 4.0f, 12.0f}), 13.0, 1e-6);
  EXPECT_EQ(grad_norm({}), 0.0f);
  std::vector<float> big(1000, 1e-3f);
  EXPECT_NEAR(grad_norm(big), std::sqrt(1000.0) * 1e-3, 1e-8);

  AdamSettings s;
  Adam opt(2, s);
  std::vector<float> p = {1.0f, 2.0f}, g = {1.0f, 1.0f}, g3 = {1.0f, 1.0f, 1.0f};
  opt.step(p, g);
  EXPECT_THROW(opt.step(p, g3), std::invalid_argument);
  std::vector<float> p3 = {1, 2, 3};
  EXPECT_THROW(opt.step(p3, g), std::invalid_argument);
  opt.reset(2, s);
  EXPECT_EQ(opt.t, 0);
  EXPECT_EQ(opt.m, std::vector<float>(2, 0.0f));
  EXPECT_EQ(opt.v, std::vector<float>(2, 0.0f));
}

// begin() then apply() over any split of the elements is step(): the same bits, clipping and
// weight decay included; and for_blocks (learners/data_parallel.hpp) visits every element of
// every array exactly once, on one thread or two.
TEST(AdamSplit, BeginAndApplyInBlocksIsStep) {
  const int64_t n = 3 * kBlock + 17;
  AdamSettings s;
  s.lr = 3e-3f, s.weight_decay = 1e-2f, s.max_grad_norm = 0.5f;
  Adam whole(n, s), split(n, s);
  std::vector<float> p1(static_cast<size_t>(n)), p2, g1(static_cast<size_t>(n)), g2;
  for (int64_t i = 0; i < n; ++i) p1[size_t(i)] = std::sin(0.37f * float(i));
  p2 = p1;
  for (int step = 0; step < 3; ++step) {
    for (int64_t i = 0; i < n; ++i) g1[size_t(i)] = std::cos(0.11f * float(i * (step + 1)));
    g2 = g1;
    const float norm1 = whole.step(p1, g1);
    const float norm2 = split.begin(p2, g2);
    EXPECT_EQ(norm1, norm2);
    split.apply(p2, g2, 0, 5);  // uneven pieces, in no particular order
    split.apply(p2, g2, kBlock + 3, n);
    split.apply(p2, g2, 5, kBlock + 3);
    ASSERT_EQ(p1, p2) << "step " << step;
    ASSERT_EQ(whole.m, split.m);
    ASSERT_EQ(whole.v, split.v);
    EXPECT_EQ(whole.t, split.t);
  }
}

TEST(AdamSplit, ForBlocksVisitsEveryElementOnce) {
  const std::vector<int64_t> sizes = {0, 1, kBlock, kBlock + 1, 3 * kBlock - 5, 7};
  for (int threads : {1, 2}) {
    tst::BudgetGuard budget(threads);
    std::vector<std::vector<int>> seen(sizes.size());
    for (size_t k = 0; k < sizes.size(); ++k) seen[k].assign(size_t(sizes[k]), 0);
    for_blocks(
        int(sizes.size()), [&](int k) { return sizes[size_t(k)]; },
        [&](int k, int64_t lo, int64_t hi) {
          EXPECT_LE(hi - lo, kBlock);
          for (int64_t i = lo; i < hi; ++i) ++seen[size_t(k)][size_t(i)];
        });
    for (size_t k = 0; k < sizes.size(); ++k)
      for (int64_t i = 0; i < sizes[k]; ++i)
        ASSERT_EQ(seen[k][size_t(i)], 1) << "array " << k << " element " << i << ", " << threads;
  }
}
