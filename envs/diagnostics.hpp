// Diagnostics of the step for bench/ (not part of the env API): a probe called around every
// chunk, on the thread that steps it.
#pragma once

#include "envs/env.hpp"

namespace batchnav {

struct EnvDiagnostics {
  using ChunkProbe = BatchEnv::ChunkProbe;
  // probe(ctx, b, e, false) before and probe(ctx, b, e, true) after each chunk [b, e);
  // nullptr (the default) turns it off.
  static void set_chunk_probe(BatchEnv& env, ChunkProbe probe, void* ctx) {
    env.probe_ = probe;
    env.probe_ctx_ = ctx;
  }
};

}  // namespace batchnav
