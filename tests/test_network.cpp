// learners/network.hpp: every op's backward against central finite differences (float32
// network, double loss), every seed-network builder end to end (parameter and input
// gradients), the param_grads / accumulation / zero_grad contract, initialisation bounds and
// determinism, a hand-computed forward, the architectures against independent double-precision
// forwards written from spec 5.1 / 5.2, and the checkpoint tensor naming.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "learners/network.hpp"
#include "test_helpers.hpp"

using namespace batchnav;

namespace {

// ---- helpers -------------------------------------------------------------------------------

Matrix random_matrix(tst::Rng& g, int rows, int cols, double lo, double hi) {
  Matrix m(rows, cols);
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) m(i, j) = float(g.u(lo, hi));
  return m;
}

// Entries of magnitude in [lo, hi] with random sign (away from a ReLU kink at 0).
Matrix away_from_zero(tst::Rng& g, int rows, int cols, double lo, double hi) {
  Matrix m(rows, cols);
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) m(i, j) = float((g.below(2) ? 1.0 : -1.0) * g.u(lo, hi));
  return m;
}

const Matrix& run_forward(const Network& net, Workspace& ws, const std::vector<Matrix>& in) {
  std::vector<ConstMatrixMap> maps;
  for (const Matrix& m : in) maps.emplace_back(m.data(), m.rows(), m.cols());
  return net.forward(ws, maps.data());
}

// sum(c .* out) in double; `kinks` receives the sign of every ReLU / LeakyReLU input so a
// finite difference that straddles a kink can be recognised and skipped.
double loss_of(const Network& net, Workspace& ws, const std::vector<Matrix>& in, const Matrix& c,
               std::vector<uint8_t>* kinks = nullptr) {
  const Matrix& out = run_forward(net, ws, in);
  double l = 0.0;
  for (Eigen::Index i = 0; i < out.size(); ++i) l += double(c.data()[i]) * double(out.data()[i]);
  if (kinks) {
    kinks->clear();
    for (const Op& op : net.ops()) {
      if (op.kind != Op::Kind::kActivation) continue;
      if (op.act != Activation::kRelu && op.act != Activation::kLeakyRelu) continue;
      // The sign of the output is the sign of the input for slopes in [0, 1] (and a fused
      // Linear's own buffer holds W x without the bias: network.cpp).
      const Matrix& y = ws.value(op.out);
      for (Eigen::Index i = 0; i < y.size(); ++i) kinks->push_back(y.data()[i] > 0.0f);
    }
  }
  return l;
}

struct FdReport {
  double worst = 0.0;  // max |analytic - numeric| / max(1e-2, |numeric|)
  int checked = 0, skipped = 0;
  std::string where;
};

constexpr double kFdEps = 1e-3;
constexpr double kFdTol = 2e-2;

void fd_compare(FdReport& r, double analytic, double numeric, const std::string& what) {
  const double e = std::fabs(analytic - numeric) / std::max(1e-2, std::fabs(numeric));
  ++r.checked;
  if (e > r.worst) {
    r.worst = e;
    std::ostringstream o;
    o << what << ": analytic " << analytic << " numeric " << numeric;
    r.where = o.str();
  }
}

// Central difference of the loss w.r.t. *x (a float inside the network's params or an input).
// Returns false when the two evaluations sit on different sides of a ReLU kink.
bool central(Network& net, Workspace& ws, const std::vector<Matrix>& in, const Matrix& c, float* x,
             double& numeric) {
  const float x0 = *x;
  std::vector<uint8_t> k0, kp, km;
  loss_of(net, ws, in, c, &k0);
  *x = float(double(x0) + kFdEps);
  const double xp = double(*x);
  const double lp = loss_of(net, ws, in, c, &kp);
  *x = float(double(x0) - kFdEps);
  const double xm = double(*x);
  const double lm = loss_of(net, ws, in, c, &km);
  *x = x0;
  numeric = (lp - lm) / (xp - xm);
  return kp == k0 && km == k0;
}

// Checks d(sum(c .* out))/d(params) and d/d(inputs) of `net` on `in` against central
// differences. Parameter gradients are read from net.grads after backward on zeroed grads.
FdReport grad_check(Network& net, std::vector<Matrix> in, uint64_t seed, bool check_params = true) {
  tst::Rng g(seed);
  Workspace ws;
  const int batch = int(in[0].cols());
  const Matrix c = random_matrix(g, net.output_dim(), batch, -1.0, 1.0);
  net.zero_grad();
  run_forward(net, ws, in);
  net.backward(ws, c, true, true);
  const std::vector<float> pg = net.grads;
  std::vector<Matrix> ig;
  for (int k = 0; k < net.n_inputs(); ++k) ig.push_back(ws.grad(k));

  FdReport r;
  double numeric = 0.0;
  if (check_params) {
    for (size_t p = 0; p < net.params.size(); ++p) {
      if (!central(net, ws, in, c, &net.params[p], numeric)) {
        ++r.skipped;
        continue;
      }
      fd_compare(r, pg[p], numeric, "param " + std::to_string(p));
    }
  }
  for (int k = 0; k < net.n_inputs(); ++k) {
    EXPECT_EQ(ig[size_t(k)].rows(), in[size_t(k)].rows());
    EXPECT_EQ(ig[size_t(k)].cols(), in[size_t(k)].cols());
    for (Eigen::Index i = 0; i < in[size_t(k)].size(); ++i) {
      if (!central(net, ws, in, c, in[size_t(k)].data() + i, numeric)) {
        ++r.skipped;
        continue;
      }
      fd_compare(r, ig[size_t(k)].data()[i], numeric,
                 "input " + std::to_string(k) + " entry " + std::to_string(i));
    }
  }
  return r;
}

