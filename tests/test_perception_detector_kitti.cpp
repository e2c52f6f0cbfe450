// The shipped YOLOX-Nano on real KITTI frames (kitti-raw of the data folder, docs/DATA.md): the near cars one sees
// in chosen frames are found, and nothing is detected on the sky or on empty road. The expected
// boxes were written down by looking at the frames (with a pixel grid drawn over them), before
// running the detector: approximate, hence IoU > 0.5 rather than a tight match. Skips when the data
// folder lacks the frames.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/paths.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/perception/frame_source.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;
namespace fs = std::filesystem;

namespace {

fs::path raw_dir() { return test::data_dir() / "kitti-raw"; }

fs::path frame_file(const std::string& sequence, int frame) {
  return raw_dir() / sequence / "image_02" / fmt::format("{:06d}.jpg", frame);
}

bool have_data() {
  return fs::exists(frame_file("residential-268", 0)) &&
         fs::exists(frame_file("avenue-91", 60));
}

#define SKIP_WITHOUT_DATA()                                                                                  \
  if (!have_data())                                                                                          \
  GTEST_SKIP() << test::missing_data("kitti-raw/residential-268 and kitti-raw/avenue-91")

struct Car {
  const char* what;
  Box box;  // corners written down by eye
};

struct Region {
  const char* what;
  double x1, y1, x2, y2;  // a box lying wholly inside is on sky / road only
  bool contains(const Box& b) const { return b.x1() >= x1 && b.y1() >= y1 && b.x2() <= x2 && b.y2() <= y2; }
};

struct Frame {
  const char* sequence;
  int frame;
  std::vector<Car> cars;
  /// The horizon by eye: a vehicle stands on the road, so its box's bottom is below it; a box
  /// ending above it lies on sky, trees or facades.
  double horizon_y;
  std::vector<Region> empty;
};

const std::vector<Frame>& frames() {
  static const std::vector<Frame> f = {
      {"residential-268", 0,
       {{"black VW parked on the left", Box::from_corners(133, 198, 362, 312)},
        {"white car parked on the right", Box::from_corners(712, 190, 872, 302)}},
       185,
       {{"the empty road between the parked cars", 370, 228, 700, 375}}},
      {"residential-268", 100,
       {{"grey hatchback on the left", Box::from_corners(288, 184, 432, 272)},
        {"orange car parked on the right", Box::from_corners(700, 188, 868, 300)}},
       185,
       {{"the empty road ahead", 440, 232, 690, 375}}},
      {"avenue-91", 60,
       {{"silver car on the left", Box::from_corners(314, 180, 398, 218)}},
       185,
       {{"the empty road ahead", 400, 212, 1000, 375}, {"the sky", 380, 0, 720, 95}}},
  };
  return f;
}

std::string describe(const std::vector<Detection>& d) {
  std::string s;
  for (const auto& x : d)
    s += fmt::format("  class {} score {:.2f} ({:.0f}, {:.0f})-({:.0f}, {:.0f})\n", x.class_id, x.score, x.box.x1(),
                     x.box.y1(), x.box.x2(), x.box.y2());
  return s;
}

}  // namespace

TEST(DetectorKitti, DefaultModelIsYoloxAt416) {
  SKIP_WITHOUT_DATA();
  DetectorOptions o;
  o.model = resolve_detector_model({});
  const Detector d(o);
  EXPECT_EQ(d.options().layout, YoloLayout::Yolox);
  EXPECT_EQ(d.options().input_size, 416);
}

TEST(DetectorKitti, FindsTheNearCars) {
  SKIP_WITHOUT_DATA();
  DetectorOptions o;
  o.model = default_detector_model();
  Detector detector(o);
  for (const Frame& f : frames()) {
    const cv::Mat img = cv::imread(frame_file(f.sequence, f.frame).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty());
    const auto d = detector.detect(img, f.frame);
    for (const Car& car : f.cars) {
      double best = 0;
      for (const Detection& x : d) best = std::max(best, iou(x.box, car.box));
      EXPECT_GT(best, 0.5) << f.sequence << " frame " << f.frame << ": " << car.what << "; detections:\n"
                           << describe(d);
    }
    for (const Detection& x : d) {
      EXPECT_TRUE(x.class_id == 2 || x.class_id == 5 || x.class_id == 7) << x.class_id;
      EXPECT_GT(x.box.y2(), f.horizon_y - 15)
          << f.sequence << " frame " << f.frame << ": a detection wholly above the horizon\n" << describe({x});
      for (const Region& r : f.empty)
        EXPECT_FALSE(r.contains(x.box)) << f.sequence << " frame " << f.frame << ": a detection on " << r.what
                                        << "\n" << describe({x});
    }
  }
}

