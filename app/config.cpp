// `batchnav config`: the resolved simulator configuration as YAML (--describe: with each key's
// help and allowed range).
#include <iostream>
#include <memory>

#include "app/common.hpp"

namespace batchnav {

namespace {

struct ConfigArgs {
  CommonArgs common;
  bool describe = false;
};

int run_config(const ConfigArgs& a) {
  Settings s = settings_of(a.common);
  const int readings = s.sensor.n_rays / s.sensor.pool;
  std::cout << "# derived: " << readings << " LiDAR readings per instance, observation width "
            << observation_dim(s) << " (" << s.obs_layout
            << "), 2 actions\n";
  std::cout << bind_settings(s).to_yaml(a.describe);
  return 0;
}

}  // namespace

Command add_config(CLI::App& app) {
  auto a = std::make_shared<ConfigArgs>();
  CLI::App* cmd = app.add_subcommand("config", "print the resolved configuration as YAML");
  add_common(cmd, a->common);
  cmd->add_flag("--describe", a->describe, "add each key's help and allowed range");
  return {cmd, [a] { return run_config(*a); }};
}

}  // namespace batchnav
