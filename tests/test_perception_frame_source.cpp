// Frame sources: a folder of images and a video file behind one interface; an MP4 written here
// with cv::VideoWriter reads back with its frame count, size and rate, and `fvl extract` gives the
// same frames and tracks from it as from the PNG folder it was made of.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/data/store.hpp"
#include "fvl/models/baselines.hpp"
#include "fvl/perception/extract.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/predict.hpp"
#include "fvl/perception/frame_source.hpp"
#include "support/test_support.hpp"
#include "support/texture_frames.hpp"

using namespace fvl;
using namespace fvl::perception;
namespace fs = std::filesystem;

namespace {

const perception::ExtractOptions kDefaultPerception;

constexpr int kW = 320, kH = 192, kFrames = 16;

// The sliding texture with its "car" box moving right 4 px a frame; its detections in MOT text
// (1-based frames).
cv::Mat frame_image(int i) { return test::sliding_texture_frame(i, {kW, kH}, 32, 40, 4); }

void write_pngs(const fs::path& dir) {
  fs::create_directories(dir);
  for (int i = 0; i < kFrames; ++i) cv::imwrite((dir / fmt::format("{:06d}.png", i + 1)).string(), frame_image(i));
}

std::string detections_text() {
  std::string mot;
  for (int i = 0; i < kFrames; ++i) mot += fmt::format("{},-1,{},90,60,40,0.9,2,-1\n", i + 1, 40 + 4 * i);
  return mot;
}

// Writes an MP4 of the frames with the first codec this OpenCV build has; the codec, or "" if none.
std::string write_mp4(const fs::path& file, double fps) {
  for (const char* c : {"avc1", "mp4v"}) {
    cv::VideoWriter w(file.string(), cv::VideoWriter::fourcc(c[0], c[1], c[2], c[3]), fps, {kW, kH});
    if (!w.isOpened()) continue;
    for (int i = 0; i < kFrames; ++i) w.write(frame_image(i));
    w.release();
    if (fs::exists(file) && fs::file_size(file) > 0) return c;
  }
  return "";
}

double mean_abs_diff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  const cv::Scalar m = cv::mean(d);
  return (m[0] + m[1] + m[2]) / 3;
}

}  // namespace

TEST(FrameSource, FolderByNumbers) {
  test::TempDir dir;
  write_pngs(dir / "frames");
  FrameSource s = FrameSource::open(dir / "frames");
  EXPECT_FALSE(s.is_video());
  ASSERT_EQ(s.size(), kFrames);
  EXPECT_EQ(s.numbers().front(), 1);
  EXPECT_EQ(s.numbers().back(), kFrames);
  EXPECT_EQ(s.width(), kW);
  EXPECT_EQ(s.height(), kH);
  EXPECT_FALSE(s.fps());
  EXPECT_EQ(s.index_of(3), 2);
  EXPECT_EQ(s.index_of(99), -1);
  EXPECT_EQ(s.stem(2), "000003");
  EXPECT_EQ(mean_abs_diff(s.read(4), frame_image(4)), 0);  // PNG is lossless
  EXPECT_EQ(s.read_number(5, true).type(), CV_8UC1);
  EXPECT_THROW(s.read_number(99), InputError);
  // A frame of another size names its file.
  cv::imwrite((dir / "frames" / fmt::format("{:06d}.png", kFrames + 1)).string(), cv::Mat(10, 10, CV_8UC3, cv::Scalar(0)));
  FrameSource t = FrameSource::open(dir / "frames");
  try {
    t.read(kFrames);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(fmt::format("{:06d}.png", kFrames + 1)), std::string::npos) << e.what();
  }
}

TEST(FrameSource, Errors) {
  test::TempDir dir;
  EXPECT_THROW(FrameSource::open(dir / "nowhere"), InputError);
  test::write_text(dir / "notes.mp4", "not a video");
  try {
    FrameSource::open(dir / "notes.mp4");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("notes.mp4"), std::string::npos) << e.what();
  }
}

TEST(FrameSource, Mp4ReadsBackAsTheFolder) {
  test::TempDir dir;
  const std::string codec = write_mp4(dir / "drive.mp4", 12.5);
  if (codec.empty()) GTEST_SKIP() << "this OpenCV build writes no MP4 (neither avc1 nor mp4v)";
  FrameSource v = FrameSource::open(dir / "drive.mp4");
  EXPECT_TRUE(v.is_video());
  ASSERT_EQ(v.size(), kFrames) << codec;
  EXPECT_EQ(v.numbers().front(), 1);
  EXPECT_EQ(v.numbers().back(), kFrames);
  EXPECT_EQ(v.width(), kW);
  EXPECT_EQ(v.height(), kH);
  ASSERT_TRUE(v.fps());
  EXPECT_NEAR(*v.fps(), 12.5, 0.01);
  EXPECT_EQ(v.stem(0), "000001");
  EXPECT_NE(v.describe(3).find("drive.mp4 frame 4"), std::string::npos);
  // Lossy, but each frame is near the one written there ...
  std::vector<cv::Mat> forward;
  for (int i = 0; i < kFrames; ++i) {
    forward.push_back(v.read(i));
    EXPECT_LT(mean_abs_diff(forward.back(), frame_image(i)), 4.0) << "frame " << i << " " << codec;
  }
  // ... and nearer to it than to its neighbours: no frame is shifted or repeated.
  for (int i = 1; i + 1 < kFrames; ++i) {
    const double own = mean_abs_diff(forward[i], frame_image(i));
    EXPECT_LT(own, mean_abs_diff(forward[i], frame_image(i - 1))) << "frame " << i << " " << codec;
    EXPECT_LT(own, mean_abs_diff(forward[i], frame_image(i + 1))) << "frame " << i << " " << codec;
  }
  // Going back re-opens the file: the same pixels.
  EXPECT_EQ(mean_abs_diff(v.read(2), forward[2]), 0);
  EXPECT_EQ(mean_abs_diff(v.read(2), forward[2]), 0);  // the cached frame
  EXPECT_EQ(v.read(7, true).type(), CV_8UC1);
  EXPECT_THROW(v.read(kFrames), InputError);
}

