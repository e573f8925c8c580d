#include "app/common.hpp"

#include <spawn.h>
#include <sys/wait.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

#include "core/rng.hpp"
#include "envs/actions_csv.hpp"

extern char** environ;

namespace batchnav {

const CLI::Validator kNonNegative(
    [](std::string& v) {
      return (!v.empty() && v[0] == '-') ? std::string("must be >= 0, got ") + v : std::string();
    },
    "NONNEGATIVE");

void add_common(CLI::App* cmd, CommonArgs& c, bool with_world) {
  if (with_world) cmd->add_option("--world", c.world, "world preset (see `batchnav worlds`)");
  cmd->add_option("--config", c.config_file, "YAML config file")->check(CLI::ExistingFile);
  cmd->add_option("--threads", c.threads, "thread budget (0 = all hardware threads)")
      ->check(CLI::Range(0, 1024));
  cmd->add_option("overrides", c.overrides, "config overrides, key=value");
}

Settings settings_of(const CommonArgs& c) {
  std::vector<std::string> ov = c.overrides;
  if (c.threads >= 0) ov.push_back("run.threads=" + std::to_string(c.threads));
  return resolve_settings(c.world, c.config_file, ov);
}

void add_rollout_options(CLI::App* cmd, RolloutArgs& r, int max_steps, int max_envs,
                         const std::string& out_help) {
  cmd->add_option("--seed", r.seed, "seed (default: run.seed)")->check(kNonNegative);
  cmd->add_option("--actions", r.actions, "CSV of step,env,a0,a1 rows, or 'random'");
  cmd->add_option("--steps", r.steps, "steps")->check(CLI::Range(1, max_steps));
  r.envs_option =
      cmd->add_option("--envs", r.envs, "instances (default: run.n_envs from --config, else 4)")
          ->check(CLI::Range(1, max_envs));
  cmd->add_option("--out", r.out, out_help)->required();
}

namespace {
bool has_key(const std::vector<std::string>& overrides, const std::string& key) {
  for (const auto& o : overrides)
    if (o.rfind(key + "=", 0) == 0) return true;
  return false;
}
}  // namespace

Settings rollout_settings(const CommonArgs& c, const RolloutArgs& r) {
  std::vector<std::string> ov = c.overrides;
  const bool envs_given = r.envs_option != nullptr && r.envs_option->count() > 0;
  if (envs_given || (c.config_file.empty() && !has_key(c.overrides, "run.n_envs")))
    ov.insert(ov.begin(), "run.n_envs=" + std::to_string(r.envs));
  if (r.seed >= 0) ov.insert(ov.begin(), "run.seed=" + std::to_string(r.seed));
  if (c.threads >= 0) ov.push_back("run.threads=" + std::to_string(c.threads));
  return resolve_settings(c.world, c.config_file, ov);
}

namespace {
void random_actions(uint64_t seed, int step, int envs, float* out) {
  for (int i = 0; i < envs; ++i) {
    CounterRng rng(stream_key(seed, uint64_t(i), uint64_t(RngPurpose::kPolicy), uint64_t(step)));
    out[2 * i] = rng.uniform();
    out[2 * i + 1] = rng.uniform(-1.0f, 1.0f);
  }
}
}  // namespace

void run_rollout(BatchEnv& env, const std::string& actions, int steps,
                 const std::function<void(int)>& after_step) {
  const int n = env.n_envs();
  if (actions == "random") {
    for (int t = 0; t < steps; ++t) {
      random_actions(env.seed(), t, n, env.action_block());
      env.step();
      after_step(t);
    }
    return;
  }
  ActionsCsv file(actions, n);
  for (int t = 0; t < steps; ++t) {
    file.read_step(t, env.action_block());
    env.step();
    after_step(t);
  }
  file.finish();
}

int run_figures_script(const std::string& who, const std::string& name, const char* env_override,
                       const std::vector<std::string>& args) {
  const char* e = std::getenv(env_override);
  const std::string script = e ? e : std::string(BATCHNAV_SOURCE_DIR) + "/scripts/" + name;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(script, ec)) {
    std::fprintf(stderr, "%s: no figures: %s is missing\n", who.c_str(), script.c_str());
    return 1;
  }
  std::fflush(stdout);
  std::vector<std::string> words = {"python3", script};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawnp(&pid, "python3", nullptr, nullptr, argv.data(), environ) != 0)
    throw std::runtime_error(who + ": cannot start python3 for the figures");
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "%s: the figures failed (%s)\n", who.c_str(), script.c_str());
    return 1;
  }
  return 0;
}

}  // namespace batchnav
