// DDPG (Lillicrap et al. 2016): a deterministic actor mu(s), a critic Q(s, a), target copies
// updated softly after every gradient step, a uniform replay ring, Gaussian or
// Ornstein-Uhlenbeck exploration noise. The update schedule covers the seed variants: a round of
// `updates_per_round` gradient steps at each episode end (the reference D1: 200 per episode;
// D2: 100, minibatch 8000) or every `update_every` env steps (the fast presets).
//
// DDPG is MDDPG (learners/mddpg.hpp) with one actor and one replay ring: the same code makes
// the same random draws and the same arithmetic. This class only fixes those two settings,
// keeps DDPG's checkpoint tensor names ("actor", "critic", "actor_target", "replay", ...), and
// names the one actor and ring.
#pragma once

#include <cstdint>

#include "learners/mddpg.hpp"

namespace batchnav {

class Ddpg : public Mddpg {
 public:
  Ddpg(const DdpgSettings& s, int n_envs, int obs_dim, uint64_t seed);

  using Mddpg::actor;
  Network& actor() { return Mddpg::actor(0); }
  ReplayBuffer& replay() { return ring(0, 0); }
};

}  // namespace batchnav
