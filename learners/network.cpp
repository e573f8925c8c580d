#include "learners/network.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/rng.hpp"

#ifdef BATCHNAV_USE_OPENBLAS
#include <cblas.h>  // OpenBLAS's: cblas_sgemm and openblas_set_num_threads
#endif

namespace batchnav {

int Network::add_buffer(int dim) {
  if (dim <= 0) throw std::invalid_argument("network: buffer width must be positive");
  dims_.push_back(dim);
  return int(dims_.size()) - 1;
}

int Network::input(int dim) {
  if (!ops_.empty() || n_inputs_ >= 2)
    throw std::logic_error("network: inputs (at most 2) come before every op");
  ++n_inputs_;
  return add_buffer(dim);
}

int Network::linear(int x, int out_dim, float init_bound) {
  Op op;
  op.kind = Op::Kind::kLinear;
  op.in0 = x;
  op.rows = out_dim;
  op.cols = dims_.at(x);
  op.w = int64_t(params.size());
  op.b = op.w + int64_t(op.rows) * op.cols;
  params.resize(size_t(op.b + op.rows), 0.0f);
  grads.resize(params.size(), 0.0f);
  op.out = add_buffer(out_dim);
  ops_.push_back(op);
  init_bound_.push_back(init_bound);
  return op.out;
}

int Network::activation(int x, Activation a, float slope) {
  Op op;
  op.kind = Op::Kind::kActivation;
  op.in0 = x;
  op.act = a;
  op.slope = slope;
  op.out = add_buffer(dims_.at(x));
  ops_.push_back(op);
  init_bound_.push_back(0.0f);
  return op.out;
}

int Network::add(int a, int b) {
  if (dims_.at(a) != dims_.at(b)) throw std::invalid_argument("network: add of unequal widths");
  Op op;
  op.kind = Op::Kind::kAdd;
  op.in0 = a;
  op.in1 = b;
  op.out = add_buffer(dims_[a]);
  ops_.push_back(op);
  init_bound_.push_back(0.0f);
  return op.out;
}

int Network::concat(int a, int b) {
  Op op;
  op.kind = Op::Kind::kConcat;
  op.in0 = a;
  op.in1 = b;
  op.out = add_buffer(dims_.at(a) + dims_.at(b));
  ops_.push_back(op);
  init_bound_.push_back(0.0f);
  return op.out;
}

int Network::heads(int x, std::vector<int> src_rows, std::vector<Activation> acts) {
  if (src_rows.size() != acts.size() || src_rows.empty())
    throw std::invalid_argument("network: heads need one activation per output row");
  for (int r : src_rows)
    if (r < 0 || r >= dims_.at(x)) throw std::invalid_argument("network: head row out of range");
  Op op;
  op.kind = Op::Kind::kHeads;
  op.in0 = x;
  op.head_src = std::move(src_rows);
  op.head_act = std::move(acts);
  op.out = add_buffer(int(op.head_src.size()));
  ops_.push_back(op);
  init_bound_.push_back(0.0f);
  return op.out;
}

namespace {
// C (m x n) = op(A) op(B) (beta 0) or C += op(A) op(B) (beta 1), column-major. With OpenBLAS
// this calls sgemm directly: Eigen's own BLAS binding would first zero C and then accumulate.
void gemm(bool ta, bool tb, int m, int n, int k, const float* a, int lda, const float* b, int ldb,
          bool accumulate, float* c, int ldc) {
#ifdef BATCHNAV_USE_OPENBLAS
  cblas_sgemm(CblasColMajor, ta ? CblasTrans : CblasNoTrans, tb ? CblasTrans : CblasNoTrans, m, n,
              k, 1.0f, a, lda, b, ldb, accumulate ? 1.0f : 0.0f, c, ldc);
#else
  using Stride = Eigen::OuterStride<>;
  Eigen::Map<const Matrix, 0, Stride> A(a, ta ? k : m, ta ? m : k, Stride(lda));
  Eigen::Map<const Matrix, 0, Stride> B(b, tb ? n : k, tb ? k : n, Stride(ldb));
  Eigen::Map<Matrix, 0, Stride> C(c, m, n, Stride(ldc));
  if (!ta && !tb)
    accumulate ? C.noalias() += A * B : C.noalias() = A * B;
  else if (ta && !tb)
    accumulate ? C.noalias() += A.transpose() * B : C.noalias() = A.transpose() * B;
  else if (!ta && tb)
    accumulate ? C.noalias() += A * B.transpose() : C.noalias() = A * B.transpose();
  else
    accumulate ? C.noalias() += A.transpose() * B.transpose()
               : C.noalias() = A.transpose() * B.transpose();
#endif
}
}  // namespace

void Network::init(uint64_t seed) {
#ifdef BATCHNAV_USE_OPENBLAS
  // The learners' products run on one thread (results must not depend on the thread count).
  static const bool once = (openblas_set_num_threads(1), true);
  (void)once;
#endif
  for (size_t k = 0; k < ops_.size(); ++k) {
    const Op& op = ops_[k];
    if (op.kind != Op::Kind::kLinear) continue;
    CounterRng rng(stream_key(seed, 0x4E4554ull /* "NET" */, k));
    const float fan = 1.0f / std::sqrt(float(op.cols));
    const float wb = init_bound_[k] >= 0.0f ? init_bound_[k] : fan;
    for (int64_t i = 0; i < int64_t(op.rows) * op.cols; ++i)
      params[size_t(op.w + i)] = rng.uniform(-wb, wb);
    for (int i = 0; i < op.rows; ++i) params[size_t(op.b + i)] = rng.uniform(-fan, fan);
  }
  zero_grad();
}

void Network::zero_grad() {
  std::fill(grads.begin(), grads.end(), 0.0f);
}

std::vector<Network::TensorView> Network::tensors() const {
  std::vector<TensorView> out;
  int layer = 0;
  for (const Op& op : ops_) {
    if (op.kind != Op::Kind::kLinear) continue;
    const std::string p = "layer" + std::to_string(layer++);
    out.push_back({p + ".weight", op.rows, op.cols, op.w});
    out.push_back({p + ".bias", op.rows, 1, op.b});
  }
  return out;
}

double workspace_bytes(const Network& net, double batch) {
  double rows = 0;
  for (int i = 0; i < net.n_buffers(); ++i) rows += net.buffer_dim(i);
  return 2.0 * rows * batch * sizeof(float);
}

void Workspace::prepare(const Network& net, int batch) {
  // Which ops run fused: recomputed every call (a few dozen comparisons), as another network
  // of the same buffer shapes may have used this workspace.
  fused_.resize(net.ops().size());
  for (size_t k = 0; k < fused_.size(); ++k) fused_[k] = net.fused_with_next(k);
  // Keyed on the shapes, not only the address: another network may live at the same address.
  bool same = net_ == &net && batch_ == batch && int(values_.size()) == net.n_buffers();
  for (int i = 0; same && i < net.n_buffers(); ++i)
    same = values_[size_t(i)].rows() == net.buffer_dim(i);
  if (same) return;
  net_ = &net;
  batch_ = batch;
  int widest = 1;
  for (int i = 0; i < net.n_buffers(); ++i) widest = std::max(widest, net.buffer_dim(i));
  bias_scratch_.resize(widest);

  values_.resize(size_t(net.n_buffers()));
  grads_.resize(size_t(net.n_buffers()));
  for (int i = 0; i < net.n_buffers(); ++i) {
    values_[size_t(i)].resize(net.buffer_dim(i), batch);
    grads_[size_t(i)].resize(net.buffer_dim(i), batch);
  }
}

namespace {

inline float activate(Activation a, float x, float slope) {
  switch (a) {
    case Activation::kIdentity:
      return x;
    case Activation::kRelu:
      return x > 0.0f ? x : 0.0f;
    case Activation::kLeakyRelu:
      return x > 0.0f ? x : slope * x;
    case Activation::kTanh:
      return std::tanh(x);
    case Activation::kSigmoid:
      return 1.0f / (1.0f + std::exp(-x));
  }
  return x;
}

// d(activation)/dx from the input x and the output y.
inline float activate_grad(Activation a, float x, float y, float slope) {
  switch (a) {
    case Activation::kIdentity:
      return 1.0f;
    case Activation::kRelu:
      return x > 0.0f ? 1.0f : 0.0f;
    case Activation::kLeakyRelu:
      return x > 0.0f ? 1.0f : slope;
    case Activation::kTanh:
      return 1.0f - y * y;
    case Activation::kSigmoid:
      return y * (1.0f - y);
  }
  return 1.0f;
}

void forward_activation(Activation a, float slope, const Matrix& x, Matrix& y) {
  switch (a) {  // the two hot cases as Eigen expressions (vectorised)
    case Activation::kRelu:
      y = x.cwiseMax(0.0f);
      return;
    case Activation::kLeakyRelu:
      y = x.cwiseMax(slope * x);
      return;  // slope in [0, 1]
    default:
      break;
  }
  const float* px = x.data();
  float* py = y.data();
  for (Eigen::Index i = 0; i < x.size(); ++i) py[i] = activate(a, px[i], slope);
}

// dx = (or +=, unless `assign`) f'(x) * dy.
void backward_activation(Activation a, float slope, const Matrix& x, const Matrix& y,
                         const Matrix& dy, Matrix& dx, bool assign) {
  const float* px = x.data();
  const float* py = y.data();
  const float* pd = dy.data();
  float* po = dx.data();
  const Eigen::Index n = x.size();
  if (assign && a == Activation::kRelu) {
    for (Eigen::Index i = 0; i < n; ++i) po[i] = px[i] > 0.0f ? pd[i] : 0.0f;
  } else if (assign && a == Activation::kLeakyRelu) {
    for (Eigen::Index i = 0; i < n; ++i) po[i] = px[i] > 0.0f ? pd[i] : slope * pd[i];
  } else if (a == Activation::kRelu) {
    for (Eigen::Index i = 0; i < n; ++i) po[i] += px[i] > 0.0f ? pd[i] : 0.0f;
  } else if (a == Activation::kLeakyRelu) {
    for (Eigen::Index i = 0; i < n; ++i) po[i] += px[i] > 0.0f ? pd[i] : slope * pd[i];
  } else {
    if (assign) dx.setZero();
    for (Eigen::Index i = 0; i < n; ++i) po[i] += activate_grad(a, px[i], py[i], slope) * pd[i];
  }
}

}  // namespace

bool Network::fused_with_next(size_t k) const {
  if (k + 1 >= ops_.size()) return false;
  const Op& lin = ops_[k];
  const Op& act = ops_[k + 1];
  if (lin.kind != Op::Kind::kLinear || act.kind != Op::Kind::kActivation || act.in0 != lin.out)
    return false;
  if (!(act.act == Activation::kRelu ||
        (act.act == Activation::kLeakyRelu && act.slope >= 0.0f && act.slope <= 1.0f)))
    return false;
  for (size_t j = 0; j < ops_.size(); ++j)
    if (j != k + 1 && (ops_[j].in0 == lin.out || ops_[j].in1 == lin.out)) return false;
  return lin.out != output_buffer();
}

// A Linear followed by a ReLU / LeakyReLU that is the only reader of its output (the hidden
// layers of every seed network) runs as one op: forward writes act(W x + b) into the
// activation's buffer in one pass after the product (the linear's buffer keeps W x), and
// backward takes the mask from the activation's output (y > 0 exactly where W x + b > 0 for
// slopes in [0, 1]) and sums the bias gradient in the same pass. The arithmetic is the same as
// the two ops' apart, so the results are bit-identical; the passes over the batch-wide
// buffers (tens of megabytes for 8000 samples) are fewer.
const Matrix& Network::forward(Workspace& ws, const ConstMatrixMap* inputs) const {
  const int batch = int(inputs[0].cols());
  ws.prepare(*this, batch);
  for (int k = 0; k < n_inputs_; ++k) {
    if (inputs[k].rows() != dims_[k] || inputs[k].cols() != batch)
      throw std::invalid_argument("network: input " + std::to_string(k) + " is " +
                                  std::to_string(inputs[k].rows()) + " x " +
                                  std::to_string(inputs[k].cols()) + ", expected " +
                                  std::to_string(dims_[k]) + " x " + std::to_string(batch));
    ws.values_[size_t(k)] = inputs[k];
  }
  for (size_t k = 0; k < ops_.size(); ++k) {
    const Op& op = ops_[k];
    Matrix& y = ws.values_[size_t(op.out)];
    const Matrix& x = ws.values_[size_t(op.in0)];
    switch (op.kind) {
      case Op::Kind::kLinear: {
        // y = W x + b, W column-major (out x in).
        Eigen::Map<const Eigen::VectorXf> b(params.data() + op.b, op.rows);
        gemm(false, false, op.rows, batch, op.cols, params.data() + op.w, op.rows, x.data(),
             op.cols, false, y.data(), op.rows);
        if (ws.fused_[k]) {
          const Op& act = ops_[k + 1];
          Matrix& ya = ws.values_[size_t(act.out)];
          if (act.act == Activation::kRelu)
            ya = (y.colwise() + b).cwiseMax(0.0f);
          else
            ya = (y.colwise() + b).cwiseMax(act.slope * (y.colwise() + b));
          ++k;  // the activation is done
          break;
        }
        y.colwise() += b;
        break;
      }
      case Op::Kind::kActivation:
        forward_activation(op.act, op.slope, x, y);
        break;
      case Op::Kind::kAdd:
        y = x + ws.values_[size_t(op.in1)];
        break;
      case Op::Kind::kConcat:
        y.topRows(x.rows()) = x;
        y.bottomRows(ws.values_[size_t(op.in1)].rows()) = ws.values_[size_t(op.in1)];
        break;
      case Op::Kind::kHeads:
        for (size_t r = 0; r < op.head_src.size(); ++r)
          for (int j = 0; j < batch; ++j)
            y(Eigen::Index(r), j) = activate(op.head_act[r], x(op.head_src[r], j), 0.0f);
        break;
    }
  }
  return ws.values_.back();
}

void Network::backward(Workspace& ws, const Matrix& d_out, bool want_input_grad0,
                       bool want_input_grad1, bool param_grads) {
  backward_to(ws, d_out, param_grads ? grads.data() : nullptr, want_input_grad0, want_input_grad1);
}

void Network::backward_to(Workspace& ws, const Matrix& d_out, float* param_grad,
                          bool want_input_grad0, bool want_input_grad1, bool overwrite) const {
  const bool param_grads = param_grad != nullptr;
  if (ws.net_ != this || d_out.rows() != dims_.back() || d_out.cols() != ws.batch_)
    throw std::invalid_argument("network: backward needs the forward of the same batch");
  // A buffer's gradient is assigned by its first contribution and added to by later ones, so
  // no buffer is zeroed first and most updates are plain writes (the hidden layers of a batch
  // of 8000 are tens of megabytes: memory traffic, not arithmetic, would set the pace).
  std::vector<uint8_t>& has = ws.has_grad_;
  has.assign(ws.grads_.size(), 0);
  ws.grads_.back() = d_out;
  has.back() = 1;
  const bool want[2] = {want_input_grad0, want_input_grad1};
  auto needed = [&](int buf) { return buf >= n_inputs_ || want[buf]; };
  auto first = [&](int buf) {
    const bool f = !has[size_t(buf)];
    has[size_t(buf)] = 1;
    return f;
  };
  bool bias_ready = false;  // a fused activation has summed the next Linear's bias gradient
  for (size_t k = ops_.size(); k-- > 0;) {
    const Op& op = ops_[k];
    if (!has[size_t(op.out)]) {  // nothing flows back through this op
      if (overwrite && param_grads && op.kind == Op::Kind::kLinear) {
        std::fill_n(param_grad + op.w, int64_t(op.rows) * op.cols, 0.0f);
        std::fill_n(param_grad + op.b, op.rows, 0.0f);
      }
      continue;
    }
    const Matrix& dy = ws.grads_[size_t(op.out)];
    const Matrix& x = ws.values_[size_t(op.in0)];
    Matrix& dx = ws.grads_[size_t(op.in0)];
    switch (op.kind) {
      case Op::Kind::kLinear: {
        // y = W x + b:  dW += dy x^T,  db += sum_j dy,  dx += W^T dy.
        if (param_grads) {
          Eigen::Map<Eigen::VectorXf> db(param_grad + op.b, op.rows);
          gemm(false, true, op.rows, op.cols, ws.batch_, dy.data(), op.rows, x.data(), op.cols,
               !overwrite, param_grad + op.w, op.rows);
          // Bias: sum the columns in a fixed order into an aligned scratch vector. (Eigen's
          // rowwise().sum() into a Map at an arbitrary offset picks its reduction order by the
          // destination's alignment, which would make runs differ in the last bits.)
          auto acc = ws.bias_scratch_.head(op.rows);
          if (!bias_ready) {
            acc = dy.col(0);
            for (Eigen::Index j = 1; j < dy.cols(); ++j) acc += dy.col(j);
          }
          if (overwrite)
            db = acc;
          else
            db += acc;
        }
        bias_ready = false;
        if (needed(op.in0)) {
          gemm(true, false, op.cols, ws.batch_, op.rows, params.data() + op.w, op.rows, dy.data(),
               op.rows, !first(op.in0), dx.data(), op.cols);
        }
        break;
      }
      case Op::Kind::kActivation:
        if (k > 0 && ws.fused_[k - 1]) {
          // The Linear's output has this op as its only reader: assign, masked by the output,
          // and sum the columns for the Linear's bias gradient while each is in cache.
          first(op.in0);
          const Matrix& y = ws.values_[size_t(op.out)];
          auto acc = ws.bias_scratch_.head(dx.rows());
          const bool relu = op.act == Activation::kRelu;
          const float slope = op.slope;
          for (Eigen::Index j = 0; j < dy.cols(); ++j) {
            const float* py = y.col(j).data();
            const float* pd = dy.col(j).data();
            float* po = dx.col(j).data();
            if (relu)
              for (Eigen::Index i = 0; i < dy.rows(); ++i) po[i] = py[i] > 0.0f ? pd[i] : 0.0f;
            else
              for (Eigen::Index i = 0; i < dy.rows(); ++i)
                po[i] = py[i] > 0.0f ? pd[i] : slope * pd[i];
            if (param_grads) {
              if (j == 0)
                acc = dx.col(0);
              else
                acc += dx.col(j);
            }
          }
          bias_ready = param_grads;
          break;
        }
        if (needed(op.in0))
          backward_activation(op.act, op.slope, x, ws.values_[size_t(op.out)], dy, dx,
                              first(op.in0));
        break;
      case Op::Kind::kAdd:
        if (needed(op.in0)) {
          if (first(op.in0))
            dx = dy;
          else
            dx += dy;
        }
        if (needed(op.in1)) {
          Matrix& d1 = ws.grads_[size_t(op.in1)];
          if (first(op.in1))
            d1 = dy;
          else
            d1 += dy;
        }
        break;
      case Op::Kind::kConcat:
        if (needed(op.in0)) {
          if (first(op.in0))
            dx = dy.topRows(x.rows());
          else
            dx += dy.topRows(x.rows());
        }
        if (needed(op.in1)) {
          Matrix& d1 = ws.grads_[size_t(op.in1)];
          if (first(op.in1))
            d1 = dy.bottomRows(d1.rows());
          else
            d1 += dy.bottomRows(d1.rows());
        }
        break;
      case Op::Kind::kHeads: {
        if (!needed(op.in0)) break;
        if (first(op.in0)) dx.setZero();  // heads may read only some rows
        const Matrix& y = ws.values_[size_t(op.out)];
        for (size_t r = 0; r < op.head_src.size(); ++r)
          for (int j = 0; j < ws.batch_; ++j) {
            const int s = op.head_src[r];
            dx(s, j) += activate_grad(op.head_act[r], x(s, j), y(Eigen::Index(r), j), 0.0f) *
                        dy(Eigen::Index(r), j);
          }
        break;
      }
    }
  }
  for (int k = 0; k < n_inputs_; ++k)  // an input no gradient reached
    if (want[k] && !has[size_t(k)]) ws.grads_[size_t(k)].setZero();
}

void soft_update(std::vector<float>& target, const std::vector<float>& online, float tau) {
  soft_update(target.data(), online.data(), target.size(), tau);
}

void soft_update(float* t, const float* o, size_t n, float tau) {
  const float keep = 1.0f - tau;
  for (size_t i = 0; i < n; ++i) t[i] = keep * t[i] + tau * o[i];
}

// ---- the seed networks ------------------------------------------------------------------

namespace {
int mlp_trunk(Network& net, int x, const MlpSpec& spec, size_t from = 0) {
  for (size_t k = from; k < spec.hidden.size(); ++k)
    x = net.activation(net.linear(x, spec.hidden[k]), spec.act, spec.slope);
  return x;
}
}  // namespace

Network make_mlp_actor(int obs_dim, const MlpSpec& spec, bool coupled) {
  Network net;
  int x = mlp_trunk(net, net.input(obs_dim), spec);
  x = net.linear(x, coupled ? 1 : 2);
  net.heads(x, coupled ? std::vector<int>{0, 0} : std::vector<int>{0, 1},
            {Activation::kSigmoid, Activation::kTanh});
  return net;
}

Network make_mlp_q(int obs_dim, int act_dim, const MlpSpec& spec, int join_layer) {
  Network net;
  const int s = net.input(obs_dim);
  const int a = net.input(act_dim);
  int x;
  if (join_layer <= 0 || spec.hidden.empty()) {
    x = mlp_trunk(net, net.concat(s, a), spec);
  } else {
    x = net.activation(net.linear(s, spec.hidden[0]), spec.act, spec.slope);
    x = mlp_trunk(net, net.concat(x, a), spec, 1);
  }
  net.linear(x, 1);
  return net;
}

Network make_mlp_v(int obs_dim, const MlpSpec& spec) {
  Network net;
  net.linear(mlp_trunk(net, net.input(obs_dim), spec), 1);
  return net;
}

namespace {
// out = LeakyReLU(FC2(LeakyReLU(FC1(x))) + x)   (spec 5.1)
int residual_block(Network& net, int x, int hidden, float slope) {
  const int h = net.activation(net.linear(x, hidden), Activation::kLeakyRelu, slope);
  const int y = net.linear(h, net.buffer_dim(x));
  return net.activation(net.add(y, x), Activation::kLeakyRelu, slope);
}
int residual_trunk(Network& net, int obs_dim, int hidden, float slope) {
  const int x0 = net.input(obs_dim);
  const int rb1 = residual_block(net, x0, hidden, slope);
  return residual_block(net, net.concat(x0, rb1), hidden, slope);
}
}  // namespace

Network make_residual_actor(int obs_dim, int hidden, float slope) {
  Network net;
  const int t = residual_trunk(net, obs_dim, hidden, slope);
  const int m0 = net.linear(t, 1, 1.0f / std::sqrt(16.0f));  // spec 5.1: head 1 init +-1/sqrt(16)
  const int m1 = net.linear(t, 1, 1.0f / std::sqrt(32.0f));  // head 2 init +-1/sqrt(32)
  net.heads(net.concat(m0, m1), {0, 1}, {Activation::kSigmoid, Activation::kTanh});
  return net;
}

Network make_residual_v(int obs_dim, int hidden, float slope) {
  Network net;
  net.linear(residual_trunk(net, obs_dim, hidden, slope), 1);
  return net;
}

}  // namespace batchnav
