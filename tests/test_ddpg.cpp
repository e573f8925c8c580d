// learners/ddpg.hpp: one gradient step against the critic and actor losses computed here
// (finite differences of the TD loss and of -Q(s, mu(s)) through the updated critic), the TD
// loss going down, the soft target update in closed form, uniform replay sampling, what
// observe() stores, exploration noise, the update schedule (per episode end, every k env steps,
// learning_starts), noise decay, and checkpoint round trips.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/batch_state.hpp"
#include "learners/ddpg.hpp"
#include "learners/safetensors.hpp"
#include "learners/state_io.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

DdpgSettings small_settings() {
  DdpgSettings s;
  s.actor_hidden = "8";
  s.critic_hidden = "8,8";
  s.batch = 4;
  s.buffer = 16;
  s.gamma = 0.9f;
  s.tau = 0.1f;
  s.lr_actor = 1e-3f;
  s.lr_critic = 1e-3f;
  s.noise_sigma = 0.0f;
  s.update_every = 0;
  s.updates_per_round = 1;
  s.learning_starts = 0;
  return s;
}

std::vector<float> rand_vec(tst::Rng& g, int n, double lo, double hi) {
  std::vector<float> v(static_cast<size_t>(n));
  for (float& x : v) x = float(g.u(lo, hi));
  return v;
}

// Signs of every ReLU input of the last forward in ws (to skip differences across a kink).
void kinks(const Network& net, const Workspace& ws, std::vector<uint8_t>& out) {
  for (const Op& op : net.ops())
    if (op.kind == Op::Kind::kActivation &&
        (op.act == Activation::kRelu || op.act == Activation::kLeakyRelu)) {
      const Matrix& x = ws.value(op.in0);
      for (Eigen::Index i = 0; i < x.size(); ++i) out.push_back(x.data()[i] > 0.0f);
    }
}

double q_of(const Network& critic, const std::vector<float>& s, const float* a,
            std::vector<uint8_t>* sig = nullptr) {
  Workspace ws;
  const ConstMatrixMap in[2] = {ConstMatrixMap(s.data(), Eigen::Index(s.size()), 1),
                                ConstMatrixMap(a, 2, 1)};
  const double q = critic.forward(ws, in)(0, 0);
  if (sig) kinks(critic, ws, *sig);
  return q;
}

std::vector<float> mu_of(const Network& actor, const std::vector<float>& s,
                         std::vector<uint8_t>* sig = nullptr) {
  Workspace ws;
  const ConstMatrixMap in(s.data(), Eigen::Index(s.size()), 1);
  const Matrix& m = actor.forward(ws, &in);
  if (sig) kinks(actor, ws, *sig);
  return {m(0, 0), m(1, 0)};
}

struct Fd {
  double worst = 0;
  int checked = 0, skipped = 0;
};

// Central differences of loss(sig) over params, skipping kink crossings.
template <class Loss>
Fd fd_check(std::vector<float>& params, const std::vector<float>& grads, Loss loss) {
  Fd r;
  for (size_t p = 0; p < params.size(); ++p) {
    const float x0 = params[p];
    std::vector<uint8_t> k0, kp, km;
    loss(&k0);
    params[p] = float(double(x0) + 1e-3);
    const double xp = params[p];
    const double lp = loss(&kp);
    params[p] = float(double(x0) - 1e-3);
    const double xm = params[p];
    const double lm = loss(&km);
    params[p] = x0;
    if (kp != k0 || km != k0) {
      ++r.skipped;
      continue;
    }
    const double num = (lp - lm) / (xp - xm);
    ++r.checked;
    r.worst = std::max(r.worst, std::fabs(double(grads[p]) - num) / std::max(1e-2, std::fabs(num)));
  }
  return r;
}

// Row-major tensor of a network layer from a checkpoint, back to the network's column-major
// flat order.
std::vector<float> flat_from(const TensorFile& f, const std::string& prefix, const Network& like) {
  std::vector<float> out(like.params.size());
  for (const auto& tv : like.tensors()) {
    const NamedTensor& t = f.at(prefix + "." + tv.name);
    for (int r = 0; r < tv.rows; ++r)
      for (int c = 0; c < tv.cols; ++c)
        out[size_t(tv.offset + int64_t(c) * tv.rows + r)] = t.data[size_t(r) * tv.cols + c];
  }
  return out;
}

}  // namespace

