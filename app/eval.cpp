// `batchnav eval`: a trained policy's deterministic evaluation (learners/trainer.hpp
// evaluate), printed and optionally written as JSON, its paths optionally drawn.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "app/common.hpp"
#include "app/picture.hpp"
#include "core/atomic_file.hpp"
#include "core/folder_lock.hpp"
#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

namespace {

struct EvalArgs {
  std::string checkpoint, world, json, render;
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
  Settings s = eval_settings(ck.config.env, *ck.agent, a.world, a.overrides, a.episodes, draw);
  if (a.threads >= 0) s.threads = a.threads;
  set_thread_budget(s.threads);
  warn_on_observation_change(ck.config.env, s);
  std::vector<std::vector<Vec2>> paths;
  std::vector<Vec2> targets;
  const EvalResult r = evaluate(*ck.agent, s, a.episodes, uint64_t(a.seed), draw ? &paths : nullptr,
                                draw ? &targets : nullptr);
  const std::string json = eval_json(r, s.world, dir);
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
