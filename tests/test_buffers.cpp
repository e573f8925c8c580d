// learners/buffers.hpp: compute_advantages against advantages and returns written out by hand
// (no segment end, a termination, a truncation with and without bootstrap, Monte-Carlo
// returns, GAE lambda 0.95), and the replay ring's wrap-around and gather.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "learners/buffers.hpp"

using namespace batchnav;

namespace {

constexpr int kN = 2, kT = 4;

// Instance 0: rewards 1 2 3 4, values 0.5 1 1.5 2, last value 10.
// Instance 1: rewards -1 0 1 0.5, values 0.25 -0.5 0 1, last value -2.
RolloutBuffer make_rollout() {
  RolloutBuffer rb;
  rb.reset(kN, kT, 3, 2);
  const float r[kN][kT] = {{1, 2, 3, 4}, {-1, 0, 1, 0.5f}};
  const float v[kN][kT] = {{0.5f, 1, 1.5f, 2}, {0.25f, -0.5f, 0, 1}};
  for (int t = 0; t < kT; ++t)
    for (int i = 0; i < kN; ++i) {
      rb.reward[size_t(t * kN + i)] = r[i][t];
      rb.value[size_t(t * kN + i)] = v[i][t];
    }
  rb.last_value = {10.0f, -2.0f};
  return rb;
}

size_t at(int t, int i) {
  return size_t(t * kN + i);
}

void expect_adv(const RolloutBuffer& rb, int i, const std::vector<double>& adv, double tol = 1e-6) {
  for (int t = 0; t < kT; ++t) {
    EXPECT_NEAR(rb.advantage[at(t, i)], adv[size_t(t)], tol) << "instance " << i << " t " << t;
    EXPECT_NEAR(rb.ret[at(t, i)], adv[size_t(t)] + rb.value[at(t, i)], tol)
        << "ret = A + V, instance " << i << " t " << t;
  }
}

}  // namespace

TEST(BuffersRollout, LayoutAndReset) {
  RolloutBuffer rb;
  rb.reset(3, 5, 4, 2);
  EXPECT_EQ(rb.size(), 15);
  EXPECT_EQ(rb.obs.rows(), 4);
  EXPECT_EQ(rb.obs.cols(), 15);
  EXPECT_EQ(rb.act.rows(), 2);
  EXPECT_EQ(rb.logp.size(), 15u);
  EXPECT_EQ(rb.final_value.size(), 15u);
  EXPECT_EQ(rb.last_value.size(), 3u);
  for (uint8_t x : rb.terminated) EXPECT_EQ(x, 0);
}

// (a) no segment end: bootstrap from last_value. gamma = lambda = 0.5.
TEST(GaeAdvantages, NoEndsBootstrapFromLastValue) {
  RolloutBuffer rb = make_rollout();
  compute_advantages(rb, 0.5f, 0.5f, true);
  // Instance 0: deltas d3 = 4 + 0.5*10 - 2 = 7, d2 = 3 + 0.5*2 - 1.5 = 2.5,
  // d1 = 2 + 0.5*1.5 - 1 = 1.75, d0 = 1 + 0.5*1 - 0.5 = 1; A_t = d_t + 0.25 A_{t+1}.
  expect_adv(rb, 0, {1.703125, 2.8125, 4.25, 7.0});
  // Instance 1: d3 = 0.5 + 0.5*-2 - 1 = -1.5, d2 = 1 + 0.5*1 - 0 = 1.5,
  // d1 = 0 + 0.5*0 + 0.5 = 0.5, d0 = -1 + 0.5*-0.5 - 0.25 = -1.5.
  // A3 = -1.5, A2 = 1.5 - 0.375 = 1.125, A1 = 0.5 + 0.28125 = 0.78125, A0 = -1.5 + 0.1953125.
  expect_adv(rb, 1, {-1.3046875, 0.78125, 1.125, -1.5});
  // Without bootstrap the rollout end is terminal: A3 = r3 - V3 = 2 for instance 0.
  RolloutBuffer nb = make_rollout();
  compute_advantages(nb, 0.5f, 0.5f, false);
  expect_adv(nb, 0,
             {1 + 0.25 * (1.75 + 0.25 * (2.5 + 0.25 * 2.0)), 1.75 + 0.25 * (2.5 + 0.25 * 2.0),
              2.5 + 0.25 * 2.0, 2.0});
}