// ---- one gradient step
// -----------------------------------------------------------------------------

TEST(DdpgGradient, CriticAndActorGradientsOfOneStep) {
  for (bool done : {false, true}) {
    SCOPED_TRACE(done ? "done" : "not done");
    DdpgSettings s = small_settings();
    const int obs = 4;
    Ddpg d(s, 1, obs, 31);
    tst::Rng g(31);
    const std::vector<float> st = rand_vec(g, obs, -1, 1), s2 = rand_vec(g, obs, -1, 1);
    const float a[2] = {0.3f, -0.6f};
    const float r = 1.5f;
    d.replay().push(st.data(), a, r, s2.data(), done);  // one transition: the minibatch is known
    const Network A0 = d.actor(), C0 = d.critic();      // the targets start as copies
    const std::vector<float> a2 = mu_of(A0, s2);
    const double y = r + (done ? 0.0 : 0.9 * q_of(C0, s2, a2.data()));
    const double q0 = q_of(C0, st, a);
    const UpdateStats u = d.gradient_step();
    EXPECT_NEAR(u.value_loss, (q0 - y) * (q0 - y), 1e-5 * (1 + (q0 - y) * (q0 - y)));

    Network c = C0;  // d/dtheta of (Q_theta(s, a) - y)^2
    const Fd fc = fd_check(c.params, d.critic().grads, [&](std::vector<uint8_t>* k) {
      const double e = q_of(c, st, a, k) - y;
      return e * e;
    });
    EXPECT_GE(fc.checked, int(c.params.size()) * 8 / 10);
    EXPECT_LT(fc.worst, 2e-2) << "critic gradient";

    // The TD loss on this transition went down.
    const double q1 = q_of(d.critic(), st, a);
    EXPECT_LT(std::fabs(q1 - y), std::fabs(q0 - y));

    // Actor: d/dphi of -Q_{theta'}(s, mu_phi(s)) through the critic after its step.
    const Network C1 = d.critic();
    EXPECT_NEAR(u.policy_loss, -q_of(C1, st, mu_of(A0, st).data()), 1e-5);
    Network act = A0;
    const Fd fa = fd_check(act.params, d.actor().grads, [&](std::vector<uint8_t>* k) {
      const std::vector<float> m = mu_of(act, st, k);
      return -q_of(C1, st, m.data(), k);
    });
    EXPECT_GE(fa.checked, int(act.params.size()) * 8 / 10);
    EXPECT_LT(fa.worst, 2e-2) << "actor gradient";
    // The step raised Q(s, mu(s)) under the updated critic.
    EXPECT_GT(q_of(C1, st, mu_of(d.actor(), st).data()), q_of(C1, st, mu_of(A0, st).data()));
    std::cout << "[ fd       ] ddpg critic worst " << fc.worst << " (" << fc.skipped
              << " kinks), actor worst " << fa.worst << " (" << fa.skipped << " kinks)\n";

    // Targets moved by exactly tau: t = (1 - tau) t + tau * online, from the initial copies.
    TensorFile f;
    d.save(f);
    const std::vector<float> ct = flat_from(f, "critic_target", C0);
    const std::vector<float> at = flat_from(f, "actor_target", A0);
    const float keep = 1.0f - s.tau;
    for (size_t i = 0; i < ct.size(); ++i)
      ASSERT_EQ(ct[i], keep * C0.params[i] + s.tau * C1.params[i]) << "critic target " << i;
    for (size_t i = 0; i < at.size(); ++i)
      ASSERT_EQ(at[i], keep * A0.params[i] + s.tau * d.actor().params[i]) << "actor target " << i;
    EXPECT_EQ(flat_from(f, "critic", C0), d.critic().params);
  }
}

