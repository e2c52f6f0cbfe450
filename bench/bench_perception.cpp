// Perception speed on this machine: dense flow at 1280 x 640 per method (frames per second =
// items_per_second), ROI pooling of O_t, SORT per frame, VO per frame.
//   build/bench_perception --benchmark_filter=Flow
#include <benchmark/benchmark.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "fvl/perception/flow.hpp"
#include "fvl/perception/roi_pool.hpp"
#include "fvl/perception/tracker.hpp"
#include "fvl/perception/visual_odometry.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

constexpr int kW = 1280, kH = 640;

// A driving-like pair: multi-scale texture, the second frame zoomed by 1% about the centre
// (forward motion) and shifted 2 px.
std::pair<cv::Mat, cv::Mat> frame_pair() {
  static std::pair<cv::Mat, cv::Mat> p = [] {
    cv::Mat coarse(kH / 8, kW / 8, CV_8U), fine(kH, kW, CV_8U), a;
    cv::RNG rng(1);
    rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
    rng.fill(fine, cv::RNG::UNIFORM, 0, 256);
    cv::resize(coarse, a, {kW, kH}, 0, 0, cv::INTER_CUBIC);
    cv::GaussianBlur(fine, fine, {0, 0}, 1.5);
    cv::addWeighted(a, 0.6, fine, 0.4, 0, a);
    cv::Mat b;
    const cv::Matx23d A(1.01, 0, -0.01 * kW / 2 + 2, 0, 1.01, -0.01 * kH / 2);
    cv::warpAffine(a, b, A, a.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    return std::make_pair(a, b);
  }();
  return p;
}

void BM_Flow(benchmark::State& state, FlowMethod method, std::string preset, double scale) {
  FlowOptions o;
  o.method = method;
  o.dis_preset = preset;
  o.scale = scale;
  FlowEstimator est(o);
  const auto [a, b] = frame_pair();
  for (auto _ : state) benchmark::DoNotOptimize(est.flow(a, b));
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("1280x640 frames/s = items_per_second");
}

void BM_RoiPool(benchmark::State& state) {
  cv::Mat flow(kH, kW, CV_32FC2, cv::Scalar(1, 2));
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> x(0, kW), y(0, kH), s(20, 300);
  std::vector<Box> boxes;
  for (int i = 0; i < 1000; ++i) boxes.push_back({x(rng), y(rng), s(rng), s(rng) * 0.6});
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(roi_pool_feature(flow, boxes[i++ % boxes.size()]));
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("boxes/s");
}

void BM_SortFrame(benchmark::State& state) {
  // 20 objects moving linearly, a frame's worth of detections per update.
  const int n = static_cast<int>(state.range(0));
  Sort sort;
  int f = 0;
  for (auto _ : state) {
    std::vector<Box> dets;
    for (int k = 0; k < n; ++k) dets.push_back({50.0 + 60 * k + 2.0 * (f % 100), 300.0 + (k % 5) * 40, 40, 30});
    benchmark::DoNotOptimize(sort.update(dets));
    ++f;
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("frames/s");
}

void BM_VisualOdometry(benchmark::State& state) {
  const auto [a, b] = frame_pair();
  VisualOdometry vo(PinholeCamera::from_fov(kW, kH, 80));
  bool flip = false;
  for (auto _ : state) {
    vo.add_frame(flip ? a : b);
    flip = !flip;
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("1280x640 frames/s");
}

}  // namespace

BENCHMARK_CAPTURE(BM_Flow, dis_ultrafast, FlowMethod::Dis, "ultrafast", 1.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Flow, dis_fast, FlowMethod::Dis, "fast", 1.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Flow, dis_medium, FlowMethod::Dis, "medium", 1.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Flow, farneback, FlowMethod::Farneback, "medium", 1.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Flow, tvl1, FlowMethod::TvL1, "medium", 1.0)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK_CAPTURE(BM_Flow, tvl1_half_scale, FlowMethod::TvL1, "medium", 0.5)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_RoiPool);
BENCHMARK(BM_SortFrame)->Arg(5)->Arg(20)->Arg(50);
BENCHMARK(BM_VisualOdometry)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
