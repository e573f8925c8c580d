// `batchnav eval`: a trained policy's deterministic evaluation (learners/trainer.hpp
// evaluate), printed and optionally written as JSON, its paths optionally drawn.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "app/common.hpp"
#include "app/picture.hpp"
#include "core/atomic_file.hpp"
#include "core/folder_lock.hpp"
#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "learners/sweep/repro.hpp"  // tail_median
#include "learners/trainer.hpp"

namespace batchnav {

namespace {

struct EvalArgs {
  std::string checkpoint, world, json, render, pairs_from;
  std::vector<std::string> overrides;
  int episodes = 200, threads = -1;
  long long seed = 12345;
};

void add_eval_options(CLI::App* cmd, EvalArgs& a) {
  cmd->add_option("--checkpoint", a.checkpoint, "run folder (or its checkpoint/ folder)")
      ->required();
  cmd->add_option("--world", a.world, "world to evaluate in (default: the run's world)");
  cmd->add_option("--episodes", a.episodes, "evaluation episodes")->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--json", a.json, "write the results as JSON");
  cmd->add_option("--render", a.render, "draw the paths (.svg or .png)");
  cmd->add_option("--seed", a.seed, "seed of the evaluation targets")
      ->check(CLI::Range(0LL, 1LL << 62));
  cmd->add_option("--threads", a.threads, "thread budget")->check(CLI::Range(0, 1024));
  cmd->add_option("--pairs-from", a.pairs_from,
                  "a `batchnav plan --json` file: evaluate on its start/target pairs (its seed and "
                  "count) and compare the path lengths with its planners'")
      ->check(CLI::ExistingFile);
  cmd->add_option("overrides", a.overrides,
                  "env overrides, key=value (e.g. env.arrival_radius=0.3)");
}

// Says so when the evaluation's observation is scaled or laid out differently from training's
// (same width: allowed, e.g. another world).
void warn_on_observation_change(const Settings& t, const Settings& s) {
  std::string diff;
  auto cmp = [&](const char* key, double trained, double now) {
    if (trained != now)
      diff += std::string(" ") + key + " " + std::to_string(trained) + " -> " +
              std::to_string(now) + ";";
  };
  cmp("obs.range_norm", t.range_norm, s.range_norm);
  cmp("obs.distance_norm", t.distance_norm, s.distance_norm);
  cmp("obs.dra_distance_norm", t.dra_distance_norm, s.dra_distance_norm);
  cmp("obs.round_angles", t.round_angles, s.round_angles);
  cmp("sensor.fov_deg", t.sensor.fov_deg, s.sensor.fov_deg);
  cmp("sensor.range_max", t.sensor.range_max, s.sensor.range_max);
  cmp("sensor.no_return", t.sensor.no_return, s.sensor.no_return);
  if (t.obs_layout != s.obs_layout)
    diff += " obs.layout " + t.obs_layout + " -> " + s.obs_layout + ";";
  if (!diff.empty())
    std::fprintf(stderr, "eval: warning: the observation differs from training's:%s\n",
                 diff.c_str());
}

// The first 64 episodes' paths (more would not stay readable), each with its targets.
void draw_paths(const Settings& s, const EvalResult& r, const std::vector<std::vector<Vec2>>& paths,
                const std::vector<Vec2>& targets, const std::string& out) {
  BatchEnv env(s);
  Scene scene;
  scene.world = &env.world();
  scene.start = {s.start_x, s.start_y};
  scene.robot_radius = s.radius;
  scene.arrival_radius = float(r.arrival_radius_m);
  const size_t shown = std::min<size_t>(paths.size(), 64);
  for (size_t i = 0; i < shown; ++i) scene.paths.push_back(Path{paths[i], int(i)});
  const size_t per = size_t(std::max(1, s.target_count));  // targets per episode, in order
  for (size_t k = 0; k < targets.size() && k < shown * per; ++k)
    scene.targets.push_back({targets[k], int(k / per)});
  render_scene(scene, out);
  std::fprintf(stderr, "eval: drew %zu paths -> %s\n", scene.paths.size(), out.c_str());
}

// Whether `out` is a file inside the run folder `dir` (or a folder below it).
bool inside_run(const std::string& out, const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path run = fs::weakly_canonical(dir, ec);
  const fs::path rel = fs::weakly_canonical(out, ec).lexically_relative(run);
  return !ec && !rel.empty() && *rel.begin() != "..";
}

nlohmann::json read_plan_json(const std::string& file) {
  std::ifstream in(file);
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("--pairs-from " + file + ": not JSON (" + e.what() + ")");
  }
  for (const char* k : {"pairs", "seed", "start_goal", "planners", "world"})
    if (!j.contains(k))
      throw ConfigError("--pairs-from " + file + ": no '" + k +
                        "' (not a `batchnav plan --json` file)");
  if (int(j["start_goal"].size()) != j["pairs"].get<int>())
    throw ConfigError("--pairs-from " + file + ": start_goal does not hold 'pairs' pairs");
  return j;
}

// eval.json plus, per pair, the policy's path length beside each planner's smoothed one less
// the arrival radius (the policy's episode ends on the arrival circle), and per planner the
// median ratio and the ratio of the total lengths over the pairs both solved. The pairs must be the
// ones the evaluation met.
std::string compare_with_plan(const std::string& eval_text, const nlohmann::json& plan,
                              const std::string& file, const Settings& s, const EvalResult& r,
                              const std::vector<std::vector<Vec2>>& paths,
                              const std::vector<Vec2>& targets) {
  nlohmann::json out = nlohmann::json::parse(eval_text);
  const int n = plan["pairs"].get<int>();
  const std::string pw = plan["world"].get<std::string>(),
                    pm = plan.value("map_file", std::string());
  if (pw != s.world || pm != s.map_file)
    throw ConfigError("--pairs-from " + file + ": planned in world " + pw +
                      (pm.empty() ? "" : " with map.file " + pm) +
                      ", but this evaluation runs in " + s.world +
                      (s.map_file.empty() ? "" : " with map.file " + s.map_file) +
                      ": plan and eval must use the same world and target keys");
  for (int i = 0; i < n; ++i) {
    const auto& sg = plan["start_goal"][size_t(i)];
    const float gx = sg[1][0].get<float>(), gy = sg[1][1].get<float>();
    const float sx = sg[0][0].get<float>(), sy = sg[0][1].get<float>();
    if (gx != targets[size_t(i)].x || gy != targets[size_t(i)].y || sx != s.start_x ||
        sy != s.start_y)
      throw ConfigError(
          "--pairs-from " + file + ": pair " + std::to_string(i) + " is (" + std::to_string(sx) +
          ", " + std::to_string(sy) + ") -> (" + std::to_string(gx) + ", " + std::to_string(gy) +
          ") but this evaluation's episode " + std::to_string(i) + " goes to (" +
          std::to_string(targets[size_t(i)].x) + ", " + std::to_string(targets[size_t(i)].y) +
          "): plan and eval must use the same world and target keys (plan's world: " +
          plan["world"].get<std::string>() + ")");
  }
  nlohmann::json rows = nlohmann::json::array();
  nlohmann::json summary = nlohmann::json::object();
  std::vector<double> policy_len(size_t(n), -1.0);
  for (int i = 0; i < n; ++i) {
    const auto& p = paths[size_t(i)];
    const bool arrived = !p.empty() && std::hypot(p.back().x - targets[size_t(i)].x,
                                                  p.back().y - targets[size_t(i)].y) <=
                                           float(r.arrival_radius_m) + 1e-4f;
    double len = 0.0;
    for (size_t k = 1; k < p.size(); ++k)
      len += std::hypot(double(p[k].x) - p[k - 1].x, double(p[k].y) - p[k - 1].y);
    if (arrived) policy_len[size_t(i)] = len;
    rows.push_back({{"arrived", arrived}, {"path_length", len}});
  }
  // Per planner, over the pairs both solved: the median of the pairs' ratios and the ratio of
  // the total lengths. (Not the mean ratio: a target just outside the arrival circle gives a
  // reference of millimetres, and its ratio of hundreds would outweigh every other pair.)
  for (const auto& [name, pl] : plan["planners"].items()) {
    std::vector<double> ratios;
    double policy_sum = 0.0, ref_sum = 0.0;
    for (int i = 0; i < n; ++i) {
      const auto& res = pl["results"][size_t(i)];
      if (policy_len[size_t(i)] < 0.0 || !res["found"].get<bool>()) continue;
      // The policy stops on the arrival circle: the planner's path is counted to it too.
      const double ref = res["smoothed_length"].get<double>() - r.arrival_radius_m;
      if (ref <= 1e-6) continue;
      ratios.push_back(policy_len[size_t(i)] / ref);
      policy_sum += policy_len[size_t(i)], ref_sum += ref;
      rows[size_t(i)][name + "_to_arrival_circle"] = ref;
    }
    const bool any = !ratios.empty();
    summary[name] = {
        {"pairs_both_solved", ratios.size()},
        {"median_path_over_smoothed",
         any ? nlohmann::json(tail_median(ratios, ratios.size())) : nlohmann::json(nullptr)},
        {"total_path_over_smoothed",
         any ? nlohmann::json(policy_sum / ref_sum) : nlohmann::json(nullptr)}};
  }
  const double steps = r.mean_steps_all * r.episodes;
  out["pairs_from"] = file;
  out["against_planners"] = summary;
  out["decision_ms_per_robot_step"] = steps > 0 ? 1e3 * r.wall_s / steps : 0.0;
  out["pairs"] = rows;
  return out.dump(2) + "\n";
}

int run_eval(const EvalArgs& a) {
  const std::string dir = run_folder_of(a.checkpoint);
  // The outputs are checked before the evaluation, which may take minutes.
  if (!a.json.empty()) check_writable(a.json);
  if (!a.render.empty()) check_picture_path(a.render);
  // Writing into the run folder (D/eval.json, as the trainer does): only while no training
  // run holds it, and the folder is held meanwhile.
  std::unique_ptr<FolderLock> lock;
  if (has_checkpoint(dir) && ((!a.json.empty() && inside_run(a.json, dir)) ||
                              (!a.render.empty() && inside_run(a.render, dir))))
    lock = std::make_unique<FolderLock>(dir, "an evaluation writing into the run");
  LoadedCheckpoint ck = load_checkpoint(dir);
  const bool draw = !a.render.empty();
  int episodes = a.episodes;
  uint64_t seed = uint64_t(a.seed);
  nlohmann::json plan;
  if (!a.pairs_from.empty()) {
    plan = read_plan_json(a.pairs_from);
    episodes = plan["pairs"].get<int>();
    seed = plan["seed"].get<uint64_t>();
  }
  const bool keep_paths = draw || !a.pairs_from.empty();
  Settings s = eval_settings(ck.config.env, *ck.agent, a.world, a.overrides, episodes, keep_paths);
  if (!a.pairs_from.empty() && s.target_count > 0)
    throw ConfigError("--pairs-from: target.count = " + std::to_string(s.target_count) +
                      " (tours); a plan's pairs hold one target each: add target.count=0");
  if (a.threads >= 0) s.threads = a.threads;
  set_thread_budget(s.threads);
  warn_on_observation_change(ck.config.env, s);
  std::vector<std::vector<Vec2>> paths;
  std::vector<Vec2> targets;
  const EvalResult r = evaluate(*ck.agent, s, episodes, seed, keep_paths ? &paths : nullptr,
                                keep_paths ? &targets : nullptr);
  std::string json = eval_json(r, s.world, dir);
  if (!a.pairs_from.empty())
    json = compare_with_plan(json, plan, a.pairs_from, s, r, paths, targets);
  std::cout << json;
  if (!a.json.empty()) write_file_atomic(a.json, json);
  if (draw) draw_paths(s, r, paths, targets, a.render);
  return 0;
}

}  // namespace

Command add_eval(CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand("eval", "evaluate a trained policy deterministically");
  add_eval_options(cmd, *a);
  return {cmd, [a] { return run_eval(*a); }};
}

}  // namespace batchnav