TEST(DdpgGradient, TdRegressionLossGoesDown) {
  DdpgSettings s = small_settings();
  s.batch = 32;
  s.lr_critic = 3e-3f;
  const int obs = 3;
  Ddpg d(s, 1, obs, 32);
  tst::Rng g(32);
  std::vector<std::vector<float>> S, A;
  std::vector<float> R;
  for (int k = 0; k < 5; ++k) {  // done = 1: y = r, a fixed regression target
    S.push_back(rand_vec(g, obs, -1, 1));
    A.push_back({float(g.u(0, 1)), float(g.u(-1, 1))});
    R.push_back(float(g.u(-2, 2)));
    d.replay().push(S.back().data(), A.back().data(), R.back(), S.back().data(), true);
  }
  auto loss = [&] {
    double l = 0;
    for (int k = 0; k < 5; ++k) {
      const double e = q_of(d.critic(), S[size_t(k)], A[size_t(k)].data()) - R[size_t(k)];
      l += e * e;
    }
    return l / 5;
  };
  const double l0 = loss();
  for (int k = 0; k < 50; ++k) d.gradient_step();
  const double l1 = loss();
  std::cout << "[ ddpg     ] TD regression loss " << l0 << " -> " << l1 << " in 50 steps\n";
  EXPECT_LT(l1, 0.7 * l0);
}

TEST(DdpgReplay, UniformSamplingCoversTheFilledPart) {
  DdpgSettings s = small_settings();
  s.batch = 1;
  s.lr_actor = s.lr_critic = 0.0f;  // the networks stay put: Q(s, a) is one constant
  s.buffer = 16;
  const int obs = 3, K = 8;
  Ddpg d(s, 1, obs, 33);
  const std::vector<float> st = {0.1f, -0.2f, 0.3f};
  const float a[2] = {0.5f, 0.0f};
  for (int k = 0; k < K; ++k)  // transitions differ only in their reward 10 (k + 1)
    d.replay().push(st.data(), a, 10.0f * float(k + 1), st.data(), true);
  const double q = q_of(d.critic(), st, a);
  ASSERT_LT(std::fabs(q), 5.0);
  const int draws = tst::scaled(4000, 1600);
  std::vector<int> count(size_t(K), 0);
  for (int j = 0; j < draws; ++j) {
    const UpdateStats u = d.gradient_step();  // loss (q - r_k)^2 names the transition drawn
    const int k = int(std::lround((q + std::sqrt(u.value_loss)) / 10.0)) - 1;
    ASSERT_GE(k, 0) << "sampled outside the filled part of the buffer";
    ASSERT_LT(k, K) << "sampled outside the filled part of the buffer";
    ++count[size_t(k)];
  }
  double chi2 = 0;
  const double e = double(draws) / K;
  for (int c : count) chi2 += (c - e) * (c - e) / e;
  // chi-square with 7 degrees of freedom: P(chi2 > 24.3) = 0.001.
  EXPECT_LT(chi2, 24.3) << "counts far from uniform";
  for (int c : count) EXPECT_GT(c, 0);
}

TEST(DdpgReplay, SamplesAfterWrapAroundStayInTheRing) {
  DdpgSettings s = small_settings();
  s.batch = 1;
  s.lr_actor = s.lr_critic = 0.0f;
  s.buffer = 4;
  const int obs = 2;
  Ddpg d(s, 1, obs, 34);
  const std::vector<float> st = {0.4f, 0.1f};
  const float a[2] = {0.2f, 0.2f};
  for (int k = 0; k < 6; ++k) d.replay().push(st.data(), a, 10.0f * float(k + 1), st.data(), true);
  EXPECT_EQ(d.replay().size(), 4);
  const double q = q_of(d.critic(), st, a);
  std::vector<int> seen(6, 0);
  for (int j = 0; j < 400; ++j) {
    const int k = int(std::lround((q + std::sqrt(d.gradient_step().value_loss)) / 10.0)) - 1;
    ASSERT_GE(k, 2) << "an overwritten transition was drawn";
    ASSERT_LT(k, 6);
    ++seen[size_t(k)];
  }
  for (int k = 2; k < 6; ++k) EXPECT_GT(seen[size_t(k)], 50) << k;
}

// ---- observe(), act()
// ------------------------------------------------------------------------------

