// `batchnav plan`: classical planners on start/target pairs drawn by the world's own rules
// (learners/planners/): success, path length (grid and smoothed), planning time, expanded nodes.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "app/common.hpp"
#include "app/picture.hpp"
#include "core/atomic_file.hpp"
#include "learners/evaluate.hpp"
#include "learners/planners/grid.hpp"
#include "learners/planners/meta.hpp"
#include "learners/planners/sampling.hpp"

namespace batchnav {

namespace {

struct PlanArgs {
  CommonArgs common;
  std::vector<std::string> planners{"astar", "dijkstra"};
  int pairs = 20;
  int64_t seed = 0;
  float resolution = 0.05f;
  double time_budget = 1.0;
  std::string json, render;
  int render_pairs = 3;
};

const char* const kColourNames[10] = {"blue",  "orange", "green", "red",   "purple",
                                      "brown", "pink",   "grey",  "olive", "cyan"};

int run_plan(const PlanArgs& a) {
  if (!a.json.empty()) check_writable(a.json);
  if (!a.render.empty()) check_picture_path(a.render);
  std::vector<std::string> ov = a.common.overrides;
  ov.push_back("run.n_envs=" + std::to_string(a.pairs));
  ov.push_back("run.seed=" + std::to_string(a.seed));
  CommonArgs c = a.common;
  c.overrides = ov;
  Settings s = settings_of(c);
  if (s.target_count > 0)
    throw ConfigError("target.count = " + std::to_string(s.target_count) +
                      ": plan takes one target per pair; add target.count=0");
  // The pairs: each instance's start and first target, drawn as `batchnav eval --seed` draws
  // its episodes' (no fixed first goal, the evaluation's reset stream).
  s.target_first_goal = false;
  BatchEnv env(s);
  env.reset(eval_reset_seed(uint64_t(a.seed)));
  const BatchState& st = env.state();
  std::vector<std::pair<Vec2, Vec2>> pairs;
  for (int i = 0; i < a.pairs; ++i)
    pairs.push_back(
        {{st.x[size_t(i)], st.y[size_t(i)]}, {st.target_x[size_t(i)], st.target_y[size_t(i)]}});
  {
    const Aabb b = env.world().map.bounds();
    const double pad = 2.0 * (s.radius + a.resolution);
    const double cells = (double(b.max_x - b.min_x) + pad) / a.resolution *
                         ((double(b.max_y - b.min_y) + pad) / a.resolution);
    constexpr double kMaxPlanCells = double(1 << 26);  // the search keeps ~13 bytes per cell
    if (cells > kMaxPlanCells)
      throw ConfigError("--resolution " + std::to_string(a.resolution) + " gives " +
                        std::to_string(int64_t(cells)) + " grid cells for world " + s.world +
                        " (at most " + std::to_string(int64_t(kMaxPlanCells)) +
                        "): choose a coarser resolution");
  }
  const PlanGrid grid = make_plan_grid(env.world().map, s.radius, a.resolution);
  const OccupancyGrid& gg = grid.geometry;
  const Aabb bounds{gg.origin_x, gg.origin_y, gg.x_at(gg.width), gg.y_at(gg.height)};
  set_sampling_seed(uint32_t(a.seed));
  std::fprintf(
      stderr, "plan: %s, %d pairs (seed %lld), grid %d x %d cells of %.3g m, robot radius %.3g m\n",
      s.world.c_str(), a.pairs, static_cast<long long>(a.seed), grid.geometry.width,
      grid.geometry.height, a.resolution, s.radius);

  nlohmann::json out = {{"world", s.world},
                        {"map_file", s.map_file},
                        {"pairs", a.pairs},
                        {"seed", a.seed},
                        {"resolution", a.resolution},
                        {"robot_radius", s.radius},
                        {"grid", {grid.geometry.width, grid.geometry.height}}};
  nlohmann::json& jp = out["start_goal"] = nlohmann::json::array();
  for (const auto& [from, to] : pairs) jp.push_back({{from.x, from.y}, {to.x, to.y}});
  std::printf(
      "| planner | success | mean length m | mean smoothed m | mean ms per pair | mean expanded "
      "|\n");
  std::printf("|---|---|---|---|---|---|\n");
  Scene scene;
  scene.world = &env.world();
  scene.start = {s.start_x, s.start_y};
  scene.robot_radius = s.radius;
  scene.arrival_radius = s.arrival_radius;
  for (int k = 0; k < std::min(a.render_pairs, a.pairs); ++k)
    scene.targets.push_back({pairs[size_t(k)].second, 7});
  int planner_index = 0;
  for (const std::string& name : a.planners) {
    nlohmann::json rows = nlohmann::json::array();
    int found = 0;
    double len = 0, smooth = 0, ms = 0, expanded = 0;
    for (size_t k = 0; k < pairs.size(); ++k) {
      const auto& [from, to] = pairs[k];
      PlanResult r;
      double sl = 0.0;
      if (name == "astar" || name == "dijkstra") {
        r = grid_plan(grid, from, to, name == "astar" ? GridSearch::kAStar : GridSearch::kDijkstra);
        if (r.found) sl = path_length(smooth_path(grid, r.path));
      } else if (name == "qpso" || name == "ga" || name == "qlearning") {
        const uint64_t key = stream_key(uint64_t(a.seed), k);
        r = name == "qpso" ? qpso_plan(grid, from, to, SwarmSettings{}, key)
            : name == "ga"
                ? ga_plan(grid, from, to, SwarmSettings{}, key)
                : qlearning_plan(env.world().map, s.radius, from, to, QLearningSettings{}, key);
        if (r.found) sl = path_length(smooth_path(grid, r.path));
      } else {
        r = sampling_plan(env.world().map, s.radius, bounds, from, to,
                          name == "rrtstar" ? SamplingPlanner::kRRTStar : SamplingPlanner::kPRM,
                          a.time_budget, sl);
      }
      rows.push_back({{"found", r.found},
                      {"length", r.found ? nlohmann::json(r.length) : nlohmann::json(nullptr)},
                      {"smoothed_length", r.found ? nlohmann::json(sl) : nlohmann::json(nullptr)},
                      {"ms", 1e3 * r.seconds},
                      {"expanded", r.expanded},
                      {"why", r.why}});
      if (r.found && int(k) < a.render_pairs) scene.paths.push_back({r.path, planner_index});
      ms += 1e3 * r.seconds;
      expanded += double(r.expanded);
      if (r.found) ++found, len += r.length, smooth += sl;
    }
    const double n = double(pairs.size());
    std::printf("| %s | %.3f | %.3f | %.3f | %.3f | %.0f |\n", name.c_str(), found / n,
                found ? len / found : 0.0, found ? smooth / found : 0.0, ms / n, expanded / n);
    ++planner_index;
    out["planners"][name] = {
        {"success_rate", found / n},
        {"mean_length", found ? nlohmann::json(len / found) : nlohmann::json(nullptr)},
        {"mean_smoothed_length", found ? nlohmann::json(smooth / found) : nlohmann::json(nullptr)},
        {"mean_ms", ms / n},
        {"results", rows}};
  }
  if (!a.render.empty()) {
    render_scene(scene, a.render);
    std::string legend;
    for (size_t k = 0; k < a.planners.size(); ++k)
      legend += (k ? ", " : "") + a.planners[k] + " " + kColourNames[k % 10];
    std::fprintf(stderr, "plan: drew the first %d pairs' paths -> %s (%s; targets grey)\n",
                 std::min(a.render_pairs, a.pairs), a.render.c_str(), legend.c_str());
  }
  if (!a.json.empty()) {
    write_file_atomic(a.json, out.dump(1) + "\n");
    std::fprintf(stderr, "plan: wrote %s\n", a.json.c_str());
  }
  return 0;
}

}  // namespace

Command add_plan(CLI::App& app) {
  auto a = std::make_shared<PlanArgs>();
  CLI::App* cmd = app.add_subcommand("plan",
                                     "classical planners (grid A*, Dijkstra; OMPL RRT*, PRM; QPSO, "
                                     "GA, Q-learning) on start/target pairs");
  add_common(cmd, a->common);
  cmd->add_option("--planner", a->planners,
                  "astar, dijkstra, rrtstar, prm, qpso, ga, qlearning (several, comma-separated: "
                  "each in turn)")
      ->check(CLI::IsMember({"astar", "dijkstra", "rrtstar", "prm", "qpso", "ga", "qlearning"}))
      ->delimiter(',');
  cmd->add_option("--pairs", a->pairs, "start/target pairs (the env's instances' first targets)")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", a->seed, "seed of the pairs")->check(kNonNegative);
  cmd->add_option("--resolution", a->resolution, "grid cell, m")->check(CLI::Range(1e-3f, 10.0f));
  cmd->add_option("--time-budget", a->time_budget, "rrtstar / prm: seconds per pair")
      ->check(CLI::Range(1e-3, 3600.0));
  cmd->add_option("--render", a->render,
                  "draw the first pairs' paths, one colour per planner (.png, .svg)");
  cmd->add_option("--render-pairs", a->render_pairs, "how many pairs --render draws")
      ->check(CLI::Range(1, 64));
  cmd->add_option("--json", a->json, "write every pair's result as JSON");
  return {cmd, [a] { return run_plan(*a); }};
}

}  // namespace batchnav
