#include "learners/state_io.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace batchnav {

namespace {

std::string shape_text(const std::vector<int64_t>& s) {
  std::string out = "[";
  for (size_t k = 0; k < s.size(); ++k) out += (k ? ", " : "") + std::to_string(s[k]);
  return out + "]";
}

// The tensor `name`, of exactly `shape`.
const NamedTensor& tensor_of_shape(const TensorFile& f, const std::string& name,
                                   const std::vector<int64_t>& shape, const std::string& hint) {
  const NamedTensor& t = f.at(name);
  if (t.shape != shape)
    checkpoint_fail(f, "tensor '" + name + "' has shape " + shape_text(t.shape) +
                           ", this configuration needs " + shape_text(shape) + hint);
  return t;
}

void check_finite(const TensorFile& f, const NamedTensor& t) {
  for (size_t k = 0; k < t.data.size(); ++k)
    if (!std::isfinite(t.data[k]))
      checkpoint_fail(f, "tensor '" + t.name + "' holds a non-finite value (" +
                             std::to_string(t.data[k]) + " at index " + std::to_string(k) +
                             "): the run diverged or the file is corrupted");
}

std::vector<int64_t> layer_shape(const Network::TensorView& tv) {
  return tv.cols == 1 && tv.name.find(".bias") != std::string::npos
             ? std::vector<int64_t>{tv.rows}
             : std::vector<int64_t>{tv.rows, tv.cols};
}

const std::string& meta(const TensorFile& f, const std::string& key) {
  auto it = f.metadata.find(key);
  if (it == f.metadata.end()) checkpoint_fail(f, "metadata key '" + key + "' is missing");
  return it->second;
}

}  // namespace

void checkpoint_fail(const TensorFile& f, const std::string& what) {
  throw CheckpointError((f.path.empty() ? std::string("checkpoint") : f.path) + ": " + what);
}

void put_vector(TensorFile& f, const std::string& name, const std::vector<float>& v) {
  f.tensors.push_back({name, {int64_t(v.size())}, v});
}

void get_vector(const TensorFile& f, const std::string& name, std::vector<float>& v) {
  const NamedTensor& t = tensor_of_shape(f, name, {int64_t(v.size())}, "");
  check_finite(f, t);
  v = t.data;
}

void put_network(TensorFile& f, const std::string& prefix, const Network& net) {
  for (const auto& tv : net.tensors()) {
    NamedTensor t;
    t.name = prefix + "." + tv.name;
    t.shape = layer_shape(tv);
    t.data.resize(size_t(tv.rows) * size_t(tv.cols));
    for (int r = 0; r < tv.rows; ++r)  // column-major storage -> row-major tensor
      for (int c = 0; c < tv.cols; ++c)
        t.data[size_t(r) * tv.cols + c] = net.params[size_t(tv.offset + int64_t(c) * tv.rows + r)];
    f.tensors.push_back(std::move(t));
  }
}

void get_network(const TensorFile& f, const std::string& prefix, Network& net) {
  for (const auto& tv : net.tensors()) {
    const std::string name = prefix + "." + tv.name;
    const std::vector<int64_t> shape = layer_shape(tv);
    const NamedTensor* t = f.find(name);
    // A transposed weight ([in, out], as a y = x W layer stores it) has the right count.
    const bool transposed = t && shape.size() == 2 && tv.rows != tv.cols &&
                            t->shape == std::vector<int64_t>{tv.cols, tv.rows};
    const NamedTensor& ok = tensor_of_shape(
        f, name, shape,
        transposed ? " (it is stored transposed: weights are [out, in], as PyTorch's nn.Linear)"
                   : " (the checkpoint's network differs from the configured one)");
    check_finite(f, ok);
    for (int r = 0; r < tv.rows; ++r)
      for (int c = 0; c < tv.cols; ++c)
        net.params[size_t(tv.offset + int64_t(c) * tv.rows + r)] = ok.data[size_t(r) * tv.cols + c];
  }
}

void put_adam(TensorFile& f, const std::string& prefix, const Adam& opt) {
  put_vector(f, prefix + ".adam_m", opt.m);
  put_vector(f, prefix + ".adam_v", opt.v);
  put_int(f, prefix + ".adam_t", opt.t);
}

