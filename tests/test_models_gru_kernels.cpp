// The fused kernels against libtorch: the packed GEMM against torch::matmul, the fast gate
// functions against libm, the fused GRU forward against torch::nn::GRUCell, and the hand-written
// backward against libtorch autograd of the plain implementation, in float (the fast path) and
// in double (where the two must agree to rounding).
#include <gtest/gtest.h>

#include <cstdlib>
#include <limits>

#include <ATen/Parallel.h>

#include "fvl/kernels/fast_math.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/gru_kernels.hpp"
#include "fvl/kernels/linear_kernels.hpp"
#include "fvl/models/rnn_ed.hpp"

using namespace fvl;
using torch::Tensor;

namespace {

double max_rel_diff(const Tensor& a, const Tensor& b) {
  const double scale = std::max(1e-30, b.abs().max().item<double>());
  return (a - b).abs().max().item<double>() / scale;
}

// Runs `f` with the kernels on `threads` threads, restoring torch's setting.
template <class F>
auto with_threads(int threads, F&& f) {
  const int old = at::get_num_threads();
  at::set_num_threads(threads);
  auto r = f();
  at::set_num_threads(old);
  return r;
}

Tensor bf16_round(const Tensor& t) { return t.to(torch::kBFloat16).to(t.scalar_type()); }

// C = init + A B through PackedB and gemm() against matmul; at Bf16, against matmul of the operands
// rounded to bf16, computed in double (the same products, exact in fp32: only the order of the
// fp32 sums differs), and far from the unrounded product (bf16 ran).
template <class T>
void check_gemm(int64_t M, int64_t N, int64_t K, bool a_transposed, bool b_transposed, bool stacked, int mode,
                kernels::Precision precision = kernels::Precision::Fp32) {
  const auto dtype = c10::CppTypeToScalarType<T>::value;
  const auto opt = torch::TensorOptions().dtype(dtype);
  Tensor A = torch::randn({M, K}, opt), Bm = torch::randn({K, N}, opt), bias = torch::randn({N}, opt);
  Tensor C0 = torch::randn({M, N + 3}, opt);  // ldc > N: columns past N must stay untouched
  // A as stored: [M, K] rows, or [K, M] (transposed access).
  Tensor a_store = a_transposed ? A.t().contiguous() : A;
  // B's source: rows of [K, N], or rows of [N, K] (transposed), optionally split in two stacked matrices.
  Tensor src = b_transposed ? Bm.t().contiguous() : Bm;
  const int64_t src_rows = src.size(0), split = stacked ? src_rows / 2 : src_rows;
  Tensor top = src.slice(0, 0, split).contiguous(), bottom = src.slice(0, split).contiguous();
  kernels::Rows<T> rows;
  rows.first = top.data_ptr<T>();
  rows.ld = src.size(1);
  if (stacked) {
    rows.second = bottom.data_ptr<T>();
    rows.split = split;
  }
  kernels::PackedB<T> packed;
  if (b_transposed)
    packed.pack_transposed(rows, K, N, 2, precision);
  else
    packed.pack_rows(rows, K, N, 2, precision);
  const bool bf16 = precision == kernels::Precision::Bf16;
  ASSERT_EQ(packed.bf16(), bf16);
  Tensor C = C0.clone();
  const int64_t ars = a_transposed ? 1 : K, acs = a_transposed ? M : 1;
  // Split the columns in two parts at a panel boundary, as the threads do.
  const int64_t cut = std::min<int64_t>(N, kernels::kPanel);
  for (auto [n0, n1] : {std::pair<int64_t, int64_t>{0, cut}, {cut, N}})
    kernels::gemm<T>(M, a_store.data_ptr<T>(), ars, acs, packed, C.data_ptr<T>(), N + 3, mode == 1,
                     mode == 2 ? bias.data_ptr<T>() : nullptr, n0, n1);
  const auto product = [&](const Tensor& a, const Tensor& b) {
    Tensor e = torch::matmul(a.to(torch::kDouble), b.to(torch::kDouble));
    if (mode == 1) e += C0.slice(1, 0, N).to(torch::kDouble);
    if (mode == 2) e += bias.to(torch::kDouble);
    return e;
  };
  const Tensor result = C.slice(1, 0, N).to(torch::kDouble);
  const double tol = bf16 ? 2e-6 : std::is_same_v<T, float> ? 1e-5 : 1e-12;
  const std::string what = "M " + std::to_string(M) + " N " + std::to_string(N) + " K " + std::to_string(K) + " aT " +
                           std::to_string(a_transposed) + " bT " + std::to_string(b_transposed) + " stacked " +
                           std::to_string(stacked) + " mode " + std::to_string(mode) + (bf16 ? " bf16" : "");
  EXPECT_LT(max_rel_diff(result, bf16 ? product(bf16_round(A), bf16_round(Bm)) : product(A, Bm)), tol) << what;
  EXPECT_TRUE(torch::equal(C.slice(1, N), C0.slice(1, N))) << what;
  if (bf16 && K >= 16) {  // 8 bits of mantissa: far from exact, within bf16's rounding
    const double err = max_rel_diff(result, product(A, Bm));
    EXPECT_GT(err, 1e-5) << what;
    EXPECT_LT(err, 3e-2) << what;
  }
}

// One GRU step by its equations with a ReLU candidate (torch::nn::GRUCell has only tanh).
Tensor relu_gru_step(torch::nn::GRUCell cell, const Tensor& x, const Tensor& h) {
  auto gi = torch::nn::functional::linear(x, cell->weight_ih, cell->bias_ih).chunk(3, 1);
  auto gh = torch::nn::functional::linear(h, cell->weight_hh, cell->bias_hh).chunk(3, 1);
  Tensor r = torch::sigmoid(gi[0] + gh[0]), z = torch::sigmoid(gi[1] + gh[1]);
  Tensor n = torch::relu(gi[2] + r * gh[2]);
  return (1 - z) * n + z * h;
}

Tensor reference_step(torch::nn::GRUCell cell, const Tensor& x, const Tensor& h, gru::Activation act) {
  return act == gru::Activation::Relu ? relu_gru_step(cell, x, h) : cell(x, h);
}

// The plain implementation: a loop of torch::nn::GRUCell (or its equations with ReLU).
Tensor reference_encoder(torch::nn::GRUCell cell, const Tensor& u, const Tensor& h0,
                         gru::Activation act = gru::Activation::Tanh) {
  Tensor h = h0;
  for (int64_t t = 0; t < u.size(1); ++t) h = reference_step(cell, u.select(1, t), h, act);
  return h;
}

Tensor reference_decoder(const Tensor& H, const Tensor& ue, torch::nn::Linear phi_Y,
                         torch::nn::GRUCell cell, int64_t steps,
                         gru::Activation act = gru::Activation::Tanh, bool zero_first_input = false) {
  Tensor h = H;
  std::vector<Tensor> out;
  for (int64_t i = 0; i < steps; ++i) {
    Tensor f = zero_first_input && i == 0 ? torch::zeros_like(h) : torch::relu(phi_Y(h));
    if (ue.defined()) f = (f + ue.select(1, i)) * 0.5;
    h = reference_step(cell, f, h, act);
    out.push_back(h);
  }
  return torch::stack(out, 1);
}

std::vector<Tensor> grads_of(const Tensor& loss, const std::vector<Tensor>& wrt) {
  std::vector<Tensor> g = torch::autograd::grad({loss}, wrt, {}, /*retain_graph=*/true, false, /*allow_unused=*/true);
  return g;
}

// Forward and every gradient of the fused encoders against the GRUCell loop.
void check_encoders(torch::Dtype dtype, int streams, int64_t B, int64_t Tn, int64_t I, int64_t H, int threads,
                    gru::Activation act = gru::Activation::Tanh) {
  torch::manual_seed(11);
  const auto opt = torch::TensorOptions().dtype(dtype);
  std::vector<torch::nn::GRUCell> cells;
  std::vector<Tensor> u, h0;
  for (int s = 0; s < streams; ++s) {
    cells.emplace_back(torch::nn::GRUCell(I, H));
    cells.back()->to(dtype);
    u.push_back(torch::randn({B, Tn, I}, opt).requires_grad_());
    h0.push_back((torch::randn({B, H}, opt) * 0.5).requires_grad_());
  }
  std::vector<gru::Cell> views;
  std::vector<Tensor> wrt;
  for (int s = 0; s < streams; ++s) {
    views.push_back({cells[s]->weight_ih, cells[s]->bias_ih, cells[s]->weight_hh, cells[s]->bias_hh});
    for (const Tensor& t : {u[s], h0[s], cells[s]->weight_ih, cells[s]->bias_ih, cells[s]->weight_hh, cells[s]->bias_hh})
      wrt.push_back(t);
  }
  gru::WeightCache cache;
  auto fused = with_threads(threads, [&] { return gru::encoders(u, h0, views, &cache, act); });
  Tensor loss_f = torch::zeros({}, opt), loss_r = torch::zeros({}, opt);
  const double tol_fwd = dtype == torch::kFloat ? 2e-6 : 1e-13, tol_grad = dtype == torch::kFloat ? 5e-5 : 1e-11;
  for (int s = 0; s < streams; ++s) {
    Tensor ref = reference_encoder(cells[s], u[s], h0[s], act);
    EXPECT_LT((fused[s] - ref).abs().max().item<double>(), tol_fwd) << "stream " << s;
    Tensor w = torch::randn({B, H}, opt);
    loss_f = loss_f + (fused[s] * w).sum();
    loss_r = loss_r + (ref * w).sum();
  }
  auto gf = with_threads(threads, [&] { return grads_of(loss_f, wrt); });
  auto gr = grads_of(loss_r, wrt);
  for (size_t i = 0; i < wrt.size(); ++i)
    EXPECT_LT(max_rel_diff(gf[i], gr[i]), tol_grad) << "input " << i << " (stream " << i / 6 << ", u h0 w_ih b_ih w_hh b_hh)";
}

void check_decoder(torch::Dtype dtype, bool with_e, int64_t B, int64_t H, int64_t steps, int threads,
                   gru::Activation act = gru::Activation::Tanh, bool zero_first_input = false) {
  torch::manual_seed(12);
  const auto opt = torch::TensorOptions().dtype(dtype);
  torch::nn::GRUCell cell(H, H);
  torch::nn::Linear phi_Y(H, H);
  cell->to(dtype);
  phi_Y->to(dtype);
  Tensor Hh = torch::randn({B, H}, opt).requires_grad_();
  Tensor ue = with_e ? torch::rand({B, steps, H}, opt).requires_grad_() : Tensor();
  gru::Cell view{cell->weight_ih, cell->bias_ih, cell->weight_hh, cell->bias_hh};
  gru::WeightCache cache;
  Tensor fused = with_threads(threads, [&] {
    return gru::decoder(Hh, ue, phi_Y->weight, phi_Y->bias, view, steps, &cache, act, zero_first_input);
  });
  Tensor ref = reference_decoder(Hh, ue, phi_Y, cell, steps, act, zero_first_input);
  ASSERT_EQ(fused.sizes(), ref.sizes());
  EXPECT_LT((fused - ref).abs().max().item<double>(), dtype == torch::kFloat ? 2e-6 : 1e-13);
  Tensor w = torch::randn(ref.sizes(), opt);
  std::vector<Tensor> wrt{Hh, phi_Y->weight, phi_Y->bias, cell->weight_ih, cell->bias_ih, cell->weight_hh, cell->bias_hh};
  if (with_e) wrt.push_back(ue);
  auto gf = with_threads(threads, [&] { return grads_of((fused * w).sum(), wrt); });
  auto gr = grads_of((ref * w).sum(), wrt);
  const double tol = dtype == torch::kFloat ? 5e-5 : 1e-11;
  for (size_t i = 0; i < wrt.size(); ++i)
    EXPECT_LT(max_rel_diff(gf[i], gr[i]), tol) << "input " << i << " (H W_Y b_Y w_ih b_ih w_hh b_hh ue)";
}

}  // namespace

