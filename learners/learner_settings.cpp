#include "learners/learner_settings.hpp"

#include <algorithm>
#include <sstream>

#include "envs/worlds.hpp"

namespace batchnav {

namespace {

void add_train_keys(ConfigSchema& k, TrainSettings& t) {
  k.add("learner.algo", &t.algo, {"ppo", "ddpg", "mddpg"}, "learning algorithm");
  k.add("train.steps", &t.steps, 1, int64_t(1) << 50, "env steps to train (all instances)");
  k.add("train.progress_s", &t.progress_s, 0.0, 1e6, "seconds between progress lines (0: none)");
  k.add("train.checkpoint_every", &t.checkpoint_every, 0, 1 << 30,
        "updates between checkpoints (0: at the end only)");
  k.add("train.checkpoint_s", &t.checkpoint_s, 0.0, 1e9,
        "also checkpoint after an update once this many seconds have passed (0: off)");
  k.add("train.log_every", &t.log_every, 1, 1 << 30, "updates per updates.csv row");
  k.add("train.select_every", &t.select_every, 0, int64_t(1) << 50,
        "env steps between evaluations that keep the best policy in DIR/best (0: off)");
  k.add("train.select_episodes", &t.select_episodes, 1, 1 << 20,
        "deterministic episodes per selection evaluation (targets apart from eval's)");
  k.add("train.eval_episodes", &t.eval_episodes, 0, 1 << 24,
        "deterministic-policy evaluation episodes after training (0: none)");
  k.add("train.on_nonfinite", &t.on_nonfinite, {"stop", "continue"},
        "a NaN or infinite loss: stop (the last checkpoint stays) or continue past it");
}

void add_ppo_keys(ConfigSchema& k, PpoSettings& p) {
  k.add("ppo.network", &p.network, {"residual", "mlp"},
        "actor and critic networks (spec 5.1, 5.2)");
  k.add("ppo.hidden", &p.hidden, {}, "residual: block width; mlp: widths, e.g. 400,300");
  k.add("ppo.activation", &p.activation, {"relu", "leaky_relu", "tanh"}, "mlp hidden activation");
  k.add("ppo.steps_per_env", &p.steps_per_env, 1, 1 << 24,
        "rollout length per instance (batch = steps_per_env * run.n_envs)");
  k.add("ppo.epochs", &p.epochs, 1, 1 << 20, "passes over each batch");
  k.add("ppo.minibatches", &p.minibatches, 1, 1 << 20, "gradient steps per epoch");
  k.add("ppo.lr_actor", &p.lr_actor, 0.0, 10.0, "actor Adam learning rate");
  k.add("ppo.lr_critic", &p.lr_critic, 0.0, 10.0, "critic Adam learning rate");
  k.add("ppo.gamma", &p.gamma, 0.0, 1.0, "discount");
  k.add("ppo.lambda", &p.lambda, 0.0, 1.0, "GAE lambda (1: Monte-Carlo returns, the reference)");
  k.add("ppo.clip", &p.clip, 0.0, 10.0, "clipped-surrogate epsilon");
  k.add("ppo.ent_coef", &p.ent_coef, 0.0, 100.0, "entropy bonus weight (learned std only)");
  k.add("ppo.vf_coef", &p.vf_coef, 0.0, 100.0, "value-loss weight");
  k.add("ppo.max_grad_norm", &p.max_grad_norm, 0.0, 1e6, "gradient-norm clip (0: off)");
  k.add("ppo.adv_norm", &p.adv_norm, "normalise advantages per batch");
  k.add("ppo.learned_std", &p.learned_std, "learn a state-independent log std");
  k.add("ppo.var_init", &p.var_init, 1e-8, 100.0, "fixed std: initial variance per dimension");
  k.add("ppo.var_decay", &p.var_decay, 0.0, 1.0, "fixed std: variance factor per segment end");
  k.add("ppo.var_min", &p.var_min, 0.0, 100.0, "fixed std: decay only while var >= this");
  k.add("ppo.var_decay_after", &p.var_decay_after, 0, int64_t(1) << 50,
        "fixed std: env steps before the decay starts");
  k.add("ppo.var_decay_every", &p.var_decay_every, 0, int64_t(1) << 50,
        "fixed std: 0 decays at each segment end (spec 5.1), E once every E env steps "
        "(NAV-early: 50)");
  k.add("ppo.log_std_init", &p.log_std_init, -20.0, 5.0, "learned std: initial log sigma");
  k.add("ppo.bootstrap", &p.bootstrap, "bootstrap timeouts and the rollout end from V");
  k.add("ppo.reset_each_rollout", &p.reset_each_rollout,
        "reset every instance at each rollout start (the reference)");
}

void add_ddpg_keys(ConfigSchema& k, DdpgSettings& d) {
  k.add("ddpg.actor_hidden", &d.actor_hidden, {}, "actor widths, e.g. 400,300");
  k.add("ddpg.critic_hidden", &d.critic_hidden, {}, "critic widths, e.g. 400,300");
  k.add("ddpg.critic_join", &d.critic_join, 0, 1,
        "0: Q(concat(s, a)); 1: the action joins after the first layer (seed 002)");
  k.add("ddpg.coupled_head", &d.coupled_head,
        "the reference actor's one-unit head: a0 = sigmoid(z), a1 = tanh(z)");
  k.add("ddpg.lr_actor", &d.lr_actor, 0.0, 10.0, "actor Adam learning rate");
  k.add("ddpg.lr_critic", &d.lr_critic, 0.0, 10.0, "critic Adam learning rate");
  k.add("ddpg.gamma", &d.gamma, 0.0, 1.0, "discount");
  k.add("ddpg.tau", &d.tau, 0.0, 1.0, "soft target update rate");
  k.add("ddpg.buffer", &d.buffer, 1, int64_t(1) << 32, "replay capacity, transitions");
  k.add("ddpg.batch", &d.batch, 1, 1 << 20, "minibatch size");
  k.add("ddpg.noise", &d.noise, {"gaussian", "ou"}, "exploration noise process");
  k.add("ddpg.noise_sigma", &d.noise_sigma, 0.0, 100.0, "noise sigma per action dimension");
  k.add("ddpg.noise_decay", &d.noise_decay, 0.0, 1.0, "sigma factor per update round");
  k.add("ddpg.noise_min", &d.noise_min, 0.0, 100.0, "sigma floor of the decay");
  k.add("ddpg.ou_theta", &d.ou_theta, 0.0, 10.0, "Ornstein-Uhlenbeck mean reversion");
  k.add("ddpg.update_every", &d.update_every, 0, 1 << 30,
        "env steps between update rounds (0: a round at each episode end)");
  k.add("ddpg.updates_per_round", &d.updates_per_round, 0, 1 << 24, "gradient steps per round");
  k.add("ddpg.learning_starts", &d.learning_starts, 0, int64_t(1) << 40,
        "transitions stored before the first update");
  k.add("ddpg.random_steps", &d.random_steps, 0, int64_t(1) << 40,
        "env steps with uniform random actions at the start");
  k.add("ddpg.critic_weight_decay", &d.critic_weight_decay, 0.0, 10.0, "critic L2 weight decay");
  k.add("ddpg.max_grad_norm", &d.max_grad_norm, 0.0, 1e6, "gradient-norm clip (0: off)");
}

void add_mddpg_keys(ConfigSchema& k, MddpgSettings& m) {
  k.add("mddpg.actors", &m.actors, 1, 256, "actor networks sharing the critic (seed 000 N)");
  k.add("mddpg.replay", &m.replay, {"single", "outcome"},
        "one replay ring per actor, or four per actor split by the step's outcome");
  k.add("mddpg.p_arrival", &m.p_arrival, 0.0, 1.0, "outcome replay: share of arrival samples");
  k.add("mddpg.p_exploration", &m.p_exploration, 0.0, 1.0,
        "outcome replay: share of exploration samples (no outcome or timeout)");
  k.add("mddpg.p_collision", &m.p_collision, 0.0, 1.0, "outcome replay: share of collisions");
  k.add("mddpg.p_impassable", &m.p_impassable, 0.0, 1.0,
        "outcome replay: share of impassable-zone samples");
  k.add("mddpg.eval_actor", &m.eval_actor, -1, 255,
        "actor used for deterministic evaluation (-1: the best by recent return)");
  k.add("mddpg.return_smoothing", &m.return_smoothing, 1e-6, 1.0,
        "weight of each new segment return in an actor's recent-return average");
}

}  // namespace

// The keys in this order (config.yaml lists them so): env, train, ppo, ddpg, mddpg.
ConfigSchema bind_run_config(RunConfig& c) {
  ConfigSchema k = bind_settings(c.env);
  add_train_keys(k, c.train);
  add_ppo_keys(k, c.train.ppo);
  add_ddpg_keys(k, c.train.ddpg);
  add_mddpg_keys(k, c.train.mddpg);
  return k;
}

std::vector<int> parse_widths(const std::string& key, const std::string& text) {
  std::vector<int> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t used = 0;
    int w = 0;
    try {
      w = std::stoi(item, &used);
    } catch (...) {
      used = 0;
    }
    if (used == 0 || used != item.size() || w < 1 || w > 65536)
      throw ConfigError(key + " = '" + text +
                        "': expected comma-separated layer widths in [1, 65536], e.g. 400,300");
    out.push_back(w);
  }
  if (out.empty()) throw ConfigError(key + " is empty: expected layer widths, e.g. 400,300");
  return out;
}

