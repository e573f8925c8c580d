// learners/ppo.hpp: exploration actions and their stored log-densities against a diagonal
// Gaussian written out here, the deterministic policy, the clipped-surrogate and value
// gradients against finite differences of the losses computed here from the networks, the
// learned-std step direction, advantage normalisation, the fixed-variance decay rule, what
// observe() stores, checkpoint round trips and determinism.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/batch_state.hpp"
#include "learners/ppo.hpp"
#include "learners/safetensors.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

constexpr double kLog2Pi = 1.83787706640934548356;

PpoSettings small_settings() {
  PpoSettings s;
  s.network = "mlp";
  s.hidden = std::string(1, '8');  // (a literal here trips a GCC 12 -Wrestrict false positive)
  s.activation = "tanh";           // smooth: no kinks in the finite differences
  s.steps_per_env = 4;
  s.epochs = 1;
  s.minibatches = 1;
  s.var_init = 0.25f;
  s.var_decay_after = 0;
  return s;
}

Matrix forward_copy(const Network& net, const Matrix& x) {
  Workspace ws;
  ConstMatrixMap m(x.data(), x.rows(), x.cols());
  return net.forward(ws, &m);
}

Matrix obs_matrix(const BatchState& st) {
  return ConstMatrixMap(st.obs.data(), st.obs_dim, st.n);
}

double gauss_logp(double a0, double a1, double m0, double m1, double s0, double s1) {
  const double z0 = (a0 - m0) / s0, z1 = (a1 - m1) / s1;
  return -0.5 * (z0 * z0 + z1 * z1) - std::log(s0) - std::log(s1) - kLog2Pi;
}

// The clipped-surrogate loss of the reference, computed here in double from an actor copy:
//   L = -mean_j min(r_j A_j, clip(r_j, 1 - eps, 1 + eps) A_j),  r_j = exp(logp_j - logp_old_j)
double surrogate(const Network& actor, const RolloutBuffer& rb, const std::vector<int64_t>& idx,
                 double s0, double s1, double clip) {
  const Matrix mean = forward_copy(actor, rb.obs);
  double l = 0.0;
  for (int64_t k : idx) {
    const double lp = gauss_logp(rb.act(0, k), rb.act(1, k), mean(0, k), mean(1, k), s0, s1);
    const double r = std::exp(lp - double(rb.logp[size_t(k)]));
    const double A = rb.advantage[size_t(k)];
    l -= std::min(r * A, std::clamp(r, 1 - clip, 1 + clip) * A);
  }
  return l / double(idx.size());
}

double value_loss(const Network& critic, const RolloutBuffer& rb, const std::vector<int64_t>& idx) {
  const Matrix v = forward_copy(critic, rb.obs);
  double l = 0.0;
  for (int64_t k : idx) {
    const double e = double(v(0, k)) - double(rb.ret[size_t(k)]);
    l += e * e;
  }
  return l / double(idx.size());
}

// Fills a rollout of the agent with random observations and actions, and old log-densities
// chosen so the ratios at the current parameters are `ratios` (cycled).
void fill_rollout(Ppo& ppo, tst::Rng& g, const std::vector<double>& ratios) {
  RolloutBuffer& rb = ppo.rollout();
  for (Eigen::Index k = 0; k < rb.obs.size(); ++k) rb.obs.data()[k] = float(g.u(-1, 1));
  const Matrix mean = forward_copy(ppo.actor(), rb.obs);
  const std::vector<float> sig = ppo.sigma();
  for (int64_t k = 0; k < rb.size(); ++k) {
    rb.act(0, k) = float(g.u(0, 1));
    rb.act(1, k) = float(g.u(-1, 1));
    const double lp =
        gauss_logp(rb.act(0, k), rb.act(1, k), mean(0, k), mean(1, k), sig[0], sig[1]);
    rb.logp[size_t(k)] = float(lp - std::log(ratios[size_t(k) % ratios.size()]));
    rb.advantage[size_t(k)] = float((g.below(2) ? 1 : -1) * g.u(0.3, 1.5));
    rb.ret[size_t(k)] = float(g.u(-2, 2));
  }
}

