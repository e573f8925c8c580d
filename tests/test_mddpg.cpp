// learners/mddpg.hpp: DDPG is MDDPG with one actor and one ring under DDPG's tensor names;
// instances are split among the actors in contiguous groups; each transition is filed in the
// ring of its actor and of its step's outcome; minibatches draw the rings in the configured
// proportions (a statistical test with a fixed seed) and fall back to the non-empty rings;
// the critic loss is the mean over the actors' equal shares (eq. 11); checkpoints round-trip.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "core/batch_state.hpp"
#include "learners/ddpg.hpp"
#include "learners/mddpg.hpp"
#include "learners/state_io.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

DdpgSettings small_ddpg() {
  DdpgSettings s;
  s.actor_hidden = "8";
  s.critic_hidden = "8,8";
  s.batch = 8;
  s.buffer = 64;
  s.gamma = 0.9f;
  s.tau = 0.1f;
  s.lr_actor = 1e-3f;
  s.lr_critic = 1e-3f;
  s.noise_sigma = 0.1f;
  s.update_every = 4;
  s.updates_per_round = 2;
  s.learning_starts = 0;
  return s;
}

MddpgSettings one_actor_one_ring() {
  MddpgSettings m;
  m.actors = 1;
  m.replay = "single";
  return m;
}

std::vector<int> outcomes_at(int t, int n) {
  std::vector<int> o(size_t(n), 0);
  for (int i = 0; i < n; ++i)
    if ((t * 7 + i * 3) % 11 == 0) o[size_t(i)] = 1 + (t + i) % 4;
  return o;
}

}  // namespace

// DDPG is MDDPG with one actor and one ring (one implementation): the same steps give the same
// rounds and weights, and a DDPG checkpoint keeps DDPG's tensor names, in DDPG's order, each
// holding what MDDPG stores under its own name for the same role.
TEST(Mddpg, DdpgIsOneActorOneRingUnderDdpgNames) {
  const DdpgSettings d = small_ddpg();
  const int n = 4, obs = 5;
  Ddpg ref(d, n, obs, 77);
  Mddpg m(d, one_actor_one_ring(), n, obs, 77);
  ASSERT_EQ(ref.actor().params, m.actor(0).params) << "same initialisation";
  ASSERT_EQ(ref.critic().params, m.critic().params);
  tst::Rng g1(5), g2(5);
  BatchState s1 = tst::random_obs_state(n, obs, g1), s2 = tst::random_obs_state(n, obs, g2);
  int64_t step1 = 0, env1 = 0, step2 = 0, env2 = 0;
  int rounds = 0;
  for (int t = 0; t < 60; ++t) {
    const auto o = outcomes_at(t, n);
    const int r1 = tst::step_with(ref, s1, g1, step1, env1, o);
    const int r2 = tst::step_with(m, s2, g2, step2, env2, o);
    ASSERT_EQ(r1, r2) << "step " << t;
    rounds += r1;
  }
  EXPECT_GT(rounds, 20);
  EXPECT_EQ(ref.actor().params, m.actor(0).params) << "actor after " << rounds << " rounds";
  EXPECT_EQ(ref.critic().params, m.critic().params);
  std::vector<float> a1(size_t(2 * n)), a2(size_t(2 * n));
  ref.act_deterministic(s1.obs.data(), n, a1.data());
  m.act_deterministic(s2.obs.data(), n, a2.data());
  EXPECT_EQ(a1, a2);

  TensorFile fd, fm;
  ref.save(fd);
  m.save(fm);
  std::vector<std::string> names;
  for (const NamedTensor& t : fd.tensors) names.push_back(t.name);
  const std::vector<std::string> ddpg_names = {// the names DDPG checkpoints have always had
                                               "actor.layer0.weight",
                                               "actor.layer0.bias",
                                               "actor.layer1.weight",
                                               "actor.layer1.bias",
                                               "critic.layer0.weight",
                                               "critic.layer0.bias",
                                               "critic.layer1.weight",
                                               "critic.layer1.bias",
                                               "critic.layer2.weight",
                                               "critic.layer2.bias",
                                               "actor_target.layer0.weight",
                                               "actor_target.layer0.bias",
                                               "actor_target.layer1.weight",
                                               "actor_target.layer1.bias",
                                               "critic_target.layer0.weight",
                                               "critic_target.layer0.bias",
                                               "critic_target.layer1.weight",
                                               "critic_target.layer1.bias",
                                               "critic_target.layer2.weight",
                                               "critic_target.layer2.bias",
                                               "actor.adam_m",
                                               "actor.adam_v",
                                               "critic.adam_m",
                                               "critic.adam_v",
                                               "ou_state",
                                               "replay.obs",
                                               "replay.act",
                                               "replay.rew",
                                               "replay.next_obs",
                                               "replay.done"};
  EXPECT_EQ(names, ddpg_names);
  auto mddpg_name = [](const std::string& s) {
    for (const auto& [from, to] :
         std::vector<std::pair<std::string, std::string>>{{"actor_target.", "actor0_target."},
                                                          {"actor.", "actor0."},
                                                          {"replay.", "replay.0.0."}})
      if (s.rfind(from, 0) == 0) return to + s.substr(from.size());
    return s;
  };
  for (const NamedTensor& t : fd.tensors) {
    const NamedTensor* u = fm.find(mddpg_name(t.name));
    ASSERT_NE(u, nullptr) << t.name;
    EXPECT_EQ(t.shape, u->shape) << t.name;
    EXPECT_EQ(t.data, u->data) << t.name;
  }
  for (const auto& [k, v] : fd.metadata) EXPECT_EQ(fm.metadata.at(mddpg_name(k)), v) << k;
  // Each reads its own names back.
  Ddpg back(d, n, obs, 1);
  back.load(fd);
  EXPECT_EQ(back.actor().params, ref.actor().params);
  EXPECT_EQ(back.replay().obs, ref.replay().obs);
  EXPECT_THROW(back.load(fm), CheckpointError) << "MDDPG's names are not DDPG's";
}

