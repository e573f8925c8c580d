#include "learners/adam.hpp"

#include <cmath>
#include <stdexcept>

namespace batchnav {

void Adam::reset(int64_t n, const AdamSettings& s) {
  settings = s;
  m.assign(size_t(n), 0.0f);
  v.assign(size_t(n), 0.0f);
  t = 0;
}

float grad_norm(const std::vector<float>& g) {
  double s = 0.0;
  for (float x : g) s += double(x) * double(x);
  return float(std::sqrt(s));
}

float Adam::step(std::vector<float>& params, std::vector<float>& grads) {
  const float norm = begin(params, grads);
  apply(params, grads, 0, int64_t(m.size()));
  return norm;
}

float Adam::begin(std::vector<float>& params, std::vector<float>& grads) {
  if (params.size() != m.size() || grads.size() != m.size())
    throw std::invalid_argument("adam: parameter count differs from the optimiser's");
  float norm = 0.0f;
  if (settings.max_grad_norm > 0.0f) {
    norm = grad_norm(grads);
    const float coef = settings.max_grad_norm / (norm + 1e-6f);
    if (coef < 1.0f)
      for (float& g : grads) g *= coef;
  }
  ++t;
  return norm;
}

void Adam::apply(std::vector<float>& params, const std::vector<float>& grads, int64_t lo,
                 int64_t hi) {
  const float b1 = settings.beta1, b2 = settings.beta2;
  // torch: step_size = lr / (1 - b1^t); denom = sqrt(v) / sqrt(1 - b2^t) + eps
  const float bc1 = 1.0f - float(std::pow(double(b1), double(t)));
  const float bc2_sqrt = float(std::sqrt(1.0 - std::pow(double(b2), double(t))));
  const float step_size = settings.lr / bc1;
  const float wd = settings.weight_decay, eps = settings.eps;
  float* p = params.data();
  const float* g = grads.data();
  float* pm = m.data();
  float* pv = v.data();
  for (size_t i = size_t(lo), n = size_t(hi); i < n; ++i) {
    const float gi = wd != 0.0f ? g[i] + wd * p[i] : g[i];
    pm[i] = b1 * pm[i] + (1.0f - b1) * gi;
    pv[i] = b2 * pv[i] + (1.0f - b2) * gi * gi;
    const float denom = std::sqrt(pv[i]) / bc2_sqrt + eps;
    p[i] -= step_size * pm[i] / denom;
  }
}

}  // namespace batchnav