std::vector<int64_t> all_of(const RolloutBuffer& rb) {
  std::vector<int64_t> v(size_t(rb.size()));
  for (size_t k = 0; k < v.size(); ++k) v[k] = int64_t(k);
  return v;
}

template <class Loss>
double max_fd_error(std::vector<float>& params, const std::vector<float>& grads, Loss loss) {
  double worst = 0.0;
  for (size_t p = 0; p < params.size(); ++p) {
    const float x0 = params[p];
    params[p] = float(double(x0) + 1e-3);
    const double xp = params[p];
    const double lp = loss();
    params[p] = float(double(x0) - 1e-3);
    const double xm = params[p];
    const double lm = loss();
    params[p] = x0;
    const double num = (lp - lm) / (xp - xm);
    worst = std::max(worst, std::fabs(double(grads[p]) - num) / std::max(1e-2, std::fabs(num)));
  }
  return worst;
}

// Drives a Ppo with a synthetic environment: random observations, a reward favouring
// a0 = 0.7 and a1 = -0.3, a termination now and then.
void drive(Ppo& ppo, int n, int obs_dim, int updates, uint64_t seed) {
  tst::Rng g(seed);
  BatchState st = tst::random_obs_state(n, obs_dim, g);
  std::vector<float> actions(size_t(2 * n));
  int64_t step = 0, env_steps = 0;
  while (ppo.updates() < updates) {
    ppo.act(st, actions.data(), step++);
    for (float& x : st.obs) x = float(g.u(-1, 1));
    for (int i = 0; i < n; ++i) {
      const float a0 = actions[size_t(2 * i)], a1 = actions[size_t(2 * i + 1)];
      st.reward[i] = -(a0 - 0.7f) * (a0 - 0.7f) - (a1 + 0.3f) * (a1 + 0.3f);
      st.terminated[i] = g.below(7) == 0;
      st.truncated[i] = !st.terminated[i] && g.below(11) == 0;
      for (int k = 0; k < obs_dim; ++k) st.final_obs[size_t(i * obs_dim + k)] = float(g.u(-1, 1));
    }
    env_steps += n;
    ppo.observe(st, env_steps);
    while (ppo.update_due()) ppo.update();
  }
}

}  // namespace

// ---- acting
// --------------------------------------------------------------------------------------

TEST(PpoAct, ActionsInBoundsAndLogpOfTheClippedAction) {
  for (bool learned : {false, true}) {
    SCOPED_TRACE(learned ? "learned std" : "fixed variance");
    PpoSettings s = small_settings();
    s.var_init = 1.0f;  // sigma 1: many actions fall outside the bounds and are clipped
    s.learned_std = learned;
    s.log_std_init = 0.2f;
    const int n = 32, obs = 5;
    Ppo ppo(s, n, obs, 42);
    const std::vector<float> sig = ppo.sigma();
    const double want_sig = learned ? std::exp(0.2) : 1.0;
    EXPECT_NEAR(sig[0], want_sig, 1e-6);
    EXPECT_NEAR(sig[1], want_sig, 1e-6);
    tst::Rng g(3);
    BatchState st = tst::random_obs_state(n, obs, g);
    std::vector<float> a(size_t(2 * n));
    ppo.act(st, a.data(), 17);
    const Matrix o = obs_matrix(st);
    const Matrix mean = forward_copy(ppo.actor(), o);
    const Matrix value = forward_copy(ppo.critic(), o);
    const RolloutBuffer& rb = ppo.rollout();
    int clipped = 0;
    for (int i = 0; i < n; ++i) {
      const float a0 = a[size_t(2 * i)], a1 = a[size_t(2 * i + 1)];
      EXPECT_GE(a0, 0.0f);
      EXPECT_LE(a0, 1.0f);
      EXPECT_GE(a1, -1.0f);
      EXPECT_LE(a1, 1.0f);
      clipped += a0 == 0.0f || a0 == 1.0f || a1 == -1.0f || a1 == 1.0f;
      EXPECT_EQ(rb.act(0, i), a0);
      EXPECT_EQ(rb.act(1, i), a1);
      EXPECT_EQ(rb.obs.col(i), o.col(i));
      EXPECT_NEAR(rb.logp[size_t(i)], gauss_logp(a0, a1, mean(0, i), mean(1, i), sig[0], sig[1]),
                  1e-4 * (1 + std::fabs(rb.logp[size_t(i)])))
          << i;
      EXPECT_NEAR(rb.value[size_t(i)], value(0, i), 1e-6);
    }
    EXPECT_GT(clipped, n / 4) << "scenario should clip many actions";
    // The same step gives the same actions, another step others.
    std::vector<float> b(a.size()), c(a.size());
    ppo.act(st, b.data(), 17);
    EXPECT_EQ(a, b);
    ppo.act(st, c.data(), 18);
    EXPECT_NE(a, c);
  }
}

