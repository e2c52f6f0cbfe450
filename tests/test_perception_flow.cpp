// Dense flow (DIS, Farneback, TV-L1) on textures moved by a known amount, .flo files, and the ROI
// pooling of O_t on hand-computed fields.
#include <gtest/gtest.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/perception/flow.hpp"
#include "fvl/perception/roi_pool.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

// Random blobs, smoothed: texture at several scales, so every method has something to lock on.
cv::Mat texture(int w, int h, unsigned seed) {
  cv::Mat coarse(h / 4, w / 4, CV_8U), fine(h, w, CV_8U);
  cv::RNG rng(seed);
  rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
  rng.fill(fine, cv::RNG::UNIFORM, 0, 256);
  cv::Mat img;
  cv::resize(coarse, img, {w, h}, 0, 0, cv::INTER_CUBIC);
  cv::GaussianBlur(fine, fine, {0, 0}, 1.5);
  cv::addWeighted(img, 0.6, fine, 0.4, 0, img);
  cv::GaussianBlur(img, img, {0, 0}, 1.0);
  return img;
}

// The image content moved by (dx, dy): moved(x + dx, y + dy) = img(x, y).
cv::Mat shifted(const cv::Mat& img, double dx, double dy) {
  cv::Mat out;
  const cv::Matx23d A(1, 0, dx, 0, 1, dy);
  cv::warpAffine(img, out, A, img.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
  return out;
}

// Median of u and v over the interior (a margin for the borders that came in).
cv::Vec2d interior_median(const cv::Mat& f, int margin) {
  std::vector<float> u, v;
  for (int y = margin; y < f.rows - margin; ++y)
    for (int x = margin; x < f.cols - margin; ++x) {
      u.push_back(f.at<cv::Vec2f>(y, x)[0]);
      v.push_back(f.at<cv::Vec2f>(y, x)[1]);
    }
  std::nth_element(u.begin(), u.begin() + u.size() / 2, u.end());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return {u[u.size() / 2], v[v.size() / 2]};
}

}  // namespace

class FlowMethods : public ::testing::TestWithParam<FlowMethod> {};

TEST_P(FlowMethods, RecoversAKnownTranslation) {
  const cv::Mat a = texture(160, 120, 3);
  const cv::Mat b = shifted(a, 3.0, -2.0);
  FlowOptions o;
  o.method = GetParam();
  FlowEstimator est(o);
  const cv::Mat f = est.flow(a, b);
  ASSERT_EQ(f.type(), CV_32FC2);
  ASSERT_EQ(f.size(), a.size());
  const cv::Vec2d m = interior_median(f, 16);
  EXPECT_NEAR(m[0], 3.0, 0.25) << to_string(GetParam());
  EXPECT_NEAR(m[1], -2.0, 0.25) << to_string(GetParam());
  // The reverse pair gives the opposite flow.
  const cv::Vec2d r = interior_median(est.flow(b, a), 16);
  EXPECT_NEAR(r[0], -3.0, 0.25);
  EXPECT_NEAR(r[1], 2.0, 0.25);
}

