// Pictures of an evaluation: the error-against-horizon lines land where the axes say, one colour
// per model; cases without windows are left out; Table II as a picture; bad input.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/eval/plots.hpp"
#include "fvl/models/baselines.hpp"
#include "support/test_support.hpp"

using namespace fvl;
namespace fs = std::filesystem;

namespace {

bool has_color_near(const cv::Mat& img, double x, double y, const plot::Color& c, int r = 2, int tol = 40) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const int px = int(std::lround(x)) + dx, py = int(std::lround(y)) + dy;
      if (px < 0 || py < 0 || px >= img.cols || py >= img.rows) continue;
      const cv::Vec3b p = img.at<cv::Vec3b>(py, px);
      if (std::max({std::abs(p[2] - c[0]), std::abs(p[1] - c[1]), std::abs(p[0] - c[2])}) <= tol) return true;
    }
  return false;
}

MetricSummary summary(std::vector<double> de, std::vector<double> iou, std::size_t count) {
  MetricSummary s;
  s.step_de = de;
  s.step_iou = iou;
  s.fde = de.back();
  double a = 0;
  for (double d : de) a += d;
  s.ade = a / double(de.size());
  s.fiou = iou.back();
  s.count = count;
  return s;
}

// Two models, four horizon steps: errors growing linearly (model A) and quadratically (model B),
// apart at every step (a later line covers an earlier one where they meet).
EvaluationTable table(bool with_challenging = true) {
  EvaluationTable t;
  t.dataset = "synthetic";
  t.spec = {4, 4, 1};
  t.windows = with_challenging ? 30 : 10;
  t.easy_threshold = 12.5;
  t.easy_count = 10;
  t.challenging_count = with_challenging ? 20 : 0;
  MetricSummary none;
  none.fde = none.ade = none.fiou = std::nan("");
  for (int m = 0; m < 2; ++m) {
    ModelResult r;
    r.model = m == 0 ? "Linear" : "RNN-ED-XOE";
    std::vector<double> de, iou;
    for (int i = 1; i <= 4; ++i) {
      de.push_back(m == 0 ? 10.0 * i : 2.5 * i * i + 5);
      iou.push_back(1.0 - 0.1 * i - 0.05 * m);
    }
    r.all = summary(de, iou, t.windows);
    r.easy = summary(m == 0 ? std::vector<double>{1, 2, 3, 4} : std::vector<double>{2, 4, 6, 8}, iou, 10);
    r.challenging = with_challenging ? summary(de, iou, 20) : none;
    t.rows.push_back(r);
  }
  return t;
}

}  // namespace