TEST(Gemm, MatchesMatmulForOddShapesLayoutsAndModes) {
  if (!kernels::avx512_supported()) std::printf("note: no AVX-512 here; the BLAS path is tested twice\n");
  torch::manual_seed(5);
  for (bool avx : {true, false}) {
    kernels::set_avx512(avx);
    for (auto [M, N, K] : {std::tuple<int64_t, int64_t, int64_t>{1, 1, 1}, {3, 5, 7}, {8, 32, 16}, {13, 33, 9},
                           {9, 70, 64}, {10, 40, 33}, {64, 96, 40}})
      for (bool at : {false, true})
        for (bool bt : {false, true})
          for (bool st : {false, true})
            for (int mode : {0, 1, 2}) {
              check_gemm<float>(M, N, K, at, bt, st && (bt ? N : K) >= 2, mode);
              if (avx) check_gemm<double>(M, N, K, at, bt, st && (bt ? N : K) >= 2, mode);
            }
  }
  kernels::set_avx512(true);
}

TEST(FastMath, GateFunctionsMatchLibm) {
  double worst_sig = 0, worst_tanh = 0, worst_exp = 0;
  for (double x = -100; x <= 100; x += 0.01) {
    const float xf = float(x);
    worst_sig = std::max(worst_sig, std::abs(fast::sigmoid(xf) - 1 / (1 + std::exp(-double(xf)))));
    const double t = std::tanh(double(xf));
    worst_tanh = std::max(worst_tanh, std::abs(fast::tanh(xf) - t) / std::max(std::abs(t), 1e-30));
    if (std::abs(x) < 80) {
      const double e = std::exp(double(xf));
      worst_exp = std::max(worst_exp, std::abs(fast::exp(xf) - e) / e);
    }
  }
  EXPECT_LT(worst_sig, 2e-7);   // absolute, values in (0, 1)
  EXPECT_LT(worst_tanh, 5e-7);  // relative, also near 0
  EXPECT_LT(worst_exp, 5e-7);   // relative
  EXPECT_FLOAT_EQ(fast::tanh(1e-5f), 1e-5f);
  EXPECT_GE(fast::sigmoid(-1000.f), 0.f);
  EXPECT_LT(fast::sigmoid(-1000.f), 1e-37f);
  EXPECT_EQ(fast::sigmoid(1000.f), 1.f);
  EXPECT_EQ(fast::tanh(50.f), 1.f);
  EXPECT_EQ(fast::tanh(-50.f), -1.f);
}