TEST(PpoAct, NoiseIsStandardNormalScaledBySigma) {
  PpoSettings s = small_settings();
  s.var_init = 0.0025f;  // sigma 0.05: nothing is clipped for means inside (0.25, 0.75)
  const int n = 16, obs = 4;
  Ppo ppo(s, n, obs, 9);
  tst::Rng g(4);
  BatchState st = tst::random_obs_state(n, obs, g);
  const Matrix mean = forward_copy(ppo.actor(), obs_matrix(st));
  std::vector<float> a(size_t(2 * n));
  double sum[2] = {0, 0}, sq[2] = {0, 0}, cross = 0;
  int m = 0;
  for (int step = 0; step < 400; ++step) {
    ppo.act(st, a.data(), step);
    for (int i = 0; i < n; ++i) {
      const double z0 = (a[size_t(2 * i)] - mean(0, i)) / 0.05,
                   z1 = (a[size_t(2 * i + 1)] - mean(1, i)) / 0.05;
      sum[0] += z0, sum[1] += z1, sq[0] += z0 * z0, sq[1] += z1 * z1, cross += z0 * z1;
      ++m;
    }
  }
  for (int k = 0; k < 2; ++k) {
    EXPECT_NEAR(sum[k] / m, 0.0, 5.0 / std::sqrt(m)) << k;
    EXPECT_NEAR(sq[k] / m, 1.0, 5.0 * std::sqrt(2.0 / m)) << k;
  }
  EXPECT_NEAR(cross / m, 0.0, 5.0 / std::sqrt(m));
}

TEST(PpoAct, DeterministicIsTheClampedMean) {
  PpoSettings s = small_settings();
  const int n = 64, obs = 5;
  Ppo ppo(s, n, obs, 5);
  // Large weights push the tanh/sigmoid heads close to their limits; the clamp must keep them.
  for (float& p : ppo.actor().params) p *= 4.0f;
  tst::Rng g(5);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n));
  ppo.act_deterministic(st.obs.data(), n, a.data());
  const Matrix mean = forward_copy(ppo.actor(), obs_matrix(st));
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(a[size_t(2 * i)], std::clamp(mean(0, i), 0.0f, 1.0f)) << i;
    EXPECT_EQ(a[size_t(2 * i + 1)], std::clamp(mean(1, i), -1.0f, 1.0f)) << i;
  }
  // Any batch size, independent of the training n (Eigen's one-column product may round
  // differently from the batched one: equal to float precision, not bit for bit).
  std::vector<float> one(2);
  ppo.act_deterministic(st.obs.data() + 3 * obs, 1, one.data());
  EXPECT_NEAR(one[0], a[6], 1e-6);
  EXPECT_NEAR(one[1], a[7], 1e-6);
}

// ---- the losses' gradients
// -----------------------------------------------------------------------

