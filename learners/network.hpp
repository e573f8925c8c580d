// Network: a small static graph of batched operations over column-major activation buffers
// (features x batch, one column per sample), so the simulator's row-major obs block
// (n x obs_dim) is already a valid input without a copy.
//
// Why a graph rather than a fixed MLP class: the seed networks differ in how layers connect
// (seed 001's residual blocks with a concatenation before block 2, seed 002's critic that joins
// the action at its second layer, DDPG's coupled speed head), and a list of ops with explicit
// buffers expresses all of them with one forward and one backward loop. Every op's forward and
// backward sit side by side in network.cpp and a finite-difference check guards each.
//
// Storage follows llm.c: all parameters are one contiguous float array, gradients another, so
// Adam, the soft target update and a copy are each one loop. Activations live in a Workspace
// that belongs to the caller, one per batch size in use (training minibatch, inference over all
// instances), so forward and backward never allocate after the workspace's first use.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace batchnav {

using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>;  // column-major
using ConstMatrixMap = Eigen::Map<const Matrix>;
using MatrixMap = Eigen::Map<Matrix>;

enum class Activation : uint8_t { kIdentity, kRelu, kLeakyRelu, kTanh, kSigmoid };

struct Op {
  enum class Kind : uint8_t { kLinear, kActivation, kAdd, kConcat, kHeads };
  Kind kind = Kind::kLinear;
  int in0 = -1, in1 = -1, out = -1;  // buffer ids
  // kLinear: W (rows x cols) at params[w], bias (rows) at params[b].
  int rows = 0, cols = 0;
  int64_t w = 0, b = 0;
  // kActivation: act, slope (LeakyReLU).
  Activation act = Activation::kIdentity;
  float slope = 0.0f;
  // kHeads: output row r = head_act[r](input row head_src[r]).
  std::vector<int> head_src;
  std::vector<Activation> head_act;
};

class Workspace;

class Network {
 public:
  // Builder. Buffers are numbered; inputs come first. Each call returns the new buffer's id.
  int input(int dim);
  int linear(int x, int out_dim, float init_bound = -1.0f);  // bound < 0: 1/sqrt(fan_in)
  int activation(int x, Activation a, float slope = 0.0f);
  int add(int a, int b);
  int concat(int a, int b);
  int heads(int x, std::vector<int> src_rows, std::vector<Activation> acts);

  // Initialises every Linear as PyTorch's nn.Linear does (weight and bias uniform in
  // +-1/sqrt(fan_in)) unless the layer gave its own weight bound, from a counter-based stream.
  void init(uint64_t seed);

  int n_inputs() const { return n_inputs_; }
  int input_dim(int k) const { return dims_[k]; }
  int output_dim() const { return dims_.back(); }
  int output_buffer() const { return int(dims_.size()) - 1; }
  int n_buffers() const { return int(dims_.size()); }
  int buffer_dim(int id) const { return dims_[id]; }
  const std::vector<Op>& ops() const { return ops_; }
  int64_t n_params() const { return int64_t(params.size()); }
  // Op k is a Linear whose output only the ReLU / LeakyReLU op k + 1 reads: the two run as
  // one (network.cpp, forward()).
  bool fused_with_next(size_t k) const;

  // Forward on a batch: inputs[k] is (input_dim(k) x batch). Returns the output buffer.
  const Matrix& forward(Workspace& ws, const ConstMatrixMap* inputs) const;
  // Backward from d(loss)/d(output) (output_dim x batch): accumulates parameter gradients into
  // `grads` and, for inputs flagged in `want_input_grad`, leaves d(loss)/d(input k) in
  // ws.grad(k). Needs the forward of the same batch in ws.
  // `param_grads` false skips the parameter gradients (DDPG's actor step only needs the
  // critic's d(Q)/d(action)).
  void backward(Workspace& ws, const Matrix& d_out, bool want_input_grad0 = false,
                bool want_input_grad1 = false, bool param_grads = true);
  // As backward, adding the parameter gradients into param_grad (n_params() floats; nullptr:
  // none) instead of `grads`, or with `overwrite` writing them there (every element, with no
  // zeroing first): several threads can each take a batch's chunk into a buffer of their own
  // (each with its own Workspace).
  void backward_to(Workspace& ws, const Matrix& d_out, float* param_grad,
                   bool want_input_grad0 = false, bool want_input_grad1 = false,
                   bool overwrite = false) const;
  void zero_grad();