TEST(GruKernels, EncodersMatchGruCellAndAutogradInDouble) {
  check_encoders(torch::kDouble, 1, 5, 4, 3, 6, 1);
  check_encoders(torch::kDouble, 2, 5, 4, 3, 6, 2);
  check_encoders(torch::kDouble, 1, 7, 3, 5, 4, 2);  // one stream split over two threads
}

TEST(GruKernels, EncodersMatchGruCellAndAutogradInFloat) {
  for (bool avx : {true, false}) {  // the micro-kernels (where the CPU has AVX-512) and BLAS
    kernels::set_avx512(avx);
    check_encoders(torch::kFloat, 2, 9, 5, 7, 40, 2);
    check_encoders(torch::kFloat, 1, 19, 3, 50, 33, 2);
    check_encoders(torch::kFloat, 2, 1, 2, 4, 8, 1);
  }
  kernels::set_avx512(true);
}

TEST(GruKernels, DecoderMatchesGruCellAndAutogradInDouble) {
  check_decoder(torch::kDouble, true, 5, 6, 4, 1);
  check_decoder(torch::kDouble, false, 5, 6, 4, 2);
  check_decoder(torch::kDouble, true, 3, 5, 1, 2);
}

TEST(GruKernels, DecoderMatchesGruCellAndAutogradInFloat) {
  for (bool avx : {true, false}) {
    kernels::set_avx512(avx);
    check_decoder(torch::kFloat, true, 17, 40, 5, 2);
    check_decoder(torch::kFloat, false, 9, 33, 3, 1);
    check_decoder(torch::kFloat, true, 1, 8, 3, 2);
  }
  kernels::set_avx512(true);
}