TEST(PpoGradient, PolicyAndValueGradientsMatchFiniteDifferences) {
  PpoSettings s = small_settings();
  s.lr_actor = s.lr_critic = 1e-3f;
  s.clip = 0.2f;
  s.vf_coef = 0.5f;
  s.max_grad_norm = 0.0f;  // the gradient arrays stay unscaled after the step
  const int n = 3, obs = 4;
  Ppo ppo(s, n, obs, 77);  // batch 12
  tst::Rng g(8);
  // Ratios inside the clip range, above 1 + eps and below 1 - eps (each away from the kinks).
  fill_rollout(ppo, g, {1.0, 0.9, 1.35, 0.7, 1.1, 1.3, 0.65, 0.95});
  const Network actor0 = ppo.actor(), critic0 = ppo.critic();
  const std::vector<float> sig = ppo.sigma();
  const std::vector<int64_t> idx = all_of(ppo.rollout());
  const double L0 = surrogate(actor0, ppo.rollout(), idx, sig[0], sig[1], 0.2);
  const double V0 = value_loss(critic0, ppo.rollout(), idx);

  const UpdateStats u = ppo.gradient_step({});
  EXPECT_NEAR(u.policy_loss, L0, 1e-5 * (1 + std::fabs(L0)));
  EXPECT_NEAR(u.value_loss, V0, 1e-5 * (1 + V0));
  EXPECT_NEAR(u.entropy,
              2 * (0.5 + 0.5 * kLog2Pi) + std::log(double(sig[0])) + std::log(double(sig[1])),
              1e-5);
  EXPECT_NEAR(u.noise_scale, 0.5, 1e-6);  // sqrt(0.25)

  Network a = actor0;
  const double ea = max_fd_error(a.params, ppo.actor().grads, [&] {
    return surrogate(a, ppo.rollout(), idx, sig[0], sig[1], 0.2);
  });
  EXPECT_LT(ea, 2e-2) << "policy gradient";
  Network c = critic0;
  const double ec = max_fd_error(c.params, ppo.critic().grads,
                                 [&] { return 0.5 * value_loss(c, ppo.rollout(), idx); });
  EXPECT_LT(ec, 2e-2) << "value gradient (vf_coef 0.5)";
  std::cout << "[ fd       ] ppo policy worst rel. error " << ea << ", value " << ec << "\n";

  // A small step lowers both losses on the same batch.
  const double L1 = surrogate(ppo.actor(), ppo.rollout(), idx, sig[0], sig[1], 0.2);
  const double V1 = value_loss(ppo.critic(), ppo.rollout(), idx);
  EXPECT_LT(L1, L0);
  EXPECT_LT(V1, V0);
}