TEST(DdpgObserve, StoresTransitionsWithFinalObsAndTerminationAsDone) {
  DdpgSettings s = small_settings();
  s.noise_sigma = 0.2f;
  const int n = 4, obs = 3;
  Ddpg d(s, n, obs, 35);
  tst::Rng g(35);
  BatchState st = tst::random_obs_state(n, obs, g);
  const BatchState before = st;
  std::vector<float> a(size_t(2 * n));
  d.act(st, a.data(), 0);
  for (float& x : st.obs) x = float(g.u(-1, 1));
  for (float& x : st.final_obs) x = float(g.u(-1, 1));
  const int outcome[4] = {0, 1, 2, 3};  // none, arrival, collision, timeout
  for (int i = 0; i < n; ++i) {
    st.outcome[i] = uint8_t(outcome[i]);
    st.terminated[i] = outcome[i] == 1 || outcome[i] == 2;
    st.truncated[i] = outcome[i] == 3;
    st.reward[i] = 0.5f * float(i) - 1.0f;
  }
  d.observe(st, n);
  const ReplayBuffer& rb = d.replay();
  ASSERT_EQ(rb.size(), n);
  for (int i = 0; i < n; ++i) {
    SCOPED_TRACE(i);
    const bool ended = outcome[i] != 0;
    for (int k = 0; k < obs; ++k) {
      EXPECT_EQ(rb.obs[size_t(i * obs + k)], before.obs[size_t(i * obs + k)]);
      EXPECT_EQ(rb.next_obs[size_t(i * obs + k)],
                ended ? st.final_obs[size_t(i * obs + k)] : st.obs[size_t(i * obs + k)]);
    }
    EXPECT_EQ(rb.act[size_t(2 * i)], a[size_t(2 * i)]);
    EXPECT_EQ(rb.act[size_t(2 * i + 1)], a[size_t(2 * i + 1)]);
    EXPECT_EQ(rb.rew[size_t(i)], 0.5f * float(i) - 1.0f);
    EXPECT_EQ(rb.done[size_t(i)], (outcome[i] == 1 || outcome[i] == 2) ? 1.0f : 0.0f)
        << "timeouts bootstrap (done = 0), terminations do not";
  }
}

TEST(DdpgAct, ZeroSigmaIsDeterministicNoiseOtherwise) {
  for (const char* noise : {"gaussian", "ou"}) {
    SCOPED_TRACE(noise);
    DdpgSettings s = small_settings();
    s.noise = noise;
    s.noise_sigma = 0.0f;
    const int n = 32, obs = 5;
    Ddpg d(s, n, obs, 36);
    tst::Rng g(36);
    BatchState st = tst::random_obs_state(n, obs, g);
    std::vector<float> a(size_t(2 * n)), det(size_t(2 * n));
    d.act(st, a.data(), 3);
    d.act_deterministic(st.obs.data(), n, det.data());
    EXPECT_EQ(a, det);
    // Deterministic = the actor's heads (sigmoid, tanh), within bounds.
    Workspace ws;
    ConstMatrixMap o(st.obs.data(), obs, n);
    const Matrix& m = d.actor().forward(ws, &o);
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(det[size_t(2 * i)], std::clamp(m(0, i), 0.0f, 1.0f));
      EXPECT_EQ(det[size_t(2 * i + 1)], std::clamp(m(1, i), -1.0f, 1.0f));
    }
  }
  // Gaussian sigma 0.05: the noise is N(0, sigma^2) around the deterministic action.
  DdpgSettings s = small_settings();
  s.noise_sigma = 0.05f;
  const int n = 16, obs = 4;
  Ddpg d(s, n, obs, 37);
  tst::Rng g(37);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n)), det(size_t(2 * n));
  d.act_deterministic(st.obs.data(), n, det.data());
  double sq = 0, sum = 0;
  int m = 0;
  for (int step = 0; step < 300; ++step) {
    d.act(st, a.data(), step);
    for (size_t k = 0; k < a.size(); ++k) {
      ASSERT_GE(a[k], k % 2 == 0 ? 0.0f : -1.0f);
      ASSERT_LE(a[k], 1.0f);
      const double z = (a[k] - det[k]) / 0.05;
      sum += z, sq += z * z, ++m;
    }
  }
  EXPECT_NEAR(sum / m, 0.0, 5.0 / std::sqrt(m));
  EXPECT_NEAR(sq / m, 1.0, 5.0 * std::sqrt(2.0 / m));
}