TEST(Mddpg, ActorsDriveContiguousGroupsWithTheirOwnNetworks) {
  DdpgSettings d = small_ddpg();
  d.noise_sigma = 0.0f;
  d.batch = 9;
  MddpgSettings ms;
  ms.actors = 3;
  const int n = 7, obs = 4;
  Mddpg m(d, ms, n, obs, 3);
  const int want[7] = {0, 0, 0, 1, 1, 2, 2};  // i * 3 / 7
  for (int i = 0; i < n; ++i) EXPECT_EQ(m.actor_of(i), want[i]) << i;
  EXPECT_NE(m.actor(0).params, m.actor(1).params) << "actors start apart";
  tst::Rng g(8);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(size_t(2 * n));
  m.act(st, a.data(), 0);
  for (int i = 0; i < n; ++i) {  // zero noise: the actor's own deterministic action
    float one[2];
    Network& net = m.actor(m.actor_of(i));
    Workspace ws;
    mean_actions(net, ws, st.obs.data() + size_t(i) * obs, obs, 1, one);
    EXPECT_FLOAT_EQ(a[size_t(2 * i)], one[0]) << i;
    EXPECT_FLOAT_EQ(a[size_t(2 * i + 1)], one[1]) << i;
  }
}

TEST(Mddpg, TransitionsGoToTheRingOfTheirActorAndOutcome) {
  DdpgSettings d = small_ddpg();
  d.updates_per_round = 0;
  MddpgSettings ms;
  ms.actors = 2;
  ms.replay = "outcome";
  const int n = 4, obs = 3;
  Mddpg m(d, ms, n, obs, 9);
  tst::Rng g(2);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  // Instance i (actor i / 2) gets outcome i + 1 in step 0, no outcome in step 1.
  tst::step_with(m, st, g, step, env, {1, 2, 3, 4});
  tst::step_with(m, st, g, step, env, {0, 0, 0, 0});
  EXPECT_EQ(m.ring(0, kReplayArrival).size(), 1);
  EXPECT_EQ(m.ring(0, kReplayCollision).size(), 1);
  EXPECT_EQ(m.ring(0, kReplayExploration).size(), 2) << "no outcome";
  EXPECT_EQ(m.ring(1, kReplayExploration).size(), 3) << "a timeout explores; and no outcome";
  EXPECT_EQ(m.ring(1, kReplayImpassable).size(), 1);
  EXPECT_EQ(m.ring(1, kReplayArrival).size(), 0);
  EXPECT_EQ(m.ring(1, kReplayCollision).size(), 0);
  EXPECT_EQ(m.ring(0, kReplayArrival).done[0], 1.0f) << "an arrival is terminal";
  EXPECT_EQ(m.ring(1, kReplayImpassable).done[0], 1.0f);
  EXPECT_EQ(replay_kind(kTimeout), kReplayExploration);
  EXPECT_EQ(replay_kind(kNoOutcome), kReplayExploration);
}