void expect_fd_ok(const FdReport& r, const std::string& name, int min_checked) {
  EXPECT_GE(r.checked, min_checked) << name;
  EXPECT_LE(r.skipped, std::max(2, r.checked / 4)) << name << ": too many kink crossings";
  EXPECT_LT(r.worst, kFdTol) << name << ": worst " << r.where;
}

// Weight of a Linear op as the network stores it (column-major rows x cols).
float& weight(Network& net, const Op& op, int r, int c) {
  return net.params[size_t(op.w + int64_t(c) * op.rows + r)];
}

std::vector<const Op*> linear_ops(const Network& net) {
  std::vector<const Op*> out;
  for (const Op& op : net.ops())
    if (op.kind == Op::Kind::kLinear) out.push_back(&op);
  return out;
}

// ---- an independent double-precision forward of the seed networks ---------------------------

using Vec = std::vector<double>;

// y = W x + b of Linear layer `l` (the l-th Linear op), reading W as PyTorch's (out x in) through
// the named tensors.
Vec dense(const Network& net, int l, const Vec& x) {
  const auto tv = net.tensors();
  const Network::TensorView& w = tv[size_t(2 * l)];
  const Network::TensorView& b = tv[size_t(2 * l + 1)];
  EXPECT_EQ(size_t(w.cols), x.size());
  Vec y(size_t(w.rows), 0.0);
  for (int r = 0; r < w.rows; ++r) {
    double s = net.params[size_t(b.offset + r)];
    for (int c = 0; c < w.cols; ++c)
      s += double(net.params[size_t(w.offset + int64_t(c) * w.rows + r)]) * x[size_t(c)];
    y[size_t(r)] = s;
  }
  return y;
}
Vec relu(Vec v) {
  for (double& x : v) x = std::max(0.0, x);
  return v;
}
Vec lrelu(Vec v, double s) {
  for (double& x : v) x = x > 0 ? x : s * x;
  return v;
}
Vec plus(Vec a, const Vec& b) {
  for (size_t i = 0; i < a.size(); ++i) a[i] += b[i];
  return a;
}
Vec cat(Vec a, const Vec& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}
double sigm(double x) {
  return 1.0 / (1.0 + std::exp(-x));
}

Vec column(const Matrix& m, int j) {
  Vec v(size_t(m.rows()));
  for (int i = 0; i < m.rows(); ++i) v[size_t(i)] = m(i, j);
  return v;
}

// Spec 5.1: rb(x) = LReLU(FC2(LReLU(FC1(x))) + x); trunk = rb2([x0, rb1(x0)]).
Vec ref_residual_trunk(const Network& net, const Vec& x0, double s) {
  const Vec rb1 = lrelu(plus(dense(net, 1, lrelu(dense(net, 0, x0), s)), x0), s);
  const Vec x1 = cat(x0, rb1);
  return lrelu(plus(dense(net, 3, lrelu(dense(net, 2, x1), s)), x1), s);
}

}  // namespace

// ---- per-op gradient checks -------------------------------------------------------------------

TEST(NetworkGrad, Linear) {
  tst::Rng g(11);
  Network net;
  net.linear(net.input(3), 4);
  net.init(1);
  const FdReport r = grad_check(net, {random_matrix(g, 3, 4, -1, 1)}, 101);
  expect_fd_ok(r, "linear", 16 + 12);
  EXPECT_EQ(r.skipped, 0);
}

TEST(NetworkGrad, EachActivationForwardAndBackward) {
  struct Case {
    Activation a;
    float slope;
    const char* name;
  };
  const Case cases[] = {{Activation::kIdentity, 0.0f, "identity"},
                        {Activation::kRelu, 0.0f, "relu"},
                        {Activation::kLeakyRelu, 0.2f, "leaky_relu 0.2"},
                        {Activation::kLeakyRelu, 0.01f, "leaky_relu 0.01"},
                        {Activation::kTanh, 0.0f, "tanh"},
                        {Activation::kSigmoid, 0.0f, "sigmoid"}};
  for (const Case& cs : cases) {
    SCOPED_TRACE(cs.name);
    tst::Rng g(12);
    Network net;
    net.activation(net.input(5), cs.a, cs.slope);
    net.init(1);
    const Matrix x = away_from_zero(g, 5, 4, 0.1, 2.5);  // ReLU kinks at 0 stay 0.1 away
    Workspace ws;
    const Matrix& y = run_forward(net, ws, {x});
    for (Eigen::Index i = 0; i < x.size(); ++i) {
      const double v = x.data()[i];
      double want = v;
      switch (cs.a) {
        case Activation::kIdentity:
          want = v;
          break;
        case Activation::kRelu:
          want = v > 0 ? v : 0.0;
          break;
        case Activation::kLeakyRelu:
          want = v > 0 ? v : double(cs.slope) * v;
          break;
        case Activation::kTanh:
          want = std::tanh(v);
          break;
        case Activation::kSigmoid:
          want = sigm(v);
          break;
      }
      EXPECT_NEAR(y.data()[i], want, 1e-6) << "x = " << v;
    }
    const FdReport r = grad_check(net, {x}, 102);
    expect_fd_ok(r, cs.name, 20);
    EXPECT_EQ(r.skipped, 0);
  }
}

TEST(NetworkGrad, AddOfTwoInputsAndAResidual) {
  tst::Rng g(13);
  Network net;  // y = linear(in0) + in1
  const int a = net.input(3), b = net.input(3);
  net.add(net.linear(a, 3), b);
  net.init(2);
  const FdReport r =
      grad_check(net, {random_matrix(g, 3, 5, -1, 1), random_matrix(g, 3, 5, -1, 1)}, 103);
  expect_fd_ok(r, "add", 12 + 30);

  Network twice;  // y = x + x: both operands are the same buffer
  const int x = twice.input(2);
  twice.add(x, x);
  twice.init(0);
  Workspace ws;
  const Matrix in = random_matrix(g, 2, 3, -1, 1);
  const Matrix& y = run_forward(twice, ws, {in});
  EXPECT_TRUE(y.isApprox(2.0f * in));
  const Matrix c = random_matrix(g, 2, 3, -1, 1);
  twice.backward(ws, c, true);
  EXPECT_TRUE(ws.grad(0).isApprox(2.0f * c)) << ws.grad(0);
}

