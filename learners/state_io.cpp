#include "learners/state_io.hpp"

#include <cstdio>
#include <cstdlib>

#include "learners/ddpg_common.hpp"

namespace batchnav {

namespace {
[[noreturn]] void fail(const TensorFile& f, const std::string& what) {
  throw CheckpointError((f.path.empty() ? std::string("checkpoint") : f.path) + ": " + what);
}
}  // namespace

void put_vector(TensorFile& f, const std::string& name, const std::vector<float>& v) {
  f.tensors.push_back({name, {int64_t(v.size())}, v});
}

void get_vector(const TensorFile& f, const std::string& name, std::vector<float>& v) {
  const NamedTensor& t = f.at(name);
  if (t.data.size() != v.size())
    fail(f, "tensor '" + name + "' has " + std::to_string(t.data.size()) +
                " values, this configuration needs " + std::to_string(v.size()));
  v = t.data;
}

void put_network(TensorFile& f, const std::string& prefix, const Network& net) {
  for (const auto& tv : net.tensors()) {
    NamedTensor t;
    t.name = prefix + "." + tv.name;
    t.shape = tv.cols == 1 && tv.name.find(".bias") != std::string::npos
                  ? std::vector<int64_t>{tv.rows}
                  : std::vector<int64_t>{tv.rows, tv.cols};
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
    const NamedTensor& t = f.at(name);
    if (t.data.size() != size_t(tv.rows) * size_t(tv.cols))
      fail(f, "tensor '" + name + "' has " + std::to_string(t.data.size()) + " values, expected " +
                  std::to_string(int64_t(tv.rows) * tv.cols) +
                  " (the checkpoint's network differs from the configured one)");
    for (int r = 0; r < tv.rows; ++r)
      for (int c = 0; c < tv.cols; ++c)
        net.params[size_t(tv.offset + int64_t(c) * tv.rows + r)] = t.data[size_t(r) * tv.cols + c];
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
  opt.t = get_int(f, prefix + ".adam_t");
}

void put_int(TensorFile& f, const std::string& key, int64_t v) {
  f.metadata[key] = std::to_string(v);
}

void put_float(TensorFile& f, const std::string& key, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%a", v);
  f.metadata[key] = buf;
}

namespace {
const std::string& meta(const TensorFile& f, const std::string& key) {
  auto it = f.metadata.find(key);
  if (it == f.metadata.end()) fail(f, "metadata key '" + key + "' is missing");
  return it->second;
}
}  // namespace

int64_t get_int(const TensorFile& f, const std::string& key) {
  const std::string& s = meta(f, key);
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0') fail(f, "metadata '" + key + "' = '" + s + "' is not an integer");
  return v;
}

double get_float(const TensorFile& f, const std::string& key) {
  const std::string& s = meta(f, key);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0') fail(f, "metadata '" + key + "' = '" + s + "' is not a number");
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
  const int64_t m = get_int(f, prefix + ".size"), next = get_int(f, prefix + ".next");
  if (m < 0 || m > rb.capacity() || next < 0 || next >= rb.capacity())
    throw CheckpointError(f.path + ": replay size " + std::to_string(m) + " does not fit " +
                          capacity_key + " (a ring of " + std::to_string(rb.capacity()) + ")");
  auto take = [&](const std::string& name, std::vector<float>& dst, int64_t width) {
    const NamedTensor& t = f.at(prefix + name);
    if (int64_t(t.data.size()) != m * width)
      throw CheckpointError(f.path + ": tensor '" + prefix + name + "' has the wrong size");
    std::copy(t.data.begin(), t.data.end(), dst.begin());
  };
  take(".obs", rb.obs, rb.obs_dim());
  take(".act", rb.act, rb.act_dim());
  take(".rew", rb.rew, 1);
  take(".next_obs", rb.next_obs, rb.obs_dim());
  take(".done", rb.done, 1);
  rb.restore(m, next);
}

void DdpgSchedule::save(TensorFile& f) const {
  put_float(f, "ddpg.sigma", sigma);
  put_int(f, "ddpg.gradient_steps", gradient_steps);
  put_int(f, "ddpg.rounds", rounds);
  put_int(f, "ddpg.rounds_due", rounds_due);
  put_int(f, "ddpg.steps_since_round", steps_since_round);
  put_int(f, "ddpg.env_steps", env_steps);
}

void DdpgSchedule::load(const TensorFile& f) {
  sigma = float(get_float(f, "ddpg.sigma"));
  gradient_steps = get_int(f, "ddpg.gradient_steps");
  rounds = get_int(f, "ddpg.rounds");
  rounds_due = get_int(f, "ddpg.rounds_due");
  steps_since_round = get_int(f, "ddpg.steps_since_round");
  env_steps = get_int(f, "ddpg.env_steps");
}

}  // namespace batchnav