TEST(EvalPlots, HorizonLinesAreWhereTheAxesSayOneColourPerModel) {
  test::TempDir tmp("evalplots");
  const auto t = table();
  const auto files = write_evaluation_plots(t, tmp.path());
  std::vector<std::string> names;
  for (const auto& f : files) names.push_back(f.filename().string());
  EXPECT_EQ(names, (std::vector<std::string>{"horizon_error.png", "horizon_error.svg", "horizon_error_easy.png",
                                             "horizon_error_easy.svg", "horizon_error_challenging.png",
                                             "horizon_error_challenging.svg", "horizon_iou.png", "horizon_iou.svg",
                                             "table.png", "table.svg"}));
  for (const auto& f : files) EXPECT_TRUE(fs::is_regular_file(f)) << f;

  const auto fig = horizon_figure(t, EvalCase::All, false, 10);
  const auto a = fig.plot_area();
  const cv::Mat img = cv::imread((tmp / "horizon_error.png").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  // x in seconds: step i at i / 10 s; y the mean centre error of that step.
  EXPECT_LE(a.x_min, 0.1);
  EXPECT_GE(a.x_max, 0.4);
  EXPECT_LE(a.y_min, 7.5);
  EXPECT_GE(a.y_max, 40);
  for (int i = 1; i <= 4; ++i) {
    EXPECT_TRUE(has_color_near(img, a.px(0.1 * i), a.py(10.0 * i), plot::palette(0))) << "Linear step " << i;
    EXPECT_TRUE(has_color_near(img, a.px(0.1 * i), a.py(2.5 * i * i + 5), plot::palette(1))) << "RNN-ED step " << i;
  }
  // The IoU picture reads step_iou.
  const auto fig_iou = horizon_figure(t, EvalCase::All, true, 10);
  const auto b = fig_iou.plot_area();
  const cv::Mat iou = cv::imread((tmp / "horizon_iou.png").string(), cv::IMREAD_COLOR);
  EXPECT_TRUE(has_color_near(iou, b.px(0.4), b.py(0.6), plot::palette(0)));
  EXPECT_TRUE(has_color_near(iou, b.px(0.4), b.py(0.55), plot::palette(1)));
  // Easy case: its own values (1 .. 4 px).
  const auto fe = horizon_figure(t, EvalCase::Easy, false, 10).plot_area();
  EXPECT_LE(fe.y_max, 10);
  const cv::Mat easy = cv::imread((tmp / "horizon_error_easy.png").string(), cv::IMREAD_COLOR);
  EXPECT_TRUE(has_color_near(easy, fe.px(0.3), fe.py(3), plot::palette(0)));
}

TEST(EvalPlots, ACaseWithoutWindowsIsLeftOut) {
  test::TempDir tmp("evalplots");
  const auto files = write_evaluation_plots(table(false), tmp.path(), 5);
  EXPECT_EQ(files.size(), 8u);  // 4 pictures, PNG and SVG
  EXPECT_FALSE(fs::exists(tmp / "horizon_error_challenging.png"));
  EXPECT_FALSE(fs::exists(tmp / "horizon_error_challenging.svg"));
  // fps sets the x axis: step 4 at 0.8 s.
  EXPECT_GE(horizon_figure(table(false), EvalCase::All, false, 5).plot_area().x_max, 0.8);
}

TEST(EvalPlots, TablePictureGrowsWithTheRows) {
  test::TempDir tmp("evalplots");
  auto t = table();
  save_table_picture(t, tmp / "two.png");
  t.rows.push_back(t.rows[0]);
  t.rows.back().model = "ConstAccel";
  t.rows.push_back(t.rows[1]);
  t.rows.back().model = "Conv1D";
  save_table_picture(t, tmp / "four.png");
  const cv::Mat two = cv::imread((tmp / "two.png").string()), four = cv::imread((tmp / "four.png").string());
  ASSERT_FALSE(two.empty());
  ASSERT_FALSE(four.empty());
  EXPECT_GT(four.rows, two.rows);
  EXPECT_GT(two.cols, 600);  // ten columns of text
}

TEST(EvalPlots, FromARealEvaluation) {
  // Constant-velocity windows: both baselines are exact, every error is 0 and every IoU 1.
  const int64_t b = 6;
  WindowBatch batch;
  batch.image_size = torch::tensor({640.f, 320.f}).repeat({b, 1});
  batch.past_boxes = torch::empty({b, 5, 4});
  batch.future_boxes = torch::empty({b, 3, 4});
  for (int64_t k = 0; k < b; ++k)
    for (int i = 0; i < 8; ++i) {
      auto row = torch::tensor({float(100 + (k + 1) * i), float(50 + k), 40.f, 30.f});
      (i < 5 ? batch.past_boxes[k][i] : batch.future_boxes[k][i - 5]).copy_(row);
    }
  LinearBaseline lin;
  ConstAccelBaseline ca;
  const auto t = evaluate({&lin, &ca}, batch, {5, 3, 1}, "cv");
  test::TempDir tmp("evalplots");
  const auto files = write_evaluation_plots(t, tmp.path());
  EXPECT_GE(files.size(), 8u);
  const auto a = horizon_figure(t, EvalCase::All, false, 10).plot_area();
  const cv::Mat img = cv::imread((tmp / "horizon_error.png").string(), cv::IMREAD_COLOR);
  EXPECT_TRUE(has_color_near(img, a.px(0.3), a.py(0), plot::palette(1)));  // ConstAccel, drawn last
}

TEST(EvalPlots, BadInput) {
  test::TempDir tmp("evalplots");
  EvaluationTable empty;
  try {
    write_evaluation_plots(empty, tmp / "x");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no models"), std::string::npos);
  }
  EXPECT_THROW(write_evaluation_plots(table(), tmp / "y", 0), InputError);
  fvl::test::write_text(tmp / "file", "x");
  EXPECT_THROW(write_evaluation_plots(table(), tmp / "file" / "sub"), InputError);
}

TEST(EvalPlots, CliWritesThePicturesOnKitti) {
  if (!fs::exists(test::kitti_dir() / "label_02")) GTEST_SKIP() << test::missing_data("kitti-tracking/label_02");
  test::TempDir tmp("evalplots");
  const auto r = test::run_cli("eval --data '" + test::kitti_dir().string() +
                               "' --models linear,constaccel --json '' --plots '" + (tmp / "plots").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote 10 pictures"), std::string::npos) << r.output;
  for (const char* f : {"horizon_error", "horizon_error_easy", "horizon_error_challenging", "horizon_iou", "table"}) {
    EXPECT_FALSE(cv::imread((tmp / "plots" / (std::string(f) + ".png")).string()).empty()) << f;
    const std::string svg = read_file(tmp / "plots" / (std::string(f) + ".svg"));
    EXPECT_NE(svg.find("<svg"), std::string::npos) << f;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << f;
  }
}
