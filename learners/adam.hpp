// Adam with PyTorch's semantics (torch.optim.Adam, amsgrad off): bias-corrected moments, eps
// added to the bias-corrected root of the second moment, optional L2 weight decay added to the
// gradient. One loop over the flat parameter array. Optional gradient-norm clipping as
// torch.nn.utils.clip_grad_norm_ (total 2-norm over all parameters, scale max_norm / (norm +
// 1e-6)).
#pragma once

#include <cstdint>
#include <vector>

namespace batchnav {

struct AdamSettings {
  float lr = 1e-3f;
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;
  float weight_decay = 0.0f;
  float max_grad_norm = 0.0f;  // 0: no clipping
};

class Adam {
 public:
  Adam() = default;
  Adam(int64_t n, const AdamSettings& s) { reset(n, s); }
  void reset(int64_t n, const AdamSettings& s);
  // One step on params from grads (grads are read, and scaled when clipped). Returns the
  // gradient norm before clipping (0 if clipping is off and not asked for).
  float step(std::vector<float>& params, std::vector<float>& grads);
  // The same step in two parts, for callers that run the element loop on several threads:
  // begin() clips grads (the norm over all of them) and counts the step, returning the norm;
  // apply() then updates elements [lo, hi). Each element is updated on its own, so any split
  // of [0, n) into apply() calls gives the bits of step().
  float begin(std::vector<float>& params, std::vector<float>& grads);
  void apply(std::vector<float>& params, const std::vector<float>& grads, int64_t lo, int64_t hi);

  AdamSettings settings;
  std::vector<float> m, v;  // first and second moments, one contiguous array each
  int64_t t = 0;            // steps taken
};

// Total 2-norm of a gradient array.
float grad_norm(const std::vector<float>& g);

}  // namespace batchnav