TEST(FrameSource, ExtractFromMp4AsFromFrames) {
  test::TempDir dir;
  write_pngs(dir / "frames");
  test::write_text(dir / "detections.txt", detections_text());
  const std::string codec = write_mp4(dir / "drive.mp4", 10);
  if (codec.empty()) GTEST_SKIP() << "this OpenCV build writes no MP4 (neither avc1 nor mp4v)";
  ExtractOptions o;
  o.sort.min_hits = 1;
  o.ego = perception::EgoSource::None;
  VideoInput folder, video;
  folder.name = video.name = "drive";
  folder.frames = dir / "frames";
  video.frames = dir / "drive.mp4";
  folder.detections = video.detections = dir / "detections.txt";
  const pipeline::ExtractedVideo a = pipeline::extract_video(folder, o);
  const pipeline::ExtractedVideo b = pipeline::extract_video(video, o);
  EXPECT_EQ(b.info.width, kW);
  EXPECT_EQ(b.info.height, kH);
  EXPECT_DOUBLE_EQ(b.info.fps, 10);
  ASSERT_EQ(a.tracks.size(), 1u);
  ASSERT_EQ(b.tracks.size(), a.tracks.size());
  EXPECT_EQ(b.tracks[0].frames, a.tracks[0].frames);
  EXPECT_EQ(a.tracks[0].frames.size(), std::size_t(kFrames));
  ASSERT_EQ(b.tracks[0].flow.size(), a.tracks[0].flow.size());
  // The flow of the decoded frames is near that of the lossless ones: the box moves 4 px a frame.
  const FlowFeature& fa = a.tracks[0].flow[6];
  const FlowFeature& fb = b.tracks[0].flow[6];
  double err = 0;
  for (std::size_t k = 0; k < fa.size(); ++k) err += std::abs(fa[k] - fb[k]) / fa.size();
  EXPECT_LT(err, 1.0) << codec;
  // The frame rate from the command line wins over the file's.
  video.fps = 5;
  EXPECT_DOUBLE_EQ(pipeline::extract_video(video, o).info.fps, 5);

  // The CLI: --video, and --frames given a file is an error naming it.
  const auto r = test::run_cli(fmt::format("extract --video {} --detections {} --ego none --min-hits 1 --out {}",
                                           (dir / "drive.mp4").string(), (dir / "detections.txt").string(),
                                           (dir / "store").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const TrackSet store = read_track_store(dir / "store");
  ASSERT_EQ(store.videos.size(), 1u);
  EXPECT_EQ(store.videos[0].name, "drive");
  EXPECT_EQ(store.tracks.size(), 1u);
  const auto bad = test::run_cli(fmt::format("extract --frames {} --detections {} --out {}",
                                             (dir / "drive.mp4").string(), (dir / "detections.txt").string(),
                                             (dir / "store2").string()));
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("drive.mp4: --frames takes a folder"), std::string::npos) << bad.output;
}

TEST(FrameSource, PredictFromMp4AsFromFrames) {
  test::TempDir dir;
  write_pngs(dir / "frames");
  test::write_text(dir / "detections.txt", detections_text());
  const std::string codec = write_mp4(dir / "drive.mp4", 10);
  if (codec.empty()) GTEST_SKIP() << "this OpenCV build writes no MP4 (neither avc1 nor mp4v)";
  const pipeline::PredictOptions models{{std::make_shared<LinearBaseline>()}};
  pipeline::DriveFiles files;
  files.detections = dir / "detections.txt";
  pipeline::PictureOptions po;
  po.video = false;
  files.frames = dir / "frames";
  po.out = dir / "from_frames";
  const auto a = pipeline::predict_drive(files, models, po, kDefaultPerception).pictures;
  files.frames = dir / "drive.mp4";
  po.out = dir / "from_video";
  const auto b = pipeline::predict_drive(files, models, po, kDefaultPerception).pictures;
  EXPECT_GT(a.frames, 0);
  EXPECT_EQ(b.frames, a.frames);
  EXPECT_GT(a.predictions, 0);
  EXPECT_EQ(b.predictions, a.predictions);
  ASSERT_EQ(b.pngs.size(), a.pngs.size());
  const cv::Mat pa = cv::imread(a.pngs.back().string()), pb = cv::imread(b.pngs.back().string());
  EXPECT_EQ(pb.size(), pa.size());
  // The same drawing over the decoded frame: within the codec's noise (measured 4.2 grey levels).
  EXPECT_LT(mean_abs_diff(pa, pb), 6.0);

  const auto r = test::run_cli(fmt::format("--quiet predict --video {} --detections {} --model linear --no-video --out {}",
                                           (dir / "drive.mp4").string(), (dir / "detections.txt").string(),
                                           (dir / "cli").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(fmt::format("drew {} frames", a.frames)), std::string::npos) << r.output;
}