INSTANTIATE_TEST_SUITE_P(All, FlowMethods, ::testing::Values(FlowMethod::Dis, FlowMethod::Farneback, FlowMethod::TvL1),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST(Flow, ReducedScaleKeepsPixelUnits) {
  const cv::Mat a = texture(200, 120, 5);
  const cv::Mat b = shifted(a, 4.0, 1.0);
  FlowOptions o;
  o.scale = 0.5;
  const cv::Vec2d m = interior_median(FlowEstimator(o).flow(a, b), 20);
  EXPECT_NEAR(m[0], 4.0, 0.4);
  EXPECT_NEAR(m[1], 1.0, 0.4);
}

TEST(Flow, ColourInputAndBadOptions) {
  cv::Mat a;
  cv::cvtColor(texture(96, 64, 1), a, cv::COLOR_GRAY2BGR);
  EXPECT_EQ(FlowEstimator().flow(a, a).size(), a.size());
  EXPECT_THROW(parse_flow_method("raft"), InputError);
  EXPECT_EQ(parse_flow_method("tvl1"), FlowMethod::TvL1);
  FlowOptions o;
  o.dis_preset = "slow";
  EXPECT_THROW(FlowEstimator{o}, InputError);
  o = {};
  o.scale = 0;
  EXPECT_THROW(FlowEstimator{o}, InputError);
}

TEST(Flo, RoundTripAndErrors) {
  test::TempDir dir;
  cv::Mat f(7, 5, CV_32FC2);
  for (int y = 0; y < 7; ++y)
    for (int x = 0; x < 5; ++x) f.at<cv::Vec2f>(y, x) = {x + 0.25f, -y * 1.5f};
  write_flo(dir / "a.flo", f);
  const cv::Mat g = read_flo(dir / "a.flo");
  ASSERT_EQ(g.size(), f.size());
  EXPECT_EQ(cv::norm(f, g, cv::NORM_INF), 0.0);
  EXPECT_EQ(std::filesystem::file_size(dir / "a.flo"), 12u + 7 * 5 * 8);

  test::write_text(dir / "bad.flo", "PIEX0000000000000000");
  try {
    read_flo(dir / "bad.flo");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.flo"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("tag"), std::string::npos);
  }
  std::string bytes = read_file(dir / "a.flo");
  test::write_text(dir / "short.flo", bytes.substr(0, bytes.size() - 4));
  EXPECT_THROW(read_flo(dir / "short.flo"), InputError);
  EXPECT_THROW(read_flo(dir / "missing.flo"), InputError);
}

TEST(Flow, EndPointError) {
  cv::Mat truth(2, 2, CV_32FC2, cv::Scalar(1, 0)), est(2, 2, CV_32FC2, cv::Scalar(1, 0));
  est.at<cv::Vec2f>(0, 0) = {4, 4};  // error 5 at one pixel of four
  EXPECT_DOUBLE_EQ(mean_end_point_error(est, truth), 1.25);
  truth.at<cv::Vec2f>(0, 0) = {1e10f, 1e10f};  // unknown: skipped
  EXPECT_DOUBLE_EQ(mean_end_point_error(est, truth), 0.0);
}

// ---------------------------------------------------------------------------------------------
// ROI pooling

namespace {

// u = x, v = y in pixel-index coordinates: bilinear interpolation is exact on it, so a cell's
// mean is the mean of its sample points.
cv::Mat coordinate_field(int w, int h) {
  cv::Mat f(h, w, CV_32FC2);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) f.at<cv::Vec2f>(y, x) = {float(x), float(y)};
  return f;
}

}  // namespace

TEST(RoiPool, ConstantField) {
  const cv::Mat f(60, 80, CV_32FC2, cv::Scalar(2.0, -1.0));
  const FlowFeature o = roi_pool_feature(f, Box{40, 30, 20, 16});
  for (int c = 0; c < 25; ++c) {
    EXPECT_FLOAT_EQ(o[2 * c], 2.0f);
    EXPECT_FLOAT_EQ(o[2 * c + 1], -1.0f);
  }
}

TEST(RoiPool, CellMeansOnALinearFieldRowMajor) {
  const cv::Mat f = coordinate_field(200, 100);
  RoiGridSpec spec;  // context 1.2: the ROI of {100, 50, 50, 25} is 60 x 30 from (70, 35)
  const FlowFeature o = roi_pool_feature(f, Box{100, 50, 50, 25}, spec);
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) {
      // Cell centre in continuous coordinates, minus 0.5 for pixel-index coordinates.
      const double u = 70 + 12.0 * (c + 0.5) - 0.5, v = 35 + 6.0 * (r + 0.5) - 0.5;
      EXPECT_NEAR(o[2 * (r * 5 + c)], u, 1e-4) << r << "," << c;
      EXPECT_NEAR(o[2 * (r * 5 + c) + 1], v, 1e-4) << r << "," << c;
    }
  // Context is an option: 1.0 pools the box itself.
  spec.context = 1.0;
  const FlowFeature p = roi_pool_feature(f, Box{100, 50, 50, 25}, spec);
  EXPECT_NEAR(p[0], 75 + 5 - 0.5, 1e-4);
  EXPECT_NEAR(p[1], 37.5 + 2.5 - 0.5, 1e-4);
}