// A batch larger than Ppo::kTrainChunk runs through the networks in chunks: the gradient is
// still the whole batch's.
TEST(PpoGradient, ChunkedBatchGradientMatchesFiniteDifferences) {
  for (const bool learned : {false, true}) {
    SCOPED_TRACE(learned ? "learned std" : "fixed variance");
    PpoSettings s = small_settings();
    s.steps_per_env = 2701;  // 2701 samples: 5 chunks of 541 and a last one of 537
    s.vf_coef = 0.5f;
    s.learned_std = learned;
    s.log_std_init = -0.6f;
    s.lr_actor = 1e-3f;
    const int n = 1, obs = 4;
    Ppo ppo(s, n, obs, 81);
    ASSERT_GT(ppo.rollout().size(), 2 * Ppo::kTrainChunk);
    ASSERT_NE(ppo.rollout().size() % Ppo::kTrainChunk, 0);
    tst::Rng g(12);
    fill_rollout(ppo, g, {1.0, 0.9, 1.35, 0.7, 1.1, 1.3, 0.65, 0.95});
    const Network actor0 = ppo.actor(), critic0 = ppo.critic();
    const std::vector<float> sig = ppo.sigma();
    const std::vector<int64_t> idx = all_of(ppo.rollout());
    const double L0 = surrogate(actor0, ppo.rollout(), idx, sig[0], sig[1], s.clip);
    const double V0 = value_loss(critic0, ppo.rollout(), idx);
    const UpdateStats u = ppo.gradient_step({});
    EXPECT_NEAR(u.policy_loss, L0, 1e-5 * (1 + std::fabs(L0)));
    EXPECT_NEAR(u.value_loss, V0, 1e-5 * (1 + V0));
    Network a = actor0;
    EXPECT_LT(
        max_fd_error(a.params, ppo.actor().grads,
                     [&] { return surrogate(a, ppo.rollout(), idx, sig[0], sig[1], s.clip); }),
        2e-2)
        << "policy gradient";
    Network c = critic0;
    EXPECT_LT(max_fd_error(c.params, ppo.critic().grads,
                           [&] { return 0.5 * value_loss(c, ppo.rollout(), idx); }),
              2e-2)
        << "value gradient";
    if (learned) {
      // The log-std gradient is the whole batch's (finite differences on log sigma), and Adam's
      // first step moves each log sigma by lr against its sign.
      const double h = 1e-3;
      for (int k = 0; k < 2; ++k) {
        double sp[2] = {sig[0], sig[1]}, sm[2] = {sig[0], sig[1]};
        sp[k] *= std::exp(h), sm[k] *= std::exp(-h);
        const double d = (surrogate(actor0, ppo.rollout(), idx, sp[0], sp[1], s.clip) -
                          surrogate(actor0, ppo.rollout(), idx, sm[0], sm[1], s.clip)) /
                         (2 * h);
        ASSERT_GT(std::fabs(d), 1e-3) << k;
        EXPECT_NEAR(ppo.log_std_grad()[size_t(k)], d, 2e-2 * std::fabs(d)) << k;
        const double moved = std::log(double(ppo.sigma()[size_t(k)])) - std::log(double(sig[k]));
        EXPECT_NEAR(moved, d > 0 ? -s.lr_actor : s.lr_actor, 1e-5) << k;
      }
    }
  }
}

TEST(PpoGradient, ClippedSamplesGiveNoGradient) {
  PpoSettings s = small_settings();
  const int n = 2, obs = 3;
  Ppo ppo(s, n, obs, 78);
  tst::Rng g(9);
  fill_rollout(ppo, g, {1.5});
  RolloutBuffer& rb = ppo.rollout();
  for (float& A : rb.advantage) A = std::fabs(A);  // r > 1 + eps and A > 0: clipped branch
  ppo.gradient_step({});
  for (float x : ppo.actor().grads) EXPECT_EQ(x, 0.0f);
  // r < 1 - eps with A > 0 is the unclipped branch (min picks r A): gradient flows.
  fill_rollout(ppo, g, {0.5});
  for (float& A : rb.advantage) A = std::fabs(A);
  ppo.gradient_step({});
  double norm = 0;
  for (float x : ppo.actor().grads) norm += double(x) * x;
  EXPECT_GT(norm, 0.0);
}

TEST(PpoGradient, MinibatchUsesOnlyItsSamples) {
  PpoSettings s = small_settings();
  const int n = 3, obs = 4;
  Ppo ppo(s, n, obs, 79);
  tst::Rng g(10);
  fill_rollout(ppo, g, {1.0, 1.1, 0.9});
  const std::vector<int64_t> idx = {7, 2, 2, 11};
  const std::vector<float> sig = ppo.sigma();
  const Network actor0 = ppo.actor(), critic0 = ppo.critic();
  const double L0 = surrogate(actor0, ppo.rollout(), idx, sig[0], sig[1], s.clip);
  const UpdateStats u = ppo.gradient_step(idx);
  EXPECT_NEAR(u.policy_loss, L0, 1e-5 * (1 + std::fabs(L0)));
  EXPECT_NEAR(u.value_loss, value_loss(critic0, ppo.rollout(), idx), 1e-5);
  Network a = actor0;
  EXPECT_LT(max_fd_error(a.params, ppo.actor().grads,
                         [&] { return surrogate(a, ppo.rollout(), idx, sig[0], sig[1], s.clip); }),
            2e-2);
}