TEST(NetworkGrad, ConcatOfTwoInputs) {
  tst::Rng g(14);
  Network net;  // y = linear(concat(in0, in1))
  const int a = net.input(2), b = net.input(3);
  const int c = net.concat(a, b);
  EXPECT_EQ(net.buffer_dim(c), 5);
  net.linear(c, 4);
  net.init(3);
  const Matrix x0 = random_matrix(g, 2, 4, -1, 1), x1 = random_matrix(g, 3, 4, -1, 1);
  const FdReport r = grad_check(net, {x0, x1}, 104);
  expect_fd_ok(r, "concat", 24 + 20);

  Network raw;  // forward layout: rows of in0 on top
  const int r0 = raw.input(2), r1 = raw.input(3);
  raw.concat(r0, r1);
  raw.init(0);
  Workspace ws;
  const Matrix& y = run_forward(raw, ws, {x0, x1});
  EXPECT_EQ(y.topRows(2), x0);
  EXPECT_EQ(y.bottomRows(3), x1);

  Network self;  // concat(x, x): the input's gradient is the sum of both halves
  const int s0 = self.input(2);
  self.concat(s0, s0);
  self.init(0);
  Workspace sw;
  run_forward(self, sw, {x0});
  const Matrix d = random_matrix(g, 4, 4, -1, 1);
  self.backward(sw, d, true);
  EXPECT_TRUE(sw.grad(0).isApprox(d.topRows(2) + d.bottomRows(2))) << sw.grad(0);
}

TEST(NetworkGrad, HeadsIncludingTheCoupledHead) {
  tst::Rng g(15);
  {  // rows picked out of order, one activation each
    Network net;
    net.heads(net.input(3), {2, 0, 1},
              {Activation::kSigmoid, Activation::kTanh, Activation::kIdentity});
    net.init(0);
    const Matrix x = random_matrix(g, 3, 4, -2, 2);
    Workspace ws;
    const Matrix& y = run_forward(net, ws, {x});
    for (int j = 0; j < 4; ++j) {
      EXPECT_NEAR(y(0, j), sigm(x(2, j)), 1e-6);
      EXPECT_NEAR(y(1, j), std::tanh(double(x(0, j))), 1e-6);
      EXPECT_NEAR(y(2, j), x(1, j), 1e-7);
    }
    expect_fd_ok(grad_check(net, {x}, 105), "heads {2,0,1}", 12);
  }
  {  // coupled: a0 = sigmoid(z), a1 = tanh(z); dz collects both heads
    Network net;
    net.heads(net.input(1), {0, 0}, {Activation::kSigmoid, Activation::kTanh});
    net.init(0);
    const Matrix z = random_matrix(g, 1, 5, -2, 2);
    Workspace ws;
    const Matrix& y = run_forward(net, ws, {z});
    for (int j = 0; j < 5; ++j) {
      EXPECT_NEAR(y(0, j), sigm(z(0, j)), 1e-6);
      EXPECT_NEAR(y(1, j), std::tanh(double(z(0, j))), 1e-6);
    }
    const Matrix c = random_matrix(g, 2, 5, -1, 1);
    net.backward(ws, c, true);
    for (int j = 0; j < 5; ++j) {
      const double s = sigm(z(0, j)), t = std::tanh(double(z(0, j)));
      EXPECT_NEAR(ws.grad(0)(0, j), c(0, j) * s * (1 - s) + c(1, j) * (1 - t * t), 1e-6);
    }
    expect_fd_ok(grad_check(net, {z}, 106), "coupled head", 5);
  }
  {  // a head reading one row of three: the other rows get no gradient
    Network net;
    net.heads(net.linear(net.input(3), 3), {1}, {Activation::kTanh});
    net.init(5);
    const FdReport r = grad_check(net, {random_matrix(g, 3, 4, -1, 1)}, 108);
    expect_fd_ok(r, "heads {1}", 12 + 12);
    const Op& lin = net.ops()[0];
    for (int c = 0; c < 3; ++c)
      for (int row : {0, 2}) EXPECT_EQ(net.grads[size_t(lin.w + c * 3 + row)], 0.0f);
    Network direct;  // heads straight on an input: rows it does not read get 0, not stale values
    direct.heads(direct.input(3), {2}, {Activation::kSigmoid});
    direct.init(0);
    Workspace ws;
    const Matrix z = random_matrix(g, 3, 2, -1, 1);
    run_forward(direct, ws, {z});
    ws.grad(0).setConstant(7.0f);
    direct.backward(ws, Matrix::Ones(1, 2), true);
    for (int j = 0; j < 2; ++j) {
      EXPECT_EQ(ws.grad(0)(0, j), 0.0f);
      EXPECT_EQ(ws.grad(0)(1, j), 0.0f);
      EXPECT_NEAR(ws.grad(0)(2, j), sigm(z(2, j)) * (1 - sigm(z(2, j))), 1e-6);
    }
  }
  {  // coupled behind a Linear (the DDPG actor's last layer)
    Network net;
    net.heads(net.linear(net.input(3), 1), {0, 0}, {Activation::kSigmoid, Activation::kTanh});
    net.init(4);
    expect_fd_ok(grad_check(net, {random_matrix(g, 3, 4, -1, 1)}, 107), "linear + coupled head",
                 4 + 12);
  }
}

// ---- the seed networks end to end ------------------------------------------------------------

