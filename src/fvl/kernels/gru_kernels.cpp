#include "fvl/kernels/gru_kernels.hpp"

#include <omp.h>

#include <algorithm>
#include <cstring>
#include <functional>

#include "fvl/kernels/fast_math.hpp"
#include "fvl/kernels/kernel_jobs.hpp"

namespace fvl::gru {

using kernels::add_colsum_jobs;
using kernels::add_gemm_jobs;
using kernels::gemm;
using kernels::Jobs;
using kernels::kPanel;
using kernels::PackedB;
using kernels::Precision;
using kernels::Rows;
using kernels::run_jobs;
using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

namespace {

// ---- Gate arithmetic --------------------------------------------------------------------------
// Forward: gi, gh are the [3H] pre-activations x W_ih^T + b_ih and h W_hh^T + b_hh of one row.
// Saved per row (ld 4H): r, z, n, gh_n.
template <class T, bool kSave, bool kRelu>
[[gnu::always_inline]] inline void gates_forward_body(int64_t rows, int64_t H, const T* gi,
                                                      int64_t gi_ld, const T* gh, int64_t gh_ld,
                                                      const T* hp, int64_t hp_ld, T* hn,
                                                      int64_t hn_ld, T* saved) {
  for (int64_t b = 0; b < rows; ++b) {
    const T* __restrict gib = gi + b * gi_ld;
    const T* __restrict ghb = gh + b * gh_ld;
    const T* __restrict hpb = hp + b * hp_ld;
    T* __restrict hnb = hn + b * hn_ld;
    T* __restrict sb = kSave ? saved + b * 4 * H : nullptr;
#pragma omp simd
    for (int64_t j = 0; j < H; ++j) {
      const T r = fast::sigmoid(gib[j] + ghb[j]);
      const T z = fast::sigmoid(gib[H + j] + ghb[H + j]);
      const T ghn = ghb[2 * H + j];
      const T an = gib[2 * H + j] + r * ghn;
      T n;
      if constexpr (kRelu) n = an > T(0) ? an : T(0);
      else n = fast::tanh(an);
      hnb[j] = n + z * (hpb[j] - n);
      if constexpr (kSave) {
        sb[j] = r;
        sb[H + j] = z;
        sb[2 * H + j] = n;
        sb[3 * H + j] = ghn;
      }
    }
  }
}

// Backward of one step: dh (ld dh_ld) holds dL/dh_t on entry and dL/dh_{t-1} through the direct
// path z * dh on exit; writes dL/d(gi) and dL/d(gh) (the n part of gh is scaled by r).
template <class T, bool kRelu>
[[gnu::always_inline]] inline void gates_backward_body(int64_t rows, int64_t H, T* dh, int64_t dh_ld,
                                                       const T* saved, const T* hp, int64_t hp_ld,
                                                       T* dgi, int64_t dgi_ld, T* dgh, int64_t dgh_ld) {
  for (int64_t b = 0; b < rows; ++b) {
    T* __restrict dhb = dh + b * dh_ld;
    const T* __restrict sb = saved + b * 4 * H;
    const T* __restrict hpb = hp + b * hp_ld;
    T* __restrict dgib = dgi + b * dgi_ld;
    T* __restrict dghb = dgh + b * dgh_ld;
#pragma omp simd
    for (int64_t j = 0; j < H; ++j) {
      const T r = sb[j], z = sb[H + j], n = sb[2 * H + j], ghn = sb[3 * H + j];
      const T d = dhb[j];
      T dn;  // dn/da_n: 1 - n^2 for tanh, the step for ReLU (n > 0 exactly where a_n > 0)
      if constexpr (kRelu) dn = n > T(0) ? T(1) : T(0);
      else dn = T(1) - n * n;
      const T dan = d * (T(1) - z) * dn;
      const T dar = dan * ghn * r * (T(1) - r);
      const T daz = d * (hpb[j] - n) * z * (T(1) - z);
      dgib[j] = dar;
      dgib[H + j] = daz;
      dgib[2 * H + j] = dan;
      dghb[j] = dar;
      dghb[H + j] = daz;
      dghb[2 * H + j] = dan * r;
      dhb[j] = d * z;
    }
  }
}

template <bool kSave, bool kRelu>
__attribute__((target("avx512f,avx512dq"))) void gates_forward_avx512(
    int64_t rows, int64_t H, const float* gi, int64_t gi_ld, const float* gh, int64_t gh_ld,
    const float* hp, int64_t hp_ld, float* hn, int64_t hn_ld, float* saved) {
  gates_forward_body<float, kSave, kRelu>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
}

template <bool kRelu>
__attribute__((target("avx512f,avx512dq"))) void gates_backward_avx512(
    int64_t rows, int64_t H, float* dh, int64_t dh_ld, const float* saved, const float* hp,
    int64_t hp_ld, float* dgi, int64_t dgi_ld, float* dgh, int64_t dgh_ld) {
  gates_backward_body<float, kRelu>(rows, H, dh, dh_ld, saved, hp, hp_ld, dgi, dgi_ld, dgh, dgh_ld);
}

template <class T, bool kRelu>
void gates_forward_as(int64_t rows, int64_t H, const T* gi, int64_t gi_ld, const T* gh, int64_t gh_ld,
                      const T* hp, int64_t hp_ld, T* hn, int64_t hn_ld, T* saved) {
  if constexpr (std::is_same_v<T, float>) {
    if (kernels::avx512()) {
      if (saved)
        return gates_forward_avx512<true, kRelu>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
      return gates_forward_avx512<false, kRelu>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
    }
  }
  if (saved) return gates_forward_body<T, true, kRelu>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
  gates_forward_body<T, false, kRelu>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
}

template <class T>
void gates_forward(Activation act, int64_t rows, int64_t H, const T* gi, int64_t gi_ld, const T* gh,
                   int64_t gh_ld, const T* hp, int64_t hp_ld, T* hn, int64_t hn_ld, T* saved) {
  if (act == Activation::Relu)
    return gates_forward_as<T, true>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
  gates_forward_as<T, false>(rows, H, gi, gi_ld, gh, gh_ld, hp, hp_ld, hn, hn_ld, saved);
}

template <class T, bool kRelu>
void gates_backward_as(int64_t rows, int64_t H, T* dh, int64_t dh_ld, const T* saved, const T* hp,
                       int64_t hp_ld, T* dgi, int64_t dgi_ld, T* dgh, int64_t dgh_ld) {
  if constexpr (std::is_same_v<T, float>) {
    if (kernels::avx512())
      return gates_backward_avx512<kRelu>(rows, H, dh, dh_ld, saved, hp, hp_ld, dgi, dgi_ld, dgh, dgh_ld);
  }
  gates_backward_body<T, kRelu>(rows, H, dh, dh_ld, saved, hp, hp_ld, dgi, dgi_ld, dgh, dgh_ld);
}

template <class T>
void gates_backward(Activation act, int64_t rows, int64_t H, T* dh, int64_t dh_ld, const T* saved,
                    const T* hp, int64_t hp_ld, T* dgi, int64_t dgi_ld, T* dgh, int64_t dgh_ld) {
  if (act == Activation::Relu)
    return gates_backward_as<T, true>(rows, H, dh, dh_ld, saved, hp, hp_ld, dgi, dgi_ld, dgh, dgh_ld);
  gates_backward_as<T, false>(rows, H, dh, dh_ld, saved, hp, hp_ld, dgi, dgi_ld, dgh, dgh_ld);
}

// ---- Work splitting ---------------------------------------------------------------------------
struct Task {
  int stream;
  int64_t b0, b1;
};

// Streams run concurrently; the threads left over split each stream's rows.
std::vector<Task> row_tasks(int streams, int64_t B, int threads) {
  const int64_t chunks = std::clamp<int64_t>(threads / streams, 1, std::max<int64_t>(B, 1));
  std::vector<Task> tasks;
  for (int s = 0; s < streams; ++s)
    for (int64_t c = 0; c < chunks; ++c) tasks.push_back({s, B * c / chunks, B * (c + 1) / chunks});
  return tasks;
}

template <class F>
void run_tasks(const std::vector<Task>& tasks, int threads, const F& f) {
  const int nt = std::min<int>(threads, int(tasks.size()));
  if (nt <= 1) {
    for (const auto& t : tasks) f(t);
    return;
  }
#pragma omp parallel for num_threads(nt) schedule(static, 1)
  for (size_t i = 0; i < tasks.size(); ++i) f(tasks[i]);
}

// Kernel buffers come from the reusable pool (gemm.hpp).
Tensor buf(c10::IntArrayRef shape, const torch::TensorOptions& opt) {
  return kernels::scratch(shape, opt.dtype().toScalarType());
}

// ---- Packing ----------------------------------------------------------------------------------
template <class T>
Rows<T> stacked(const Tensor& a, const Tensor& b) {
  Rows<T> r;
  r.first = a.data_ptr<T>();
  r.ld = a.size(1);
  if (b.defined()) {
    r.second = b.data_ptr<T>();
    r.split = a.size(0);
  }
  return r;
}

template <class T>
std::shared_ptr<const PackedB<T>> pack_weight(const Tensor& a, const Tensor& b, bool transposed,
                                              WeightCache* cache, int threads, Precision precision) {
  if constexpr (std::is_same_v<T, float>) {
    if (cache) return cache->get(a, b, transposed, precision);
  }
  auto p = std::make_shared<PackedB<T>>();
  const int64_t rows = a.size(0) + (b.defined() ? b.size(0) : 0), cols = a.size(1);
  if (transposed)
    p->pack_transposed(stacked<T>(a, b), cols, rows, threads, precision);
  else
    p->pack_rows(stacked<T>(a, b), rows, cols, threads, precision);
  return p;
}

// An activation matrix [rows, cols] (contiguous) as the B operand of a weight-gradient product.
template <class T>
std::shared_ptr<const PackedB<T>> pack_activation(const T* data, int64_t rows, int64_t cols, int threads,
                                                  Precision precision) {
  auto p = std::make_shared<PackedB<T>>();
  Rows<T> r;
  r.first = data;
  r.ld = cols;
  p->pack_rows(r, rows, cols, threads, precision);
  return p;
}

// ---- Encoders ---------------------------------------------------------------------------------
template <class T>
struct EncoderState {
  int64_t B = 0, Tn = 0, I = 0, H = 0;
  Activation act = Activation::Tanh;
  Tensor u, b_ih, b_hh;
  std::shared_ptr<const PackedB<T>> wih_t, whh_t;
  Tensor gi, gh, hs, gates;  // [B, T, 3H], [B, 3H], [T + 1, B, H], [T, B, 4H] (if saved)
};

template <class T>
std::vector<EncoderState<T>> encoders_forward(const std::vector<Tensor>& u, const std::vector<Tensor>& h0,
                                              const std::vector<Cell>& cells, WeightCache* cache, bool save,
                                              Activation act, Precision precision) {
  const int threads = kernels::kernel_threads();
  const int S = int(u.size());
  std::vector<EncoderState<T>> st(S);
  for (int s = 0; s < S; ++s) {
    auto& e = st[s];
    e.u = u[s].contiguous();
    e.B = e.u.size(0);
    e.Tn = e.u.size(1);
    e.I = e.u.size(2);
    e.H = cells[s].w_hh.size(1);
    e.act = act;
    e.b_ih = cells[s].b_ih.contiguous();
    e.b_hh = cells[s].b_hh.contiguous();
    e.wih_t = pack_weight<T>(cells[s].w_ih, {}, true, cache, threads, precision);
    e.whh_t = pack_weight<T>(cells[s].w_hh, {}, true, cache, threads, precision);
    const auto opt = e.u.options();
    e.gi = buf({e.B, e.Tn, 3 * e.H}, opt);
    e.gh = buf({e.B, 3 * e.H}, opt);
    e.hs = buf({e.Tn + 1, e.B, e.H}, opt);
    e.hs[0].copy_(h0[s]);
    if (save) e.gates = buf({e.Tn, e.B, 4 * e.H}, opt);
  }
  run_tasks(row_tasks(S, st[0].B, threads), threads, [&](const Task& task) {
    const auto& e = st[task.stream];
    const int64_t b0 = task.b0, rows = task.b1 - task.b0, B = e.B, H = e.H, G = 3 * H, Tn = e.Tn;
    T* gi = e.gi.template data_ptr<T>();
    T* gh = e.gh.template data_ptr<T>() + b0 * G;
    T* hs = e.hs.template data_ptr<T>();
    T* gates = e.gates.defined() ? e.gates.template data_ptr<T>() : nullptr;
    // Input projections of all steps of these rows: one product.
    gemm<T>(rows * Tn, e.u.template data_ptr<T>() + b0 * Tn * e.I, e.I, 1, *e.wih_t, gi + b0 * Tn * G,
            G, false, e.b_ih.template data_ptr<T>());
    for (int64_t t = 0; t < Tn; ++t) {
      const T* hp = hs + (t * B + b0) * H;
      gemm<T>(rows, hp, H, 1, *e.whh_t, gh, G, false, e.b_hh.template data_ptr<T>());
      gates_forward<T>(e.act, rows, H, gi + (b0 * Tn + t) * G, Tn * G, gh, G, hp, H, hs + ((t + 1) * B + b0) * H, H,
                       gates ? gates + (t * B + b0) * 4 * H : nullptr);
    }
  });
  return st;
}

// Gradients per stream: u, h0, w_ih, b_ih, w_hh, b_hh.
template <class T>
std::vector<Tensor> encoders_backward(const std::vector<EncoderState<T>>& st, const std::vector<Cell>& cells,
                                      const std::vector<Tensor>& grad_hT, Precision precision) {
  const int threads = kernels::kernel_threads();
  const int S = int(st.size());
  std::vector<Tensor> dgi(S), dgh(S), carry(S);
  std::vector<std::shared_ptr<const PackedB<T>>> whh(S);
  for (int s = 0; s < S; ++s) {
    const auto& e = st[s];
    const auto opt = e.u.options();
    dgi[s] = buf({e.B, e.Tn, 3 * e.H}, opt);
    dgh[s] = buf({e.Tn, e.B, 3 * e.H}, opt);
    carry[s] = grad_hT[s].defined() ? grad_hT[s].contiguous().clone() : buf({e.B, e.H}, opt).zero_();
    whh[s] = pack_weight<T>(cells[s].w_hh, {}, false, nullptr, threads, precision);
  }
  run_tasks(row_tasks(S, st[0].B, threads), threads, [&](const Task& task) {
    const auto& e = st[task.stream];
    const int s = task.stream;
    const int64_t b0 = task.b0, rows = task.b1 - task.b0, B = e.B, H = e.H, G = 3 * H, Tn = e.Tn;
    const T* hs = e.hs.template data_ptr<T>();
    const T* gates = e.gates.template data_ptr<T>();
    T* dgi_p = dgi[s].template data_ptr<T>();
    T* dgh_p = dgh[s].template data_ptr<T>();
    T* dh = carry[s].template data_ptr<T>() + b0 * H;
    for (int64_t t = Tn - 1; t >= 0; --t) {
      T* dgh_t = dgh_p + (t * B + b0) * G;
      gates_backward<T>(e.act, rows, H, dh, H, gates + (t * B + b0) * 4 * H, hs + (t * B + b0) * H, H,
                        dgi_p + (b0 * Tn + t) * G, Tn * G, dgh_t, G);
      gemm<T>(rows, dgh_t, G, 1, *whh[s], dh, H, true);  // dh_{t-1} += dG_h W_hh
    }
  });
  // Weight gradients: one product over all steps each.
  std::vector<Tensor> grads(6 * S);
  Jobs jobs;
  for (int s = 0; s < S; ++s) {
    const auto& e = st[s];
    const int64_t B = e.B, H = e.H, G = 3 * H, Tn = e.Tn, I = e.I;
    const auto opt = e.u.options();
    auto wih = pack_weight<T>(cells[s].w_ih, {}, false, nullptr, threads, precision);
    auto u_b = pack_activation<T>(e.u.template data_ptr<T>(), B * Tn, I, threads, precision);
    auto hs_b = pack_activation<T>(e.hs.template data_ptr<T>(), Tn * B, H, threads, precision);
    Tensor du = buf({B, Tn, I}, opt), dwih = buf({G, I}, opt), dbih = buf({G}, opt),
           dwhh = buf({G, H}, opt), dbhh = buf({G}, opt);
    const T* dgi_p = dgi[s].template data_ptr<T>();
    const T* dgh_p = dgh[s].template data_ptr<T>();
    add_gemm_jobs<T>(jobs, threads, B * Tn, dgi_p, G, 1, wih, du.template data_ptr<T>(), I);   // dG W_ih
    add_gemm_jobs<T>(jobs, threads, G, dgi_p, 1, G, u_b, dwih.template data_ptr<T>(), I);      // dG^T u
    add_gemm_jobs<T>(jobs, threads, G, dgh_p, 1, G, hs_b, dwhh.template data_ptr<T>(), H);     // dG_h^T h
    add_colsum_jobs<T>(jobs, threads, dgi_p, B * Tn, G, G, dbih.template data_ptr<T>());
    add_colsum_jobs<T>(jobs, threads, dgh_p, Tn * B, G, G, dbhh.template data_ptr<T>());
    grads[6 * s + 0] = du;
    grads[6 * s + 1] = carry[s];
    grads[6 * s + 2] = dwih;
    grads[6 * s + 3] = dbih;
    grads[6 * s + 4] = dwhh;
    grads[6 * s + 5] = dbhh;
  }
  run_jobs(jobs, threads);
  return grads;
}

template <class T>
struct EncodersFnT : torch::autograd::Function<EncodersFnT<T>> {
  static variable_list forward(AutogradContext* ctx, at::TensorList in, WeightCache* cache, int64_t act,
                               Precision precision) {
    const int S = int(in.size() / 6);
    std::vector<Tensor> u(S), h0(S);
    std::vector<Cell> cells(S);
    for (int s = 0; s < S; ++s) {
      u[s] = in[6 * s];
      h0[s] = in[6 * s + 1];
      cells[s] = {in[6 * s + 2], in[6 * s + 3], in[6 * s + 4], in[6 * s + 5]};
    }
    auto st = encoders_forward<T>(u, h0, cells, cache, true, Activation(act), precision);
    variable_list out;
    std::vector<Tensor> us, hs, gates;
    for (int s = 0; s < S; ++s) {
      out.push_back(st[s].hs[st[s].Tn].clone());
      us.push_back(st[s].u);
      hs.push_back(st[s].hs);
      gates.push_back(st[s].gates);
    }
    ctx->saved_data["u"] = us;
    ctx->saved_data["hs"] = hs;
    ctx->saved_data["gates"] = gates;
    ctx->saved_data["act"] = act;
    ctx->saved_data["bf16"] = precision == Precision::Bf16;
    ctx->save_for_backward(in.vec());
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    auto saved = ctx->get_saved_variables();
    const int S = int(saved.size() / 6);
    std::vector<EncoderState<T>> st(S);
    std::vector<Cell> cells(S);
    const auto us = ctx->saved_data["u"].toTensorVector(), hs = ctx->saved_data["hs"].toTensorVector(),
               gates = ctx->saved_data["gates"].toTensorVector();
    const auto act = Activation(ctx->saved_data["act"].toInt());
    for (int s = 0; s < S; ++s) {
      auto& e = st[s];
      e.u = us[s];
      e.hs = hs[s];
      e.gates = gates[s];
      e.B = e.u.size(0);
      e.Tn = e.u.size(1);
      e.I = e.u.size(2);
      e.H = e.hs.size(2);
      e.act = act;
      cells[s] = {saved[6 * s + 2], saved[6 * s + 3], saved[6 * s + 4], saved[6 * s + 5]};
    }
    const Precision precision = ctx->saved_data["bf16"].toBool() ? Precision::Bf16 : Precision::Fp32;
    auto grads = encoders_backward<T>(st, cells, grad_out, precision);
    grads.push_back(Tensor());  // the cache argument
    grads.push_back(Tensor());  // act
    grads.push_back(Tensor());  // the precision
    return grads;
  }
};

// ---- Decoder ----------------------------------------------------------------------------------
template <class T>
struct DecoderState {
  int64_t B = 0, D = 0, H = 0;
  bool has_e = false;
  Activation act = Activation::Tanh;
  Tensor ue, bc, b_ih;
  std::shared_ptr<const PackedB<T>> wc_t, wih_t;
  Tensor hs, fs, ys, gates, out;  // [D + 1, B, H], [D, B, H], [D, B, H] (with E), [D, B, 4H], [B, D, H]
};

template <class T>
DecoderState<T> decoder_forward(const Tensor& H0, const Tensor& ue, const Tensor& w_y, const Tensor& b_y,
                                const Cell& cell, int64_t steps, WeightCache* cache, bool save,
                                Activation act, bool zero_first_input, Precision precision) {
  const int threads = kernels::kernel_threads();
  DecoderState<T> d;
  d.B = H0.size(0);
  d.H = H0.size(1);
  d.D = steps;
  d.act = act;
  d.has_e = ue.defined() && ue.numel() > 0;
  if (d.has_e) d.ue = ue.contiguous();
  d.bc = torch::cat({b_y, cell.b_hh}).contiguous();
  d.b_ih = cell.b_ih.contiguous();
  d.wc_t = pack_weight<T>(w_y, cell.w_hh, true, cache, threads, precision);
  d.wih_t = pack_weight<T>(cell.w_ih, {}, true, cache, threads, precision);
  const auto opt = H0.options();
  const int64_t B = d.B, H = d.H, D = d.D;
  d.hs = buf({D + 1, B, H}, opt);
  d.hs[0].copy_(H0);
  d.fs = buf({D, B, H}, opt);
  if (d.has_e) d.ys = buf({D, B, H}, opt);
  if (save) d.gates = buf({D, B, 4 * H}, opt);
  d.out = buf({B, D, H}, opt);
  Tensor a_buf = buf({B, 4 * H}, opt), gi_buf = buf({B, 3 * H}, opt);

  run_tasks(row_tasks(1, B, threads), threads, [&](const Task& task) {
    const int64_t b0 = task.b0, rows = task.b1 - task.b0;
    T* hs = d.hs.template data_ptr<T>();
    T* fs = d.fs.template data_ptr<T>();
    T* ys = d.has_e ? d.ys.template data_ptr<T>() : nullptr;
    const T* ue_p = d.has_e ? d.ue.template data_ptr<T>() : nullptr;
    T* gates = d.gates.defined() ? d.gates.template data_ptr<T>() : nullptr;
    T* out = d.out.template data_ptr<T>();
    T* a = a_buf.template data_ptr<T>() + b0 * 4 * H;
    T* gi = gi_buf.template data_ptr<T>() + b0 * 3 * H;
    for (int64_t i = 0; i < D; ++i) {
      const T* hp = hs + (i * B + b0) * H;
      // [phi_Y pre-activation | h W_hh^T + b_hh] in one product with [W_Y; W_hh].
      gemm<T>(rows, hp, H, 1, *d.wc_t, a, 4 * H, false, d.bc.template data_ptr<T>());
      T* f = fs + (i * B + b0) * H;
      // The authors' Keras decoder starts from a zero input in place of phi_Y(H): y = 0 there,
      // which also zeroes phi_Y's gradient at that step (the backward masks by y > 0).
      const bool zero_y = zero_first_input && i == 0;
      for (int64_t b = 0; b < rows; ++b) {
        const T* __restrict ab = a + b * 4 * H;
        T* __restrict fb = f + b * H;
        if (d.has_e) {
          const T* __restrict eb = ue_p + ((b0 + b) * D + i) * H;
          T* __restrict yb = ys + (i * B + b0 + b) * H;
#pragma omp simd
          for (int64_t j = 0; j < H; ++j) {
            const T y = ab[j] > T(0) && !zero_y ? ab[j] : T(0);
            yb[j] = y;
            fb[j] = T(0.5) * (y + eb[j]);  // f = Average(phi_Y(h), phi_e(E))
          }
        } else {
#pragma omp simd
          for (int64_t j = 0; j < H; ++j) fb[j] = ab[j] > T(0) && !zero_y ? ab[j] : T(0);
        }
      }
      gemm<T>(rows, f, H, 1, *d.wih_t, gi, 3 * H, false, d.b_ih.template data_ptr<T>());
      T* hn = hs + ((i + 1) * B + b0) * H;
      gates_forward<T>(d.act, rows, H, gi, 3 * H, a + H, 4 * H, hp, H, hn, H,
                       gates ? gates + (i * B + b0) * 4 * H : nullptr);
      for (int64_t b = 0; b < rows; ++b)
        std::memcpy(out + ((b0 + b) * D + i) * H, hn + b * H, sizeof(T) * H);
    }
  });
  return d;
}

// Gradients: H, ue, w_y, b_y, w_ih, b_ih, w_hh, b_hh.
template <class T>
std::vector<Tensor> decoder_backward(const DecoderState<T>& d, const Tensor& w_y, const Cell& cell,
                                     const Tensor& grad_out, Precision precision) {
  const int threads = kernels::kernel_threads();
  const int64_t B = d.B, H = d.H, D = d.D, G = 3 * H;
  const auto opt = d.hs.options();
  Tensor gout = grad_out.defined() ? grad_out.contiguous() : buf({B, D, H}, opt).zero_();
  Tensor dG = buf({D, B, G}, opt), dA = buf({D, B, 4 * H}, opt);
  Tensor carry = buf({B, H}, opt).zero_(), df_buf = buf({B, H}, opt);
  Tensor due = d.has_e ? buf({B, D, H}, opt) : Tensor();
  auto wih = pack_weight<T>(cell.w_ih, {}, false, nullptr, threads, precision);
  auto wc = pack_weight<T>(w_y, cell.w_hh, false, nullptr, threads, precision);

  run_tasks(row_tasks(1, B, threads), threads, [&](const Task& task) {
    const int64_t b0 = task.b0, rows = task.b1 - task.b0;
    const T* hs = d.hs.template data_ptr<T>();
    const T* mask_src = (d.has_e ? d.ys : d.fs).template data_ptr<T>();
    const T* gates = d.gates.template data_ptr<T>();
    const T* go = gout.template data_ptr<T>();
    T* dg = dG.template data_ptr<T>();
    T* da = dA.template data_ptr<T>();
    T* dh = carry.template data_ptr<T>() + b0 * H;
    T* df = df_buf.template data_ptr<T>() + b0 * H;
    T* due_p = d.has_e ? due.template data_ptr<T>() : nullptr;
    for (int64_t i = D - 1; i >= 0; --i) {
      for (int64_t b = 0; b < rows; ++b) {
        T* __restrict dhb = dh + b * H;
        const T* __restrict gob = go + ((b0 + b) * D + i) * H;
#pragma omp simd
        for (int64_t j = 0; j < H; ++j) dhb[j] += gob[j];
      }
      T* dg_i = dg + (i * B + b0) * G;
      T* da_i = da + (i * B + b0) * 4 * H;
      gates_backward<T>(d.act, rows, H, dh, H, gates + (i * B + b0) * 4 * H, hs + (i * B + b0) * H, H, dg_i, G,
                        da_i + H, 4 * H);
      gemm<T>(rows, dg_i, G, 1, *wih, df, H, false);  // dL/df = dG W_ih
      for (int64_t b = 0; b < rows; ++b) {
        const T* __restrict dfb = df + b * H;
        const T* __restrict mb = mask_src + (i * B + b0 + b) * H;
        T* __restrict dab = da_i + b * 4 * H;
        if (d.has_e) {
          T* __restrict dueb = due_p + ((b0 + b) * D + i) * H;
#pragma omp simd
          for (int64_t j = 0; j < H; ++j) {
            const T half = T(0.5) * dfb[j];
            dueb[j] = half;
            dab[j] = mb[j] > T(0) ? half : T(0);
          }
        } else {
#pragma omp simd
          for (int64_t j = 0; j < H; ++j) dab[j] = mb[j] > T(0) ? dfb[j] : T(0);
        }
      }
      gemm<T>(rows, da_i, 4 * H, 1, *wc, dh, H, true);  // dh_{i-1} += [dphi_Y | dG_h] [W_Y; W_hh]
    }
  });

  Tensor dwc = buf({4 * H, H}, opt), dbc = buf({4 * H}, opt);
  Tensor dwih = buf({G, H}, opt), dbih = buf({G}, opt);
  auto hs_b = pack_activation<T>(d.hs.template data_ptr<T>(), D * B, H, threads, precision);
  auto fs_b = pack_activation<T>(d.fs.template data_ptr<T>(), D * B, H, threads, precision);
  Jobs jobs;
  add_gemm_jobs<T>(jobs, threads, 4 * H, dA.template data_ptr<T>(), 1, 4 * H, hs_b, dwc.template data_ptr<T>(), H);
  add_gemm_jobs<T>(jobs, threads, G, dG.template data_ptr<T>(), 1, G, fs_b, dwih.template data_ptr<T>(), H);
  add_colsum_jobs<T>(jobs, threads, dA.template data_ptr<T>(), D * B, 4 * H, 4 * H, dbc.template data_ptr<T>());
  add_colsum_jobs<T>(jobs, threads, dG.template data_ptr<T>(), D * B, G, G, dbih.template data_ptr<T>());
  run_jobs(jobs, threads);
  return {carry, due, dwc.slice(0, 0, H), dbc.slice(0, 0, H), dwih, dbih, dwc.slice(0, H), dbc.slice(0, H)};
}

template <class T>
struct DecoderFnT : torch::autograd::Function<DecoderFnT<T>> {
  static variable_list forward(AutogradContext* ctx, const Tensor& H0, const Tensor& ue, const Tensor& w_y,
                               const Tensor& b_y, const Tensor& w_ih, const Tensor& b_ih, const Tensor& w_hh,
                               const Tensor& b_hh, int64_t steps, WeightCache* cache, int64_t act,
                               bool zero_first_input, Precision precision) {
    Cell cell{w_ih, b_ih, w_hh, b_hh};
    auto d = decoder_forward<T>(H0, ue, w_y, b_y, cell, steps, cache, true, Activation(act), zero_first_input,
                                precision);
    ctx->save_for_backward({w_y, w_ih, w_hh});
    ctx->saved_data["hs"] = d.hs;
    ctx->saved_data["fs"] = d.fs;
    ctx->saved_data["ys"] = d.ys;
    ctx->saved_data["gates"] = d.gates;
    ctx->saved_data["has_e"] = d.has_e;
    ctx->saved_data["act"] = act;
    ctx->saved_data["bf16"] = precision == Precision::Bf16;
    return {d.out};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    auto saved = ctx->get_saved_variables();
    DecoderState<T> d;
    d.hs = ctx->saved_data["hs"].toTensor();
    d.fs = ctx->saved_data["fs"].toTensor();
    d.gates = ctx->saved_data["gates"].toTensor();
    d.has_e = ctx->saved_data["has_e"].toBool();
    if (d.has_e) d.ys = ctx->saved_data["ys"].toTensor();
    d.act = Activation(ctx->saved_data["act"].toInt());
    d.D = d.fs.size(0);
    d.B = d.fs.size(1);
    d.H = d.fs.size(2);
    Cell cell{saved[1], Tensor(), saved[2], Tensor()};
    const Precision precision = ctx->saved_data["bf16"].toBool() ? Precision::Bf16 : Precision::Fp32;
    auto g = decoder_backward<T>(d, saved[0], cell, grad_out[0], precision);
    g.push_back(Tensor());  // steps
    g.push_back(Tensor());  // cache
    g.push_back(Tensor());  // act
    g.push_back(Tensor());  // zero_first_input
    g.push_back(Tensor());  // precision
    return g;
  }
};

bool needs_autograd(std::initializer_list<const Tensor*> ts) {
  if (!torch::GradMode::is_enabled()) return false;
  for (const Tensor* t : ts)
    if (t->defined() && t->requires_grad()) return true;
  return false;
}

void check_weights(std::initializer_list<const Tensor*> ts) {
  for (const Tensor* t : ts) TORCH_CHECK(t->is_contiguous(), "gru: weights must be contiguous");
}

void check_float_or_double(const Tensor& t, const char* what) {
  TORCH_CHECK(t.scalar_type() == torch::kFloat || t.scalar_type() == torch::kDouble, "gru: ", what,
              " must be float32 or float64");
  TORCH_CHECK(t.device().is_cpu(), "gru: ", what, " must be on the CPU");
}

}  // namespace

// ---- WeightCache ------------------------------------------------------------------------------
WeightCache::Packed WeightCache::get(const Tensor& a, const Tensor& b, bool transposed, Precision precision) {
  std::lock_guard<std::mutex> lock(mutex_);
  const void* a_impl = a.unsafeGetTensorImpl();
  const void* b_impl = b.defined() ? b.unsafeGetTensorImpl() : nullptr;
  Entry* slot = nullptr;
  const bool bf16 = kernels::effective(precision) == Precision::Bf16;
  for (auto& e : entries_)
    if (e.a_impl == a_impl && e.b_impl == b_impl && e.transposed == transposed && e.bf16 == bf16) slot = &e;
  const int64_t av = a._version(), bv = b.defined() ? b._version() : -1;
  const void* ad = a.data_ptr();
  const void* bd = b.defined() ? b.data_ptr() : nullptr;
  // The layout follows the kernel choice too (kernels::set_avx512 switches it at run time).
  if (slot && slot->a_version == av && slot->b_version == bv && slot->a_data == ad && slot->b_data == bd &&
      slot->packed->packed() == kernels::avx512() && slot->packed->bf16() == bf16)
    return slot->packed;
  if (!slot) slot = &entries_.emplace_back();
  auto p = std::make_shared<PackedB<float>>();
  const int64_t rows = a.size(0) + (b.defined() ? b.size(0) : 0), cols = a.size(1);
  const int threads = kernels::kernel_threads();
  if (transposed)
    p->pack_transposed(stacked<float>(a, b), cols, rows, threads, precision);
  else
    p->pack_rows(stacked<float>(a, b), rows, cols, threads, precision);
  *slot = Entry{a, b, a_impl, ad, av, b_impl, bd, bv, transposed, bf16, std::move(p)};
  return slot->packed;
}

void WeightCache::clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  entries_.clear();
}