// The Keras architecture's kernels: ReLU candidates, and a decoder whose first input is zero.
TEST(GruKernels, ReluEncodersMatchTheirEquationsAndAutograd) {
  const auto relu = gru::Activation::Relu;
  check_encoders(torch::kDouble, 2, 5, 4, 3, 6, 2, relu);
  check_encoders(torch::kDouble, 1, 7, 3, 5, 4, 2, relu);
  for (bool avx : {true, false}) {
    kernels::set_avx512(avx);
    check_encoders(torch::kFloat, 2, 9, 5, 7, 40, 2, relu);
    check_encoders(torch::kFloat, 1, 19, 3, 50, 33, 1, relu);
  }
  kernels::set_avx512(true);
}

TEST(GruKernels, ReluDecoderWithZeroFirstInputMatchesItsEquationsAndAutograd) {
  const auto relu = gru::Activation::Relu;
  check_decoder(torch::kDouble, true, 5, 6, 4, 1, relu, true);
  check_decoder(torch::kDouble, false, 5, 6, 4, 2, relu, true);
  check_decoder(torch::kDouble, false, 4, 5, 3, 2, gru::Activation::Tanh, true);  // each choice alone
  check_decoder(torch::kDouble, true, 4, 5, 3, 1, relu, false);
  for (bool avx : {true, false}) {
    kernels::set_avx512(avx);
    check_decoder(torch::kFloat, true, 17, 40, 5, 2, relu, true);
    check_decoder(torch::kFloat, false, 9, 33, 3, 1, relu, true);
  }
  kernels::set_avx512(true);
}

TEST(GruKernels, WithoutGradModeNothingIsRecordedAndResultsAgree) {
  torch::manual_seed(4);
  torch::nn::GRUCell cell(8, 8);
  gru::Cell view{cell->weight_ih, cell->bias_ih, cell->weight_hh, cell->bias_hh};
  Tensor u = torch::randn({3, 4, 8}), h0 = torch::zeros({3, 8});
  Tensor with_grad = gru::encoders({u}, {h0}, {view})[0];
  EXPECT_TRUE(with_grad.requires_grad());
  torch::InferenceMode guard;
  Tensor inference = gru::encoders({u}, {h0}, {view})[0];
  EXPECT_FALSE(inference.requires_grad());
  EXPECT_TRUE(torch::allclose(inference, with_grad.detach(), 0, 0));
}

TEST(GruKernels, CacheFollowsParameterUpdates) {
  torch::manual_seed(6);
  torch::nn::GRUCell cell(8, 8);
  gru::Cell view{cell->weight_ih, cell->bias_ih, cell->weight_hh, cell->bias_hh};
  gru::WeightCache cache;
  Tensor u = torch::randn({2, 3, 8}), h0 = torch::zeros({2, 8});
  torch::NoGradGuard g;
  Tensor before = gru::encoders({u}, {h0}, {view}, &cache)[0];
  EXPECT_TRUE(torch::allclose(gru::encoders({u}, {h0}, {view}, &cache)[0], before, 0, 0));
  cell->weight_hh.mul_(0.5);  // an optimizer step: in place, bumps the version
  Tensor after = gru::encoders({u}, {h0}, {view}, &cache)[0];
  EXPECT_LT((after - reference_encoder(cell, u, h0)).abs().max().item<double>(), 2e-6);
  EXPECT_GT((after - before).abs().max().item<double>(), 1e-4);
}