TEST(DetectorKitti, DetectCommandOnFramesAndVideo) {
  SKIP_WITHOUT_DATA();
  test::TempDir dir;
  // Five frames as a folder (KITTI's 0-based numbers) and as an MP4 (1-based).
  fs::create_directories(dir / "frames");
  cv::VideoWriter w;
  for (int i = 0; i < 5; ++i) {
    fs::copy_file(frame_file("residential-268", i), dir / "frames" / fmt::format("{:06d}.jpg", i));
    const cv::Mat img = cv::imread(frame_file("residential-268", i).string());
    if (i == 0)
      for (const char* c : {"avc1", "mp4v"})
        if (w.open((dir / "drive.mp4").string(), cv::VideoWriter::fourcc(c[0], c[1], c[2], c[3]), 10, img.size()))
          break;
    if (w.isOpened()) w.write(img);
  }
  w.release();
  const auto r = test::run_cli(fmt::format("--quiet detect --frames {} --out {}", (dir / "frames").string(),
                                           (dir / "det.txt").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("yolox at 416 x 416"), std::string::npos) << r.output;
  const auto d = read_detections(dir / "det.txt");
  ASSERT_FALSE(d.empty());
  int first = 99, last = -1;
  for (const auto& x : d) first = std::min(first, x.frame), last = std::max(last, x.frame);
  EXPECT_EQ(first, 0);
  EXPECT_EQ(last, 4);
  // A higher score threshold keeps fewer.
  const auto strict = test::run_cli(fmt::format("--quiet detect --frames {} --score 0.7 --out {}",
                                                (dir / "frames").string(), (dir / "strict.txt").string()));
  ASSERT_EQ(strict.exit_code, 0) << strict.output;
  EXPECT_LT(read_detections(dir / "strict.txt").size(), d.size());
  const auto bad = test::run_cli(fmt::format("detect --frames {} --model {} --out {}", (dir / "frames").string(),
                                             (dir / "none.onnx").string(), (dir / "x.txt").string()));
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("none.onnx"), std::string::npos) << bad.output;

  if (!fs::exists(dir / "drive.mp4")) GTEST_SKIP() << "this OpenCV build writes no MP4";
  const auto v = test::run_cli(fmt::format("--quiet detect --video {} --out {}", (dir / "drive.mp4").string(),
                                           (dir / "video.txt").string()));
  ASSERT_EQ(v.exit_code, 0) << v.output;
  const auto dv = read_detections(dir / "video.txt");
  ASSERT_FALSE(dv.empty());
  first = 99, last = -1;
  for (const auto& x : dv) first = std::min(first, x.frame), last = std::max(last, x.frame);
  EXPECT_EQ(first, 1);
  EXPECT_EQ(last, 5);
  // The same cars from the compressed frames: the near white car of frame 0 (1 in the video).
  double best = 0;
  for (const auto& x : dv)
    if (x.frame == 1) best = std::max(best, iou(x.box, Box::from_corners(712, 190, 872, 302)));
  EXPECT_GT(best, 0.5) << describe(dv);
}

TEST(DetectorKitti, ExtractWithTheDetector) {
  SKIP_WITHOUT_DATA();
  test::TempDir dir;
  fs::create_directories(dir / "residential" / "image_02");
  for (int i = 0; i < 8; ++i)
    fs::copy_file(frame_file("residential-268", i), dir / "residential" / "image_02" / fmt::format("{:06d}.jpg", i));
  // No --detections: the default detector runs.
  const auto r = test::run_cli(fmt::format("--quiet extract --frames {} --camera {} --out {}",
                                           (dir / "residential" / "image_02").string(),
                                           (raw_dir() / "residential-268" / "calib.txt").string(),
                                           (dir / "store").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("detections ("), std::string::npos) << r.output;
  const TrackSet store = read_track_store(dir / "store");
  ASSERT_EQ(store.videos.size(), 1u);
  EXPECT_EQ(store.videos[0].name, "residential");
  EXPECT_EQ(store.videos[0].width, 1242);
  // The two parked cars near the camera are tracked over the 8 frames.
  int long_tracks = 0;
  for (const Track& t : store.tracks) long_tracks += t.frames.size() >= 6;
  EXPECT_GE(long_tracks, 2) << r.output;
}