TEST(PpoGradient, LearnedStdStepsAgainstTheLossGradient) {
  for (float ent : {0.0f, 5.0f}) {
    SCOPED_TRACE(ent);
    PpoSettings s = small_settings();
    s.learned_std = true;
    s.log_std_init = -0.5f;
    s.ent_coef = ent;
    s.lr_actor = 0.01f;
    const int n = 3, obs = 4;
    Ppo ppo(s, n, obs, 80);
    tst::Rng g(11);
    fill_rollout(ppo, g, {1.0, 1.05, 0.95});
    const Network actor0 = ppo.actor();
    const std::vector<int64_t> idx = all_of(ppo.rollout());
    // d/d(log sigma_k) of L - ent * H, by central differences on log sigma.
    double grad[2];
    for (int k = 0; k < 2; ++k) {
      auto loss = [&](double d) {
        double ls[2] = {-0.5, -0.5};
        ls[k] += d;
        const double H = 2 * (0.5 + 0.5 * kLog2Pi) + ls[0] + ls[1];
        return surrogate(actor0, ppo.rollout(), idx, std::exp(ls[0]), std::exp(ls[1]), s.clip) -
               ent * H;
      };
      grad[k] = (loss(1e-4) - loss(-1e-4)) / 2e-4;
      ASSERT_GT(std::fabs(grad[k]), 1e-3) << "scenario: gradient too small to show a sign";
    }
    ppo.gradient_step({});
    const std::vector<float> sig = ppo.sigma();
    for (int k = 0; k < 2; ++k) {
      // Adam's first step is lr * sign(g).
      const double want = std::exp(-0.5 - 0.01 * (grad[k] > 0 ? 1 : -1));
      EXPECT_NEAR(sig[size_t(k)], want, 1e-5) << "dimension " << k << ", dL/dlogstd " << grad[k];
    }
  }
}

// ---- update(), observe()
// --------------------------------------------------------------------------

TEST(PpoUpdate, AdvantagesNormalisedWithTheUnbiasedStd) {
  PpoSettings s = small_settings();
  s.lambda = 0.95f;
  const int n = 4, obs = 3;
  Ppo ppo(s, n, obs, 81);
  tst::Rng g(12);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n));
  for (int t = 0; t < s.steps_per_env; ++t) {
    ppo.act(st, a.data(), t);
    for (int i = 0; i < n; ++i) st.reward[i] = float(g.u(-1, 3));
    ppo.observe(st, (t + 1) * n);
  }
  ASSERT_TRUE(ppo.update_due());
  EXPECT_FALSE(ppo.at_boundary());
  ppo.update();
  const std::vector<float>& A = ppo.rollout().advantage;
  double m = 0, v = 0;
  for (float x : A) m += x;
  m /= double(A.size());
  for (float x : A) v += (x - m) * (x - m);
  v /= double(A.size() - 1);
  EXPECT_NEAR(m, 0.0, 1e-6);
  EXPECT_NEAR(v, 1.0, 1e-5);
  EXPECT_TRUE(ppo.at_boundary());
  EXPECT_FALSE(ppo.update_due());
  EXPECT_EQ(ppo.updates(), 1);
}