// The whole model: fused forward() against forward_reference(), and all parameter gradients.
// RNN-ED's fused layer against relu(F::linear) and libtorch autograd: leading dimensions, a
// partial panel (40 outputs), with and without the ReLU, the input with and without a gradient,
// on both kernel paths and on 1 and 2 threads, in double (to rounding) and in float.
TEST(LinearKernels, MatchLinearAndReluWithTheirGradients) {
  for (auto dtype : {torch::kDouble, torch::kFloat})
  for (bool relu : {true, false})
  for (bool x_grad : {true, false})
  for (int path : {0, 1})  // 0: AVX-512 where supported, 1: BLAS
  for (int threads : {1, 2}) {
    SCOPED_TRACE(testing::Message() << (dtype == torch::kDouble ? "double" : "float") << " relu " << relu << " x_grad "
                                    << x_grad << " path " << path << " threads " << threads);
    torch::manual_seed(31);
    const auto opt = torch::TensorOptions().dtype(dtype);
    const Tensor x = torch::randn({3, 70, 50}, opt).requires_grad_(x_grad);
    const Tensor w = (torch::randn({40, 50}, opt) * 0.2).requires_grad_(), b = torch::randn({40}, opt).requires_grad_();
    const Tensor ref = relu ? torch::relu(torch::nn::functional::linear(x, w, b)) : torch::nn::functional::linear(x, w, b);
    kernels::set_avx512(path == 0);
    const Tensor y = with_threads(threads, [&] { return gru::linear(x, w, b, relu); });
    ASSERT_EQ(y.sizes(), ref.sizes());
    const double tol = dtype == torch::kDouble ? 1e-12 : 2e-6;
    EXPECT_LT(max_rel_diff(y, ref), tol);
    if (relu) {
      EXPECT_GT((ref == 0).sum().item<int64_t>(), 0);  // the mask matters
    }
    const Tensor g = torch::randn(ref.sizes(), opt);
    std::vector<Tensor> wrt{w, b};
    if (x_grad) wrt.push_back(x);
    const auto gy = with_threads(threads, [&] { return grads_of((y * g).sum(), wrt); });
    const auto gr = grads_of((ref * g).sum(), wrt);
    kernels::set_avx512(true);
    for (size_t i = 0; i < wrt.size(); ++i) EXPECT_LT(max_rel_diff(gy[i], gr[i]), dtype == torch::kDouble ? 1e-12 : 5e-6) << i;
  }
}

// A NaN passes the ReLU as through torch::relu; no rows give an empty result and zero gradients;
// without grad mode nothing is recorded.
TEST(LinearKernels, NanPassesEmptyInputAndInference) {
  const Tensor w = torch::randn({40, 50}).requires_grad_(), b = torch::randn({40}).requires_grad_();
  Tensor x = torch::randn({4, 50});
  x[2][7] = std::numeric_limits<float>::quiet_NaN();
  const Tensor y = gru::linear(x, w, b, true);
  EXPECT_TRUE(torch::isnan(y[2]).all().item<bool>());
  EXPECT_FALSE(torch::isnan(y.index({torch::tensor({0, 1, 3})})).any().item<bool>());
  const Tensor empty = gru::linear(torch::randn({0, 50}), w, b, true);
  EXPECT_EQ(empty.sizes(), (std::vector<int64_t>{0, 40}));
  const auto g = grads_of(empty.sum(), {w, b});
  EXPECT_EQ(g[0].abs().sum().item<double>(), 0);
  EXPECT_EQ(g[1].abs().sum().item<double>(), 0);
  {
    torch::NoGradGuard no_grad;
    const Tensor z = gru::linear(x, w, b, true);
    EXPECT_FALSE(z.requires_grad());
    EXPECT_TRUE(torch::allclose(z, y.detach(), 0, 0, true));
  }
  EXPECT_THROW(gru::linear(torch::randn({4, 49}), w, b, true), c10::Error);
}

TEST(RnnEdFused, EveryVariantMatchesTheReferencePath) {
  for (auto box_input : {BoxInput::Position, BoxInput::PositionVelocity})
  for (auto arch : {RnnEdArch::Fvl, RnnEdArch::Keras})
  for (const char* v : {"x", "xe", "xo", "xoe"}) {
    SCOPED_TRACE(to_string(arch) + " " + to_string(box_input));
    torch::manual_seed(21);
    auto config = ModelConfig::from_cli_name(v, 24, 5, 4);
    config.arch = arch;
    config.box_input = box_input;
    auto m = std::make_shared<RnnEd>(config);
    WindowBatch b;
    const int64_t B = 6;
    b.image_size = torch::tensor({640.f, 360.f}).repeat({B, 1});
    b.past_boxes = torch::rand({B, 5, 4}) * 300 + 10;
    b.past_flow = torch::randn({B, 5, 50}) * 5;
    b.planned_ego = torch::randn({B, 4, 3});
    b.past_ego = torch::randn({B, 5, 3});
    Tensor fused = m->forward(b), ref = m->forward_reference(b);
    EXPECT_LT((fused - ref).abs().max().item<double>(), 2e-6) << v;
    Tensor w = torch::randn(ref.sizes());
    auto params = m->parameters();
    auto gf = grads_of((fused * w).sum(), params), gr = grads_of((ref * w).sum(), params);
    auto named = m->named_parameters();
    for (size_t i = 0; i < params.size(); ++i)
      EXPECT_LT(max_rel_diff(gf[i], gr[i]), 5e-5) << v << " " << named[i].key();
    m->set_fused(false);
    EXPECT_TRUE(torch::allclose(m->forward(b), ref, 0, 0));
  }
}