TEST(Mddpg, MinibatchesDrawTheRingsInTheConfiguredProportions) {
  DdpgSettings d = small_ddpg();
  d.batch = 200;
  d.buffer = 4000;
  d.updates_per_round = 0;
  MddpgSettings ms;
  ms.actors = 2;
  ms.replay = "outcome";
  ms.p_arrival = 0.4f, ms.p_exploration = 0.3f, ms.p_collision = 0.2f, ms.p_impassable = 0.1f;
  const int n = 8, obs = 3;
  Mddpg m(d, ms, n, obs, 10);
  tst::Rng g(3);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  // Every actor gets every outcome (instances 0-3 are actor 0's, 4-7 actor 1's); far more
  // exploration than anything else, as in training.
  for (int t = 0; t < 40; ++t) tst::step_with(m, st, g, step, env, {1, 2, 0, 4, 4, 0, 2, 1});
  int count[4] = {0, 0, 0, 0};
  const int draws = 100;
  for (int k = 0; k < draws; ++k) {
    m.gradient_step();
    for (int kind : m.last_kinds()) ++count[kind];
  }
  const double total = double(draws) * d.batch, p[4] = {0.4, 0.3, 0.2, 0.1};
  for (int r = 0; r < 4; ++r) {
    const double sd = std::sqrt(total * p[r] * (1 - p[r]));
    EXPECT_NEAR(count[r], total * p[r], 4.0 * sd) << "ring " << r;
  }
}

TEST(Mddpg, EmptyRingsShareOutTheirProportion) {
  DdpgSettings d = small_ddpg();
  d.batch = 200;
  d.updates_per_round = 0;
  MddpgSettings ms;
  ms.actors = 1;
  ms.replay = "outcome";
  ms.p_arrival = 0.5f, ms.p_exploration = 0.3f, ms.p_collision = 0.2f, ms.p_impassable = 0.0f;
  const int n = 2, obs = 3;
  Mddpg m(d, ms, n, obs, 11);
  tst::Rng g(4);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  tst::step_with(m, st, g, step, env, {0, 0});  // only exploration so far
  m.gradient_step();
  for (int kind : m.last_kinds()) ASSERT_EQ(kind, kReplayExploration);
  tst::step_with(m, st, g, step, env, {2, 4});  // a collision, and an impassable (weight 0)
  int count[4] = {0, 0, 0, 0};
  for (int k = 0; k < 50; ++k) {
    m.gradient_step();
    for (int kind : m.last_kinds()) ++count[kind];
  }
  EXPECT_EQ(count[kReplayArrival], 0) << "empty";
  EXPECT_EQ(count[kReplayImpassable], 0) << "weight 0";
  const double total = 50.0 * d.batch, p = 0.3 / 0.5;  // exploration's renormalised share
  EXPECT_NEAR(count[kReplayExploration], total * p, 4.0 * std::sqrt(total * p * (1 - p)));
}

TEST(Mddpg, CriticLossIsTheMeanOverActorsOfTheirShares) {
  // Two actors with one transition each in a batch of 2: the critic's first step equals a
  // step on the mean of the two squared TD errors, each with its own actor's target action.
  DdpgSettings d = small_ddpg();
  d.batch = 2;
  d.updates_per_round = 0;
  d.lr_critic = 1e-2f;
  d.lr_actor = 0.0f;
  MddpgSettings ms;
  ms.actors = 2;
  ms.replay = "single";
  const int n = 2, obs = 3;
  Mddpg m(d, ms, n, obs, 12);
  tst::Rng g(6);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  tst::step_with(m, st, g, step, env, {0, 0});
  const ReplayBuffer& r0 = m.ring(0, 0);
  const ReplayBuffer& r1 = m.ring(1, 0);
  ASSERT_EQ(r0.size(), 1);
  ASSERT_EQ(r1.size(), 1);
  Network critic = m.critic();  // before the step (the targets equal the online networks)
  auto q_of = [&](const float* s, const float* a) {
    Matrix sm(obs, 1), am(2, 1);
    for (int k = 0; k < obs; ++k) sm(k, 0) = s[k];
    am << a[0], a[1];
    const ConstMatrixMap in[2] = {ConstMatrixMap(sm.data(), obs, 1),
                                  ConstMatrixMap(am.data(), 2, 1)};
    Workspace ws;
    return double(critic.forward(ws, in)(0, 0));
  };
  auto target_of = [&](const ReplayBuffer& r, int k) {  // with actor k's raw (unclamped) output
    Workspace ws;
    Matrix s2(obs, 1);
    for (int j = 0; j < obs; ++j) s2(j, 0) = r.next_obs[size_t(j)];
    const ConstMatrixMap sm(s2.data(), obs, 1);
    const Matrix& raw = m.actor(k).forward(ws, &sm);
    const float a[2] = {raw(0, 0), raw(1, 0)};
    return double(r.rew[0]) + 0.9 * (1.0 - r.done[0]) * q_of(r.next_obs.data(), a);
  };
  const double y0 = target_of(r0, 0), y1 = target_of(r1, 1);
  const double e0 = q_of(r0.obs.data(), r0.act.data()) - y0;
  const double e1 = q_of(r1.obs.data(), r1.act.data()) - y1;
  const UpdateStats u = m.gradient_step();
  EXPECT_NEAR(u.value_loss, 0.5 * (e0 * e0 + e1 * e1), 1e-4 * (1 + 0.5 * (e0 * e0 + e1 * e1)));
}