// ---- Entry points -----------------------------------------------------------------------------
std::vector<Tensor> encoders(const std::vector<Tensor>& u, const std::vector<Tensor>& h0,
                             const std::vector<Cell>& cells, WeightCache* cache, Activation act,
                             Precision precision) {
  TORCH_CHECK(!u.empty() && u.size() == h0.size() && u.size() == cells.size(), "gru::encoders: one u, h0, cell per stream");
  const auto dtype = u[0].scalar_type();
  check_float_or_double(u[0], "u");
  bool grad = false;
  std::vector<Tensor> in;
  for (size_t s = 0; s < u.size(); ++s) {
    TORCH_CHECK(u[s].dim() == 3 && u[s].size(0) == u[0].size(0) && u[s].size(1) == u[0].size(1),
                "gru::encoders: streams must share batch and length");
    const int64_t H = cells[s].w_hh.size(1);
    TORCH_CHECK(cells[s].w_ih.size(0) == 3 * H && cells[s].w_ih.size(1) == u[s].size(2) && cells[s].w_hh.size(0) == 3 * H,
                "gru::encoders: cell weights do not match the input");
    TORCH_CHECK(h0[s].dim() == 2 && h0[s].size(0) == u[s].size(0) && h0[s].size(1) == H, "gru::encoders: h0 must be [B, H]");
    TORCH_CHECK(s == 0 || H == cells[0].w_hh.size(1), "gru::encoders: streams must share the hidden size");
    for (const Tensor* t : {&u[s], &h0[s], &cells[s].w_ih, &cells[s].b_ih, &cells[s].w_hh, &cells[s].b_hh}) {
      TORCH_CHECK(t->scalar_type() == dtype, "gru::encoders: mixed dtypes");
      in.push_back(*t);
    }
    check_weights({&cells[s].w_ih, &cells[s].w_hh});
    grad = grad || needs_autograd({&u[s], &h0[s], &cells[s].w_ih, &cells[s].b_ih, &cells[s].w_hh, &cells[s].b_hh});
  }
  if (dtype == torch::kDouble) cache = nullptr;
  if (grad) {
    if (dtype == torch::kFloat) return EncodersFnT<float>::apply(at::TensorList(in), cache, int64_t(act), precision);
    return EncodersFnT<double>::apply(at::TensorList(in), cache, int64_t(act), Precision::Fp32);
  }
  std::vector<Tensor> out;
  if (dtype == torch::kFloat) {
    for (auto& e : encoders_forward<float>(u, h0, cells, cache, false, act, precision)) out.push_back(e.hs[e.Tn]);
  } else {
    for (auto& e : encoders_forward<double>(u, h0, cells, nullptr, false, act, Precision::Fp32)) out.push_back(e.hs[e.Tn]);
  }
  return out;
}

