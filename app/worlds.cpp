// `batchnav worlds`: the world presets, one line each.
#include "envs/worlds.hpp"

#include <cstdio>

#include "app/common.hpp"

namespace batchnav {

Command add_worlds(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("worlds", "list the world presets");
  return {cmd, [] {
            for (const auto& p : world_presets())
              std::printf("%-18s %s\n", p.name.c_str(), p.description.c_str());
            return 0;
          }};
}

}  // namespace batchnav
