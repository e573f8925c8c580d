// Named-tensor I/O of learner state for checkpoints. Network weights are written per layer as
// PyTorch lays out nn.Linear ("<prefix>.layer0.weight" is out x in, row-major; ".bias" is out),
// so a PyTorch user can load them into the same architecture; Adam moments and other arrays
// are written flat. Scalars go to the metadata as exact text (integers in decimal, floats as
// hexadecimal floating point), so a round trip is bit-exact.
//
// Reading checks what the code that uses the values relies on, and throws CheckpointError
// naming the file, the tensor or key, what it holds and what was expected: tensor shapes (not
// only element counts: a weight stored transposed, in x out, is refused), finite floats, and
// integers in the range their user can take (no silent saturation or narrowing).
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "learners/adam.hpp"
#include "learners/buffers.hpp"
#include "learners/network.hpp"
#include "learners/safetensors.hpp"

namespace batchnav {

[[noreturn]] void checkpoint_fail(const TensorFile& f, const std::string& what);

// A 1-D tensor of v.size() finite values.
void put_vector(TensorFile& f, const std::string& name, const std::vector<float>& v);
void get_vector(const TensorFile& f, const std::string& name, std::vector<float>& v);
// Each Linear's "<prefix>.layerK.weight" [out, in] and ".bias" [out], finite.
void put_network(TensorFile& f, const std::string& prefix, const Network& net);
void get_network(const TensorFile& f, const std::string& prefix, Network& net);
// Moments of the optimiser's size (the second >= 0) and the step count in [0, 2^53] (exact
// as the double Adam raises the betas to).
void put_adam(TensorFile& f, const std::string& prefix, const Adam& opt);
void get_adam(const TensorFile& f, const std::string& prefix, Adam& opt);

// A replay ring's filled part ("<prefix>.obs" [size, obs_dim], ... and its size and next
// slot). get_replay throws when the stored ring does not fit `rb` (a different capacity,
// named by `capacity_key`) or is not a state a ring can be in (next != size before it is
// full, done flags other than 0 and 1, non-finite values).
void put_replay(TensorFile& f, const std::string& prefix, const ReplayBuffer& rb);
void get_replay(const TensorFile& f, const std::string& prefix, ReplayBuffer& rb,
                const std::string& capacity_key);

// The largest a loaded count of steps, updates or rounds may be: far above any run (2^62), with
// room for the run's own increments without a signed overflow.
inline constexpr int64_t kMaxLoadedCount = int64_t(1) << 62;

void put_int(TensorFile& f, const std::string& key, int64_t v);
void put_float(TensorFile& f, const std::string& key, double v);
int64_t get_int(const TensorFile& f, const std::string& key,
                int64_t lo = std::numeric_limits<int64_t>::min(),
                int64_t hi = std::numeric_limits<int64_t>::max());
// Any double, NaN and infinities included (statistics that may be undefined).
double get_float(const TensorFile& f, const std::string& key);
// A finite double in [lo, hi].
double get_finite(const TensorFile& f, const std::string& key,
                  double lo = -std::numeric_limits<double>::max(),
                  double hi = std::numeric_limits<double>::max());

}  // namespace batchnav
