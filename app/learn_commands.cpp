#include "app/learn_commands.hpp"

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "app/render.hpp"
#include "core/atomic_file.hpp"
#include "core/parallel.hpp"
#include "learners/trainer.hpp"

namespace batchnav {

void add_train_options(CLI::App* cmd, TrainArgs& a) {
  cmd->add_option("--preset", a.preset, "training preset (--list shows them)");
  cmd->add_option("--config", a.config_file, "YAML config file")->check(CLI::ExistingFile);
  cmd->add_option("--envs", a.envs, "parallel instances (run.n_envs)")
      ->check(CLI::Range(1, 1 << 24));
  cmd->add_option("--threads", a.threads, "thread budget (0 = all hardware threads)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("--steps", a.steps, "env steps to train (train.steps)")
      ->check(CLI::Range(1LL, 1LL << 50));
  cmd->add_option("--seed", a.seed, "seed (run.seed)")->check(CLI::Range(0LL, 1LL << 62));
  cmd->add_option("--out", a.out, "run folder (default runs/<preset>-seed<S>)");
  cmd->add_option("--resume", a.resume, "continue the run in this folder from its checkpoint");
  cmd->add_flag("--quiet", a.quiet, "no progress lines");
  cmd->add_flag("--print-config", a.print_config, "print the resolved config and exit");
  cmd->add_flag("--describe", a.describe,
                "with --print-config: add each key's help and allowed range");
  cmd->add_flag("--list", a.list, "list the training presets and exit");
  cmd->add_option("overrides", a.overrides, "config overrides, key=value");
}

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

int cmd_train(const TrainArgs& a) {
  if (a.list) {
    for (const auto& p : train_presets())
      std::printf("%-34s %-16s %s\n", p.name.c_str(), p.world.c_str(), p.description.c_str());
    return 0;
  }
  TrainOptions opts;
  opts.quiet = a.quiet;
  if (!a.resume.empty()) {
    if (!a.preset.empty() || !a.config_file.empty() || !a.overrides.empty() || a.envs >= 0 ||
        a.steps >= 0 || a.seed >= 0)
      throw std::runtime_error(
          "--resume continues a run with its own config: drop --preset, --config, --envs, "
          "--steps, --seed and key=value overrides");
    opts.out_dir = a.resume;
    opts.resume = true;
    RunConfig unused;
    const TrainSummary s = train(unused, opts);
    return s.env_steps > 0 ? 0 : 1;
  }
  std::vector<std::string> ov = a.overrides;
  if (a.envs >= 0) ov.push_back("run.n_envs=" + std::to_string(a.envs));
  if (a.threads >= 0) ov.push_back("run.threads=" + std::to_string(a.threads));
  if (a.steps >= 0) ov.push_back("train.steps=" + std::to_string(a.steps));
  if (a.seed >= 0) ov.push_back("run.seed=" + std::to_string(a.seed));
  RunConfig c = resolve_run_config(a.preset, a.config_file, ov);
  if (a.describe && !a.print_config)
    throw std::runtime_error("--describe goes with --print-config");
  if (a.print_config) {
    std::cout << bind_run_config(c).to_yaml(a.describe);
    return 0;
  }
  opts.out_dir = a.out;
  if (opts.out_dir.empty())
    opts.out_dir = "runs/" + (c.preset.empty() ? c.env.world + "_" + c.train.algo : c.preset) +
                   "-seed" + std::to_string(c.env.seed);
  if (std::filesystem::exists(std::filesystem::path(opts.out_dir) / "checkpoint" /
                              "checkpoint.json"))
    throw std::runtime_error(opts.out_dir + " already holds a run: continue it with --resume " +
                             opts.out_dir + ", or choose another --out");
  train(c, opts);
  return 0;
}

int cmd_eval(const EvalArgs& a) {
  namespace fs = std::filesystem;
  std::string dir = a.checkpoint;
  if (fs::path(dir).filename() == "checkpoint") dir = fs::path(dir).parent_path().string();
  LoadedCheckpoint ck = load_checkpoint(dir);
  Settings s = ck.config.env;
  if (!a.world.empty() && a.world != s.world) {
    s = resolve_settings(a.world, "", a.overrides);
  } else {
    ConfigSchema schema = bind_settings(s);
    for (const auto& o : a.overrides) schema.set_override(o);
    validate_settings(s);
  }
  if (a.threads >= 0) s.threads = a.threads;
  set_thread_budget(s.threads);
  s.n_envs = a.episodes;
  {
    BatchEnv probe(s);  // the observation must be the one the policy was trained on
    const int want = observation_dim(ck.config.env);
    if (probe.obs_dim() != want)
      throw std::runtime_error(
          "eval: world " + s.world + " gives " + std::to_string(probe.obs_dim()) +
          "-wide observations; the checkpoint's policy takes " + std::to_string(want));
  }
  {  // same width, but scaled or laid out differently: allowed (another world), said aloud
    const Settings& t = ck.config.env;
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
  std::vector<std::vector<Vec2>> paths;
  std::vector<Vec2> targets;
  const bool draw = !a.render.empty();
  const EvalResult r = evaluate(*ck.agent, s, a.episodes, uint64_t(a.seed), draw ? &paths : nullptr,
                                draw ? &targets : nullptr);
  const std::string json = eval_json(r, s.world, dir);
  std::cout << json;
  if (!a.json.empty()) write_file_atomic(a.json, json);
  if (draw) {
    BatchEnv env(s);
    Scene scene;
    scene.world = &env.world();
    scene.start = {s.start_x, s.start_y};
    scene.robot_radius = s.radius;
    scene.targets = targets;
    for (size_t i = 0; i < paths.size() && i < 64; ++i)  // at most 64 paths stay readable
      scene.paths.push_back(Path{paths[i], int(i)});
    const size_t per = size_t(std::max(1, s.target_count));  // targets per episode
    scene.targets.resize(std::min<size_t>(scene.targets.size(), 64 * per));
    render_scene(scene, a.render);
    std::fprintf(stderr, "eval: drew %zu paths -> %s\n", scene.paths.size(), a.render.c_str());
  }
  return 0;
}

}  // namespace batchnav