TEST(NetworkGrad, SeedNetworkBuilders) {
  const int obs = 5, batch = 4;
  MlpSpec relu, leaky, tanh_spec;
  relu.hidden = leaky.hidden = tanh_spec.hidden = {8, 8};
  leaky.act = Activation::kLeakyRelu;
  leaky.slope = 0.2f;
  tanh_spec.act = Activation::kTanh;
  struct Case {
    std::string name;
    Network net;
  };
  std::vector<Case> cases;
  cases.push_back({"mlp_actor relu", make_mlp_actor(obs, relu)});
  cases.push_back({"mlp_actor relu coupled", make_mlp_actor(obs, relu, true)});
  cases.push_back({"mlp_actor leaky", make_mlp_actor(obs, leaky)});
  cases.push_back({"mlp_actor tanh", make_mlp_actor(obs, tanh_spec)});
  cases.push_back({"mlp_q join 0", make_mlp_q(obs, 2, relu, 0)});
  cases.push_back({"mlp_q join 1", make_mlp_q(obs, 2, relu, 1)});
  cases.push_back({"mlp_q join 1 tanh", make_mlp_q(obs, 2, tanh_spec, 1)});
  cases.push_back({"mlp_v", make_mlp_v(obs, relu)});
  cases.push_back({"residual_actor", make_residual_actor(obs, 8)});
  cases.push_back({"residual_v", make_residual_v(obs, 8)});
  uint64_t seed = 200;
  for (Case& cs : cases) {
    SCOPED_TRACE(cs.name);
    ++seed;
    cs.net.init(seed);
    tst::Rng g(seed);
    std::vector<Matrix> in{random_matrix(g, obs, batch, -1, 1)};
    if (cs.net.n_inputs() == 2) in.push_back(random_matrix(g, 2, batch, -1, 1));
    const FdReport r = grad_check(cs.net, in, seed);
    expect_fd_ok(r, cs.name, int(cs.net.n_params()) / 2);
    std::cout << "[ fd       ] " << cs.name << ": " << r.checked << " checked, " << r.skipped
              << " skipped at a kink, worst rel. error " << r.worst << "\n";
  }
}

// ---- the backward contract ---------------------------------------------------------------------

TEST(NetworkBackward, ParamGradsFalseLeavesGradsAndStillGivesInputGrads) {
  MlpSpec spec;
  spec.hidden = {8, 8};
  spec.act = Activation::kTanh;
  Network q = make_mlp_q(5, 2, spec, 1);
  q.init(7);
  tst::Rng g(7);
  const std::vector<Matrix> in{random_matrix(g, 5, 3, -1, 1), random_matrix(g, 2, 3, -1, 1)};
  const Matrix c = random_matrix(g, 1, 3, -1, 1);
  Workspace ws;
  run_forward(q, ws, in);
  q.zero_grad();
  q.backward(ws, c, true, true, true);
  const Matrix da_full = ws.grad(1), ds_full = ws.grad(0);

  for (size_t i = 0; i < q.grads.size(); ++i) q.grads[i] = 0.25f * float(i);  // sentinel
  const std::vector<float> sentinel = q.grads;
  run_forward(q, ws, in);
  q.backward(ws, c, false, true, false);
  EXPECT_EQ(q.grads, sentinel);
  EXPECT_TRUE(ws.grad(1).isApprox(da_full, 1e-6f)) << ws.grad(1) << "\nvs\n" << da_full;
  q.backward(ws, c, true, false, false);
  EXPECT_EQ(q.grads, sentinel);
  EXPECT_TRUE(ws.grad(0).isApprox(ds_full, 1e-6f));
}

TEST(NetworkBackward, AnUnusedInputGetsAZeroGradient) {
  Network net;
  const int a = net.input(3);
  net.input(2);  // never read
  net.linear(a, 2);
  net.init(1);
  tst::Rng g(2);
  const std::vector<Matrix> in{random_matrix(g, 3, 4, -1, 1), random_matrix(g, 2, 4, -1, 1)};
  Workspace ws;
  run_forward(net, ws, in);
  ws.grad(1).setConstant(5.0f);  // stale values must not survive
  net.backward(ws, random_matrix(g, 2, 4, -1, 1), true, true);
  EXPECT_TRUE(ws.grad(1).isZero()) << ws.grad(1);
  EXPECT_EQ(ws.grad(1).rows(), 2);
}

TEST(NetworkBackward, GradientsAccumulateAndZeroGradClears) {
  Network v = make_residual_v(4, 8);
  v.init(9);
  tst::Rng g(9);
  const Matrix x1 = random_matrix(g, 4, 3, -1, 1), x2 = random_matrix(g, 4, 5, -1, 1);
  const Matrix c1 = random_matrix(g, 1, 3, -1, 1), c2 = random_matrix(g, 1, 5, -1, 1);
  Workspace w1, w2;
  auto single = [&](const Matrix& x, const Matrix& c, Workspace& ws) {
    v.zero_grad();
    run_forward(v, ws, {x});
    v.backward(ws, c);
    return v.grads;
  };
  const std::vector<float> g1 = single(x1, c1, w1), g2 = single(x2, c2, w2);
  v.zero_grad();
  run_forward(v, w1, {x1});
  v.backward(w1, c1);
  run_forward(v, w2, {x2});
  v.backward(w2, c2);  // PyTorch semantics: += into the same gradient array
  ASSERT_EQ(v.grads.size(), g1.size());
  for (size_t i = 0; i < g1.size(); ++i)
    EXPECT_NEAR(v.grads[i], g1[i] + g2[i], 1e-6 * (1 + std::fabs(g1[i]) + std::fabs(g2[i]))) << i;
  // The same batch twice doubles.
  v.zero_grad();
  run_forward(v, w1, {x1});
  v.backward(w1, c1);
  v.backward(w1, c1);
  for (size_t i = 0; i < g1.size(); ++i)
    EXPECT_NEAR(v.grads[i], 2 * g1[i], 1e-6 * (1 + std::fabs(g1[i])));
  v.zero_grad();
  for (float x : v.grads) ASSERT_EQ(x, 0.0f);
}

