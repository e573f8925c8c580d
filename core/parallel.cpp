#include "core/parallel.hpp"

#include <omp.h>
#include <tbb/global_control.h>

#include <memory>
#include <thread>

namespace batchnav {

namespace {
int g_budget = 1;
std::unique_ptr<tbb::global_control> g_tbb_limit;
}  // namespace

int set_thread_budget(int n) {
  if (n <= 0) n = int(std::max(1u, std::thread::hardware_concurrency()));
  g_budget = n;
  omp_set_num_threads(n);
  g_tbb_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                      size_t(n));
  return g_budget;
}

int thread_budget() {
  return g_budget;
}

}  // namespace batchnav
