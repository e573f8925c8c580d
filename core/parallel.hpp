// One thread budget for the whole process. OpenMP runs the simulator's loops; oneTBB and Eigen
// are capped to the same number so that no two pools oversubscribe the cores.
//
// Work is split into fixed chunks of instances and every instance's update depends only on its
// own state and its own counter-based random stream, so results are bit-identical for any
// number of threads.
#pragma once

#include <algorithm>

namespace batchnav {

// n <= 0 selects the number of hardware threads. Returns the budget in force.
int set_thread_budget(int n);
int thread_budget();

// Calls f(begin, end) for consecutive chunks of [0, n) of `grain` items, in parallel, using no
// more threads than give each at least min_per_thread items (below that, waking a thread costs
// more than it saves).
template <class F>
void parallel_for_chunks(int n, int grain, F&& f, int min_per_thread = 1) {
  const int chunks = (n + grain - 1) / grain;
  const int threads =
      std::min({thread_budget(), chunks, std::max(1, n / std::max(1, min_per_thread))});
  if (threads <= 1) {  // no OpenMP region at all: a small batch pays no fork/join
    for (int c = 0; c < chunks; ++c) f(c * grain, std::min(n, (c + 1) * grain));
    return;
  }
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int c = 0; c < chunks; ++c) f(c * grain, std::min(n, (c + 1) * grain));
}

}  // namespace batchnav
