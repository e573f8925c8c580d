// Named-tensor I/O of learner state for checkpoints. Network weights are written per layer as
// PyTorch lays out nn.Linear ("<prefix>.layer0.weight" is out x in, row-major; ".bias" is out),
// so a PyTorch user can load them into the same architecture; Adam moments and other arrays
// are written flat. Scalars go to the metadata as exact text (integers in decimal, floats as
// hexadecimal floating point), so a round trip is bit-exact.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "learners/adam.hpp"
#include "learners/buffers.hpp"
#include "learners/network.hpp"
#include "learners/safetensors.hpp"

namespace batchnav {

void put_vector(TensorFile& f, const std::string& name, const std::vector<float>& v);
void get_vector(const TensorFile& f, const std::string& name, std::vector<float>& v);
void put_network(TensorFile& f, const std::string& prefix, const Network& net);
void get_network(const TensorFile& f, const std::string& prefix, Network& net);
void put_adam(TensorFile& f, const std::string& prefix, const Adam& opt);
void get_adam(const TensorFile& f, const std::string& prefix, Adam& opt);

// A replay ring's filled part ("<prefix>.obs", ... and its size and next slot). get_replay
// throws CheckpointError when the stored ring does not fit `rb` (a different capacity).
void put_replay(TensorFile& f, const std::string& prefix, const ReplayBuffer& rb);
void get_replay(const TensorFile& f, const std::string& prefix, ReplayBuffer& rb,
                const std::string& capacity_key);

void put_int(TensorFile& f, const std::string& key, int64_t v);
void put_float(TensorFile& f, const std::string& key, double v);
int64_t get_int(const TensorFile& f, const std::string& key);
double get_float(const TensorFile& f, const std::string& key);

}  // namespace batchnav