void validate_run_config(const RunConfig& c) {
  validate_settings(c.env);
  const TrainSettings& t = c.train;
  parse_widths("ppo.hidden", t.ppo.hidden);
  parse_widths("ddpg.actor_hidden", t.ddpg.actor_hidden);
  parse_widths("ddpg.critic_hidden", t.ddpg.critic_hidden);
  if (c.env.obs_layout != "ref16" && c.env.obs_layout != "ref16_ddpg" &&
      c.env.obs_layout != "dra14")
    throw ConfigError("obs.layout: unknown layout");
  if (t.algo == "ppo") {
    const int64_t batch = int64_t(t.ppo.steps_per_env) * c.env.n_envs;
    if (t.ppo.minibatches > batch)
      throw ConfigError("ppo.minibatches = " + std::to_string(t.ppo.minibatches) +
                        " exceeds the batch of " + std::to_string(batch) +
                        " samples (ppo.steps_per_env x run.n_envs)");
    if (batch > (int64_t(1) << 31))
      throw ConfigError("ppo.steps_per_env x run.n_envs = " + std::to_string(batch) +
                        " samples is too large a batch");
  }
  if (t.algo == "mddpg") {
    const MddpgSettings& m = t.mddpg;
    if (m.actors > c.env.n_envs)
      throw ConfigError("mddpg.actors = " + std::to_string(m.actors) + " exceeds run.n_envs = " +
                        std::to_string(c.env.n_envs) + ": every actor needs instances to drive");
    if (t.ddpg.batch % m.actors != 0)
      throw ConfigError("ddpg.batch = " + std::to_string(t.ddpg.batch) +
                        " must be a multiple of mddpg.actors = " + std::to_string(m.actors) +
                        " (each actor's transitions fill an equal share of a minibatch)");
    if (m.eval_actor >= m.actors)
      throw ConfigError("mddpg.eval_actor = " + std::to_string(m.eval_actor) +
                        " must be -1 or below mddpg.actors = " + std::to_string(m.actors));
    if (m.replay == "outcome" &&
        !(m.p_arrival + m.p_exploration + m.p_collision + m.p_impassable > 0.0f))
      throw ConfigError(
          "mddpg.p_arrival + p_exploration + p_collision + p_impassable is 0: "
          "no buffer would ever be sampled");
  }
  if (t.algo != "ppo") {
    // The first update waits for learning_starts stored transitions: a replay memory that
    // cannot hold them never updates (MDDPG: ddpg.buffer / mddpg.actors per ring, one ring per
    // actor or four by outcome).
    const int64_t actors = t.algo == "mddpg" ? t.mddpg.actors : 1;
    const int64_t rings = t.algo == "mddpg" && t.mddpg.replay == "outcome" ? 4 : 1;
    const int64_t ring = std::max<int64_t>(1, t.ddpg.buffer / actors);
    const int64_t capacity = actors * rings * ring;
    const std::string how = t.algo == "mddpg"
                                ? "mddpg.actors = " + std::to_string(actors) + " x " +
                                      std::to_string(rings) +
                                      " ring(s) (mddpg.replay = " + t.mddpg.replay +
                                      ") of ddpg.buffer / mddpg.actors = " + std::to_string(ring) +
                                      ", ddpg.buffer = " + std::to_string(t.ddpg.buffer)
                                : "ddpg.buffer = " + std::to_string(t.ddpg.buffer);
    if (t.ddpg.learning_starts > capacity)
      throw ConfigError("ddpg.learning_starts = " + std::to_string(t.ddpg.learning_starts) +
                        " exceeds the replay capacity of " + std::to_string(capacity) +
                        " transitions (" + how +
                        "): no update would ever run; raise ddpg.buffer or lower "
                        "ddpg.learning_starts");
  }
  if (t.algo != "ppo" && t.ddpg.critic_join == 1 &&
      parse_widths("ddpg.critic_hidden", t.ddpg.critic_hidden).size() < 2)
    throw ConfigError("ddpg.critic_join = 1 needs at least two ddpg.critic_hidden layers");
}

