// Sampling planners from OMPL (libompl-dev): RRT* and PRM in the plane, with the simulator's
// exact robot-disc collision test (core/collision.hpp) as the state validity checker, motions
// checked every 2 cm, path length as the optimisation objective, and a time budget. The path
// OMPL returns is reported as `length`; after OMPL's own simplifier (shortcutting and
// smoothing, PathSimplifier) as `smoothed`.
//
// OMPL's random generator is seeded (set_sampling_seed, once per process, before the first
// plan), but an optimising planner works until its time budget is spent, so how far it gets
// depends on the machine's speed: results are not bit-reproducible the way the grid planners'
// are.
#pragma once

#include <cstdint>
#include <string>

#include "core/map.hpp"
#include "learners/planners/grid.hpp"

namespace batchnav {

enum class SamplingPlanner { kRRTStar, kPRM };

// Seeds OMPL's generator; only the first call has an effect (OMPL's rule).
void set_sampling_seed(uint32_t seed);

// Plans from start to goal within `bounds`. `seconds` in the result is the wall time spent,
// about time_budget when a path was found early (the planners go on improving it).
PlanResult sampling_plan(const Map& map, float robot_radius, Aabb bounds, Vec2 start, Vec2 goal,
                         SamplingPlanner kind, double time_budget, double& smoothed_length);

}  // namespace batchnav