TEST(RnnEdFused, OnlineStepsEqualTheBatchForward) {
  for (auto arch : {RnnEdArch::Fvl, RnnEdArch::Keras}) {
  SCOPED_TRACE(to_string(arch));
  torch::manual_seed(22);
  auto config = ModelConfig::from_cli_name("xoe", 16, 4, 3);
  config.arch = arch;
  auto m = std::make_shared<RnnEd>(config);
  const int64_t N = 3;
  Tensor x = torch::rand({N, 4, 4}), o = torch::randn({N, 4, 50}), e = torch::randn({N, 3, 3});
  torch::InferenceMode guard;
  Tensor H = m->encode(x, o);
  Tensor hx = torch::zeros({N, 16}), ho = torch::zeros({N, 16});
  for (int t = 0; t < 4; ++t) {
    hx = m->encode_step(RnnEd::Stream::X, hx, x.select(1, t));
    ho = m->encode_step(RnnEd::Stream::O, ho, o.select(1, t));
  }
  EXPECT_LT((m->fuse(hx, ho) - H).abs().max().item<double>(), 1e-6);
  EXPECT_LT((m->decode(m->fuse(hx, ho), e) - m->decode(H, e)).abs().max().item<double>(), 1e-6);
  }
}

TEST(Scratch, BlocksAreReusedOnlyOnceFree) {
  kernels::release_scratch();  // free blocks of earlier tests would be candidates too
  Tensor a = kernels::scratch({1000}, torch::kFloat);
  const void* pa = a.data_ptr();
  Tensor b = kernels::scratch({1000}, torch::kFloat);
  EXPECT_NE(b.data_ptr(), pa);  // a is in use
  Tensor view = a.slice(0, 10, 20);
  a = Tensor();
  Tensor c = kernels::scratch({500}, torch::kFloat);
  EXPECT_NE(c.data_ptr(), pa);  // a view still refers to the block
  view = Tensor();
  Tensor d = kernels::scratch({20, 25}, torch::kFloat);
  EXPECT_EQ(d.data_ptr(), pa);  // free again: reused, with the asked shape
  EXPECT_EQ(d.sizes(), (std::vector<int64_t>{20, 25}));
  EXPECT_TRUE(d.is_contiguous());
  Tensor e = kernels::scratch({10}, torch::kDouble);
  EXPECT_EQ(e.scalar_type(), torch::kDouble);
  {
    torch::InferenceMode guard;
    Tensor f = kernels::scratch({10}, torch::kFloat);
    EXPECT_FALSE(f.is_inference());  // may be saved for backward later
  }
}

// A CPU without AVX-512 (or FVL_NO_AVX512=1, the CTest entry test_models_gru_kernels_no_avx512)
// must get the BLAS path and keep it: nothing may switch the micro-kernels on.
TEST(Avx512Switch, EnvironmentActsAsACpuWithoutAvx512) {
  const char* off = std::getenv("FVL_NO_AVX512");
  const bool forced_off = off && off[0] == '1';
  if (forced_off) {
    EXPECT_FALSE(kernels::avx512_supported());
  }
  kernels::set_avx512(true);
  EXPECT_EQ(kernels::avx512(), kernels::avx512_supported());
  std::printf("kernels here: %s\n", kernels::avx512() ? "AVX-512 micro-kernels" : "BLAS fallback");
  kernels::set_avx512(false);
  EXPECT_FALSE(kernels::avx512());
  const float w[4] = {1, 2, 3, 4};
  kernels::PackedB<float> p;
  p.pack_rows({w, nullptr, INT64_MAX, 2}, 2, 2);
  EXPECT_FALSE(p.packed());
  kernels::set_avx512(true);
}

// The whole model on both paths, switched at run time on one model (its weight cache must
// repack): each against autograd through the GRUCell reference, and the two against each other.
TEST(RnnEdFused, BlasFallbackMatchesTheAvx512PathAndAutograd) {
  torch::manual_seed(23);
  auto m = std::make_shared<RnnEd>(ModelConfig::from_cli_name("xoe", 40, 5, 4));  // 40: a partial panel
  WindowBatch b;
  const int64_t B = 9;
  b.image_size = torch::tensor({1242.f, 375.f}).repeat({B, 1});
  b.past_boxes = torch::rand({B, 5, 4}) * 300 + 10;
  b.past_flow = torch::randn({B, 5, 50}) * 5;
  b.planned_ego = torch::randn({B, 4, 3});
  b.past_ego = torch::randn({B, 5, 3});
  const auto params = m->parameters();
  const auto named = m->named_parameters();
  Tensor ref = m->forward_reference(b), w = torch::randn(ref.sizes());
  const auto g_ref = grads_of((ref * w).sum(), params);
  std::vector<Tensor> out(2);
  std::vector<std::vector<Tensor>> grads(2);
  for (int path : {0, 1}) {  // 0: AVX-512 where supported, 1: BLAS
    kernels::set_avx512(path == 0);
    with_threads(2, [&] {
      out[path] = m->forward(b);
      grads[path] = grads_of((out[path] * w).sum(), params);
      return 0;
    });
    EXPECT_LT((out[path] - ref).abs().max().item<double>(), 2e-6) << "path " << path;
    for (size_t i = 0; i < params.size(); ++i)
      EXPECT_LT(max_rel_diff(grads[path][i], g_ref[i]), 5e-5) << "path " << path << " " << named[i].key();
  }
  kernels::set_avx512(true);
  EXPECT_LT((out[0] - out[1]).abs().max().item<double>(), 2e-6);
  for (size_t i = 0; i < params.size(); ++i)
    EXPECT_LT(max_rel_diff(grads[0][i], grads[1][i]), 5e-5) << named[i].key();
  // Inference on the BLAS path after the AVX-512 one, through the same cache.
  kernels::set_avx512(false);
  {
    torch::InferenceMode guard;
    EXPECT_LT((m->forward(b) - ref.detach()).abs().max().item<double>(), 2e-6);
  }
  kernels::set_avx512(true);
}

