#include "learners/planners/sampling.hpp"

#include <ompl/base/PlannerData.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <chrono>
#include <cmath>
#include <mutex>

#include "core/collision.hpp"

namespace batchnav {

namespace ob = ompl::base;
namespace og = ompl::geometric;

void set_sampling_seed(uint32_t seed) {
  static std::once_flag once;
  std::call_once(once, [seed] {
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    ompl::RNG::setSeed(seed == 0 ? 1 : seed);  // OMPL takes 0 as "no seed"
  });
}

PlanResult sampling_plan(const Map& map, float radius, Aabb b, Vec2 start, Vec2 goal,
                         SamplingPlanner kind, double time_budget, double& smoothed_length) {
  const auto t0 = std::chrono::steady_clock::now();
  PlanResult r;
  smoothed_length = 0.0;
  auto done = [&](const char* why) {
    r.why = why;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  auto free_at = [&](double x, double y) {
    return x >= b.min_x && x <= b.max_x && y >= b.min_y && y <= b.max_y &&
           !circle_hits_map(map, float(x), float(y), radius);
  };
  if (!free_at(start.x, start.y)) return done("start blocked");
  if (!free_at(goal.x, goal.y)) return done("goal blocked");

  auto space = std::make_shared<ob::RealVectorStateSpace>(2);
  ob::RealVectorBounds bounds(2);
  bounds.setLow(0, b.min_x), bounds.setHigh(0, b.max_x);
  bounds.setLow(1, b.min_y), bounds.setHigh(1, b.max_y);
  space->setBounds(bounds);
  og::SimpleSetup ss(space);
  ss.setStateValidityChecker([&](const ob::State* s) {
    const auto* v = s->as<ob::RealVectorStateSpace::StateType>();
    return free_at(v->values[0], v->values[1]);
  });
  // Motions checked every 2 cm.
  const double extent = std::hypot(double(b.max_x) - b.min_x, double(b.max_y) - b.min_y);
  ss.getSpaceInformation()->setStateValidityCheckingResolution(std::min(0.5, 0.02 / extent));
  ob::ScopedState<> from(space), to(space);
  from[0] = start.x, from[1] = start.y, to[0] = goal.x, to[1] = goal.y;
  ss.setStartAndGoalStates(from, to);
  ss.setOptimizationObjective(
      std::make_shared<ob::PathLengthOptimizationObjective>(ss.getSpaceInformation()));
  if (kind == SamplingPlanner::kRRTStar)
    ss.setPlanner(std::make_shared<og::RRTstar>(ss.getSpaceInformation()));
  else
    ss.setPlanner(std::make_shared<og::PRM>(ss.getSpaceInformation()));
  const ob::PlannerStatus status = ss.solve(time_budget);
  if (status != ob::PlannerStatus::EXACT_SOLUTION) return done("no path within the time budget");
  auto to_points = [](og::PathGeometric& p, std::vector<Vec2>& out) {
    out.clear();
    for (const ob::State* s : p.getStates()) {
      const auto* v = s->as<ob::RealVectorStateSpace::StateType>();
      out.push_back({float(v->values[0]), float(v->values[1])});
    }
  };
  to_points(ss.getSolutionPath(), r.path);
  r.length = ss.getSolutionPath().length();
  ss.simplifySolution();
  smoothed_length = ss.getSolutionPath().length();
  r.found = true;
  ob::PlannerData data(ss.getSpaceInformation());
  ss.getPlannerData(data);
  r.expanded = static_cast<long long>(data.numVertices());  // the tree's or roadmap's states
  return done("");
}

}  // namespace batchnav
