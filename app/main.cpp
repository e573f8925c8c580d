// The batchnav command-line program: one subcommand per file (app/<command>.cpp, declared in
// app/common.hpp); this file builds the CLI11 app and runs the command given. Every command
// accepts config overrides as trailing key=value words (`batchnav config` lists the keys).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <vector>

#include "app/common.hpp"

int main(int argc, char** argv) {
  using namespace batchnav;
  CLI::App app{"batchnav: batch LiDAR navigation simulator"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "batchnav 0.1.0");
  const std::vector<Command> commands = {add_worlds(app), add_config(app), add_rollout(app),
                                         add_render(app), add_bench(app),  add_train(app),
                                         add_eval(app),   add_sweep(app),  add_repro(app),  add_plan(app)};
  CLI11_PARSE(app, argc, argv);
  try {
    for (const Command& c : commands)
      if (c.cli->parsed()) return c.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "batchnav: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
