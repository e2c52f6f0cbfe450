// Metrics of K sampled futures (eval/multimodal.hpp) against cases worked by hand: the KDE of three
// samples, a Gaussian cloud whose regions must cover their nominal share, an over-wide cloud that
// must not, K copies of one prediction (best-of-K = the prediction itself), a zero spread without
// NaN, masks, bad input and the reliability diagram.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <numbers>

#include <opencv2/imgcodecs.hpp>
#include <torch/torch.h>

#include <nlohmann/json.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/eval/calibration.hpp"
#include "fvl/eval/evaluate.hpp"
#include "fvl/eval/metrics.hpp"
#include "fvl/eval/multimodal.hpp"
#include "fvl/eval/plots.hpp"
#include "fvl/models/baselines.hpp"
#include "support/test_support.hpp"
#include "train_fixtures.hpp"

using namespace fvl;

namespace {

// Boxes of size 20 x 10 at the given centres, [..., 2] -> [..., 4].
torch::Tensor boxes_at(const torch::Tensor& centres) {
  auto size = torch::tensor({20.0, 10.0}, torch::kFloat64).expand(centres.sizes());
  return torch::cat({centres.to(torch::kFloat64), size}, -1);
}

// K samples per window and step drawn around a centre (100 + 5 i, 50) with standard deviation
// `spread`, and the truth drawn from N(centre, truth_spread^2): [K, B, D, 4], [B, D, 4].
std::pair<torch::Tensor, torch::Tensor> gaussian_cloud(int64_t K, int64_t B, int64_t D, double spread,
                                                       double truth_spread, uint64_t seed) {
  auto g = at::detail::createCPUGenerator(seed);
  auto centre = torch::zeros({B, D, 2}, torch::kFloat64);
  for (int64_t i = 0; i < D; ++i) {
    centre.select(1, i).select(1, 0).fill_(100.0 + 5.0 * i);
    centre.select(1, i).select(1, 1).fill_(50.0);
  }
  auto s = centre.unsqueeze(0) + spread * torch::randn({K, B, D, 2}, g, torch::kFloat64);
  auto t = centre + truth_spread * torch::randn({B, D, 2}, g, torch::kFloat64);
  return {boxes_at(s), boxes_at(t)};
}

// A stochastic predictor calibrated by construction: per window a centre c = truth + u with u ~
// N(0, sigma^2 I) (fixed by the window's index), its samples c + N(0, sigma^2 I); so the truth is
// distributed about c as the samples are. Its prediction is c.
class CalibratedCloud : public Predictor {
 public:
  explicit CalibratedCloud(double sigma) : sigma_(sigma) {}
  std::string name() const override { return "Cloud"; }
  bool stochastic() const override { return true; }
  torch::Tensor predict(const WindowBatch& b, int) override { return centres(b); }
  torch::Tensor predict_samples(const WindowBatch& b, int, int k, torch::Generator& g) override {
    auto s = centres(b).unsqueeze(0).repeat({k, 1, 1, 1});
    s.narrow(3, 0, 2).add_(sigma_ * torch::randn({k, b.size(), b.future_boxes.size(1), 2}, g));
    return s;
  }

 private:
  torch::Tensor centres(const WindowBatch& b) const {
    // The shift u of a window from a generator seeded by its first true box, the same in every chunk.
    auto c = b.future_boxes.clone();
    for (int64_t w = 0; w < b.size(); ++w) {
      auto g = at::detail::createCPUGenerator(static_cast<uint64_t>(b.future_boxes[w][0][0].item<float>() * 1000));
      c[w].narrow(1, 0, 2).add_(sigma_ * torch::randn({c.size(1), 2}, g));
    }
    return c;
  }
  double sigma_;
};

}  // namespace

