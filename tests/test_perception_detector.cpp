// The YOLO detector's letterbox, decoding of the YOLOX grid and the YOLOv5/v8 layouts, class
// filter and class-aware NMS, on hand-made output tensors; loading a model is checked for its
// error path (the real model on real frames: test_perception_detector_kitti.cpp).
#include <cmath>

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
  o.input_size = 640;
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

namespace {

// A YOLOX output at `size`: every row zero (score 0) except the given cells.
struct Cell {
  int stride, gx, gy;
  double tx, ty, tw, th, obj;
  int cls;
  double score;
};

int yolox_row(int size, int stride, int gx, int gy) {
  int row = 0;
  for (int s : {8, 16, 32}) {
    const int g = size / s;
    if (s == stride) return row + gy * g + gx;
    row += g * g;
  }
  return -1;
}

cv::Mat yolox_tensor(int size, const std::vector<Cell>& cells, int K = 80) {
  const int dims[3] = {1, yolox_rows(size), 5 + K};
  cv::Mat t(3, dims, CV_32F, cv::Scalar(0));
  float* d = t.ptr<float>();
  for (const Cell& c : cells) {
    float* r = d + std::size_t(yolox_row(size, c.stride, c.gx, c.gy)) * (5 + K);
    r[0] = float(c.tx), r[1] = float(c.ty), r[2] = float(c.tw), r[3] = float(c.th), r[4] = float(c.obj);
    r[5 + c.cls] = float(c.score);
  }
  return t;
}

}  // namespace

TEST(Detector, YoloxGridRows) {
  EXPECT_EQ(yolox_rows(416), 3549);  // 52^2 + 26^2 + 13^2, the shared YOLOX-Nano's output
  EXPECT_EQ(yolox_rows(640), 8400);
  EXPECT_EQ(yolox_row(416, 16, 0, 0), 2704);
  EXPECT_EQ(yolox_row(416, 32, 12, 12), 3548);
}

TEST(Detector, YoloxLetterboxIsTopLeft) {
  // KITTI's 1242 x 375 into 416: r = 416 / 1242, the image in rows 0..124, grey below.
  const Letterbox lb = letterbox_for(1242, 375, 416, /*top_left=*/true);
  EXPECT_DOUBLE_EQ(lb.scale, 416.0 / 1242.0);
  EXPECT_EQ(lb.pad_x, 0);
  EXPECT_EQ(lb.pad_y, 0);
  Letterbox l2;
  const cv::Mat img(375, 1242, CV_8UC3, cv::Scalar(10, 20, 30));
  const cv::Mat in = letterbox(img, 416, l2, true);
  EXPECT_EQ(in.size(), cv::Size(416, 416));
  EXPECT_EQ(in.at<cv::Vec3b>(124, 415), cv::Vec3b(10, 20, 30));    // the image's last row: int(375 r) = 125 rows
  EXPECT_EQ(in.at<cv::Vec3b>(125, 0), cv::Vec3b(114, 114, 114));   // padding
  EXPECT_EQ(in.at<cv::Vec3b>(415, 415), cv::Vec3b(114, 114, 114));
  EXPECT_EQ(l2.pad_x, 0);
  EXPECT_EQ(l2.pad_y, 0);
}

