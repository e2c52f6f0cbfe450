// The YOLO detector's letterbox, decoding of both output layouts, class filter and NMS, on
// synthetic output tensors (no model file ships with the project; loading one is checked for
// its error path).
#include <gtest/gtest.h>

#include "fvl/core/error.hpp"
#include "fvl/perception/detector.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

// One row [cx, cy, w, h, (obj), scores...] in network input pixels.
struct Row {
  double cx, cy, w, h, obj;
  int cls;
  double score;
};

cv::Mat tensor(const std::vector<Row>& rows, int K, bool v5, bool transposed) {
  const int c = (v5 ? 5 : 4) + K, n = static_cast<int>(rows.size());
  const int dims[3] = {1, transposed ? c : n, transposed ? n : c};
  cv::Mat t(3, dims, CV_32F, cv::Scalar(0));
  float* d = t.ptr<float>();
  auto set = [&](int i, int j, double v) { (transposed ? d[j * n + i] : d[i * c + j]) = float(v); };
  for (int i = 0; i < n; ++i) {
    const Row& r = rows[i];
    set(i, 0, r.cx);
    set(i, 1, r.cy);
    set(i, 2, r.w);
    set(i, 3, r.h);
    if (v5) set(i, 4, r.obj);
    set(i, (v5 ? 5 : 4) + r.cls, r.score);
  }
  return t;
}

}  // namespace

TEST(Detector, LetterboxMapsBack) {
  // 1280 x 640 into 640: scale 0.5, 160 px of padding above and below.
  const Letterbox lb = letterbox_for(1280, 640, 640);
  EXPECT_DOUBLE_EQ(lb.scale, 0.5);
  EXPECT_DOUBLE_EQ(lb.pad_x, 0);
  EXPECT_DOUBLE_EQ(lb.pad_y, 160);
  const Box b = lb.to_image({320, 320, 100, 50});
  EXPECT_EQ(b, (Box{640, 320, 200, 100}));
  Letterbox l2;
  const cv::Mat img(640, 1280, CV_8UC3, cv::Scalar(0, 0, 255));
  const cv::Mat in = letterbox(img, 640, l2);
  EXPECT_EQ(in.size(), cv::Size(640, 640));
  EXPECT_EQ(in.at<cv::Vec3b>(10, 10), cv::Vec3b(114, 114, 114));  // padding
  EXPECT_EQ(in.at<cv::Vec3b>(320, 320), cv::Vec3b(0, 0, 255));    // image
}

TEST(Detector, DecodesBothLayoutsWithNmsAndClassFilter) {
  const int K = 80;
  const Letterbox lb = letterbox_for(1280, 640, 640);
  const std::vector<Row> rows = {
      {320, 320, 100, 50, 0.9, 2, 0.9},   // car, kept
      {322, 321, 100, 50, 0.9, 2, 0.8},   // the same car, lower score: suppressed
      {322, 321, 100, 50, 0.9, 7, 0.85},  // a truck on it: another class, kept
      {100, 300, 40, 40, 0.9, 0, 0.95},   // a person: not a vehicle
      {500, 300, 40, 40, 0.2, 2, 0.9},    // low objectness (v5): 0.18 < 0.25
  };
  DetectorOptions o;
  for (bool v5 : {true, false})
    for (bool transposed : {false, true}) {
      if (v5 && transposed) continue;
      std::vector<Row> r = rows;
      if (!v5) r.back().score = 0.2;  // v8 has no objectness: the class score alone
      const auto d = decode_yolo(tensor(r, K, v5, transposed), lb, o, 7, 1280, 640);
      ASSERT_EQ(d.size(), 2u) << "v5 " << v5 << " transposed " << transposed;
      EXPECT_EQ(d[0].class_id, 2);
      EXPECT_NEAR(d[0].score, v5 ? 0.81 : 0.9, 1e-6);
      EXPECT_EQ(d[0].frame, 7);
      EXPECT_NEAR(d[0].box.cx, 640, 1e-4);
      EXPECT_NEAR(d[0].box.cy, 320, 1e-4);
      EXPECT_NEAR(d[0].box.w, 200, 1e-4);
      EXPECT_EQ(d[1].class_id, 7);
    }
  o.classes.clear();  // keep every class: the person too
  EXPECT_EQ(decode_yolo(tensor(rows, K, true, false), lb, o, 0, 1280, 640).size(), 3u);
}

TEST(Detector, ClipsToTheImageAndRejectsOtherTensors) {
  const Letterbox lb = letterbox_for(1280, 640, 640);
  DetectorOptions o;
  // A box reaching into the top padding is clipped at y = 0.
  const auto d = decode_yolo(tensor({{320, 170, 100, 40, 1, 2, 1}}, 80, true, false), lb, o, 0, 1280, 640);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_NEAR(d[0].box.y1(), 0, 1e-9);
  EXPECT_NEAR(d[0].box.y2(), 60, 1e-4);
  const int dims[3] = {1, 10, 7};
  EXPECT_THROW(decode_yolo(cv::Mat(3, dims, CV_32F, cv::Scalar(0)), lb, o, 0, 1280, 640), std::invalid_argument);
}

TEST(Detector, NmsByScore) {
  const std::vector<Box> b = {{0, 0, 10, 10}, {1, 0, 10, 10}, {50, 50, 10, 10}};
  EXPECT_EQ(non_maximum_suppression(b, {0.5, 0.9, 0.1}, 0.5), (std::vector<int>{1, 2}));
  EXPECT_EQ(non_maximum_suppression(b, {0.5, 0.9, 0.1}, 0.95), (std::vector<int>{1, 0, 2}));
}

TEST(Detector, ModelFileErrors) {
  test::TempDir dir;
  DetectorOptions o;
  o.model = dir / "missing.onnx";
  EXPECT_THROW(Detector{o}, InputError);
  test::write_text(dir / "bad.onnx", "not a protobuf");
  o.model = dir / "bad.onnx";
  try {
    Detector d(o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.onnx"), std::string::npos);
  }
}