// (b) a terminated step: no bootstrap past it, and the chain is cut there.
TEST(GaeAdvantages, TerminationCutsTheChain) {
  RolloutBuffer rb = make_rollout();
  rb.terminated[at(1, 0)] = 1;
  rb.final_value[at(1, 0)] = 100.0f;  // must be ignored
  compute_advantages(rb, 0.5f, 0.5f, true);
  // A1 = r1 - V1 = 1, A0 = d0 + 0.25 * 1 = 1.25; A2, A3 as before.
  expect_adv(rb, 0, {1.25, 1.0, 4.25, 7.0});
  expect_adv(rb, 1, {-1.3046875, 0.78125, 1.125, -1.5});  // the other instance is untouched
  // A termination that is also flagged truncated is still a termination.
  RolloutBuffer both = make_rollout();
  both.terminated[at(1, 0)] = both.truncated[at(1, 0)] = 1;
  both.final_value[at(1, 0)] = 100.0f;
  compute_advantages(both, 0.5f, 0.5f, true);
  expect_adv(both, 0, {1.25, 1.0, 4.25, 7.0});
  // Terminated at the last step: last_value is not used.
  RolloutBuffer last = make_rollout();
  last.terminated[at(3, 1)] = 1;
  compute_advantages(last, 0.5f, 0.5f, true);
  // d3 = 0.5 - 1 = -0.5; A2 = 1.5 - 0.125 = 1.375; A1 = 0.5 + 0.34375; A0 = -1.5 + 0.2109375.
  expect_adv(last, 1, {-1.2890625, 0.84375, 1.375, -0.5});
}

// (c) a truncated step bootstraps from final_value (not from V of the next stored state), and
// only when bootstrap is on.
TEST(GaeAdvantages, TruncationBootstrapsFromFinalValue) {
  RolloutBuffer rb = make_rollout();
  rb.truncated[at(1, 0)] = 1;
  rb.final_value[at(1, 0)] = 6.0f;
  compute_advantages(rb, 0.5f, 0.5f, true);
  // A1 = 2 + 0.5*6 - 1 = 4 (chain cut), A0 = 1 + 0.25*4 = 2.
  expect_adv(rb, 0, {2.0, 4.0, 4.25, 7.0});
  compute_advantages(rb, 0.5f, 0.5f, false);
  // No bootstrap anywhere: A3 = 4 - 2 = 2, A2 = 2.5 + 0.5 = 3, A1 = 2 - 1 = 1, A0 = 1.25.
  expect_adv(rb, 0, {1.25, 1.0, 3.0, 2.0});
}

// (d) lambda = 1: Monte-Carlo returns, discounted reward-to-go cut at segment ends; with
// bootstrap = false the rollout end is terminal (the reference PPO).
TEST(GaeAdvantages, LambdaOneIsMonteCarloRewardToGo) {
  RolloutBuffer rb = make_rollout();
  rb.terminated[at(1, 0)] = 1;
  rb.truncated[at(2, 1)] = 1;
  rb.final_value[at(2, 1)] = 50.0f;  // ignored without bootstrap
  const double g = 0.9;
  compute_advantages(rb, float(g), 1.0f, false);
  // Instance 0: segments [0, 1] and [2, 3].
  const double G0[kT] = {1 + g * 2, 2, 3 + g * 4, 4};
  // Instance 1: segments [0, 2] and [3].
  const double G1[kT] = {-1 + g * (0 + g * 1), 0 + g * 1, 1, 0.5};
  for (int t = 0; t < kT; ++t) {
    EXPECT_NEAR(rb.ret[at(t, 0)], G0[t], 1e-6) << t;
    EXPECT_NEAR(rb.advantage[at(t, 0)], G0[t] - rb.value[at(t, 0)], 1e-6) << t;
    EXPECT_NEAR(rb.ret[at(t, 1)], G1[t], 1e-6) << t;
    EXPECT_NEAR(rb.advantage[at(t, 1)], G1[t] - rb.value[at(t, 1)], 1e-6) << t;
  }
  // With bootstrap the truncation and the rollout end add gamma * V.
  compute_advantages(rb, float(g), 1.0f, true);
  const double B0[kT] = {1 + g * 2, 2, 3 + g * (4 + g * 10), 4 + g * 10};
  const double B1[kT] = {-1 + g * (0 + g * (1 + g * 50)), 0 + g * (1 + g * 50), 1 + g * 50,
                         0.5 + g * -2};
  for (int t = 0; t < kT; ++t) {
    EXPECT_NEAR(rb.ret[at(t, 0)], B0[t], 1e-5) << t;
    EXPECT_NEAR(rb.ret[at(t, 1)], B1[t], 1e-5) << t;
  }
}

// (e) GAE with gamma 0.99, lambda 0.95, a termination and a truncation, by hand.
TEST(GaeAdvantages, Lambda095ByHand) {
  RolloutBuffer rb = make_rollout();
  rb.terminated[at(2, 0)] = 1;
  rb.truncated[at(0, 1)] = 1;
  rb.final_value[at(0, 1)] = 3.0f;
  compute_advantages(rb, 0.99f, 0.95f, true);
  const double g = 0.99, gl = 0.99 * 0.95;
  // Instance 0: t2 terminal; t3 bootstraps from last value 10.
  const double a3 = 4 + g * 10 - 2;
  const double a2 = 3 - 1.5;
  const double a1 = (2 + g * 1.5 - 1) + gl * a2;
  const double a0 = (1 + g * 1 - 0.5) + gl * a1;
  expect_adv(rb, 0, {a0, a1, a2, a3}, 2e-6);
  // Instance 1: t0 truncated with V(final) = 3; t1..t3 one segment ending at the rollout end.
  const double b3 = 0.5 + g * -2 - 1;
  const double b2 = (1 + g * 1 - 0) + gl * b3;
  const double b1 = (0 + g * 0 + 0.5) + gl * b2;
  const double b0 = -1 + g * 3 - 0.25;
  expect_adv(rb, 1, {b0, b1, b2, b3}, 2e-6);
  // lambda 0.95 without bootstrap: the truncation and the end give V_next = 0.
  compute_advantages(rb, 0.99f, 0.95f, false);
  const double c3 = 0.5 - 1, c2 = (1 + g * 1) + gl * c3, c1 = (0.5) + gl * c2, c0 = -1 - 0.25;
  expect_adv(rb, 1, {c0, c1, c2, c3}, 2e-6);
}

