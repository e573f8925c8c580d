// Learner throughput, shared by `batchnav bench` and the Google Benchmark binary.
//
// What is counted:
//   ddpg       gradient steps per second: one step = sample a minibatch from a 100 000-transition
//              replay, critic target and TD update, actor update through the critic, Adam on
//              both, soft update of both targets (the reference D1 networks, 400-300).
//   ppo        seconds per full-batch epoch on 8000 samples: actor forward, clipped-surrogate
//              gradient, actor backward and Adam; critic forward, MSE gradient, backward and Adam.
//   inference  samples per second of the deterministic actor on one batch.
//   env+inference / env+training   robot steps per second of the whole loop (BenchRow).
// bench/torch_learners.py measures the same updates in PyTorch.
#pragma once

#include <functional>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "bench/bench_lib.hpp"

namespace batchnav {

struct LearnerRow {
  std::string impl = "batchnav";  // batchnav | pytorch
  std::string algo;               // ddpg | ppo | inference
  std::string network;            // mlp400-300 | residual
  int minibatch = 0;
  int threads = 1;
  double updates_per_s = 0.0;   // ddpg
  double epoch_s = 0.0;         // ppo
  double samples_per_s = 0.0;   // inference
  std::vector<double> windows;  // when the figure is their median (ddpg, ppo)
  std::string blas;             // pytorch: the BLAS it used (bench/torch_learners.py)
};

double measure_inference(const std::string& network, int batch, double seconds);

// The whole loop on tb3_8x8_simple with 10 rays: the deterministic residual actor for every
// instance each step ("env+inference"), or a training preset's full loop of act, step,
// observe and update ("env+training").
double measure_env_inference(int n_envs, int threads, double seconds);

// A training preset's whole loop on `threads` threads, warmed up (past DDPG's random steps and
// learning_starts) when built; window(s) runs whole cycles for at least s seconds and returns
// robot steps per second. Two loops (1 and 2 threads) alternate windows in one run.
class TrainingLoop {
 public:
  TrainingLoop(const std::string& preset, int threads);
  ~TrainingLoop();
  double window(double seconds);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Windows of each variant, taken in turn (variant 0, 1, ..., 0, 1, ...) `rounds` times, so that
// all of them see the same machine: windows[v][r] is variant v's figure in round r.
struct Interleaved {
  std::vector<std::vector<double>> windows;
};
Interleaved measure_interleaved(const std::vector<std::function<double()>>& variants, int rounds);
double median_of(std::vector<double> v);

// DDPG gradient steps per second, and PPO seconds per full-batch epoch, at each thread count of
// `threads` in turn (one agent: the same weights and replay for every window).
Interleaved ddpg_update_windows(int minibatch, const std::vector<int>& threads, double window_s,
                                int rounds);
Interleaved ppo_epoch_windows(const std::string& network, int samples,
                              const std::vector<int>& threads, double window_s, int rounds);

std::vector<LearnerRow> learner_rows(bool quick, double seconds);
std::string learner_table(const std::vector<LearnerRow>& rows,
                          const std::vector<LearnerRow>& torch_rows);
// The rows as the "learner_rows" array of `batchnav bench --json` (bench_lib.hpp bench_json).
nlohmann::ordered_json learner_json(const std::vector<LearnerRow>& rows);
// The rows of the JSON array bench/torch_learners.py writes, or the learner_rows of a
// `batchnav bench --json` file: those of algo ddpg, ppo and inference (others, such as the
// script's sgemm row, are skipped). Throws std::runtime_error naming the file on a file that
// cannot be read or is not such JSON, naming the row on a row that lacks a field, and refusing
// a PyTorch row whose "blas" is missing or not OpenBLAS (batchnav's learners use OpenBLAS: the
// comparison would be of two BLAS libraries).
std::vector<LearnerRow> read_torch_rows(const std::string& path);

}  // namespace batchnav
