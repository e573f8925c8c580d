#include "learners/make_agent.hpp"

#include "core/rng.hpp"
#include "learners/ddpg.hpp"
#include "learners/mddpg.hpp"
#include "learners/ppo.hpp"

namespace batchnav {

std::unique_ptr<Agent> make_agent(const RunConfig& c, int obs_dim) {
  const uint64_t seed = stream_key(uint64_t(c.env.seed), 0x4C45524Eull);  // "LERN"
  if (c.train.algo == "mddpg")
    return std::make_unique<Mddpg>(c.train.ddpg, c.train.mddpg, c.env.n_envs, obs_dim, seed);
  if (c.train.algo == "ddpg")
    return std::make_unique<Ddpg>(c.train.ddpg, c.env.n_envs, obs_dim, seed);
  return std::make_unique<Ppo>(c.train.ppo, c.env.n_envs, obs_dim, seed);
}

}  // namespace batchnav
