// `batchnav render`: a rollout drawn (app/picture.hpp): the map, each env's paths (a collision
// or a timeout starts a new one) and every target it was given, in its colour.
#include <cstdio>
#include <memory>
#include <stdexcept>

#include "app/common.hpp"
#include "app/picture.hpp"
#include "core/memory.hpp"
#include "core/parallel.hpp"

namespace batchnav {

namespace {

struct RenderArgs {
  CommonArgs common;
  RolloutArgs rollout;
};

bool ends_with(const std::string& s, const std::string& end) {
  return s.size() >= end.size() && s.compare(s.size() - end.size(), end.size(), end) == 0;
}

int run_render(const RenderArgs& a) {
  const RolloutArgs& r = a.rollout;
  check_picture_path(r.out);  // before the rollout, which may take minutes
  const Settings s = rollout_settings(a.common, r);
  // Every env's path keeps a point per step until the picture is drawn: about 16 bytes per
  // point in the scene (a Vec2 and the vector's room to grow) and, for an SVG, about 160 more
  // in Cairo's drawing and the file's text (measured: 64 envs x 100000 steps).
  const double points = double(s.n_envs) * (double(r.steps) + 1);
  check_memory(points * (ends_with(r.out, ".svg") ? 176 : 16),
               "render of run.n_envs = " + std::to_string(s.n_envs) + " x --steps " +
                   std::to_string(r.steps) + " (" + std::to_string(int64_t(points)) +
                   " path points)");
  set_thread_budget(s.threads);
  BatchEnv env(s);
  const BatchState& st = env.state();
  Scene scene;
  scene.world = &env.world();
  scene.start = {s.start_x, s.start_y};
  scene.robot_radius = s.radius;
  scene.arrival_radius = s.arrival_radius;
  std::vector<Path> open(st.n);
  for (int i = 0; i < st.n; ++i) {
    open[i].env = i;
    open[i].points.push_back({st.x[i], st.y[i]});
    scene.targets.push_back({{st.target_x[i], st.target_y[i]}, i});
  }
  run_rollout(env, r.actions, r.steps, [&](int) {
    for (int i = 0; i < st.n; ++i) {
      if (st.outcome[i] == kCollision || st.outcome[i] == kTimeout) {
        scene.paths.push_back(std::move(open[i]));
        open[i] = Path{{}, i};
      }
      open[i].points.push_back({st.x[i], st.y[i]});
      if (st.outcome[i] != kNoOutcome)
        scene.targets.push_back({{st.target_x[i], st.target_y[i]}, i});
    }
  });
  for (auto& p : open) scene.paths.push_back(std::move(p));
  for (int j = 0; j < st.n_moving; ++j) {
    scene.moving.push_back({st.moving_x[j], st.moving_y[j]});
    scene.moving_angle.push_back(st.moving_a[j]);
  }
  render_scene(scene, r.out);
  std::fprintf(stderr, "render: %s, %d envs x %d steps -> %s\n", s.world.c_str(), st.n, r.steps,
               r.out.c_str());
  return 0;
}

}  // namespace

Command add_render(CLI::App& app) {
  auto a = std::make_shared<RenderArgs>();
  a->rollout.steps = 200;
  CLI::App* cmd =
      app.add_subcommand("render", "draw the map, robot paths and targets (.svg or .png)");
  add_common(cmd, a->common);
  add_rollout_options(cmd, a->rollout, 100000, 4096, "output picture (.svg or .png)");
  return {cmd, [a] { return run_render(*a); }};
}

}  // namespace batchnav