TEST(NetworkBackward, BackwardToOverwritesEveryElementAsBackwardAdds) {
  // backward_to(..., overwrite) into a buffer of NaNs gives the same bits as backward() into
  // zeroed grads: every element is written.
  for (const bool actor : {false, true}) {
    Network v = actor ? make_residual_actor(4, 8) : make_residual_v(4, 8);
    v.init(11);
    tst::Rng g(11);
    const Matrix x = random_matrix(g, 4, 6, -1, 1);
    const Matrix c = random_matrix(g, v.output_dim(), 6, -1, 1);
    Workspace ws;
    v.zero_grad();
    run_forward(v, ws, {x});
    v.backward(ws, c);
    std::vector<float> out(v.grads.size(), std::nanf(""));
    v.backward_to(ws, c, out.data(), false, false, true);
    for (size_t i = 0; i < out.size(); ++i)
      ASSERT_EQ(std::memcmp(&out[i], &v.grads[i], sizeof(float)), 0) << i << ": " << out[i];
    // Without overwrite it adds: twice the gradient.
    v.backward_to(ws, c, out.data());
    for (size_t i = 0; i < out.size(); ++i)
      EXPECT_NEAR(out[i], 2 * v.grads[i], 1e-6 * (1 + std::fabs(v.grads[i])));
  }
}

// The same forward and backward must give bit-identical gradients wherever the parameter and
// gradient arrays happen to sit in memory (the trainer promises bit-exact resumes and
// thread-count independence; the heap decides the alignment of std::vector storage).
TEST(NetworkBackward, GradientsDoNotDependOnBufferAlignment) {
  // Regression: `db += dy.rowwise().sum()` into a Map over `grads` let Eigen pick the
  // reduction order by the destination's alignment (64 bytes with AVX-512), so bias gradients
  // differed in the last bits with the heap address of Network::grads and identical runs
  // drifted apart (fixed in network.cpp with a fixed-order sum into an aligned scratch).
  // The heap is not under the test's control, so the test varies where the layers sit: an
  // unused Linear branch of k outputs in front shifts every later layer by 15 k floats, and 64
  // such networks alive at once sit at different heap addresses. The gradients of the shared
  // layers must be the same bit for bit in all of them.
  auto build = [](int k) {
    Network n;
    const int x = n.input(14);
    if (k > 0) n.linear(x, k);  // unused: contributes nothing to the output
    const int h1 = n.activation(n.linear(x, 16), Activation::kRelu);
    const int h2 = n.activation(n.linear(h1, 32), Activation::kRelu);
    n.heads(n.linear(h2, 2), {0, 1}, {Activation::kSigmoid, Activation::kTanh});
    return n;
  };
  Network base = build(0);
  base.init(3);
  const auto bt = base.tensors();
  tst::Rng g(1);
  const Matrix x = random_matrix(g, 14, 32, -1, 1), c = random_matrix(g, 2, 32, -1, 1);
  std::vector<Network> nets;
  for (int k = 0; k < 64; ++k) nets.push_back(build(k));
  std::vector<float> want;
  bool aligned = false, unaligned = false;  // a 64-byte-aligned hidden bias seen, and not
  for (int k = 0; k < 64; ++k) {
    Network& n = nets[size_t(k)];
    const auto nt = n.tensors();
    const size_t skip = k > 0 ? 2 : 0;  // the unused branch's weight and bias
    ASSERT_EQ(nt.size(), bt.size() + skip);
    for (size_t t = 0; t < bt.size(); ++t)
      std::copy_n(base.params.begin() + bt[t].offset, int64_t(bt[t].rows) * bt[t].cols,
                  n.params.begin() + nt[t + skip].offset);
    for (size_t t : {skip + 1, skip + 3}) {
      const bool a = reinterpret_cast<uintptr_t>(n.grads.data() + nt[t].offset) % 64 == 0;
      aligned |= a;
      unaligned |= !a;
    }
    Workspace ws;
    run_forward(n, ws, {x});
    n.zero_grad();
    n.backward(ws, c, true);
    std::vector<float> got;
    for (size_t t = 0; t < bt.size(); ++t)
      got.insert(got.end(), n.grads.begin() + nt[t + skip].offset,
                 n.grads.begin() + nt[t + skip].offset + int64_t(bt[t].rows) * bt[t].cols);
    if (k == 0) {
      want = got;
      continue;
    }
    size_t differ = 0;
    for (size_t i = 0; i < want.size(); ++i)
      differ += std::memcmp(&want[i], &got[i], sizeof(float)) != 0;
    EXPECT_EQ(differ, 0u) << "network " << k << ": " << differ << " gradient entries differ";
  }
  if (!(aligned && unaligned)) GTEST_SKIP() << "the heap did not give both alignments";
}

TEST(NetworkBackward, RejectsAMismatchedBatchOrShape) {
  Network net = make_mlp_v(3, MlpSpec{{4}, Activation::kRelu, 0.0f});
  net.init(1);
  Workspace ws;
  tst::Rng g(1);
  EXPECT_THROW(net.backward(ws, Matrix::Zero(1, 2)), std::invalid_argument);  // no forward
  run_forward(net, ws, {random_matrix(g, 3, 2, -1, 1)});
  EXPECT_THROW(net.backward(ws, Matrix::Zero(1, 3)), std::invalid_argument);
  EXPECT_THROW(net.backward(ws, Matrix::Zero(2, 2)), std::invalid_argument);
  EXPECT_NO_THROW(net.backward(ws, Matrix::Zero(1, 2)));
  EXPECT_THROW(run_forward(net, ws, {random_matrix(g, 4, 2, -1, 1)}), std::invalid_argument);
}

