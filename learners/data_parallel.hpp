// Data-parallel gradients with results that do not depend on the thread count.
//
// A batch is cut into fixed chunks (their number and sizes depend on the batch alone); each
// chunk's gradient goes into a buffer of its own, on whichever of the pool's threads takes it;
// the buffers are then added in chunk order, element by element: g = ((g_0 + g_1) + g_2) + ...
// The sum is the same bits for 1, 2 or N threads, since neither the chunks nor the order of the
// additions depend on who computed what. Chunks run in waves of kWave so that the buffers take
// kWave x n_params floats whatever the batch (the order of the additions is still the chunks').
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "core/parallel.hpp"
#include "learners/agent.hpp"
#include "learners/network.hpp"

namespace batchnav {

class GradientChunks {
 public:
  static constexpr int kWave = 16;  // chunks whose buffers exist at once

  // Threads a call over n_chunks chunks may run on: slot < slots(n_chunks) in run()'s body.
  static int slots(int n_chunks) { return parallel_threads(std::min(n_chunks, kWave), 1); }

  // Sets out[0, n_params) to the sum over c in [0, n_chunks) of chunk c's gradient, where
  // body(c, slot, g) writes chunk c's gradient to g (every one of its n_params floats: g holds
  // another chunk's on entry), using the workspaces of `slot` (the running thread's: no two
  // chunks run on one slot at once). body's other results (loss sums) go into per-chunk slots
  // of the caller's, added in order after. Allocates only when n_params or the wave grows.
  template <class Body>
  void run(int n_chunks, int64_t n_params, float* out, Body&& body) {
    if (n_chunks <= 1) {  // the chunk's gradient is the sum: straight into out
      if (n_chunks == 1)
        body(0, 0, out);
      else
        std::fill(out, out + n_params, 0.0f);
      return;
    }
    const int wave = std::min(n_chunks, kWave);
    if (buffers_.size() < size_t(wave) * size_t(n_params))
      buffers_.resize(size_t(wave) * size_t(n_params));
    for (int first = 0; first < n_chunks; first += wave) {
      const int count = std::min(wave, n_chunks - first);
      // Chunk 0 writes straight into out (g_0 is the sum's first term); the others into
      // the wave's buffers, added to out in chunk order.
      const int skip = first == 0 ? 1 : 0;
      auto buffer = [&](int k) { return buffers_.data() + size_t(k) * size_t(n_params); };
      parallel_for_chunks(count, 1, [&](int b, int e) {
        for (int k = b; k < e; ++k) body(first + k, worker_index(), k < skip ? out : buffer(k));
      });
      parallel_for_chunks(int((n_params + kAddGrain - 1) / kAddGrain), 1, [&](int b, int e) {
        const int64_t lo = int64_t(b) * kAddGrain, hi = std::min(n_params, int64_t(e) * kAddGrain);
        for (int k = skip; k < count; ++k) {
          const float* g = buffer(k);
          for (int64_t i = lo; i < hi; ++i) out[i] += g[i];
        }
      });
    }
  }

 private:
  static constexpr int64_t kAddGrain = 1 << 15;  // floats per task of the sum
  std::vector<float> buffers_;
};

// f(k, lo, hi) for every block [lo, hi) of at most kBlock elements of arrays k = 0 .. count - 1
// (sizes(k) elements each), all blocks tasks of one parallel loop: for element-wise work over
// parameter arrays (Adam, soft updates, sums of gradient buffers), whose bits do not depend on
// how the elements are split.
inline constexpr int64_t kBlock = 1 << 15;
template <class Sizes, class F>
void for_blocks(int count, Sizes&& sizes, F&& f) {
  int tasks = 0;
  for (int k = 0; k < count; ++k) tasks += int((sizes(k) + kBlock - 1) / kBlock);
  parallel_for_chunks(tasks, 1, [&](int b, int e) {
    int k = 0, first = 0;  // array k's blocks are tasks [first, first + its block count)
    for (int t = b; t < e; ++t) {
      for (;;) {
        const int blocks = int((sizes(k) + kBlock - 1) / kBlock);
        if (t < first + blocks) break;
        first += blocks, ++k;
      }
      const int64_t lo = int64_t(t - first) * kBlock;
      f(k, lo, std::min(sizes(k), lo + kBlock));
    }
  });
}

// Each thread slot's buffers for the chunk widths in use (a run has a few: its batches' full
// chunks and shorter last ones), so that a slot's workspaces keep their shape from one chunk
// to the next and nothing reallocates. B has a member `width` (0: unused).
template <class B, size_t K = 4>
class SlotBuffers {
 public:
  void reserve(int slots) {
    if (slots_.size() < size_t(slots)) slots_.resize(size_t(slots));
  }
  B& get(int slot, int64_t width) {
    std::array<B, K>& s = slots_[size_t(slot)];
    for (B& b : s)
      if (b.width == width) return b;
    for (B& b : s)
      if (b.width == 0) return b.width = width, b;
    s[0].width = width;  // more widths than K (not reached): reuse, reallocating
    return s[0];
  }

 private:
  std::vector<std::array<B, K>> slots_;
};

// A network's forward over n samples (columns) in fixed chunks of at most kChunk on the pool's
// threads: the chunks depend on n alone, so each sample's output is the same bits for any
// thread count (and for n <= kChunk the one forward it was before).
class ChunkedForward {
 public:
  static constexpr int kChunk = 256;

  // out(first, cols, y) for each chunk, y its output (output_dim x cols); called on the thread
  // that ran the chunk, so out must only write the chunk's own columns.
  template <class Out>
  void run(const Network& net, const float* in, int in_dim, int n, Out&& out) {
    const int chunks = (n + kChunk - 1) / kChunk;
    if (chunks == 0) return;
    const int width = (n + chunks - 1) / chunks;
    buffers_.reserve(parallel_threads(chunks, 1));
    parallel_for_chunks(chunks, 1, [&](int b, int e) {
      for (int c = b; c < e; ++c) {
        const int first = c * width, cols = std::min(width, n - first);
        Workspace& ws = buffers_.get(worker_index(), cols).ws;
        ConstMatrixMap x(in + int64_t(first) * in_dim, in_dim, cols);
        out(first, cols, net.forward(ws, &x));
      }
    });
  }

  // The deterministic policy (agent.hpp mean_actions) over the chunks: the actor's output for
  // obs (n x obs_dim, row-major) clamped to the action bounds, into actions (n x 2).
  void mean_actions(const Network& actor, const float* obs, int obs_dim, int n, float* actions) {
    run(actor, obs, obs_dim, n, [&](int first, int cols, const Matrix& mean) {
      for (int q = 0; q < cols; ++q) {
        actions[2 * (first + q)] = clamp_a0(mean(0, q));
        actions[2 * (first + q) + 1] = clamp_a1(mean(1, q));
      }
    });
  }

 private:
  struct Buffer {
    int64_t width = 0;
    Workspace ws;
  };
  SlotBuffers<Buffer> buffers_;
};

}  // namespace batchnav