TEST(RoiPool, BoxPartlyOutsideSamplesTheBorder) {
  const cv::Mat f = coordinate_field(100, 50);
  RoiGridSpec spec;
  spec.context = 1.0;
  // Box from x = -10 to 10: the left half of its cells lies outside; their samples clamp to x = 0.
  const FlowFeature o = roi_pool_feature(f, Box::from_corners(-10, 10, 10, 30), spec);
  EXPECT_FLOAT_EQ(o[0], 0.0f);                // column 0: x in [-10, -6]
  EXPECT_FLOAT_EQ(o[2], 0.0f);                // column 1: x in [-6, -2]
  EXPECT_NEAR(o[4], (0.0 + 0.5) / 2, 1e-5);   // column 2, samples at x = -1.5 (clamped to 0) and 0.5
  EXPECT_NEAR(o[8], 8 - 0.5, 1e-5);           // column 4: centre 8
  // Wholly outside: every value is finite and from the border.
  const FlowFeature q = roi_pool_feature(f, Box{500, 500, 20, 20}, spec);
  for (int c = 0; c < 25; ++c) {
    EXPECT_FLOAT_EQ(q[2 * c], 99.0f);
    EXPECT_FLOAT_EQ(q[2 * c + 1], 49.0f);
  }
}

TEST(RoiPool, SkipsUnknownSamplesAndChecksInput) {
  cv::Mat f(20, 20, CV_32FC2, cv::Scalar(1.0, 1.0));
  f(cv::Rect(0, 0, 10, 20)).setTo(cv::Scalar(1e10, 1e10));  // left half unknown
  RoiGridSpec spec;
  spec.context = 1.0;
  const std::vector<float> o = roi_pool(f, Box{10, 10, 20, 20}, spec);
  EXPECT_FLOAT_EQ(o[0], 0.0f);   // cell wholly unknown
  EXPECT_FLOAT_EQ(o[8], 1.0f);   // right column known
  EXPECT_THROW(roi_pool(cv::Mat(4, 4, CV_32F), Box{2, 2, 2, 2}), std::invalid_argument);
  spec.cells = 3;
  EXPECT_EQ(roi_pool(f, Box{10, 10, 8, 8}, spec).size(), 18u);
  EXPECT_THROW(roi_pool_feature(f, Box{10, 10, 8, 8}, spec), std::invalid_argument);
}

TEST(Flow, SpecsNameMethodPresetAndScale) {
  const auto f = parse_flow_spec("dis-fast@0.5");
  EXPECT_EQ(f.method, FlowMethod::Dis);
  EXPECT_EQ(f.dis_preset, "fast");
  EXPECT_EQ(f.scale, 0.5);
  EXPECT_EQ(flow_spec(f), "dis-fast@0.5");
  EXPECT_EQ(flow_spec(parse_flow_spec("dis")), "dis-medium");
  EXPECT_EQ(flow_spec(parse_flow_spec("dis", "ultrafast")), "dis-ultrafast");
  EXPECT_EQ(flow_spec(parse_flow_spec("farneback@0.25")), "farneback@0.25");
  for (const char* bad : {"dis@0", "dis@1.5", "dis@", "dis@half", "dis-slow", "raft"})
    EXPECT_NE(fvl::test::input_error([&] { parse_flow_spec(bad); }).find("`flow`"), std::string::npos) << bad;
}