TEST(NetworkForward, WorkspaceReuseAcrossBatchSizes) {
  Network a = make_residual_actor(6, 8);
  a.init(5);
  tst::Rng g(5);
  const Matrix x = random_matrix(g, 6, 7, -1, 1);
  Workspace w_all, w_one, w_mixed;
  const Matrix all = run_forward(a, w_all, {x});
  for (int j = 0; j < 7; ++j) {
    const Matrix one = run_forward(a, w_one, {Matrix(x.col(j))});
    EXPECT_TRUE(one.isApprox(all.col(j), 1e-6f)) << j;
  }
  run_forward(a, w_mixed, {Matrix(x.leftCols(3))});
  const Matrix again = run_forward(a, w_mixed, {x});
  EXPECT_EQ(again, all);  // same batch: bit-identical
}

// ---- forward against hand computations and independent references ----------------------------

TEST(NetworkForward, HandComputedTwoLayerNetwork) {
  Network net;
  const int h = net.linear(net.input(2), 2);
  net.linear(net.activation(h, Activation::kRelu), 1);
  const auto lin = linear_ops(net);
  ASSERT_EQ(lin.size(), 2u);
  // W1 = [[1, -2], [0.5, 3]], b1 = [0.1, -0.2]; W2 = [[2, -1]], b2 = [0.5].
  weight(net, *lin[0], 0, 0) = 1.0f, weight(net, *lin[0], 0, 1) = -2.0f;
  weight(net, *lin[0], 1, 0) = 0.5f, weight(net, *lin[0], 1, 1) = 3.0f;
  net.params[size_t(lin[0]->b)] = 0.1f, net.params[size_t(lin[0]->b + 1)] = -0.2f;
  weight(net, *lin[1], 0, 0) = 2.0f, weight(net, *lin[1], 0, 1) = -1.0f;
  net.params[size_t(lin[1]->b)] = 0.5f;
  Matrix x(2, 3);
  x << 1.0f, -1.0f, 2.0f,  //
      2.0f, 0.5f, -1.0f;
  // col 0: h = (1 - 4 + 0.1, 0.5 + 6 - 0.2) = (-2.9, 6.3) -> (0, 6.3) -> -6.3 + 0.5 = -5.8
  // col 1: h = (-1 - 1 + 0.1, -0.5 + 1.5 - 0.2) = (-1.9, 0.8) -> (0, 0.8) -> -0.3
  // col 2: h = (2 + 2 + 0.1, 1 - 3 - 0.2) = (4.1, -2.2) -> (4.1, 0) -> 8.2 + 0.5 = 8.7
  Workspace ws;
  const Matrix& y = run_forward(net, ws, {x});
  ASSERT_EQ(y.rows(), 1);
  ASSERT_EQ(y.cols(), 3);
  EXPECT_NEAR(y(0, 0), -5.8, 1e-5);
  EXPECT_NEAR(y(0, 1), -0.3, 1e-5);
  EXPECT_NEAR(y(0, 2), 8.7, 1e-5);
  // Backward of sum(out) by hand, column 2 (only h0 active): dW1 row 0 += 2 * x.
  net.zero_grad();
  net.backward(ws, Matrix::Ones(1, 3), true);
  // dW2 = sum_j relu(h)_j^T = (4.1, 6.3 + 0.8); db2 = 3.
  EXPECT_NEAR(net.grads[size_t(lin[1]->w + 0)], 4.1, 1e-5);
  EXPECT_NEAR(net.grads[size_t(lin[1]->w + 1)], 7.1, 1e-5);
  EXPECT_NEAR(net.grads[size_t(lin[1]->b)], 3.0, 1e-6);
  // dh0 = 2 (col 2 only), dh1 = -1 (cols 0, 1): dW1 = [[4, -2], [-(1 - 1), -(2 + 0.5)]].
  const Op& l0 = *lin[0];
  EXPECT_NEAR(net.grads[size_t(l0.w + 0 * 2 + 0)], 4.0, 1e-5);   // W1(0, 0)
  EXPECT_NEAR(net.grads[size_t(l0.w + 1 * 2 + 0)], -2.0, 1e-5);  // W1(0, 1)
  EXPECT_NEAR(net.grads[size_t(l0.w + 0 * 2 + 1)], 0.0, 1e-5);   // W1(1, 0)
  EXPECT_NEAR(net.grads[size_t(l0.w + 1 * 2 + 1)], -2.5, 1e-5);  // W1(1, 1)
  EXPECT_NEAR(net.grads[size_t(l0.b)], 2.0, 1e-6);
  EXPECT_NEAR(net.grads[size_t(l0.b + 1)], -2.0, 1e-6);
  // dx = W1^T dh: col 0: (-0.5, -3); col 2: (2, -4).
  EXPECT_NEAR(ws.grad(0)(0, 0), -0.5, 1e-6);
  EXPECT_NEAR(ws.grad(0)(1, 0), -3.0, 1e-6);
  EXPECT_NEAR(ws.grad(0)(0, 2), 2.0, 1e-6);
  EXPECT_NEAR(ws.grad(0)(1, 2), -4.0, 1e-6);
}