Tensor decoder(const Tensor& H, const Tensor& ue, const Tensor& w_y, const Tensor& b_y, const Cell& cell,
               int64_t steps, WeightCache* cache, Activation act, bool zero_first_input, Precision precision) {
  check_float_or_double(H, "H");
  const int64_t B = H.size(0), h = H.size(1);
  TORCH_CHECK(H.dim() == 2 && w_y.size(0) == h && w_y.size(1) == h && cell.w_ih.size(0) == 3 * h &&
                  cell.w_ih.size(1) == h && cell.w_hh.size(0) == 3 * h && cell.w_hh.size(1) == h,
              "gru::decoder: weights do not match H [B, hidden]");
  TORCH_CHECK(steps >= 1, "gru::decoder: steps must be positive");
  check_weights({&w_y, &cell.w_ih, &cell.w_hh});
  const bool has_e = ue.defined() && ue.numel() > 0;
  if (has_e)
    TORCH_CHECK(ue.dim() == 3 && ue.size(0) == B && ue.size(1) == steps && ue.size(2) == h,
                "gru::decoder: ue must be [B, steps, hidden]");
  Tensor e = has_e ? ue : torch::empty({0}, H.options());  // TensorList-free "absent"
  if (H.scalar_type() == torch::kDouble) cache = nullptr;
  if (needs_autograd({&H, &ue, &w_y, &b_y, &cell.w_ih, &cell.b_ih, &cell.w_hh, &cell.b_hh})) {
    if (H.scalar_type() == torch::kFloat)
      return DecoderFnT<float>::apply(H, e, w_y, b_y, cell.w_ih, cell.b_ih, cell.w_hh, cell.b_hh, steps, cache,
                                      int64_t(act), zero_first_input, precision)[0];
    return DecoderFnT<double>::apply(H, e, w_y, b_y, cell.w_ih, cell.b_ih, cell.w_hh, cell.b_hh, steps, cache,
                                     int64_t(act), zero_first_input, Precision::Fp32)[0];
  }
  if (H.scalar_type() == torch::kFloat)
    return decoder_forward<float>(H, e, w_y, b_y, cell, steps, cache, false, act, zero_first_input, precision).out;
  return decoder_forward<double>(H, e, w_y, b_y, cell, steps, nullptr, false, act, zero_first_input, Precision::Fp32).out;
}

}  // namespace fvl::gru