void get_adam(const TensorFile& f, const std::string& prefix, Adam& opt) {
  get_vector(f, prefix + ".adam_m", opt.m);
  get_vector(f, prefix + ".adam_v", opt.v);
  for (size_t k = 0; k < opt.v.size(); ++k)
    if (opt.v[k] < 0.0f)
      checkpoint_fail(f, "tensor '" + prefix + ".adam_v' (a second moment) holds " +
                             std::to_string(opt.v[k]) + " < 0 at index " + std::to_string(k));
  opt.t = get_int(f, prefix + ".adam_t", 0, int64_t(1) << 53);
}

void put_int(TensorFile& f, const std::string& key, int64_t v) {
  f.metadata[key] = std::to_string(v);
}

void put_float(TensorFile& f, const std::string& key, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%a", v);
  f.metadata[key] = buf;
}

int64_t get_int(const TensorFile& f, const std::string& key, int64_t lo, int64_t hi) {
  const std::string& s = meta(f, key);
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0')
    checkpoint_fail(f, "metadata '" + key + "' = '" + s + "' is not an integer");
  if (errno == ERANGE || v < lo || v > hi)
    checkpoint_fail(f, "metadata '" + key + "' = " + s + " is out of range [" + std::to_string(lo) +
                           ", " + std::to_string(hi) + "]");
  return v;
}

double get_float(const TensorFile& f, const std::string& key) {
  const std::string& s = meta(f, key);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0')
    checkpoint_fail(f, "metadata '" + key + "' = '" + s + "' is not a number");
  return v;
}

double get_finite(const TensorFile& f, const std::string& key, double lo, double hi) {
  const double v = get_float(f, key);
  if (!std::isfinite(v) || v < lo || v > hi) {
    char range[96];
    std::snprintf(range, sizeof range, "[%g, %g]", lo, hi);
    checkpoint_fail(
        f, "metadata '" + key + "' = " + meta(f, key) + " is not a finite number in " + range);
  }
  return v;
}

void put_replay(TensorFile& f, const std::string& prefix, const ReplayBuffer& rb) {
  const int64_t m = rb.size(), od = rb.obs_dim(), ad = rb.act_dim();
  auto part = [&](const std::vector<float>& v, int64_t width) {
    return std::vector<float>(v.begin(), v.begin() + m * width);
  };
  f.tensors.push_back({prefix + ".obs", {m, od}, part(rb.obs, od)});
  f.tensors.push_back({prefix + ".act", {m, ad}, part(rb.act, ad)});
  f.tensors.push_back({prefix + ".rew", {m}, part(rb.rew, 1)});
  f.tensors.push_back({prefix + ".next_obs", {m, od}, part(rb.next_obs, od)});
  f.tensors.push_back({prefix + ".done", {m}, part(rb.done, 1)});
  put_int(f, prefix + ".size", m);
  put_int(f, prefix + ".next", rb.next());
}

void get_replay(const TensorFile& f, const std::string& prefix, ReplayBuffer& rb,
                const std::string& capacity_key) {
  const int64_t cap = rb.capacity();
  const int64_t m = get_int(f, prefix + ".size");
  if (m < 0 || m > cap)
    checkpoint_fail(f, "metadata '" + prefix + ".size' = " + std::to_string(m) +
                           ": the replay does not fit " + capacity_key + " (a ring of " +
                           std::to_string(cap) + ")");
  // A ring fills slot by slot: until it is full the next slot is its size.
  const int64_t next = get_int(f, prefix + ".next", m < cap ? m : 0, m < cap ? m : cap - 1);
  const int64_t od = rb.obs_dim(), ad = rb.act_dim();
  auto take = [&](const std::string& name, std::vector<float>& dst, std::vector<int64_t> shape) {
    const NamedTensor& t = tensor_of_shape(f, prefix + name, shape, "");
    check_finite(f, t);
    std::copy(t.data.begin(), t.data.end(), dst.begin());
  };
  take(".obs", rb.obs, {m, od});
  take(".act", rb.act, {m, ad});
  take(".rew", rb.rew, {m});
  take(".next_obs", rb.next_obs, {m, od});
  take(".done", rb.done, {m});
  for (int64_t k = 0; k < m; ++k)
    if (rb.done[size_t(k)] != 0.0f && rb.done[size_t(k)] != 1.0f)
      checkpoint_fail(f, "tensor '" + prefix + ".done' holds " +
                             std::to_string(rb.done[size_t(k)]) + " at index " + std::to_string(k) +
                             " (done flags are 0 or 1)");
  rb.restore(m, next);
}

}  // namespace batchnav