// ---- Mixed precision (bf16 operands, fp32 accumulation) ----------------------------------------
namespace {

// One GRU cell step with every product's operands rounded to bf16: what the bf16 kernels compute.
Tensor rounded_cell(const torch::nn::GRUCell& c, const Tensor& x, const Tensor& h) {
  const Tensor gi = torch::matmul(bf16_round(x), bf16_round(c->weight_ih).t()) + c->bias_ih;
  const Tensor gh = torch::matmul(bf16_round(h), bf16_round(c->weight_hh).t()) + c->bias_hh;
  const auto i = gi.chunk(3, 1), g = gh.chunk(3, 1);
  const Tensor r = torch::sigmoid(i[0] + g[0]), z = torch::sigmoid(i[1] + g[1]);
  const Tensor n = torch::tanh(i[2] + r * g[2]);
  return (1 - z) * n + z * h;
}

}  // namespace

TEST(GemmBf16, MatchesMatmulOfRoundedOperandsForOddShapesLayoutsAndModes) {
  if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 here (or FVL_NO_AVX512_BF16=1)";
  torch::manual_seed(7);
  for (auto [M, N, K] : {std::tuple<int64_t, int64_t, int64_t>{1, 1, 1}, {3, 5, 7}, {8, 32, 16}, {13, 33, 9},
                         {9, 70, 64}, {10, 40, 33}, {64, 96, 40}, {17, 47, 65}, {130, 64, 31}})
    for (bool at : {false, true})
      for (bool bt : {false, true})
        for (bool st : {false, true})
          for (int mode : {0, 1, 2})
            check_gemm<float>(M, N, K, at, bt, st && (bt ? N : K) >= 2, mode, kernels::Precision::Bf16);
}

TEST(GemmBf16, OffItPacksAndComputesInFp32) {
  torch::manual_seed(8);
  Tensor A = torch::randn({9, 40}), W = torch::randn({70, 40});
  kernels::Rows<float> rows{W.data_ptr<float>(), nullptr, INT64_MAX, 40};
  auto product = [&](kernels::Precision p) {
    kernels::PackedB<float> b;
    b.pack_transposed(rows, 40, 70, 1, p);
    Tensor C = torch::empty({9, 70});
    kernels::gemm<float>(9, A.data_ptr<float>(), 40, 1, b, C.data_ptr<float>(), 70, false);
    return std::pair{b.bf16(), C};
  };
  const auto fp32 = product(kernels::Precision::Fp32);
  EXPECT_FALSE(fp32.first);
  kernels::set_bf16(false);
  EXPECT_EQ(kernels::effective(kernels::Precision::Bf16), kernels::Precision::Fp32);
  const auto off = product(kernels::Precision::Bf16);
  kernels::set_bf16(true);
  EXPECT_FALSE(off.first);
  EXPECT_TRUE(torch::equal(off.second, fp32.second));
  EXPECT_EQ(kernels::bf16(), kernels::bf16_supported());
}

// FVL_NO_AVX512_BF16=1 (the CTest entry test_models_gru_kernels_no_bf16) and FVL_NO_AVX512=1 act
// as a CPU without AVX512-BF16: --precision bf16 then runs the fp32 kernels, bit for bit.
TEST(Bf16Switch, EnvironmentActsAsACpuWithoutBf16) {
  for (const char* var : {"FVL_NO_AVX512_BF16", "FVL_NO_AVX512"}) {
    const char* off = std::getenv(var);
    if (off && off[0] == '1') {
      EXPECT_FALSE(kernels::bf16_supported()) << var;
    }
  }
  std::printf("bf16 kernels here: %s\n", kernels::bf16_supported() ? "yes (AVX512-BF16)" : "no: fp32 kernels");
  torch::manual_seed(9);
  auto m = std::make_shared<RnnEd>(ModelConfig::from_cli_name("xoe", 48, 5, 4));
  WindowBatch b;
  b.image_size = torch::tensor({1242.f, 375.f}).repeat({7, 1});
  b.past_boxes = torch::rand({7, 5, 4}) * 300 + 10;
  b.past_flow = torch::randn({7, 5, 50}) * 5;
  b.planned_ego = torch::randn({7, 4, 3});
  torch::NoGradGuard g;
  const Tensor fp32 = m->forward(b);
  m->set_precision(kernels::Precision::Bf16);
  const Tensor bf16 = m->forward(b);
  if (kernels::bf16_supported()) {
    EXPECT_FALSE(torch::equal(bf16, fp32));  // it ran in bf16
    EXPECT_LT(max_rel_diff(bf16, fp32), 3e-2);
  } else {
    EXPECT_TRUE(torch::equal(bf16, fp32));
  }
  kernels::set_bf16(false);  // switched off at run time: fp32 again, the weight cache repacks
  EXPECT_TRUE(torch::equal(m->forward(b), fp32));
  kernels::set_bf16(true);
}

