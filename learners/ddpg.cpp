#include "learners/ddpg.hpp"

namespace batchnav {

namespace {
MddpgSettings one_actor_one_ring() {
  MddpgSettings m;
  m.actors = 1;
  m.replay = "single";
  m.eval_actor = 0;
  return m;
}
}  // namespace

Ddpg::Ddpg(const DdpgSettings& s, int n_envs, int obs_dim, uint64_t seed)
    : Mddpg(s, one_actor_one_ring(), n_envs, obs_dim, seed, CheckpointNames::kDdpg) {}

}  // namespace batchnav