// ---- presets ------------------------------------------------------------------------------
//
// The reference experiments (spec 5.1-5.3, 9). "_fast" variants keep the world, observation,
// reward and networks and change only how experience is gathered and replayed: many instances in
// parallel, shorter rollouts, more updates per wall second.

namespace {

std::vector<std::string> join(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Seed 001's code: proposed PPO (NAV ppo.py) on the 8x8 worlds.
const std::vector<std::string> kPpoNav = {"learner.algo=ppo",       "run.n_envs=1",
                                          "ppo.steps_per_env=8000", "ppo.epochs=50",
                                          "ppo.minibatches=1",      "ppo.lr_actor=3e-4",
                                          "ppo.lr_critic=3e-4",     "ppo.gamma=0.99",
                                          "ppo.lambda=1",           "ppo.clip=0.2",
                                          "ppo.adv_norm=true",      "ppo.learned_std=false",
                                          "ppo.var_init=0.8",       "ppo.var_decay=0.995",
                                          "ppo.var_min=0.1",        "ppo.var_decay_after=50000",
                                          "ppo.bootstrap=false",    "ppo.reset_each_rollout=true",
                                          "train.steps=1000000"};
// LILI (the class team) on 4x4: lr 1e-3, 100 epochs.
const std::vector<std::string> kPpoLili = join(
    kPpoNav, {"ppo.lr_actor=1e-3", "ppo.lr_critic=1e-3", "ppo.epochs=100", "train.steps=120000"});
const std::vector<std::string> kRes = {"ppo.network=residual", "ppo.hidden=512"};
const std::vector<std::string> kMlp = {"ppo.network=mlp", "ppo.hidden=400,300",
                                       "ppo.activation=relu"};
// D1: NAV DDPG/ddpg.py. The reference has no step cap; batchnav keeps env.max_steps (800).
const std::vector<std::string> kDdpgNav = {
    "learner.algo=ddpg",          "run.n_envs=1",        "ddpg.actor_hidden=400,300",
    "ddpg.critic_hidden=400,300", "ddpg.critic_join=0",  "ddpg.lr_actor=1e-4",
    "ddpg.lr_critic=1e-3",        "ddpg.gamma=0.99",     "ddpg.tau=0.005",
    "ddpg.buffer=1000000",        "ddpg.batch=100",      "ddpg.noise=gaussian",
    "ddpg.noise_sigma=0.1",       "ddpg.update_every=0", "ddpg.updates_per_round=200",
    "ddpg.learning_starts=100",   "train.steps=1000000"};
// D2: LILI ddpg_stage_1.py: minibatch 8000, 100 iterations once 8000 steps are stored and then
// after every episode (the reference's cumulative-counter behaviour), sigma 1.0.
const std::vector<std::string> kDdpgLili =
    join(kDdpgNav, {"ddpg.batch=8000", "ddpg.updates_per_round=100", "ddpg.learning_starts=8000",
                    "ddpg.noise_sigma=1.0", "train.steps=300000"});

// Fast variants: 64 instances, 128-step rollouts (8192 samples), GAE, minibatches.
const std::vector<std::string> kPpoFast = {"run.n_envs=64",
                                           "ppo.steps_per_env=128",
                                           "ppo.epochs=10",
                                           "ppo.minibatches=4",
                                           "ppo.lambda=0.95",
                                           "ppo.bootstrap=true",
                                           "ppo.reset_each_rollout=false",
                                           "ppo.lr_actor=3e-4",
                                           "ppo.lr_critic=1e-3",
                                           "ppo.learned_std=true",
                                           "ppo.log_std_init=-0.5",
                                           "ppo.ent_coef=0",
                                           "ppo.max_grad_norm=0.5"};
// DDPG: 32 instances, 4 gradient steps of 128 per 32 env steps, noise decaying from 0.2 to
// 0.05, gradient-norm clipping, and the best deterministic policy kept (DDPG's policy can
// collapse late in a run; the selection evaluations use targets apart from the final eval's).
const std::vector<std::string> kDdpgFast = {"run.n_envs=32",
                                            "ddpg.batch=128",
                                            "ddpg.update_every=32",
                                            "ddpg.updates_per_round=4",
                                            "ddpg.learning_starts=5000",
                                            "ddpg.random_steps=5000",
                                            "ddpg.noise_sigma=0.2",
                                            "ddpg.noise_decay=0.9998",
                                            "ddpg.noise_min=0.05",
                                            "ddpg.lr_actor=1e-4",
                                            "ddpg.lr_critic=1e-3",
                                            "ddpg.max_grad_norm=10",
                                            "train.select_every=20000",
                                            "train.select_episodes=100",
                                            "train.log_every=50"};

// Seed 000's cleaning task (cleaning_park): DDPG and MDDPG with the same budget, instances,
// networks, rates, noise and schedule; MDDPG adds 4 actors and the outcome-split replay. The
// two ablations change one of the two. Seed 000 does not give its networks or rates: these
// are the DDPG fast settings.
const std::vector<std::string> kCleaningDdpg = {"learner.algo=ddpg",
                                                "run.n_envs=32",
                                                "ddpg.actor_hidden=400,300",
                                                "ddpg.critic_hidden=400,300",
                                                "ddpg.critic_join=0",
                                                "ddpg.gamma=0.99",
                                                "ddpg.tau=0.005",
                                                "ddpg.buffer=200000",
                                                "ddpg.batch=128",
                                                "ddpg.noise=gaussian",
                                                "ddpg.noise_sigma=0.2",
                                                "ddpg.noise_decay=0.9998",
                                                "ddpg.noise_min=0.05",
                                                "ddpg.update_every=32",
                                                "ddpg.updates_per_round=4",
                                                "ddpg.learning_starts=5000",
                                                "ddpg.random_steps=5000",
                                                "ddpg.lr_actor=1e-4",
                                                "ddpg.lr_critic=1e-3",
                                                "ddpg.max_grad_norm=10",
                                                "train.steps=300000",
                                                "train.select_every=50000",
                                                "train.select_episodes=50",
                                                "train.log_every=50"};

// Seed 002: DDPG on the ROBOTIS stages, with the seed's stated choices (14 inputs: 10 rays over
// -90..90 deg, the previous v and w, heading and distance unnormalised; an actor of 512-wide
// layers with a sigmoid head for v (to 0.22 m/s) and tanh for w (to 1 rad/s); the action joining
// the critic at its second layer; OU exploration; reward eq. 5) and, where the seed gives no
// number, the authors' code of the paper's time (DRA; spec 9; docs/REPRO.md lists each choice):
// reward 200 x progress, -8 otherwise, -550 collision at 0.16 m, +500 arrival at 0.2 m with the
// next target drawn, 500 steps per episode across its arrivals, Adam 1e-3, gamma 0.99, tau 0.001,
// batch 128, replay 100 000, one update per env step from 1000 stored transitions; 150 000 env
// steps (a few hundred episodes: the authors' code "works after 250 episodes", spec 9).
const std::vector<std::string> kDdpgSeed002 = {"learner.algo=ddpg",
                                               "run.n_envs=1",
                                               "robot.v_max=0.22",
                                               "robot.w_max=1",
                                               "obs.layout=dra14",
                                               "obs.dra_distance_norm=1",
                                               "reward.arrive=500",
                                               "reward.collision=-550",
                                               "reward.progress=200",
                                               "reward.regress=0",
                                               "reward.regress_const=-8",
                                               "reward.exclusive=true",
                                               "env.arrival_radius=0.2",
                                               "env.test_arrival_radius=0.2",
                                               "env.collision_range=0.16",
                                               "env.max_steps=500",
                                               "env.max_episode_steps=500",
                                               "target.count=0",
                                               "ddpg.actor_hidden=512,512",
                                               "ddpg.critic_hidden=256,512",
                                               "ddpg.critic_join=1",
                                               "ddpg.coupled_head=false",
                                               "ddpg.lr_actor=1e-3",
                                               "ddpg.lr_critic=1e-3",
                                               "ddpg.gamma=0.99",
                                               "ddpg.tau=0.001",
                                               "ddpg.buffer=100000",
                                               "ddpg.batch=128",
                                               "ddpg.noise=ou",
                                               "ddpg.ou_theta=0.15",
                                               "ddpg.noise_sigma=0.2",
                                               "ddpg.noise_decay=0.99999",
                                               "ddpg.noise_min=0.1",
                                               "ddpg.update_every=1",
                                               "ddpg.updates_per_round=1",
                                               "ddpg.learning_starts=1000",
                                               "train.steps=150000"};

std::vector<TrainPreset> build_presets() {
  std::vector<TrainPreset> out;
  for (const std::string world : {"tb3_8x8_simple", "tb3_8x8_complex"}) {
    out.push_back({world + "_ppo_res", world, "reference proposed PPO (residual), spec 5.1",
                   join(kPpoNav, kRes)});
    out.push_back({world + "_ppo_mlp", world, "reference vanilla PPO, 400-300 MLP, spec 5.2",
                   join(kPpoNav, kMlp)});
    out.push_back({world + "_ddpg", world, "reference DDPG (D1), spec 5.3", kDdpgNav});
  }
  for (const std::string world : {"tb3_4x4_simple", "tb3_4x4_complex"}) {
    out.push_back({world + "_ppo_res", world, "class team's proposed PPO (lr 1e-3, 100 epochs)",
                   join(kPpoLili, kRes)});
    out.push_back(
        {world + "_ppo_mlp", world, "class team's PPO with the 400-300 MLP", join(kPpoLili, kMlp)});
    out.push_back({world + "_ddpg", world, "class team's modified DDPG (D2), spec 5.3", kDdpgLili});
  }
  const size_t n_ref = out.size();
  for (size_t i = 0; i < n_ref; ++i) {
    TrainPreset f = out[i];
    const bool ppo = f.name.find("_ppo_") != std::string::npos;
    const bool small = f.world.find("4x4") != std::string::npos;
    f.name += "_fast";
    f.description = "fast variant of " + out[i].name + ": many instances, same networks";
    f.assignments = join(f.assignments, ppo ? kPpoFast : kDdpgFast);
    f.assignments.push_back(ppo ? (small ? "train.steps=300000" : "train.steps=1000000")
                                : (small ? "train.steps=300000" : "train.steps=600000"));
    out.push_back(f);
  }
  // The reference DDPG presets (not their fast variants, which keep the PPO code's
  // observation and two-unit head) take the DDPG code's own observation and actor (spec 3, 5.3):
  // the previous action always 0, the unsigned heading error, D = 10.465 in 8x8 (NAV's DDPG
  // env; the class team's 4x4 keeps its 2.828), and the one-unit head whose sigmoid and tanh
  // give both actions (Table I).
  for (size_t i = 0; i < n_ref; ++i) {
    TrainPreset& p = out[i];
    if (p.name.size() < 5 || p.name.compare(p.name.size() - 5, 5, "_ddpg") != 0) continue;
    p.assignments.push_back("obs.layout=ref16_ddpg");
    p.assignments.push_back("ddpg.coupled_head=true");
    if (p.world.find("8x8") != std::string::npos)
      p.assignments.push_back("obs.distance_norm=10.465");
    p.description += ", the DDPG code's observation and one-unit head";
  }
  // The proposed PPO with NAV-early's exploration schedule (the code that wrote the published
  // demo log; spec 5.1 "NAV-early"): variance 0.5, x0.95 once every 50 env steps after 30 000.
  // The networks stay the final code's (NAV-early's 128-wide blocks with projected skips are
  // not built); docs/LEARNERS.md compares it with the final schedule.
  for (const std::string world : {"tb3_8x8_simple", "tb3_8x8_complex"})
    out.push_back(
        {world + "_ppo_res_early", world,
         "proposed PPO (residual) with NAV-early's variance schedule, spec 5.1",
         join(join(kPpoNav, kRes), {"ppo.var_init=0.5", "ppo.var_decay=0.95",
                                    "ppo.var_decay_every=50", "ppo.var_decay_after=30000"})});
  for (int k = 1; k <= 3; ++k) {
    const std::string stage = "robotis_stage" + std::to_string(k);
    out.push_back({stage + "_ddpg", stage, "seed 002's DDPG (14-D observation, 512-wide actor)",
                   kDdpgSeed002});
  }
  const std::string park = "cleaning_park";
  out.push_back({park + "_ddpg", park, "seed 000 baseline: DDPG, one replay ring", kCleaningDdpg});
  out.push_back(
      {park + "_mddpg", park, "seed 000 MDDPG: 4 actors, one critic, outcome-split replay",
       join(kCleaningDdpg, {"learner.algo=mddpg", "mddpg.actors=4", "mddpg.replay=outcome"})});
  out.push_back(
      {park + "_mddpg_actors", park, "ablation: MDDPG's 4 actors, one ring per actor",
       join(kCleaningDdpg, {"learner.algo=mddpg", "mddpg.actors=4", "mddpg.replay=single"})});
  out.push_back(
      {park + "_mddpg_split", park, "ablation: one actor, the outcome-split replay",
       join(kCleaningDdpg, {"learner.algo=mddpg", "mddpg.actors=1", "mddpg.replay=outcome"})});
  return out;
}

}  // namespace

const std::vector<TrainPreset>& train_presets() {
  static const std::vector<TrainPreset> presets = build_presets();
  return presets;
}

const TrainPreset* find_train_preset(const std::string& name) {
  for (const auto& p : train_presets())
    if (p.name == name) return &p;
  return nullptr;
}

RunConfig resolve_run_config(const std::string& preset, const std::string& yaml_path,
                             const std::vector<std::string>& overrides) {
  const TrainPreset* p = nullptr;
  if (!preset.empty()) {
    p = find_train_preset(preset);
    if (!p) {
      std::string names;
      for (const auto& q : train_presets()) names += " " + q.name;
      throw ConfigError("--preset: unknown training preset '" + preset + "'; known:" + names);
    }
  }
  // World: world= override, else the preset's, else the file's, else the default.
  std::string world;
  if (!yaml_path.empty()) {
    std::string v;
    if (yaml_file_lookup(yaml_path, "world", v)) world = v;
  }
  if (p) world = p->world;
  for (const auto& o : overrides)
    if (o.rfind("world=", 0) == 0) world = o.substr(6);

  RunConfig c;
  if (world.empty()) world = c.env.world;
  const WorldPreset* w = find_world(world);
  if (!w) {
    std::string names;
    for (const auto& n : world_names()) names += " " + n;
    throw ConfigError("unknown world '" + world + "'; known worlds:" + names);
  }
  c.env.world = world;
  w->apply(c.env);
  const ConfigSchema schema = bind_run_config(c);
  if (p) {
    for (const auto& a : p->assignments) schema.set_override(a);
    c.preset = p->name;
  }
  if (!yaml_path.empty()) schema.load_yaml_file(yaml_path);
  for (const auto& o : overrides) schema.set_override(o);
  c.env.world = world;
  validate_run_config(c);
  return c;
}

}  // namespace batchnav