TEST(DdpgAct, OuNoiseStateResetsAtEpisodeEnd) {
  DdpgSettings s = small_settings();
  s.noise = "ou";
  s.noise_sigma = 0.3f;
  s.ou_theta = 0.15f;
  const int n = 3, obs = 3;
  Ddpg d(s, n, obs, 38);
  tst::Rng g(38);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n)), det(size_t(2 * n));
  d.act_deterministic(st.obs.data(), n, det.data());
  d.act(st, a.data(), 0);
  TensorFile f0;
  d.save(f0);
  const std::vector<float> x1 = f0.at("ou_state").data;
  // First OU step from 0: x = sigma N, so the action is det + x (unclipped here).
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_NE(x1[k], 0.0f);
    const float lo = k % 2 == 0 ? 0.0f : -1.0f;
    EXPECT_EQ(a[k], std::clamp(det[k] + x1[k], lo, 1.0f)) << k;
  }
  st.outcome[1] = kCollision;
  st.terminated[1] = 1;
  d.observe(st, n);
  TensorFile f1;
  d.save(f1);
  const std::vector<float> x2 = f1.at("ou_state").data;
  EXPECT_EQ(x2[2], 0.0f);
  EXPECT_EQ(x2[3], 0.0f);
  EXPECT_EQ(x2[0], x1[0]);
  EXPECT_EQ(x2[5], x1[5]);
}

TEST(DdpgAct, RandomStepsAreUniformThenThePolicy) {
  DdpgSettings s = small_settings();
  s.random_steps = 40;
  const int n = 8, obs = 3;
  Ddpg d(s, n, obs, 39);
  tst::Rng g(39);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n)), det(size_t(2 * n));
  d.act_deterministic(st.obs.data(), n, det.data());
  double lo1 = 1, hi1 = -1;
  int64_t env_steps = 0;
  for (int step = 0; step < 5; ++step) {  // env steps 0, 8, ..., 32 < 40
    d.act(st, a.data(), step);
    EXPECT_NE(a, det);
    for (int i = 0; i < n; ++i) {
      EXPECT_GE(a[size_t(2 * i)], 0.0f);
      EXPECT_LT(a[size_t(2 * i)], 1.0f);
      lo1 = std::min(lo1, double(a[size_t(2 * i + 1)]));
      hi1 = std::max(hi1, double(a[size_t(2 * i + 1)]));
    }
    env_steps += n;
    d.observe(st, env_steps);
  }
  EXPECT_LT(lo1, -0.5);  // a1 spans [-1, 1]
  EXPECT_GT(hi1, 0.5);
  d.act(st, a.data(), 5);  // env steps 40: the policy (sigma 0)
  EXPECT_EQ(a, det);
}

// ---- the update schedule
// ----------------------------------------------------------------------------

TEST(DdpgSchedule, OneRoundPerCollisionOrTimeoutEpisodeEnd) {
  DdpgSettings s = small_settings();
  s.update_every = 0;
  s.updates_per_round = 3;
  const int n = 3, obs = 3;
  Ddpg d(s, n, obs, 40);
  tst::Rng g(40);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  EXPECT_EQ(tst::step_with(d, st, g, step, env, {0, 0, 0}), 0);
  EXPECT_EQ(tst::step_with(d, st, g, step, env, {1, 1, 0}), 0)
      << "an arrival is not an episode end";
  EXPECT_EQ(tst::step_with(d, st, g, step, env, {2, 0, 3}), 2);
  EXPECT_EQ(tst::step_with(d, st, g, step, env, {0, 3, 0}), 1);
  EXPECT_EQ(tst::step_with(d, st, g, step, env, {2, 2, 2}), 3);
  EXPECT_EQ(d.updates(), 6);
  TensorFile f;
  d.save(f);
  EXPECT_EQ(get_int(f, "ddpg.gradient_steps"), 6 * 3) << "updates_per_round steps per round";
  EXPECT_EQ(get_int(f, "ddpg.rounds"), 6);

  DdpgSettings z = s;  // updates_per_round = 0: never due
  z.updates_per_round = 0;
  Ddpg none(z, n, obs, 40);
  EXPECT_EQ(tst::step_with(none, st, g, step, env, {2, 2, 2}), 0);
}

TEST(DdpgSchedule, EveryKEnvSteps) {
  DdpgSettings s = small_settings();
  s.update_every = 6;
  const int n = 4, obs = 3;
  Ddpg d(s, n, obs, 41);
  tst::Rng g(41);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  int total = 0;
  for (int t = 1; t <= 12; ++t) {
    // Episode ends do not add rounds in this mode.
    const int got = tst::step_with(d, st, g, step, env,
                                   t % 3 == 0 ? std::vector<int>{2, 3, 2, 3} : std::vector<int>{});
    total += got;
    EXPECT_EQ(got, (4 * t) / 6 - (4 * (t - 1)) / 6) << "after " << 4 * t << " env steps";
    EXPECT_EQ(total, (4 * t) / 6);
  }
  EXPECT_EQ(d.updates(), 8);
  // update_every smaller than one batched step: several rounds per step.
  DdpgSettings s2 = s;
  s2.update_every = 1;
  Ddpg e(s2, n, obs, 41);
  EXPECT_EQ(tst::step_with(e, st, g, step, env, {}), 4);
}