TEST(GruKernels, Bf16FollowsTheRoundedReferenceAndItsGradientsTheFp32Ones) {
  if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 here (or FVL_NO_AVX512_BF16=1)";
  torch::manual_seed(13);
  const int64_t B = 11, T = 6, I = 40, H = 72;  // 72: a partial panel
  torch::nn::GRUCell cx(I, H), co(I, H);
  Tensor ux = torch::randn({B, T, I}).requires_grad_(), uo = torch::randn({B, T, I}).requires_grad_();
  Tensor h0 = torch::zeros({B, H});
  std::vector<gru::Cell> views{{cx->weight_ih, cx->bias_ih, cx->weight_hh, cx->bias_hh},
                               {co->weight_ih, co->bias_ih, co->weight_hh, co->bias_hh}};
  gru::WeightCache cache;
  auto fused = with_threads(2, [&] { return gru::encoders({ux, uo}, {h0, h0}, views, &cache, gru::Activation::Tanh, kernels::Precision::Bf16); });
  Tensor loss_f = torch::zeros({}), loss_r = torch::zeros({});
  for (int s = 0; s < 2; ++s) {
    auto c = s == 0 ? cx : co;  // a module holder: a shared handle
    const Tensor& u = s == 0 ? ux : uo;
    Tensor h = h0, hr = h0;
    for (int64_t t = 0; t < T; ++t) {
      h = rounded_cell(c, u.select(1, t), h);
      hr = c(u.select(1, t), hr);
    }
    // A hidden state a rounding away from a bf16 boundary may round the other way than in the
    // reference: close to the rounded reference, far closer than to the fp32 result.
    const double to_rounded = (fused[s] - h).abs().max().item<double>(), to_fp32 = (fused[s] - hr).abs().max().item<double>();
    EXPECT_LT(to_rounded, 5e-4) << "stream " << s;
    EXPECT_LT(to_rounded, 0.2 * to_fp32) << "stream " << s;
    const Tensor w = torch::randn({B, H});
    loss_f = loss_f + (fused[s] * w).sum();
    loss_r = loss_r + (hr * w).sum();
  }
  const std::vector<Tensor> wrt{ux, uo, cx->weight_ih, cx->weight_hh, co->weight_ih, co->weight_hh, cx->bias_hh};
  auto gf = with_threads(2, [&] { return grads_of(loss_f, wrt); });
  auto gr = grads_of(loss_r, wrt);
  for (size_t i = 0; i < wrt.size(); ++i) EXPECT_LT(max_rel_diff(gf[i], gr[i]), 3e-2) << "input " << i;

  // The decoder, with and without E.
  torch::nn::GRUCell cy(H, H);
  torch::nn::Linear phi_Y(H, H);
  Tensor Hh = torch::randn({B, H}).requires_grad_(), ue = torch::rand({B, 4, H});
  gru::Cell view{cy->weight_ih, cy->bias_ih, cy->weight_hh, cy->bias_hh};
  for (bool with_e : {true, false}) {
    const Tensor e = with_e ? ue : Tensor();
    Tensor out = with_threads(2, [&] {
      return gru::decoder(Hh, e, phi_Y->weight, phi_Y->bias, view, 4, &cache, gru::Activation::Tanh, false,
                          kernels::Precision::Bf16);
    });
    Tensor h = Hh;
    std::vector<Tensor> steps;
    for (int i = 0; i < 4; ++i) {
      Tensor f = torch::relu(torch::matmul(bf16_round(h), bf16_round(phi_Y->weight).t()) + phi_Y->bias);
      if (with_e) f = (f + e.select(1, i)) * 0.5;
      h = rounded_cell(cy, f, h);
      steps.push_back(h);
    }
    const Tensor rounded = torch::stack(steps, 1), ref = reference_decoder(Hh, e, phi_Y, cy, 4);
    const Tensor w = torch::randn(ref.sizes());
    const double to_rounded = (out - rounded).abs().max().item<double>(), to_fp32 = (out - ref).abs().max().item<double>();
    EXPECT_LT(to_rounded, 5e-4) << "with E " << with_e;
    EXPECT_LT(to_rounded, 0.2 * to_fp32) << "with E " << with_e;
    // Gradients against autograd through the rounded forward: phi_Y's ReLU keeps the same units
    // (against fp32, the ones near 0 flip with the rounding and move phi_Y's gradient by 10%).
    const std::vector<Tensor> dwrt{Hh, phi_Y->weight, cy->weight_ih, cy->weight_hh};
    auto df = with_threads(2, [&] { return grads_of((out * w).sum(), dwrt); });
    auto dr = grads_of((rounded * w).sum(), dwrt);
    for (size_t i = 0; i < dwrt.size(); ++i) EXPECT_LT(max_rel_diff(df[i], dr[i]), 3e-2) << "with E " << with_e << " input " << i;
  }
}
