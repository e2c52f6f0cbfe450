// FDE, ADE, FIOU against hand-computed values; the baselines on exact motions; Table II.
#include <gtest/gtest.h>

#include <cmath>

#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/models/baselines.hpp"

namespace fvl {
namespace {

torch::Tensor boxes(std::vector<std::vector<std::array<float, 4>>> v) {
  const auto B = static_cast<std::int64_t>(v.size()), D = static_cast<std::int64_t>(v[0].size());
  auto t = torch::empty({B, D, 4});
  for (std::int64_t b = 0; b < B; ++b)
    for (std::int64_t i = 0; i < D; ++i)
      for (int k = 0; k < 4; ++k) t[b][i][k] = v[b][i][k];
  return t;
}

TEST(Metrics, HandComputed) {
  // Two steps. Truth at (0,0) and (10,0), boxes 10x10. Prediction off by (3,4) then (6,8).
  const auto truth = boxes({{{0, 0, 10, 10}, {10, 0, 10, 10}}});
  const auto pred = boxes({{{3, 4, 10, 10}, {16, 8, 10, 10}}});
  const auto m = compute_metrics(pred, truth);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_DOUBLE_EQ(m.step_de[0][0], 5.0);
  EXPECT_DOUBLE_EQ(m.step_de[0][1], 10.0);
  EXPECT_DOUBLE_EQ(m.fde[0], 10.0);
  EXPECT_DOUBLE_EQ(m.ade[0], 7.5);
  // Final boxes: [5,15]x[-5,5] vs [11,21]x[3,13]: overlap 4 x 2 = 8, union 200 - 8.
  EXPECT_DOUBLE_EQ(m.fiou[0], 8.0 / 192.0);
  EXPECT_DOUBLE_EQ(m.step_iou[0][0], (7.0 * 6.0) / (200.0 - 42.0));
}

// The authors' code measures FDE and ADE at the top-left corner (--point top-left): the centre
// error plus half the size error, per axis.
TEST(Metrics, AtTheTopLeftCorner) {
  // Right centre, box 4 px too wide and 6 px too high: the corner is off by (2, 3).
  const auto truth = boxes({{{100, 50, 20, 10}, {110, 50, 20, 10}}});
  const auto pred = boxes({{{100, 50, 24, 16}, {113, 54, 20, 10}}});
  const auto centre = compute_metrics(pred, truth);
  const auto corner = compute_metrics(pred, truth, MetricPoint::TopLeft);
  EXPECT_DOUBLE_EQ(centre.step_de[0][0], 0.0);
  EXPECT_DOUBLE_EQ(corner.step_de[0][0], std::hypot(2.0, 3.0));
  // Right size: the same displacement either way.
  EXPECT_DOUBLE_EQ(centre.fde[0], 5.0);
  EXPECT_DOUBLE_EQ(corner.fde[0], 5.0);
  EXPECT_DOUBLE_EQ(corner.ade[0], (std::hypot(2.0, 3.0) + 5.0) / 2);
  EXPECT_DOUBLE_EQ(corner.fiou[0], centre.fiou[0]);
  EXPECT_EQ(parse_metric_point("top-left", "--point"), MetricPoint::TopLeft);
  EXPECT_EQ(parse_metric_point("centre", "--point"), MetricPoint::Centre);
  EXPECT_THROW(parse_metric_point("middle", "--point"), InputError);
}

TEST(Metrics, PerfectAndDisjoint) {
  const auto truth = boxes({{{50, 50, 20, 10}}, {{50, 50, 20, 10}}});
  const auto pred = boxes({{{50, 50, 20, 10}}, {{500, 50, 20, 10}}});
  const auto m = compute_metrics(pred, truth);
  EXPECT_DOUBLE_EQ(m.fde[0], 0.0);
  EXPECT_DOUBLE_EQ(m.fiou[0], 1.0);
  EXPECT_DOUBLE_EQ(m.fde[1], 450.0);
  EXPECT_DOUBLE_EQ(m.fiou[1], 0.0);
  const auto s = summarize(m);
  EXPECT_DOUBLE_EQ(s.fde, 225.0);
  EXPECT_DOUBLE_EQ(s.fiou, 0.5);
  EXPECT_EQ(s.count, 2u);
  const auto only_first = summarize(m, {true, false});
  EXPECT_DOUBLE_EQ(only_first.fde, 0.0);
  EXPECT_TRUE(std::isnan(summarize(m, {false, false}).fde));
  EXPECT_THROW(compute_metrics(pred, boxes({{{1, 2, 3, 4}, {1, 2, 3, 4}}})), InputError);
}

/// A batch whose past boxes follow c(s) = p(s) exactly, s = -(tau-1)..0, and future s = 1..delta.
WindowBatch polynomial_batch(double c0, double v, double a, int tau = 10, int delta = 10) {
  WindowBatch b;
  b.past_boxes = torch::empty({1, tau, 4});
  b.future_boxes = torch::empty({1, delta, 4});
  b.image_size = torch::tensor({{1280.0f, 640.0f}});
  auto f = [&](double s) { return c0 + v * s + 0.5 * a * s * s; };
  for (int i = 0; i < tau; ++i) {
    const double s = i - (tau - 1);
    b.past_boxes[0][i] = torch::tensor({f(s), f(s) / 2, 30 + f(s) / 10, 20.0});
  }
  for (int i = 0; i < delta; ++i) {
    const double s = i + 1;
    b.future_boxes[0][i] = torch::tensor({f(s), f(s) / 2, 30 + f(s) / 10, 20.0});
  }
  return b;
}

TEST(Baselines, LinearIsExactOnStraightMotion) {
  const auto b = polynomial_batch(400, 7.5, 0);
  LinearBaseline lin;
  const auto m = compute_metrics(lin.predict(b, 10), b.future_boxes);
  EXPECT_NEAR(m.fde[0], 0.0, 1e-3);
  EXPECT_NEAR(m.fiou[0], 1.0, 1e-5);
}

TEST(Baselines, ConstAccelIsExactOnConstantVelocity) {
  const auto b = polynomial_batch(400, -6.25, 0);
  ConstAccelBaseline ca;
  EXPECT_NEAR(compute_metrics(ca.predict(b, 10), b.future_boxes).fde[0], 0.0, 1e-3);
}

TEST(Baselines, ConstAccelHandComputed) {
  // c(s) = 400 + 5 s + 0.6 s^2 over s = -9..0. First differences v_k = 5 + 1.2 (s_k + 0.5) for
  // s_k = -9..-1, mean 5 + 1.2 (-4.5) = -0.4; second differences all 1.2.
  // Y_{t0+i} = 400 - 0.4 i + 0.6 i^2: i = 1 -> 400.2, i = 10 -> 456.
  const auto b = polynomial_batch(400, 5, 1.2);
  ConstAccelBaseline ca;
  const auto pred = ca.predict(b, 10);
  EXPECT_NEAR(pred[0][0][0].item<float>(), 400.2f, 1e-3);
  EXPECT_NEAR(pred[0][9][0].item<float>(), 456.0f, 1e-3);
  // The curve is followed better than by the least-squares line, which lags behind.
  LinearBaseline lin;
  EXPECT_LT(compute_metrics(pred, b.future_boxes).fde[0], compute_metrics(lin.predict(b, 10), b.future_boxes).fde[0]);
}

TEST(Baselines, ConstAccelStartsFromTheLastObservation) {
  auto b = polynomial_batch(400, 0, 0);
  b.past_boxes[0][9][0] = 410.0f;
  // v = 10 / 9, a = (10 - 0) / 8 ... mean of second differences = (v_last - v_first) / 8 = 10 / 8.
  ConstAccelBaseline ca;
  const auto p = ca.predict(b, 10);
  EXPECT_NEAR(p[0][0][0].item<float>(), 410.0 + 10.0 / 9.0 + 0.5 * 10.0 / 8.0, 1e-3);
}

TEST(Evaluate, EasyIsBelowTheMeanConstAccelFde) {
  // Three windows: two at constant velocity (ConstAccel FDE 0) and one that swerves in the future.
  auto a = polynomial_batch(400, 5, 0), b = polynomial_batch(300, -3, 0), c = polynomial_batch(500, 5, 0);
  c.future_boxes.select(2, 0) += torch::arange(1, 11).to(torch::kFloat32) * 20;  // swerves right
  WindowBatch all;
  all.past_boxes = torch::cat({a.past_boxes, b.past_boxes, c.past_boxes});
  all.future_boxes = torch::cat({a.future_boxes, b.future_boxes, c.future_boxes});
  all.image_size = torch::cat({a.image_size, b.image_size, c.image_size});
  double threshold = 0;
  const auto easy = easy_mask(all, 10, &threshold);
  EXPECT_EQ(easy, (std::vector<bool>{true, true, false}));
  EXPECT_NEAR(threshold, 200.0 / 3.0, 0.05);
  LinearBaseline lin;
  ConstAccelBaseline ca;
  const auto table = evaluate({&lin, &ca}, all, WindowSpec{}, "unit");
  ASSERT_EQ(table.rows.size(), 2u);
  EXPECT_EQ(table.rows[1].model, "ConstAccel");
  EXPECT_EQ(table.easy_count, 2u);
  EXPECT_EQ(table.rows[1].challenging.count, 1u);
  EXPECT_NEAR(table.rows[1].challenging.fde, 200.0, 0.05);
  EXPECT_NEAR(table.rows[1].easy.fde, 0.0, 0.05);
  const std::string text = table.format_text();
  EXPECT_NE(text.find("Easy Cases"), std::string::npos);
  EXPECT_NE(text.find("ConstAccel"), std::string::npos);
  const auto j = table.to_json();
  EXPECT_EQ(j["rows"][0]["model"], "Linear");
  EXPECT_EQ(j["easy_windows"], 2);
  EXPECT_EQ(j["rows"][1]["all"]["step_de"].size(), 10u);
}

TEST(Evaluate, RefusesModelsWhoseInputsAreMissing) {
  struct NeedsFlow : Predictor {
    std::string name() const override { return "NeedsFlow"; }
    bool uses_flow() const override { return true; }
    torch::Tensor predict(const WindowBatch& b, int f) override { return torch::zeros({b.size(), f, 4}); }
  } model;
  const auto b = polynomial_batch(1, 1, 0);
  EXPECT_THROW(evaluate({&model}, b, WindowSpec{}, "unit"), InputError);
}

// A predictor that knows the truth and misses it by a fixed displacement: FDE = ADE = |(dx, dy)|.
struct Shifted : Predictor {
  torch::Tensor truth;
  float dx = 0, dy = 0;
  std::string label;
  std::string name() const override { return label; }
  torch::Tensor predict(const WindowBatch& b, int) override {
    auto p = truth.slice(0, 0, b.size()).clone();
    p.select(2, 0) += dx;
    p.select(2, 1) += dy;
    return p;
  }
};

TEST(Evaluate, RowsOfSeveralRunsGiveMeanAndSpread) {
  auto all = polynomial_batch(400, 5, 0);
  for (int k = 1; k < 30; ++k) {  // 30 windows
    const auto w = polynomial_batch(300 + 5 * k, k % 7 - 3, 0.1 * k);
    all.past_boxes = torch::cat({all.past_boxes, w.past_boxes});
    all.future_boxes = torch::cat({all.future_boxes, w.future_boxes});
    all.image_size = torch::cat({all.image_size, w.image_size});
  }
  Shifted a1, a2, b;
  for (Shifted* s : {&a1, &a2, &b}) s->truth = all.future_boxes;
  a1.dx = 2, a1.label = "A";  // two runs of A: FDE 2 and 4 (mean 3, sample std sqrt 2)
  a2.dy = 4, a2.label = "A";
  b.dx = -5, b.label = "B";   // one run of B: FDE 5
  const auto table = evaluate(std::vector<ModelRuns>{{"A", {&a1, &a2}}, {"", {&b}}}, all, WindowSpec{}, "unit");
  ASSERT_EQ(table.rows.size(), 2u);
  const ModelResult& A = table.rows[0];
  EXPECT_EQ(A.run_fde.size(), 2u);
  EXPECT_NEAR(A.all.fde, 3.0, 1e-4);
  EXPECT_NEAR(A.all_std.fde, std::sqrt(2.0), 1e-4);
  EXPECT_NEAR(A.all.ade, 3.0, 1e-4);
  EXPECT_NEAR(A.all_std.step_de[4], std::sqrt(2.0), 1e-4);
  EXPECT_NEAR(table.rows[1].all.fde, 5.0, 1e-4);
  EXPECT_EQ(table.rows[1].all_std.fde, 0.0);
  const std::string text = table.format_text();
  EXPECT_NE(text.find("3.00±1.41"), std::string::npos) << text;
  EXPECT_NE(text.find("A (x2)"), std::string::npos) << text;
  // Every window of every track the same: the interval is the spread of the runs, -3 .. -1.
  std::vector<int> group(table.windows);
  for (std::size_t i = 0; i < group.size(); ++i) group[i] = static_cast<int>(i / 3);  // 3 windows per track
  const FdeComparison c = compare_fde(A, table.rows[1], group);
  EXPECT_NEAR(c.difference, -2.0, 1e-4);
  EXPECT_NEAR(c.lower, -3.0, 1e-4);
  EXPECT_NEAR(c.upper, -1.0, 1e-4);
  EXPECT_EQ(c.groups, 10u);
  EXPECT_EQ(c.windows, 30u);
  EXPECT_TRUE(c.model_better());
  EXPECT_FALSE(c.reference_better());
  // The same inputs, the same interval; the mask selects windows.
  const FdeComparison again = compare_fde(A, table.rows[1], group);
  EXPECT_EQ(again.lower, c.lower);
  std::vector<bool> first_half(table.windows, false);
  for (std::size_t i = 0; i < 15; ++i) first_half[i] = true;
  EXPECT_EQ(compare_fde(A, table.rows[1], group, first_half).windows, 15u);
}

TEST(Evaluate, BootstrapResamplesTracksNotWindows) {
  // One model better on half the tracks, worse on the other half: the mean difference is near 0
  // and the interval must straddle it; with all windows of a track alike, the interval is as wide
  // as for 8 independent values, not 80.
  ModelResult m, r;
  m.model = "M";
  r.model = "R";
  std::vector<int> group(80);
  std::vector<double> fm(80), fr(80, 10.0);
  for (int w = 0; w < 80; ++w) {
    group[static_cast<std::size_t>(w)] = w / 10;
    fm[static_cast<std::size_t>(w)] = (w / 10) % 2 ? 15.0 : 5.0;
  }
  m.run_fde = {fm};
  r.run_fde = {fr};
  const FdeComparison c = compare_fde(m, r, group);
  EXPECT_NEAR(c.difference, 0.0, 1e-9);
  EXPECT_LT(c.lower, -1.5);  // sd of a mean of 8 +-5 values: 5 / sqrt(8) = 1.77
  EXPECT_GT(c.upper, 1.5);
  EXPECT_FALSE(c.model_better());
  EXPECT_FALSE(c.reference_better());
}

}  // namespace
}  // namespace fvl
