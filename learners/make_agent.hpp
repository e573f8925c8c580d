// The learner a run config asks for (train.algo: ppo, ddpg or mddpg), seeded from run.seed.
#pragma once

#include <memory>

#include "learners/agent.hpp"
#include "learners/learner_settings.hpp"

namespace batchnav {

std::unique_ptr<Agent> make_agent(const RunConfig& c, int obs_dim);

}  // namespace batchnav