TEST(NetworkForward, SeedNetworksMatchIndependentDoubleForwards) {
  const int obs = 6, batch = 5;
  tst::Rng g(31);
  const Matrix x = random_matrix(g, obs, batch, -1, 1);
  const Matrix a = random_matrix(g, 2, batch, -1, 1);
  MlpSpec spec;
  spec.hidden = {8, 7};
  {
    Network n = make_mlp_actor(obs, spec);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(1);
    const Matrix& y = run_forward(n, ws, {x});
    for (int j = 0; j < batch; ++j) {
      const Vec z = dense(n, 2, relu(dense(n, 1, relu(dense(n, 0, column(x, j))))));
      ASSERT_EQ(z.size(), 2u);
      EXPECT_NEAR(y(0, j), sigm(z[0]), 1e-5);
      EXPECT_NEAR(y(1, j), std::tanh(z[1]), 1e-5);
    }
  }
  {
    Network n = make_mlp_actor(obs, spec, true);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(2);
    const Matrix& y = run_forward(n, ws, {x});
    for (int j = 0; j < batch; ++j) {
      const Vec z = dense(n, 2, relu(dense(n, 1, relu(dense(n, 0, column(x, j))))));
      ASSERT_EQ(z.size(), 1u);
      EXPECT_NEAR(y(0, j), sigm(z[0]), 1e-5);
      EXPECT_NEAR(y(1, j), std::tanh(z[0]), 1e-5);
    }
  }
  {
    Network n = make_mlp_q(obs, 2, spec, 0);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(3);
    const Matrix& y = run_forward(n, ws, {x, a});
    for (int j = 0; j < batch; ++j) {
      const Vec in = cat(column(x, j), column(a, j));
      const Vec q = dense(n, 2, relu(dense(n, 1, relu(dense(n, 0, in)))));
      EXPECT_NEAR(y(0, j), q[0], 1e-5);
    }
  }
  {
    Network n = make_mlp_q(obs, 2, spec, 1);  // seed 002: the action joins after layer 1
    Workspace ws;                             // one per network (see NetworkWorkspace below)
    n.init(4);
    const Matrix& y = run_forward(n, ws, {x, a});
    for (int j = 0; j < batch; ++j) {
      const Vec h1 = relu(dense(n, 0, column(x, j)));
      const Vec q = dense(n, 2, relu(dense(n, 1, cat(h1, column(a, j)))));
      EXPECT_NEAR(y(0, j), q[0], 1e-5);
    }
  }
  {
    Network n = make_mlp_v(obs, spec);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(5);
    const Matrix& y = run_forward(n, ws, {x});
    for (int j = 0; j < batch; ++j)
      EXPECT_NEAR(y(0, j), dense(n, 2, relu(dense(n, 1, relu(dense(n, 0, column(x, j))))))[0],
                  1e-5);
  }
  {
    Network n = make_residual_actor(obs, 8, 0.2f);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(6);
    const Matrix& y = run_forward(n, ws, {x});
    for (int j = 0; j < batch; ++j) {
      const Vec t = ref_residual_trunk(n, column(x, j), 0.2);
      EXPECT_NEAR(y(0, j), sigm(dense(n, 4, t)[0]), 1e-5);
      EXPECT_NEAR(y(1, j), std::tanh(dense(n, 5, t)[0]), 1e-5);
    }
  }
  {
    Network n = make_residual_v(obs, 8, 0.2f);
    Workspace ws;  // one per network (see NetworkWorkspace below)
    n.init(7);
    const Matrix& y = run_forward(n, ws, {x});
    for (int j = 0; j < batch; ++j)
      EXPECT_NEAR(y(0, j), dense(n, 4, ref_residual_trunk(n, column(x, j), 0.2))[0], 1e-5);
  }
}

TEST(NetworkWorkspace, ReuseWithAnotherArchitectureIsSafe) {
  // Regression: Workspace::prepare used to key on the Network's address and the batch only,
  // so a Network re-assigned to another architecture (or a new one constructed where a
  // destroyed one lived) kept the old buffers and forward() wrote past them.
  tst::Rng g(40);
  const Matrix x = random_matrix(g, 3, 4, -1, 1);
  Network n = make_mlp_v(3, MlpSpec{{2}, Activation::kRelu, 0.0f});
  n.init(1);
  Workspace ws;
  run_forward(n, ws, {x});
  n = make_residual_v(3, 16);  // same object, more and wider buffers
  n.init(2);
  Workspace fresh;
  const Matrix want = run_forward(n, fresh, {x});
  const Matrix got = run_forward(n, ws, {x});
  EXPECT_EQ(got, want);
}

// ---- initialisation
// ------------------------------------------------------------------------------

TEST(NetworkInit, PyTorchLinearBoundsAndSpread) {
  MlpSpec spec;
  spec.hidden = {64, 48};
  Network net = make_mlp_actor(40, spec);
  net.init(123);
  for (const Op* op : linear_ops(net)) {
    const double bound = 1.0 / std::sqrt(double(op->cols));
    double wmax = 0, bmax = 0, sum = 0;
    const int64_t nw = int64_t(op->rows) * op->cols;
    for (int64_t i = 0; i < nw; ++i) {
      const double w = net.params[size_t(op->w + i)];
      wmax = std::max(wmax, std::fabs(w));
      sum += w;
    }
    for (int i = 0; i < op->rows; ++i)
      bmax = std::max(bmax, std::fabs(double(net.params[size_t(op->b + i)])));
    EXPECT_LE(wmax, bound * (1 + 1e-6)) << op->rows << "x" << op->cols;
    EXPECT_LE(bmax, bound * (1 + 1e-6));
    if (nw >= 64) {
      EXPECT_GT(wmax, 0.9 * bound) << "weights do not fill the init range";
      // mean of U(-b, b): sd b / sqrt(3 nw); 5 sigma
      EXPECT_LT(std::fabs(sum / double(nw)), 5 * bound / std::sqrt(3.0 * double(nw)));
    }
  }
  for (float gr : net.grads) ASSERT_EQ(gr, 0.0f);
}