TEST(PpoObserve, StoresRewardsEndsAndBootstrapValues) {
  PpoSettings s = small_settings();
  s.bootstrap = true;
  const int n = 3, obs = 4;
  Ppo ppo(s, n, obs, 82);
  tst::Rng g(13);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n));
  for (int t = 0; t < s.steps_per_env; ++t) {
    ppo.act(st, a.data(), t);
    for (float& x : st.obs) x = float(g.u(-1, 1));
    for (float& x : st.final_obs) x = float(g.u(-1, 1));
    for (int i = 0; i < n; ++i) {
      st.reward[i] = float(10 * t + i);
      st.terminated[i] = t == 1 && i == 0;
      st.truncated[i] = (t == 1 && i == 0) || (t == 2 && i == 2);  // 0: both flags at once
    }
    ppo.observe(st, (t + 1) * n);
    const RolloutBuffer& rb = ppo.rollout();
    if (t == 2) {  // V(final_obs) of the truncated instance 2
      Matrix fo = ConstMatrixMap(st.final_obs.data() + 2 * obs, obs, 1);
      EXPECT_NEAR(rb.final_value[size_t(2 * n + 2)], forward_copy(ppo.critic(), fo)(0, 0), 1e-6);
    }
  }
  const RolloutBuffer& rb = ppo.rollout();
  for (int t = 0; t < s.steps_per_env; ++t)
    for (int i = 0; i < n; ++i) EXPECT_EQ(rb.reward[size_t(t * n + i)], float(10 * t + i));
  EXPECT_EQ(rb.terminated[size_t(1 * n + 0)], 1);
  EXPECT_EQ(rb.truncated[size_t(1 * n + 0)], 0) << "a termination is not also a truncation";
  EXPECT_EQ(rb.truncated[size_t(2 * n + 2)], 1);
  // last_value: V of the observation after the last step.
  const Matrix v = forward_copy(ppo.critic(), obs_matrix(st));
  for (int i = 0; i < n; ++i) EXPECT_NEAR(rb.last_value[size_t(i)], v(0, i), 1e-6);
  EXPECT_TRUE(ppo.update_due());
}

TEST(PpoVariance, DecayRule) {
  PpoSettings s = small_settings();
  s.steps_per_env = 64;
  s.learned_std = false;
  s.var_init = 0.8f;
  s.var_decay = 0.5f;
  s.var_min = 0.1f;
  s.var_decay_after = 100;
  const int n = 2, obs = 3;
  Ppo ppo(s, n, obs, 83);
  tst::Rng g(14);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n));
  int64_t step = 0;
  auto observe = [&](int64_t env_steps, bool end0, bool end1, bool trunc = false) {
    ppo.act(st, a.data(), step++);
    st.terminated[0] = end0 && !trunc;
    st.truncated[0] = end0 && trunc;
    st.terminated[1] = end1;
    st.truncated[1] = 0;
    ppo.observe(st, env_steps);
    return double(ppo.sigma()[0]) * ppo.sigma()[0];
  };
  EXPECT_NEAR(observe(50, true, false), 0.8, 1e-7) << "no decay before var_decay_after";
  EXPECT_NEAR(observe(90, true, true, true), 0.8, 1e-7);
  EXPECT_NEAR(observe(150, false, false), 0.8, 1e-7) << "no decay without a segment end";
  EXPECT_NEAR(observe(152, true, false), 0.4, 1e-7) << "one decay per segment end";
  EXPECT_NEAR(observe(154, false, false, true), 0.4, 1e-7);
  EXPECT_NEAR(observe(156, true, false, true), 0.2, 1e-7) << "a timeout is a segment end";
  EXPECT_NEAR(observe(158, true, true), 0.05, 1e-7) << "0.2 -> 0.1 (still >= var_min) -> 0.05";
  EXPECT_NEAR(observe(160, true, true), 0.05, 1e-7) << "below var_min: no more decay";
  EXPECT_NEAR(ppo.sigma()[1], std::sqrt(0.05), 1e-7);

  {
    // NAV-early: once every var_decay_every env steps, segment ends or not (n = 2 per step).
    PpoSettings e = s;
    e.var_decay_every = 50;
    Ppo every(e, n, obs, 83);
    int64_t t = 0;
    auto var_after = [&](int64_t env_steps, bool end) {
      every.act(st, a.data(), t++);
      st.terminated[0] = st.terminated[1] = end;
      st.truncated[0] = st.truncated[1] = 0;
      every.observe(st, env_steps);
      return double(every.sigma()[0]) * every.sigma()[0];
    };
    EXPECT_NEAR(var_after(100, true), 0.8, 1e-7) << "not after 100 steps: only past them";
    EXPECT_NEAR(var_after(102, true), 0.8, 1e-7) << "a segment end does not decay it";
    EXPECT_NEAR(var_after(150, false), 0.4, 1e-7) << "steps 149, 150 cross 150";
    EXPECT_NEAR(var_after(152, false), 0.4, 1e-7);
    EXPECT_NEAR(var_after(201, false), 0.2, 1e-7) << "steps 200, 201 cross 200";
    EXPECT_NEAR(var_after(203, false), 0.2, 1e-7);
    // More env steps per batch step than var_decay_every: one decay per multiple crossed.
    e.var_decay_every = 1;
    Ppo fast(e, n, obs, 83);
    fast.act(st, a.data(), 0);
    fast.observe(st, 102);  // steps 101 and 102
    EXPECT_NEAR(double(fast.sigma()[0]) * fast.sigma()[0], 0.2, 1e-7);
  }

  PpoSettings l = s;  // a learned std does not decay
  l.learned_std = true;
  l.log_std_init = -0.3f;
  Ppo learned(l, n, obs, 83);
  learned.act(st, a.data(), 0);
  st.terminated[0] = st.terminated[1] = 1;
  learned.observe(st, 1000);
  EXPECT_NEAR(learned.sigma()[0], std::exp(-0.3), 1e-6);
}

