// `batchnav worlds`: the world presets, one line each; --info: what a world (a preset, or one
// whose geometry a map.file replaced) is built of; --export: a world as a ROS map_server map.
#include "envs/worlds.hpp"

#include <cstdio>
#include <filesystem>
#include <memory>

#include "app/common.hpp"
#include "core/atomic_file.hpp"
#include "core/map_file.hpp"

namespace batchnav {

namespace {

struct WorldsArgs {
  CommonArgs common;
  std::vector<std::string> export_to;  // NAME DIR
  float resolution = 0.05f;
  bool info = false;
};

void print_info(const World& w) {
  std::printf("world %s: %d colliders (%zu boxes, %zu segments, %zu circles), %zu moving obstacles",
              w.name.c_str(), w.map.n_colliders(), w.map.boxes().size(), w.map.segments().size(),
              w.map.circles().size(), w.moving.size());
  const Aabb b = w.map.bounds();
  std::printf(", bounds [%.3g, %.3g] x [%.3g, %.3g] m\n", b.min_x, b.max_x, b.min_y, b.max_y);
  if (const auto& m = w.map_source) {
    if (m->grid.value.empty()) {
      std::printf(
          "map %s: %d models, %d boxes and %d circles in the scan plane, %zu collisions "
          "not supported\n",
          m->file.c_str(), m->models, m->boxes, m->circles, m->skipped.size());
      for (const auto& n : m->notes) std::printf("  note: %s\n", n.c_str());
    } else {
      std::printf(
          "map %s: %d x %d cells of %.4g m, %d blocked (%d unknown in the image), merged "
          "into %d boxes\n",
          m->file.c_str(), m->width, m->height, m->resolution, m->blocked, m->unknown, m->boxes);
    }
  }
}

int run_export(const WorldsArgs& a) {
  CommonArgs c = a.common;
  if (!c.world.empty() && c.world != a.export_to[0])
    throw ConfigError("--world " + c.world + " and --export " + a.export_to[0] +
                      " name two worlds");
  c.world = a.export_to[0];
  const Settings s = settings_of(c);
  const World w = build_world(s);
  const std::string dir = a.export_to[1];
  create_directories_durable(dir);
  OccupancyGrid g;
  if (w.map_source && !w.map_source->grid.value.empty()) {
    g = w.map_source->grid;  // a loaded map goes back out as it came in
  } else {
    if (w.map.n_colliders() == 0) throw ConfigError("world " + w.name + " has no static colliders");
    Aabb b = w.map.bounds();
    const float margin = 2.0f * a.resolution;
    b = {b.min_x - margin, b.min_y - margin, b.max_x + margin, b.max_y + margin};
    const double cells =
        double((b.max_x - b.min_x) / a.resolution) * double((b.max_y - b.min_y) / a.resolution);
    if (cells > double(kMaxMapCells))
      throw ConfigError("--resolution " + std::to_string(a.resolution) + " gives " +
                        std::to_string(cells) + " cells for world " + w.name + " (at most " +
                        std::to_string(kMaxMapCells) + ")");
    g = rasterize(w.map, a.resolution, b);
  }
  const std::string yaml = (std::filesystem::path(dir) / (w.name + ".yaml")).string();
  const std::string image = save_map_yaml(g, yaml);
  int occupied = 0;
  for (int8_t v : g.value) occupied += v == 100;
  std::printf("worlds: wrote %s and %s (%d x %d cells of %.4g m, %d occupied, origin %.4g, %.4g)\n",
              yaml.c_str(), image.c_str(), g.width, g.height, g.resolution, occupied, g.origin_x,
              g.origin_y);
  if (!w.moving.empty())
    std::printf("worlds: the %zu moving obstacles are not part of a static map; not written\n",
                w.moving.size());
  if (w.zones.n_colliders() > 0)
    std::printf("worlds: the %d impassable zones (not obstacles to the LiDAR) are not written\n",
                w.zones.n_colliders());
  return 0;
}

}  // namespace

Command add_worlds(CLI::App& app) {
  auto a = std::make_shared<WorldsArgs>();
  CLI::App* cmd = app.add_subcommand("worlds", "list the world presets; --info, --export a world");
  add_common(cmd, a->common);
  cmd->add_option("--export", a->export_to,
                  "write world NAME (with any map.file=... override) to DIR as map_server "
                  "YAML + PGM")
      ->expected(2)
      ->allow_extra_args(false)
      ->type_name("NAME DIR");
  cmd->add_option("--resolution", a->resolution, "cell size of --export, m")
      ->check(CLI::Range(1e-3f, 100.0f));
  cmd->add_flag("--info", a->info, "what the world (--world, map.file=...) is built of");
  return {cmd, [a] {
            if (!a->export_to.empty()) return run_export(*a);
            if (a->info) {
              print_info(build_world(settings_of(a->common)));
              return 0;
            }
            for (const auto& p : world_presets())
              std::printf("%-18s %s\n", p.name.c_str(), p.description.c_str());
            return 0;
          }};
}

}  // namespace batchnav