TEST(Detector, DecodesYoloxGridCells) {
  const int S = 416;
  const double r = 416.0 / 1242.0;
  const Letterbox lb = letterbox_for(1242, 375, S, true);
  DetectorOptions o;
  o.input_size = S;
  ASSERT_EQ(detect_yolo_layout(yolox_tensor(S, {}), S, 80), YoloLayout::Yolox);
  // Stride 16, cell (3, 5): cx = (0.5 + 3) 16 = 56, cy = (0.25 + 5) 16 = 84, w = 4 * 16 = 64,
  // h = 2 * 16 = 32 in the input; / r in the image.
  const std::vector<Cell> cells = {
      {16, 3, 5, 0.5, 0.25, std::log(4.0), std::log(2.0), 0.9, 2, 0.8},  // car, score 0.72
      {8, 40, 10, 0.0, 0.0, std::log(3.0), std::log(3.0), 0.5, 7, 0.9},  // truck at (320, 80) 24 x 24: 0.45
      {32, 12, 2, 0.5, 0.5, std::log(1.5), std::log(1.0), 0.9, 0, 0.9},  // a person: not a vehicle
      {32, 1, 1, 0.5, 0.5, 0.0, 0.0, 0.4, 2, 0.5},                       // car at 0.2 < 0.25: dropped
  };
  const auto d = decode_yolo(yolox_tensor(S, cells), lb, o, 3, 1242, 375);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].class_id, 2);
  EXPECT_EQ(d[0].frame, 3);
  EXPECT_NEAR(d[0].score, 0.72, 1e-6);
  EXPECT_NEAR(d[0].box.cx, 56 / r, 1e-3);
  EXPECT_NEAR(d[0].box.cy, 84 / r, 1e-3);
  EXPECT_NEAR(d[0].box.w, 64 / r, 1e-3);
  EXPECT_NEAR(d[0].box.h, 32 / r, 1e-3);
  EXPECT_EQ(d[1].class_id, 7);
  EXPECT_NEAR(d[1].score, 0.45, 1e-6);
  EXPECT_NEAR(d[1].box.cx, 320 / r, 1e-3);
  EXPECT_NEAR(d[1].box.cy, 80 / r, 1e-3);
  EXPECT_NEAR(d[1].box.w, 24 / r, 1e-3);
  // Motorcycles and persons on request.
  o.classes = {0, 2, 3, 5, 7};
  EXPECT_EQ(decode_yolo(yolox_tensor(S, cells), lb, o, 3, 1242, 375).size(), 3u);
  o.score_threshold = 0.5;
  EXPECT_EQ(decode_yolo(yolox_tensor(S, cells), lb, o, 3, 1242, 375).size(), 2u);  // the car and the person
}

TEST(Detector, YoloxNmsIsClassAware) {
  const int S = 416;
  const Letterbox lb = letterbox_for(416, 416, S, true);  // scale 1: input pixels are image pixels
  DetectorOptions o;
  o.input_size = S;
  // Three boxes on one car from neighbouring stride-8 cells, and a truck box on the same place.
  const double w = std::log(40.0 / 8);
  const std::vector<Cell> cells = {
      {8, 20, 20, 0.5, 0.5, w, w, 1.0, 2, 0.9},   // (164, 164) 40 x 40, 0.9: kept
      {8, 21, 20, 0.0, 0.5, w, w, 1.0, 2, 0.7},   // (168, 164): IoU 0.82 with it, suppressed
      {8, 20, 21, 0.5, 0.0, w, w, 1.0, 2, 0.6},   // (164, 168): suppressed
      {8, 21, 21, 0.0, 0.0, w, w, 1.0, 7, 0.8},   // a truck there: another class, kept
      {8, 30, 20, 0.5, 0.5, w, w, 1.0, 2, 0.5},   // (244, 164): no overlap, kept
  };
  const auto d = decode_yolo(yolox_tensor(S, cells), lb, o, 0, 416, 416);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_NEAR(d[0].score, 0.9, 1e-6);
  EXPECT_NEAR(d[0].box.cx, 164, 1e-4);  // exp(log 5) * 8: float rounding
  EXPECT_NEAR(d[0].box.cy, 164, 1e-4);
  EXPECT_NEAR(d[0].box.w, 40, 1e-4);
  EXPECT_NEAR(d[0].box.h, 40, 1e-4);
  EXPECT_EQ(d[1].class_id, 7);
  EXPECT_NEAR(d[1].box.cx, 168, 1e-4);
  EXPECT_NEAR(d[2].box.cx, 244, 1e-4);
  // A looser IoU keeps the neighbours.
  o.nms_iou = 0.9;
  EXPECT_EQ(decode_yolo(yolox_tensor(S, cells), lb, o, 0, 416, 416).size(), 5u);
}

TEST(Detector, LayoutsByShapeAndByOption) {
  // The YOLOX grid count at 416 is YOLOX only at 416; at 640 the same shape reads as YOLOv5.
  const cv::Mat t = yolox_tensor(416, {});
  EXPECT_EQ(detect_yolo_layout(t, 416, 80), YoloLayout::Yolox);
  EXPECT_EQ(detect_yolo_layout(t, 640, 80), YoloLayout::V5);
  DetectorOptions o;
  o.input_size = 640;
  o.layout = YoloLayout::Yolox;
  EXPECT_THROW(decode_yolo(t, letterbox_for(640, 640, 640, true), o, 0, 640, 640), std::invalid_argument);
  o.layout = YoloLayout::V8;
  EXPECT_THROW(decode_yolo(t, letterbox_for(640, 640, 640), o, 0, 640, 640), std::invalid_argument);
  EXPECT_EQ(parse_yolo_layout("yolox"), YoloLayout::Yolox);
  EXPECT_EQ(parse_yolo_layout("yolov8"), YoloLayout::V8);
  EXPECT_THROW(parse_yolo_layout("ssd"), InputError);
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
