// Google Benchmark of the RNN-ED pieces at the paper's shapes (hidden 512, batch 64, 10 past,
// 10 future frames, XOE), to see where a training step goes. `fvl bench` gives the headline
// figures beside the Python reference; this one splits them. Process CPU time is reported too:
// on a shared machine it is steadier than wall time. The argument is the thread count.
//   build/bench/bench_models --benchmark_filter=Train
#include <benchmark/benchmark.h>

#include <ATen/Parallel.h>

#include "fvl/core/threads.hpp"
#include "fvl/kernels/gemm.hpp"
#include "fvl/kernels/gru_kernels.hpp"
#include "fvl/models/rnn_ed.hpp"
#include "fvl/models/workload.hpp"

namespace {

using namespace fvl;
constexpr int kHidden = 512, kBatch = 64, kPast = 10, kFuture = 10;

WindowBatch batch(int64_t b) {
  torch::manual_seed(0);
  return random_windows(b, kPast, kFuture);
}

std::shared_ptr<RnnEd> model(bool fused = true) {
  torch::manual_seed(0);
  auto m = std::make_shared<RnnEd>(ModelConfig::from_cli_name("xoe", kHidden, kPast, kFuture));
  m->set_fused(fused);
  return m;
}

void setup(const benchmark::State& state) {
  kernels::keep_freed_memory();
  configure_threads(int(state.range(0)));
}

void BM_Gemm(benchmark::State& state) {
  setup(state);
  const int64_t M = kBatch, K = kHidden, N = 3 * kHidden;
  auto a = torch::randn({M, K}), w = torch::randn({N, K}), c = torch::empty({M, N});
  kernels::PackedB<float> b;
  kernels::Rows<float> rows;
  rows.first = w.data_ptr<float>();
  rows.ld = K;
  b.pack_transposed(rows, K, N);
  for (auto _ : state) kernels::gemm<float>(M, a.data_ptr<float>(), K, 1, b, c.data_ptr<float>(), N, false);
  state.counters["GFLOP/s"] = benchmark::Counter(2.0 * M * N * K, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Encoders(benchmark::State& state) {
  setup(state);
  auto m = model();
  const bool backward = state.range(1);
  auto u = torch::randn({kBatch, kPast, kHidden}).requires_grad_(backward);
  auto h0 = torch::zeros({kBatch, kHidden});
  std::vector<gru::Cell> cells{{m->gru_X->weight_ih, m->gru_X->bias_ih, m->gru_X->weight_hh, m->gru_X->bias_hh},
                               {m->gru_O->weight_ih, m->gru_O->bias_ih, m->gru_O->weight_hh, m->gru_O->bias_hh}};
  gru::WeightCache cache;
  for (auto _ : state) {
    if (backward) {
      auto h = gru::encoders({u, u}, {h0, h0}, cells, &cache);
      (h[0].sum() + h[1].sum()).backward();
    } else {
      torch::NoGradGuard g;
      benchmark::DoNotOptimize(gru::encoders({u, u}, {h0, h0}, cells, &cache));
    }
  }
}

void BM_Decoder(benchmark::State& state) {
  setup(state);
  auto m = model();
  const bool backward = state.range(1);
  auto H = torch::randn({kBatch, kHidden}).requires_grad_(backward);
  auto ue = torch::rand({kBatch, kFuture, kHidden});
  gru::Cell cell{m->gru_Y->weight_ih, m->gru_Y->bias_ih, m->gru_Y->weight_hh, m->gru_Y->bias_hh};
  gru::WeightCache cache;
  for (auto _ : state) {
    if (backward) {
      gru::decoder(H, ue, m->phi_Y->weight, m->phi_Y->bias, cell, kFuture, &cache).sum().backward();
    } else {
      torch::NoGradGuard g;
      benchmark::DoNotOptimize(gru::decoder(H, ue, m->phi_Y->weight, m->phi_Y->bias, cell, kFuture, &cache));
    }
  }
}

// range(1): 0 forward + backward only, 1 with Adam as the reference's step, 2 Adam alone.
void BM_TrainStep(benchmark::State& state) {
  setup(state);
  auto m = model(state.range(2) == 0);
  auto b = batch(kBatch);
  auto target = target_offsets(b);
  torch::optim::Adam opt(m->parameters(), torch::optim::AdamOptions(5e-4));
  auto step = [&](bool adam) {
    auto loss = torch::sqrt((m->forward(b) - target).pow(2).mean());
    for (auto& p : m->parameters()) p.mutable_grad() = torch::Tensor();
    loss.backward();
    if (adam) opt.step();
  };
  step(true);
  for (auto _ : state) {
    if (state.range(1) == 2)
      opt.step();
    else
      step(state.range(1) == 1);
  }
  state.counters["samples/s"] = benchmark::Counter(kBatch, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Predict(benchmark::State& state) {
  setup(state);
  auto m = model();
  m->eval();
  auto b = batch(state.range(1));
  torch::InferenceMode guard;
  for (auto _ : state) benchmark::DoNotOptimize(m->forward(b));
}

void BM_OnlineFrame(benchmark::State& state) {
  setup(state);
  auto m = model();
  const int64_t n = state.range(1);
  auto b = batch(n);
  torch::InferenceMode guard;
  auto in = m->normalised_inputs(b);
  auto hx = torch::zeros({n, kHidden}), ho = torch::zeros({n, kHidden});
  for (auto _ : state) {
    hx = m->encode_step(RnnEd::Stream::X, hx, in.x.select(1, 0));
    ho = m->encode_step(RnnEd::Stream::O, ho, in.o.select(1, 0));
    benchmark::DoNotOptimize(m->decode(m->fuse(hx, ho), in.e));
  }
}

}  // namespace

BENCHMARK(BM_Gemm)->Arg(1)->Unit(benchmark::kMicrosecond)->MeasureProcessCPUTime();
BENCHMARK(BM_Encoders)->ArgsProduct({{1, 2}, {0, 1}})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();
BENCHMARK(BM_Decoder)->ArgsProduct({{1, 2}, {0, 1}})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();
// threads, {0: fwd+bwd, 1: + Adam, 2: Adam alone}, {0: fused, 1: libtorch cells}
BENCHMARK(BM_TrainStep)->ArgsProduct({{1, 2}, {0, 1, 2}, {0}})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();
BENCHMARK(BM_TrainStep)->Args({2, 1, 1})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->Iterations(3);
BENCHMARK(BM_Predict)->ArgsProduct({{1, 2}, {1, 10, 20}})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();
BENCHMARK(BM_OnlineFrame)->ArgsProduct({{1, 2}, {1, 10, 20}})->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();
BENCHMARK_MAIN();