  // Named parameter tensors in op order ("layer0.weight" (rows x cols, row-major as PyTorch),
  // "layer0.bias") for checkpoints; `set_tensor` is the inverse.
  struct TensorView {
    std::string name;
    int rows, cols;  // bias: rows x 1
    int64_t offset;
  };
  std::vector<TensorView> tensors() const;

  std::vector<float> params, grads;  // one contiguous array each

 private:
  int add_buffer(int dim);
  std::vector<int> dims_;
  std::vector<Op> ops_;
  std::vector<float> init_bound_;  // per op (Linear only)
  int n_inputs_ = 0;
};

// Activation and gradient buffers for one batch size.
class Workspace {
 public:
  void prepare(const Network& net, int batch);  // allocates only when the shape changes
  int batch() const { return batch_; }
  // The buffers after forward(). A Linear fused with its activation (Network::fused_with_next)
  // leaves W x without the bias in its own buffer; the activation's buffer is exact.
  Matrix& value(int id) { return values_[id]; }
  Matrix& grad(int id) { return grads_[id]; }
  const Matrix& value(int id) const { return values_[id]; }

 private:
  friend class Network;
  int batch_ = -1;
  const Network* net_ = nullptr;
  std::vector<Matrix> values_, grads_;
  std::vector<uint8_t> has_grad_;  // backward: which gradient buffers hold a value yet
  std::vector<uint8_t> fused_;     // per op: Network::fused_with_next, computed in prepare()
  Eigen::VectorXf bias_scratch_;
};

// Bytes a Workspace of `net` holds over `batch` samples (a value and a gradient buffer per
// network buffer): for memory estimates (core/memory.hpp).
double workspace_bytes(const Network& net, double batch);

// Soft target update (Polyak): target = (1 - tau) * target + tau * online. One loop; the
// pointer form over n elements (a block of the arrays: any split gives the same bits).
void soft_update(std::vector<float>& target, const std::vector<float>& online, float tau);
void soft_update(float* target, const float* online, size_t n, float tau);

// Network builders for the seed networks (spec section 5).
struct MlpSpec {
  std::vector<int> hidden = {400, 300};
  Activation act = Activation::kRelu;
  float slope = 0.2f;
};
// Actor: obs -> hidden -> 2 outputs, a0 = sigmoid, a1 = tanh. `coupled`: one output unit z
// with a0 = sigmoid(z), a1 = tanh(z) (the reference DDPG actor, spec pitfall 6).
Network make_mlp_actor(int obs_dim, const MlpSpec& spec, bool coupled = false);
// Critic Q(s, a): `join_layer` 0 concatenates (s, a) at the input (seed 001 D1); 1 joins the
// action after the first hidden layer (seed 002).
Network make_mlp_q(int obs_dim, int act_dim, const MlpSpec& spec, int join_layer = 0);
// Value V(s).
Network make_mlp_v(int obs_dim, const MlpSpec& spec);
// The reference "proposed PPO" residual networks (spec 5.1): two residual blocks of width
// `hidden` with LeakyReLU(slope), the concatenation [x0, rb1] before block 2; the actor has a
// sigmoid head (init +-1/sqrt(16)) and a tanh head (init +-1/sqrt(32)), the critic a linear one.
Network make_residual_actor(int obs_dim, int hidden = 512, float slope = 0.2f);
Network make_residual_v(int obs_dim, int hidden = 512, float slope = 0.2f);

}  // namespace batchnav