TEST(NetworkInit, ResidualActorHeadBounds) {
  const int obs = 40;  // head fan-in 80: 1/sqrt(80) = 0.112, distinct from both head bounds
  Network net = make_residual_actor(obs, 16);
  net.init(77);
  const auto lin = linear_ops(net);
  ASSERT_EQ(lin.size(), 6u);
  auto wmax = [&](const Op& op) {
    double m = 0;
    for (int64_t i = 0; i < int64_t(op.rows) * op.cols; ++i)
      m = std::max(m, std::fabs(double(net.params[size_t(op.w + i)])));
    return m;
  };
  auto bmax = [&](const Op& op) {
    double m = 0;
    for (int i = 0; i < op.rows; ++i)
      m = std::max(m, std::fabs(double(net.params[size_t(op.b + i)])));
    return m;
  };
  for (int l = 0; l < 4; ++l)
    EXPECT_LE(wmax(*lin[size_t(l)]), 1.0 / std::sqrt(double(lin[size_t(l)]->cols)) + 1e-7);
  const Op& h1 = *lin[4];
  const Op& h2 = *lin[5];
  EXPECT_EQ(h1.cols, 2 * obs);
  EXPECT_EQ(h2.cols, 2 * obs);
  EXPECT_LE(wmax(h1), 0.25 + 1e-7);
  EXPECT_GT(wmax(h1), 0.2);  // far beyond 1/sqrt(fan_in) = 0.112
  EXPECT_LE(wmax(h2), 1.0 / std::sqrt(32.0) + 1e-7);
  EXPECT_GT(wmax(h2), 0.14);
  // Biases keep nn.Linear's default 1/sqrt(fan_in).
  EXPECT_LE(bmax(h1), 1.0 / std::sqrt(80.0) + 1e-7);
  EXPECT_LE(bmax(h2), 1.0 / std::sqrt(80.0) + 1e-7);
}

TEST(NetworkInit, SameSeedSameParamsOtherSeedOthers) {
  Network a = make_residual_actor(10, 16), b = make_residual_actor(10, 16);
  a.init(5);
  b.init(5);
  EXPECT_EQ(a.params, b.params);
  b.init(6);
  EXPECT_NE(a.params, b.params);
  int equal = 0;
  for (size_t i = 0; i < a.params.size(); ++i) equal += a.params[i] == b.params[i];
  EXPECT_LT(equal, 3);
  b.init(5);  // re-init is a pure function of the seed
  EXPECT_EQ(a.params, b.params);
  // Different layers are not copies of each other.
  const auto lin = linear_ops(a);
  EXPECT_NE(a.params[size_t(lin[0]->w)], a.params[size_t(lin[2]->w)]);
}

// ---- tensor naming
// --------------------------------------------------------------------------------

TEST(NetworkTensors, NamesShapesAndOffsets) {
  MlpSpec spec;
  spec.hidden = {8, 6};
  Network q = make_mlp_q(5, 2, spec, 1);
  const auto tv = q.tensors();
  ASSERT_EQ(tv.size(), 6u);
  const char* names[] = {"layer0.weight", "layer0.bias",   "layer1.weight",
                         "layer1.bias",   "layer2.weight", "layer2.bias"};
  const int rows[] = {8, 8, 6, 6, 1, 1}, cols[] = {5, 1, 10, 1, 6, 1};
  int64_t offset = 0;
  for (size_t i = 0; i < tv.size(); ++i) {
    EXPECT_EQ(tv[i].name, names[i]);
    EXPECT_EQ(tv[i].rows, rows[i]) << names[i];
    EXPECT_EQ(tv[i].cols, cols[i]) << names[i];
    EXPECT_EQ(tv[i].offset, offset) << names[i];  // contiguous, in op order
    offset += int64_t(tv[i].rows) * tv[i].cols;
  }
  EXPECT_EQ(offset, q.n_params());
  EXPECT_EQ(q.n_params(), 8 * 5 + 8 + 6 * 10 + 6 + 6 + 1);

  Network r = make_residual_actor(4, 8);  // (h x obs) (obs x h) (h x 2obs) (2obs x h) (1 x 2obs) x2
  const auto rt = r.tensors();
  ASSERT_EQ(rt.size(), 12u);
  const int rr[] = {8, 4, 8, 8, 1, 1}, rc[] = {4, 8, 8, 8, 8, 8};
  for (int l = 0; l < 6; ++l) {
    EXPECT_EQ(rt[size_t(2 * l)].name, "layer" + std::to_string(l) + ".weight");
    EXPECT_EQ(rt[size_t(2 * l)].rows, rr[l]) << l;
    EXPECT_EQ(rt[size_t(2 * l)].cols, rc[l]) << l;
    EXPECT_EQ(rt[size_t(2 * l + 1)].rows, rr[l]) << l;
  }
  EXPECT_EQ(r.output_dim(), 2);
  EXPECT_EQ(make_mlp_actor(4, spec, true).output_dim(), 2);
  EXPECT_EQ(make_residual_v(4, 8).output_dim(), 1);
}

TEST(NetworkBuild, RejectsBadGraphs) {
  Network n;
  const int x = n.input(3);
  n.linear(x, 2);
  EXPECT_THROW(n.input(2), std::logic_error);        // inputs come first
  EXPECT_THROW(n.add(x, 1), std::invalid_argument);  // 3 vs 2
  EXPECT_THROW(n.heads(x, {3}, {Activation::kTanh}), std::invalid_argument);
  EXPECT_THROW(n.heads(x, {0, 1}, {Activation::kTanh}), std::invalid_argument);
  EXPECT_THROW(n.linear(x, 0), std::invalid_argument);
  Network three;
  three.input(1);
  three.input(1);
  EXPECT_THROW(three.input(1), std::logic_error);
}

TEST(NetworkSoftUpdate, ClosedForm) {
  std::vector<float> t = {1.0f, -2.0f, 4.0f}, o = {3.0f, 2.0f, 0.0f};
  soft_update(t, o, 0.25f);
  EXPECT_EQ(t[0], 0.75f * 1.0f + 0.25f * 3.0f);
  EXPECT_EQ(t[1], 0.75f * -2.0f + 0.25f * 2.0f);
  EXPECT_EQ(t[2], 3.0f);
  std::vector<float> keep = t;
  soft_update(t, o, 0.0f);
  EXPECT_EQ(t, keep);
  soft_update(t, o, 1.0f);
  EXPECT_EQ(t, o);
}