// ---- checkpoints and determinism
// -------------------------------------------------------------------

TEST(PpoState, SaveLoadRoundTripAndRejectsMidRollout) {
  PpoSettings s = small_settings();
  s.learned_std = true;
  s.minibatches = 2;
  s.epochs = 2;
  const int n = 4, obs = 5;
  Ppo a(s, n, obs, 84);
  drive(a, n, obs, 2, 1);
  TensorFile f;
  a.save(f);
  {  // another seed's agent takes the weights too
    Ppo other(s, n, obs, 999);
    other.load(f);
    EXPECT_EQ(other.actor().params, a.actor().params);
  }
  Ppo b(s, n, obs, 84);  // still at its initial weights (the seed keys the noise streams)
  EXPECT_NE(b.actor().params, a.actor().params);
  b.load(f);
  EXPECT_EQ(b.actor().params, a.actor().params);
  EXPECT_EQ(b.critic().params, a.critic().params);
  EXPECT_EQ(b.sigma(), a.sigma());
  EXPECT_EQ(b.updates(), 2);
  // Both continue identically (optimiser moments and counters restored).
  drive(a, n, obs, 3, 2);
  drive(b, n, obs, 3, 2);
  EXPECT_EQ(b.actor().params, a.actor().params);
  EXPECT_EQ(b.critic().params, a.critic().params);
  EXPECT_EQ(b.sigma(), a.sigma());

  // Mid-rollout state is refused.
  tst::Rng g(15);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> act(size_t(2 * n));
  a.act(st, act.data(), 0);
  a.observe(st, 1);
  EXPECT_FALSE(a.at_boundary());
  TensorFile mid;
  a.save(mid);
  Ppo c(s, n, obs, 84);
  EXPECT_THROW(c.load(mid), CheckpointError);
  // A checkpoint of another architecture is refused.
  PpoSettings wide = s;
  wide.hidden = "9";
  Ppo w(wide, n, obs, 84);
  EXPECT_THROW(w.load(f), CheckpointError);
}

TEST(PpoDeterminism, SameSeedSameWeightsAfterTwoUpdates) {
  PpoSettings s = small_settings();
  s.minibatches = 2;
  s.epochs = 3;
  s.steps_per_env = 8;
  s.lambda = 0.95f;
  const int n = 4, obs = 5;
  Ppo a(s, n, obs, 123), b(s, n, obs, 123), c(s, n, obs, 124);
  drive(a, n, obs, 2, 7);
  drive(b, n, obs, 2, 7);
  drive(c, n, obs, 2, 7);
  EXPECT_EQ(a.actor().params, b.actor().params);
  EXPECT_EQ(a.critic().params, b.critic().params);
  EXPECT_NE(a.actor().params, c.actor().params);
  Ppo d(s, n, obs, 123);
  EXPECT_NE(a.actor().params, d.actor().params) << "two updates must move the weights";
}