// GAE with lambda = 1 written as a GAE recursion equals Monte-Carlo G - V (both code paths).
TEST(GaeAdvantages, LambdaNearOneApproachesMonteCarlo) {
  RolloutBuffer a = make_rollout(), b = make_rollout();
  a.truncated[at(1, 1)] = b.truncated[at(1, 1)] = 1;
  a.final_value[at(1, 1)] = b.final_value[at(1, 1)] = 2.0f;
  compute_advantages(a, 0.9f, 1.0f, true);
  compute_advantages(b, 0.9f, 0.999999f, true);
  for (size_t k = 0; k < a.advantage.size(); ++k)
    EXPECT_NEAR(a.advantage[k], b.advantage[k], 1e-4) << k;
}

// ---- replay ---------------------------------------------------------------------------------

TEST(ReplayBuffer, RingWrapAroundAndGather) {
  ReplayBuffer rb;
  rb.reset(3, 2, 2);
  EXPECT_EQ(rb.size(), 0);
  EXPECT_EQ(rb.capacity(), 3);
  EXPECT_EQ(rb.next(), 0);
  // Transition k: s = (k, 10k), a = (k/10, -k/10), r = 100 + k, s' = (k + 0.5, -k), done = k odd.
  auto push = [&](int k) {
    const float s[2] = {float(k), 10.0f * k}, a[2] = {0.1f * k, -0.1f * k};
    const float s2[2] = {k + 0.5f, -float(k)};
    rb.push(s, a, 100.0f + k, s2, k % 2 == 1);
  };
  const int64_t want_size[5] = {1, 2, 3, 3, 3}, want_next[5] = {1, 2, 0, 1, 2};
  for (int k = 0; k < 5; ++k) {
    push(k);
    EXPECT_EQ(rb.size(), want_size[k]) << k;
    EXPECT_EQ(rb.next(), want_next[k]) << k;
  }
  // Slots: 0 <- #3, 1 <- #4, 2 <- #2 (the oldest surviving).
  const int slot_of[3] = {3, 4, 2};
  for (int j = 0; j < 3; ++j) {
    const int k = slot_of[j];
    EXPECT_EQ(rb.obs[size_t(2 * j)], float(k));
    EXPECT_EQ(rb.obs[size_t(2 * j + 1)], 10.0f * k);
    EXPECT_EQ(rb.rew[size_t(j)], 100.0f + k);
    EXPECT_EQ(rb.done[size_t(j)], k % 2 == 1 ? 1.0f : 0.0f);
  }
  Matrix s, a, r, s2, d;
  rb.gather({2, 0, 1, 1}, s, a, r, s2, d);
  ASSERT_EQ(s.rows(), 2);
  ASSERT_EQ(s.cols(), 4);
  ASSERT_EQ(a.rows(), 2);
  ASSERT_EQ(r.rows(), 1);
  ASSERT_EQ(d.cols(), 4);
  const int want[4] = {2, 3, 4, 4};
  for (int j = 0; j < 4; ++j) {
    const int k = want[j];
    EXPECT_EQ(s(0, j), float(k));
    EXPECT_EQ(s(1, j), 10.0f * k);
    EXPECT_EQ(a(0, j), 0.1f * k);
    EXPECT_EQ(a(1, j), -0.1f * k);
    EXPECT_EQ(r(0, j), 100.0f + k);
    EXPECT_EQ(s2(0, j), k + 0.5f);
    EXPECT_EQ(s2(1, j), -float(k));
    EXPECT_EQ(d(0, j), k % 2 == 1 ? 1.0f : 0.0f);
  }
  // restore() (checkpoints) sets the counters.
  rb.restore(2, 2);
  EXPECT_EQ(rb.size(), 2);
  EXPECT_EQ(rb.next(), 2);
  push(7);
  EXPECT_EQ(rb.size(), 3);
  EXPECT_EQ(rb.next(), 0);
  EXPECT_EQ(rb.rew[2], 107.0f);
}

TEST(ReplayBuffer, RejectsZeroCapacity) {
  ReplayBuffer rb;
  EXPECT_THROW(rb.reset(0, 2, 2), std::invalid_argument);
  EXPECT_THROW(rb.reset(-5, 2, 2), std::invalid_argument);
}