TEST(DdpgSchedule, LearningStartsIsRespected) {
  for (int every : {0, 2}) {
    SCOPED_TRACE(every);
    DdpgSettings s = small_settings();
    s.update_every = every;
    s.learning_starts = 10;
    s.buffer = 64;
    const int n = 3, obs = 3;
    Ddpg d(s, n, obs, 42);
    tst::Rng g(42);
    BatchState st = tst::random_obs_state(n, obs, g);
    int64_t step = 0, env = 0;
    for (int t = 0; t < 3; ++t)  // 3, 6, 9 transitions stored: < 10
      EXPECT_EQ(tst::step_with(d, st, g, step, env, {2, 3, 2}), 0) << d.replay().size();
    EXPECT_EQ(d.updates(), 0);
    const int got = tst::step_with(d, st, g, step, env, {2, 0, 0});  // 12 stored
    EXPECT_GE(got, 1);
    if (every == 0) {
      EXPECT_EQ(got, 1) << "only this step's episode end counts";
    }
  }
}

TEST(DdpgSchedule, NoiseDecaysPerRoundToItsFloor) {
  DdpgSettings s = small_settings();
  s.noise_sigma = 1.0f;
  s.noise_decay = 0.5f;
  s.noise_min = 0.2f;
  s.update_every = 1;
  const int n = 1, obs = 3;
  Ddpg d(s, n, obs, 43);
  tst::Rng g(43);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  const float want[] = {0.5f, 0.25f, 0.2f, 0.2f};
  for (float w : want) {
    EXPECT_EQ(tst::step_with(d, st, g, step, env, {}), 1);
    EXPECT_FLOAT_EQ(d.noise_sigma(), w);
  }
}

// ---- checkpoints
// ------------------------------------------------------------------------------------

TEST(DdpgState, SaveLoadRoundTripContinuesIdentically) {
  DdpgSettings s = small_settings();
  s.noise = "ou";
  s.noise_sigma = 0.3f;
  s.update_every = 4;
  s.updates_per_round = 2;
  s.buffer = 8;  // wraps during the run
  const int n = 2, obs = 3;
  Ddpg a(s, n, obs, 44);
  tst::Rng g(44);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  for (int t = 0; t < 7; ++t) tst::step_with(a, st, g, step, env, {t == 3 ? 2 : 0, 0});
  ASSERT_EQ(a.replay().size(), 8);
  ASSERT_NE(a.replay().next(), 0);
  TensorFile f;
  a.save(f);
  Ddpg b(s, n, obs, 44);
  b.load(f);
  EXPECT_EQ(b.actor().params, a.actor().params);
  EXPECT_EQ(b.critic().params, a.critic().params);
  EXPECT_EQ(b.replay().obs, a.replay().obs);
  EXPECT_EQ(b.replay().next(), a.replay().next());
  EXPECT_EQ(b.noise_sigma(), a.noise_sigma());
  EXPECT_EQ(b.updates(), a.updates());
  // Continue both with the same inputs: identical.
  BatchState sa = st, sb = st;
  tst::Rng ga(45), gb(45);
  int64_t stepa = step, stepb = step, enva = env, envb = env;
  for (int t = 0; t < 6; ++t) {
    tst::step_with(a, sa, ga, stepa, enva, {0, t == 2 ? 3 : 0});
    tst::step_with(b, sb, gb, stepb, envb, {0, t == 2 ? 3 : 0});
  }
  EXPECT_EQ(b.actor().params, a.actor().params);
  EXPECT_EQ(b.critic().params, a.critic().params);
  TensorFile fa, fb;
  a.save(fa);
  b.save(fb);
  EXPECT_EQ(flat_from(fa, "critic_target", a.critic()), flat_from(fb, "critic_target", b.critic()));
  EXPECT_EQ(fa.metadata, fb.metadata);

  DdpgSettings small = s;  // a replay that does not fit is refused
  small.buffer = 4;
  Ddpg c(small, n, obs, 44);
  EXPECT_THROW(c.load(f), CheckpointError);
}