TEST(Mddpg, SaveLoadRoundTripContinuesIdentically) {
  DdpgSettings d = small_ddpg();
  MddpgSettings ms;
  ms.actors = 2;
  ms.replay = "outcome";
  const int n = 4, obs = 3;
  Mddpg a(d, ms, n, obs, 13);
  tst::Rng g(7);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  for (int t = 0; t < 30; ++t) tst::step_with(a, st, g, step, env, outcomes_at(t, n));
  TensorFile f;
  a.save(f);
  Mddpg b(d, ms, n, obs, 13);
  b.load(f);
  EXPECT_EQ(b.eval_actor(), a.eval_actor());
  tst::Rng ga = g, gb = g;
  BatchState sa = st, sb = st;
  int64_t stepa = step, enva = env, stepb = step, envb = env;
  for (int t = 30; t < 50; ++t) {
    tst::step_with(a, sa, ga, stepa, enva, outcomes_at(t, n));
    tst::step_with(b, sb, gb, stepb, envb, outcomes_at(t, n));
  }
  for (int k = 0; k < 2; ++k) EXPECT_EQ(a.actor(k).params, b.actor(k).params) << k;
  EXPECT_EQ(a.critic().params, b.critic().params);
}

TEST(Mddpg, EvalActorIsTheBestByRecentReturnOrTheGivenIndex) {
  DdpgSettings d = small_ddpg();
  d.updates_per_round = 0;
  MddpgSettings ms;
  ms.actors = 2;
  ms.return_smoothing = 1.0f;  // the last segment's return
  const int n = 2, obs = 3;
  Mddpg m(d, ms, n, obs, 14);
  tst::Rng g(8);
  BatchState st = tst::random_obs_state(n, obs, g);
  std::vector<float> a(4);
  m.act(st, a.data(), 0);
  st.reward[0] = -5.0f, st.reward[1] = 2.0f;
  st.terminated[0] = st.terminated[1] = 1;
  st.outcome[0] = kCollision, st.outcome[1] = kArrival;
  m.observe(st, 2);
  EXPECT_EQ(m.eval_actor(), 1);
  EXPECT_FLOAT_EQ(float(m.recent_return(0)), -5.0f);
  ms.eval_actor = 0;
  Mddpg fixed(d, ms, n, obs, 14);
  EXPECT_EQ(fixed.eval_actor(), 0);
}

TEST(Mddpg, ConsecutiveOutcomeMinibatchesDrawFreshNumbers) {
  // Two draws per sample (ring, index): a gradient step's counter block must not overlap the
  // next one's, or step g + 1 would repeat the second half of step g's samples.
  DdpgSettings d = small_ddpg();
  d.batch = 64;
  d.updates_per_round = 0;
  MddpgSettings ms;
  ms.actors = 1;
  ms.replay = "outcome";
  ms.p_arrival = ms.p_exploration = ms.p_collision = ms.p_impassable = 0.25f;
  const int n = 4, obs = 3;
  Mddpg m(d, ms, n, obs, 15);
  tst::Rng g(9);
  BatchState st = tst::random_obs_state(n, obs, g);
  int64_t step = 0, env = 0;
  for (int t = 0; t < 10; ++t) tst::step_with(m, st, g, step, env, {1, 2, 0, 4});
  m.gradient_step();
  const std::vector<int> first = m.last_kinds();
  m.gradient_step();
  const std::vector<int> second = m.last_kinds();
  int same = 0;
  for (int j = 0; j < 32; ++j) same += second[size_t(j)] == first[size_t(32 + j)];
  EXPECT_LT(same, 20) << "chance: 8 of 32 with four equally likely rings";
}