TEST(SampleMetrics, KdeOfThreeSamplesAsWorkedByHand) {
  // Samples (0, 0), (2, 0), (0, 2): covariance (n - 1) [[4/3, -2/3], [-2/3, 4/3]], Scott's factor
  // squared 3^(-1/3) = f; Sigma^-1 = [[1, 1/2], [1/2, 1]], so the Mahalanobis terms at (1, 1) are
  // (3, 1, 1) / f and log f(1, 1) = log((e^(-1.5/f) + 2 e^(-0.5/f)) / 3) - log(2 pi) - log(f 4/3) / 2
  // = -2.6303857; at (3, -1) the terms are (7, 1, 9) / f: -3.4190497.
  auto s = boxes_at(torch::tensor({0.0, 0.0, 2.0, 0.0, 0.0, 2.0}, torch::kFloat64).view({3, 1, 1, 2}))
               .expand({3, 2, 1, 4})
               .clone();
  auto t = boxes_at(torch::tensor({1.0, 1.0, 3.0, -1.0}, torch::kFloat64).view({2, 1, 2}));
  const auto m = compute_sample_metrics(s, t);
  ASSERT_TRUE(m.has_density());
  EXPECT_NEAR(m.log_density[0][0], -2.6303857194, 1e-6);
  EXPECT_NEAR(m.log_density[1][0], -3.4190497210, 1e-6);
  // Best of 3: at (1, 1) every sample is 1 or sqrt(2) away; at (3, -1), (2, 0) is sqrt(2) away.
  EXPECT_NEAR(m.min_fde[0], std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(m.min_fde[1], std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(m.mean_fde[0], std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(m.mean_fde[1], (std::sqrt(10.0) + std::sqrt(2.0) + std::sqrt(18.0)) / 3, 1e-9);
  const auto sum = summarize(m);
  EXPECT_NEAR(sum.kde_nll, (2.6303857194 + 3.4190497210) / 2, 1e-6);
}

TEST(SampleMetrics, RegionsOfAGaussianCloudCoverTheirNominalShare) {
  // Samples and truth from one distribution: calibrated by construction.
  const auto [s, t] = gaussian_cloud(400, 500, 2, 10.0, 10.0, 3);
  const auto sum = summarize(compute_sample_metrics(s, t));
  ASSERT_EQ(sum.count, 500u);
  for (int step = 0; step < 2; ++step) {
    for (double p : {0.1, 0.3, 0.5, 0.7, 0.9, 0.95}) EXPECT_NEAR(sum.coverage_at(p, step), p, 0.07) << "level " << p << " step " << step;
  }
  // The true NLL of N(mu, 10^2 I) is log(2 pi 100) + 1 = 7.443; Scott's kernel widens the estimate
  // by the factor 1 + 400^(-1/3) in variance: log(2 pi 113.6) + 100 / 113.6 = 7.45.
  EXPECT_NEAR(sum.kde_nll, 7.45, 0.15);
  EXPECT_EQ(sum.samples, 400);
}

TEST(SampleMetrics, AnOverWideCloudCoversTooMuchAndANarrowOneTooLittle) {
  const auto wide = summarize(compute_sample_metrics(gaussian_cloud(300, 300, 1, 20.0, 10.0, 5).first,
                                                     gaussian_cloud(300, 300, 1, 20.0, 10.0, 5).second));
  // Twice the true spread: the 50% region, radius 1.18 sigma_pred = 2.35 sigma_true, holds
  // 1 - exp(-2.35^2 / 2) = 94% of the true points.
  EXPECT_GT(wide.coverage_at(0.5, 0), 0.85);
  const auto [s, t] = gaussian_cloud(300, 300, 1, 5.0, 10.0, 6);
  const auto narrow = summarize(compute_sample_metrics(s, t));
  // Half the spread: the 90% region, radius 2.15 sigma_pred = 1.07 sigma_true, holds 44%.
  EXPECT_LT(narrow.coverage_at(0.9, 0), 0.6);
}

TEST(SampleMetrics, KCopiesOfOnePredictionAreThePredictionItself) {
  auto g = at::detail::createCPUGenerator(11);
  const auto pred = boxes_at(100 + 30 * torch::randn({40, 5, 2}, g, torch::kFloat64));
  const auto truth = boxes_at(100 + 30 * torch::randn({40, 5, 2}, g, torch::kFloat64));
  const auto single = compute_metrics(pred, truth);
  const auto m = compute_sample_metrics(pred.unsqueeze(0).expand({20, 40, 5, 4}), truth);
  ASSERT_EQ(m.size(), 40u);
  for (std::size_t b = 0; b < m.size(); ++b) {
    EXPECT_NEAR(m.min_ade[b], single.ade[b], 1e-9);
    EXPECT_NEAR(m.min_fde[b], single.fde[b], 1e-9);
    EXPECT_NEAR(m.mean_fde[b], single.fde[b], 1e-9);
    for (double ld : m.log_density[b]) EXPECT_EQ(ld, -20.0);  // a dot far from the truth: the clip
  }
  const auto sum = summarize(m);
  EXPECT_DOUBLE_EQ(sum.kde_nll, 20.0);
  for (const auto& level : sum.coverage)
    for (double c : level) EXPECT_EQ(c, 0.0);
  // One sample (a deterministic model's best-of-1): the best-of figures, no density.
  const auto one = compute_sample_metrics(pred.unsqueeze(0), truth);
  EXPECT_FALSE(one.has_density());
  EXPECT_NEAR(one.min_fde[3], single.fde[3], 1e-9);
  const auto one_sum = summarize(one);
  EXPECT_TRUE(std::isnan(one_sum.kde_nll));
  EXPECT_TRUE(std::isnan(one_sum.coverage_at(0.9, -1)));
  EXPECT_NEAR(one_sum.min_ade, summarize(single).ade, 1e-9);
}

TEST(SampleMetrics, ZeroSpreadOnTheTruthIsFiniteAndInside) {
  // Every sample exactly on the true box: the region is a dot that holds the truth.
  const auto truth = boxes_at(torch::full({3, 4, 2}, 50.0, torch::kFloat64));
  const auto m = compute_sample_metrics(truth.unsqueeze(0).expand({10, 3, 4, 4}), truth);
  const auto sum = summarize(m);
  EXPECT_TRUE(std::isfinite(sum.kde_nll));
  EXPECT_LT(sum.kde_nll, 0.0);  // a density far above 1 per pixel^2
  EXPECT_DOUBLE_EQ(sum.min_fde, 0.0);
  EXPECT_DOUBLE_EQ(sum.coverage_at(0.5, -1), 1.0);
  // Samples on a line (a singular covariance): finite too.
  auto line = torch::zeros({10, 3, 4, 2}, torch::kFloat64);
  line.select(3, 0).copy_(torch::arange(10, torch::kFloat64).view({10, 1, 1}).expand({10, 3, 4}));
  const auto lm = summarize(compute_sample_metrics(boxes_at(line), boxes_at(torch::full({3, 4, 2}, 4.0, torch::kFloat64))));
  EXPECT_TRUE(std::isfinite(lm.kde_nll));
}

TEST(SampleMetrics, BestOfTheFirstKOfALargerDrawAndTopLeftPoints) {
  const auto [s, t] = gaussian_cloud(200, 50, 3, 10.0, 10.0, 8);
  SampleMetricOptions o;
  o.best_of = 20;
  const auto m = compute_sample_metrics(s, t, o);
  const auto first = compute_sample_metrics(s.narrow(0, 0, 20), t);
  EXPECT_EQ(m.best_of, 20);
  EXPECT_EQ(m.samples, 200);
  for (std::size_t b = 0; b < m.size(); ++b) {
    EXPECT_DOUBLE_EQ(m.min_fde[b], first.min_fde[b]);
    EXPECT_DOUBLE_EQ(m.min_ade[b], first.min_ade[b]);
  }
  // Same sizes everywhere: the top-left corners are the centres shifted alike, same figures.
  o.point = MetricPoint::TopLeft;
  const auto tl = compute_sample_metrics(s, t, o);
  EXPECT_NEAR(tl.min_fde[7], m.min_fde[7], 1e-9);
  EXPECT_NEAR(tl.log_density[7][2], m.log_density[7][2], 1e-5);  // the kernels sum in float
}

TEST(SampleMetrics, MasksSelectWindows) {
  const auto [s, t] = gaussian_cloud(50, 10, 2, 10.0, 10.0, 9);
  const auto m = compute_sample_metrics(s, t);
  std::vector<bool> mask(10, false);
  mask[2] = mask[7] = true;
  const auto sum = summarize(m, mask);
  EXPECT_EQ(sum.count, 2u);
  EXPECT_NEAR(sum.min_fde, (m.min_fde[2] + m.min_fde[7]) / 2, 1e-12);
  EXPECT_NEAR(sum.step_nll[1], -(m.log_density[2][1] + m.log_density[7][1]) / 2, 1e-12);
  const auto none = summarize(m, std::vector<bool>(10, false));
  EXPECT_EQ(none.count, 0u);
  EXPECT_TRUE(std::isnan(none.min_fde));
  EXPECT_TRUE(std::isnan(none.coverage_at(0.5, 0)));
}

TEST(SampleMetrics, BadInputIsAnErrorNamingIt) {
  const auto [s, t] = gaussian_cloud(5, 4, 2, 10.0, 10.0, 10);
  EXPECT_NE(test::input_error([&, &s = s, &t = t] { compute_sample_metrics(s.narrow(1, 0, 3), t); }).find("[K, B, delta, 4]"),
            std::string::npos);
  auto bad = s.clone();
  bad[1][2][0][0] = std::nan("");
  EXPECT_NE(test::input_error([&, &t = t] { compute_sample_metrics(bad, t); }).find("NaN"), std::string::npos);
  SampleMetricOptions o;
  o.levels = {0.5, 1.0};
  EXPECT_NE(test::input_error([&, &s = s, &t = t] { compute_sample_metrics(s, t, o); }).find("not in (0, 1)"),
            std::string::npos);
  o = {};
  o.best_of = 6;
  EXPECT_NE(test::input_error([&, &s = s, &t = t] { compute_sample_metrics(s, t, o); }).find("best of 6 of 5"),
            std::string::npos);
}

TEST(SampleMetrics, ReliabilityDiagramDrawsEachModelWhereItsCoverageIs) {
  test::TempDir tmp("reliability");
  const auto [s, t] = gaussian_cloud(200, 200, 2, 10.0, 10.0, 12);
  const auto calibrated = summarize(compute_sample_metrics(s, t));
  const auto wide = summarize(compute_sample_metrics(gaussian_cloud(200, 200, 2, 20.0, 10.0, 13).first, t));
  const auto one = summarize(compute_sample_metrics(s.narrow(0, 0, 1), t));  // no density: left out
  const std::vector<ReliabilitySeries> series{{"CVAE", calibrated}, {"Wide", wide}, {"RNN-ED", one}};
  const plot::Figure fig = reliability_figure(series, {0, 1}, "all windows");
  const auto png = tmp / "reliability.png";
  fig.save(png);
  const cv::Mat img = cv::imread(png.string());
  ASSERT_FALSE(img.empty());
  const plot::PlotArea a = fig.plot_area();
  // The wide model's 50% point at the last step, in its palette colour (the second drawn model).
  const double y = wide.coverage_at(0.5, 1);
  bool found = false;
  const plot::Color c = plot::palette(1);
  for (int dy = -2; dy <= 2 && !found; ++dy)
    for (int dx = -2; dx <= 2 && !found; ++dx) {
      const cv::Vec3b p = img.at<cv::Vec3b>(int(std::lround(a.py(y))) + dy, int(std::lround(a.px(0.5))) + dx);
      found = std::max({std::abs(p[2] - c[0]), std::abs(p[1] - c[1]), std::abs(p[0] - c[2])}) <= 40;
    }
  EXPECT_TRUE(found) << "no line of the second model at (0.5, " << y << ")";
  EXPECT_NE(test::input_error([&] { reliability_figure({{"RNN-ED", one}}, {1}, "all"); }).find("no model with sampled"),
            std::string::npos);
  EXPECT_NE(test::input_error([&] { reliability_figure(series, {2}, "all"); }).find("no horizon step 3"), std::string::npos);
}

TEST(SampleMetrics, EvaluateAddsSampledFiguresDeterministicModelsAsTheirBestOfOne) {
  torch::manual_seed(4);
  const WindowBatch batch = test::random_batch(300, 10, 10, false, false);
  LinearBaseline linear;
  CalibratedCloud cloud_a(8.0), cloud_b(8.0);
  SampleOptions sampling;
  sampling.best_of = 20;
  sampling.kde_samples = 200;
  sampling.max_batch = 5000;  // several chunks of windows
  const std::vector<ModelRuns> rows{{"", {&linear}}, {"", {&cloud_a, &cloud_b}}};
  const EvaluationTable t = evaluate(rows, batch, WindowSpec{10, 10, 1}, "generated", MetricPoint::Centre, 4096, sampling);
  ASSERT_EQ(t.rows.size(), 2u);
  // Linear: its one prediction, so its best of 1 is its FDE and ADE, and it has no density.
  ASSERT_TRUE(t.rows[0].sampled.has_value());
  const SampleSummary& lin = t.rows[0].sampled->all;
  EXPECT_EQ(lin.best_of, 1);
  EXPECT_NEAR(lin.min_fde, t.rows[0].all.fde, 1e-4);
  EXPECT_NEAR(lin.min_ade, t.rows[0].all.ade, 1e-4);
  EXPECT_TRUE(std::isnan(lin.kde_nll));
  // The calibrated cloud: two runs, the same draw (one seed), its regions near their levels.
  const SampledResult& cloud = *t.rows[1].sampled;
  EXPECT_EQ(cloud.all.best_of, 20);
  EXPECT_EQ(cloud.all.samples, 200);
  EXPECT_EQ(cloud.runs.size(), 2u);
  EXPECT_EQ(cloud.all_std.min_fde, 0.0);
  EXPECT_NEAR(cloud.all.coverage_at(0.9, -1), 0.9, 0.06);
  EXPECT_NEAR(cloud.all.coverage_at(0.5, -1), 0.5, 0.09);
  EXPECT_LT(cloud.all.min_fde, cloud.all.mean_fde);
  EXPECT_EQ(cloud.easy.count + cloud.challenging.count, 300u);
  EXPECT_TRUE(t.has_densities());
  const std::string text = t.format_text();
  EXPECT_NE(text.find("minFDE@20"), std::string::npos) << text;
  EXPECT_NE(text.find("Cloud (x2)"), std::string::npos) << text;
  const auto j = t.to_json();
  EXPECT_EQ(j.at("sampling").at("best_of"), 20);
  EXPECT_TRUE(j.at("rows")[0].at("sampled").at("all").at("kde_nll").is_null());
  EXPECT_NEAR(j.at("rows")[1].at("sampled").at("all").at("coverage_90_last").get<double>(), cloud.all.coverage_at(0.9, -1), 1e-12);
  EXPECT_NO_THROW(reliability_figure(t));
  // Without sampling, the table and its JSON are as before: no sampled figures.
  const EvaluationTable plain = evaluate(rows, batch, WindowSpec{10, 10, 1}, "generated");
  EXPECT_FALSE(plain.rows[1].sampled.has_value());
  EXPECT_FALSE(plain.to_json().contains("sampling"));
  EXPECT_FALSE(plain.to_json().at("rows")[1].contains("sampled"));
  EXPECT_EQ(plain.format_text().find("minFDE"), std::string::npos);
}

TEST(SampleMetrics, TheDensityOnASampleOfTheWindowsTheBestOfOnAll) {
  torch::manual_seed(4);
  const WindowBatch batch = test::random_batch(300, 10, 10, false, false);
  CalibratedCloud cloud(8.0);
  SampleOptions sampling;
  sampling.best_of = 20;
  sampling.kde_samples = 200;
  sampling.max_batch = 5000;
  // The sample: sorted distinct windows, the same for the same seed, all of them when not fewer.
  sampling.kde_windows = 100;
  const auto chosen = kde_window_sample(300, sampling);
  ASSERT_EQ(chosen.size(), 100u);
  EXPECT_TRUE(std::is_sorted(chosen.begin(), chosen.end()));
  EXPECT_EQ(std::adjacent_find(chosen.begin(), chosen.end()), chosen.end());
  EXPECT_GE(chosen.front(), 0);
  EXPECT_LT(chosen.back(), 300);
  EXPECT_EQ(kde_window_sample(300, sampling), chosen);
  SampleOptions other = sampling;
  other.seed = 2;
  EXPECT_NE(kde_window_sample(300, other), chosen);
  for (std::int64_t all : {0, 300, 1000}) {
    other.kde_windows = all;
    EXPECT_EQ(kde_window_sample(300, other).size(), 300u) << all;
  }
  // 300 windows x 20 futures, then the 100 sampled ones x 200.
  EXPECT_EQ(sampled_futures(true, 300, sampling), 300 * 20 + 100 * 200);
  EXPECT_EQ(sampled_futures(false, 300, sampling), 300);
  other.kde_windows = 0;
  EXPECT_EQ(sampled_futures(true, 300, other), 300 * 200);

  std::int64_t heard = 0;
  const SampleWindowMetrics m =
      sample_metrics(cloud, batch, 10, sampling, MetricPoint::Centre, [&](std::int64_t n) { heard += n; });
  EXPECT_EQ(heard, sampled_futures(true, 300, sampling));
  ASSERT_EQ(m.size(), 300u);
  EXPECT_EQ(m.samples, 200);
  ASSERT_EQ(m.log_density.size(), 300u);
  ASSERT_EQ(m.inside.size(), 300u * 10 * m.levels.size());
  std::size_t with_density = 0;
  for (std::size_t w = 0; w < 300; ++w) {
    const bool in_sample = std::binary_search(chosen.begin(), chosen.end(), static_cast<std::int64_t>(w));
    EXPECT_EQ(m.log_density[w].size(), in_sample ? 10u : 0u) << w;
    with_density += !m.log_density[w].empty();
    if (!in_sample) {
      for (std::size_t i = 0; i < 10 * m.levels.size(); ++i) ASSERT_EQ(m.inside[w * 10 * m.levels.size() + i], 0) << w;
    }
  }
  EXPECT_EQ(with_density, 100u);

  const std::vector<ModelRuns> rows{{"", {&cloud}}};
  const EvaluationTable t = evaluate(rows, batch, WindowSpec{10, 10, 1}, "generated", MetricPoint::Centre, 4096, sampling);
  other = sampling;
  other.kde_windows = 0;
  const EvaluationTable full = evaluate(rows, batch, WindowSpec{10, 10, 1}, "generated", MetricPoint::Centre, 4096, other);
  const SampledResult& s = *t.rows[0].sampled;
  EXPECT_EQ(s.all.count, 300u);
  EXPECT_EQ(s.all.density_count, 100u);
  EXPECT_EQ(s.easy.density_count + s.challenging.density_count, 100u);
  EXPECT_EQ(full.rows[0].sampled->all.density_count, 300u);
  // The calibrated cloud's regions hold their levels on the sample too; its best of 20 on all
  // windows is the full evaluation's within the draw's noise.
  EXPECT_NEAR(s.all.coverage_at(0.9, -1), 0.9, 0.1);
  EXPECT_NEAR(s.all.min_fde, full.rows[0].sampled->all.min_fde, 0.1 * full.rows[0].sampled->all.min_fde);
  EXPECT_NEAR(s.all.kde_nll, full.rows[0].sampled->all.kde_nll, 0.5);
  const auto j = t.to_json();
  EXPECT_EQ(j.at("sampling").at("kde_windows"), 100);
  EXPECT_EQ(j.at("rows")[0].at("sampled").at("all").at("density_count"), 100);
  const std::string text = t.format_text();
  EXPECT_NE(text.find("KDE-NLL and the regions on a random 100 of the 300 windows"), std::string::npos) << text;
  EXPECT_EQ(full.format_text().find("--kde-windows"), std::string::npos);
  // One future per window has no density: one pass, no subset.
  SampleOptions single = sampling;
  single.best_of = 1;
  single.kde_samples = 1;
  std::int64_t futures = 0;
  const SampleWindowMetrics one = sample_metrics(cloud, batch, 10, single, MetricPoint::Centre, [&](std::int64_t n) { futures += n; });
  EXPECT_FALSE(one.has_density());
  EXPECT_EQ(futures, 300);
  EXPECT_EQ(sampled_futures(true, 300, single), 300);
  sampling.kde_windows = -1;
  EXPECT_NE(test::input_error([&] { sample_metrics(cloud, batch, 10, sampling); }).find("kde-windows"), std::string::npos);
  // Ctrl-C stops a long evaluation between its chunks (it has written nothing yet).
  sampling.kde_windows = 100;
  request_stop(SIGINT);
  try {
    evaluate(rows, batch, WindowSpec{10, 10, 1}, "generated", MetricPoint::Centre, 4096, sampling);
    ADD_FAILURE() << "not stopped";
  } catch (const Stopped& e) {
    EXPECT_NE(std::string(e.what()).find("nothing written"), std::string::npos) << e.what();
  }
  clear_stop_request();
}

namespace {

// A sampler whose futures are known: its best guess is the last box, its samples the last box
// moved by N(0, sigma^2) of the image in x and y.
class CalibrationFakeSampler : public FutureModel {
 public:
  explicit CalibrationFakeSampler(double sigma) : sigma_(sigma), config_(ModelConfig::from_cli_name("cvae-x", 8, 4, 3)) {}
  torch::Tensor forward(const WindowBatch& batch) override { return torch::zeros({batch.size(), config_.future, 4}); }
  const ModelConfig& config() const override { return config_; }
  bool stochastic() const override { return true; }
  torch::Tensor sample(const WindowBatch& batch, int k, torch::Generator& generator) override {
    auto offsets = torch::zeros({k, batch.size(), config_.future, 4});
    offsets.narrow(3, 0, 2).copy_(sigma_ * torch::randn({k, batch.size(), config_.future, 2}, generator, torch::kFloat));
    return offsets;
  }
  void set_spread(double spread) override { config_.cvae.spread = spread; }

 private:
  double sigma_;
  ModelConfig config_;
};

// Windows whose true future centres are the last box moved by N(0, (c sigma)^2) of the image.
WindowBatch calibration_windows(int n, double c_sigma) {
  torch::manual_seed(17);
  WindowBatch b;
  b.past_boxes = torch::tensor({50.0f, 50.0f, 10.0f, 10.0f}).repeat({n, 4, 1});
  b.image_size = torch::tensor({100.0f, 100.0f}).repeat({n, 1});
  b.future_boxes = torch::tensor({50.0f, 50.0f, 10.0f, 10.0f}).repeat({n, 3, 1});
  b.future_boxes.narrow(2, 0, 2).add_(100 * c_sigma * torch::randn({n, 3, 2}));
  return b;
}

}  // namespace

// Truth twice as spread as the samples: the 90% region then holds 90% of the true centres where it
// held about half as drawn, at a spread a little over 2 (a region estimated from 100 samples is a
// little narrow: each sample's own kernel raises the density at it). The problem is one of scale,
// so truth twice as wide needs twice the spread.
TEST(SpreadCalibration, FindsTheSpreadTheTruthNeeds) {
  CalibrationFakeSampler model(0.05);
  model.set_spread(3);  // ignored while measuring, put back after
  SpreadCalibrationOptions o;
  o.samples = 100;
  o.max_windows = 1000;
  const SpreadCalibration r = calibrate_spread(model, calibration_windows(3000, 0.1), o);
  EXPECT_EQ(r.windows, 1000);
  EXPECT_EQ(r.samples, 100);
  EXPECT_GT(r.spread, 2.0) << r.to_json().dump();
  EXPECT_LT(r.spread, 2.6) << r.to_json().dump();
  EXPECT_NEAR(r.coverage, 0.9, 0.02);
  EXPECT_LT(r.coverage_drawn, 0.6);
  EXPECT_EQ(model.config().cvae.spread, 3);
  // Samples already as wide as the truth: half that spread.
  CalibrationFakeSampler right(0.1);
  const SpreadCalibration same = calibrate_spread(right, calibration_windows(3000, 0.1), o);
  EXPECT_NEAR(r.spread / same.spread, 2, 0.2) << same.to_json().dump();
  // Beyond reach: the end of the range.
  o.max_spread = 1.5;
  EXPECT_EQ(calibrate_spread(model, calibration_windows(500, 0.1), o).spread, 1.5);
  // No windows, a model that does not sample.
  EXPECT_THROW(calibrate_spread(model, WindowBatch{}, o), InputError);
  torch::manual_seed(1);
  auto x = make_model(ModelConfig::from_cli_name("x", 8, 4, 3));
  EXPECT_THROW(calibrate_spread(*x, calibration_windows(10, 0.1), o), std::invalid_argument);
}
