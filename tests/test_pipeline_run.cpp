// The live pipeline: frame sources (a folder, a video file, a camera device, a stream URL, a
// realtime replay that drops what is not taken in time), the concurrent stages against the
// sequential run, `fvl run`'s JSON Lines, and the faults a car meets (a source that cannot be
// opened, a stream that stops, Ctrl-C): each ends cleanly with every output whole.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <fstream>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/data/store.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/pipeline/extract.hpp"
#include "fvl/pipeline/perception.hpp"
#include "fvl/pipeline/source.hpp"
#include "support/sim_video.hpp"
#include "support/test_support.hpp"
#include "support/texture_frames.hpp"

using namespace fvl;
using namespace fvl::pipeline;
namespace fs = std::filesystem;
using fvl::test::input_error;

namespace {

constexpr int kRunW = 320, kRunH = 192;

// The sliding texture with its box moving 2 px a frame, and the box's detections (MOT, 1-based
// frames, no ids).
cv::Mat frame_image(int i) { return test::sliding_texture_frame(i, {kRunW, kRunH}, 200, 20, 2); }

struct Clip {
  fs::path frames, detections;
  int n = 0;
};

Clip write_clip(const fs::path& dir, int n) {
  Clip c{dir / "frames", dir / "detections.txt", n};
  fs::create_directories(c.frames);
  std::string mot;
  for (int i = 0; i < n; ++i) {
    cv::imwrite((c.frames / fmt::format("{:06d}.png", i + 1)).string(), frame_image(i));
    mot += fmt::format("{},-1,{},90,60,40,0.9,2,-1\n", i + 1, 20 + 2 * i);
  }
  test::write_text(c.detections, mot);
  return c;
}

// Motion JPEG in AVI: every OpenCV build writes it, and a cut file still decodes up to the cut.
fs::path write_avi(const fs::path& file, int n, double fps) {
  cv::VideoWriter w(file.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, {kRunW, kRunH});
  EXPECT_TRUE(w.isOpened());
  for (int i = 0; i < n; ++i) w.write(frame_image(i));
  w.release();
  return file;
}

std::vector<nlohmann::json> json_lines(const fs::path& file) {
  std::vector<nlohmann::json> out;
  std::istringstream in(read_file(file));
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));  // throws if cut
  return out;
}

}  // namespace

TEST(Source, KindsAreToldApartByTheirSpelling) {
  test::TempDir tmp("fvl-source");
  test::write_text(tmp / "drive.mp4", "x");
  EXPECT_EQ(classify_source("rtsp://10.0.0.2:554/front"), SourceKind::Stream);
  EXPECT_EQ(classify_source("http://127.0.0.1:8000/a.mp4"), SourceKind::Stream);
  EXPECT_EQ(classify_source("/dev/video0"), SourceKind::Device);
  EXPECT_EQ(classify_source("2"), SourceKind::Device);
  EXPECT_EQ(classify_source((tmp / "drive.mp4").string()), SourceKind::File);
  EXPECT_EQ(classify_source((tmp / "frames").string()), SourceKind::Folder);
}

TEST(Source, FolderAndVideoFileDeliverEveryFrameInOrder) {
  test::TempDir tmp("fvl-source");
  const Clip c = write_clip(tmp / "clip", 12);
  const fs::path avi = write_avi(tmp / "clip.avi", 12, 25);
  for (const fs::path& spec : {c.frames, avi}) {
    SourceOptions o;
    o.spec = spec.string();
    auto s = FrameStream::open(o);
    EXPECT_FALSE(s->live());
    EXPECT_EQ(s->width(), kRunW);
    EXPECT_EQ(s->height(), kRunH);
    int n = 0;
    while (auto f = s->next()) {
      EXPECT_EQ(f->index, n);
      EXPECT_EQ(f->number, n + 1);
      EXPECT_EQ(f->bgr.type(), CV_8UC3);
      EXPECT_EQ(f->gray.type(), CV_8UC1);
      ++n;
    }
    EXPECT_EQ(n, 12) << spec;
    EXPECT_EQ(s->dropped(), 0);
    EXPECT_EQ(s->ended_early(), "") << spec;
  }
  SourceOptions o;
  o.spec = avi.string();
  EXPECT_DOUBLE_EQ(FrameStream::open(o)->fps(), 25);
}

TEST(Source, ADeviceOrStreamThatCannotBeOpenedIsNamed) {
  SourceOptions o;
  o.spec = "/dev/video97";
  EXPECT_NE(input_error([&] { FrameStream::open(o); }).find("/dev/video97: no such camera device"), std::string::npos);
  o.spec = "97";
  EXPECT_NE(input_error([&] { FrameStream::open(o); }).find("97: no such camera device"), std::string::npos);
  o.spec = "rtsp://127.0.0.1:9/front";  // nothing listens on the discard port
  o.timeout_seconds = 2;
  EXPECT_NE(input_error([&] { FrameStream::open(o); }).find("rtsp://127.0.0.1:9/front: cannot open the network stream"),
            std::string::npos);
  o.spec = "/no/such/folder";
  EXPECT_NE(input_error([&] { FrameStream::open(o); }).find("/no/such/folder: no such folder"), std::string::npos);
}

TEST(Source, ARealtimeReplayDropsWhatIsNotTakenInTime) {
  // 40 frames at 200 frames/s taken by a consumer that needs 20 ms a frame: it sees the latest
  // frame each time, the others are dropped and counted, never queued.
  test::TempDir tmp("fvl-source");
  const Clip c = write_clip(tmp / "clip", 40);
  SourceOptions o;
  o.spec = c.frames.string();
  o.realtime = true;
  o.fps = 200;
  auto s = FrameStream::open(o);
  EXPECT_TRUE(s->live());
  int taken = 0, last = 0;
  auto previous = std::chrono::steady_clock::time_point{};
  while (auto f = s->next()) {
    EXPECT_GT(f->number, last);
    EXPECT_GE(f->arrival, previous);
    last = f->number, previous = f->arrival, ++taken;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(taken + s->dropped(), 40);
  EXPECT_GT(s->dropped(), 10);
  EXPECT_EQ(last, 40) << "the last frame is delivered";
}

TEST(Source, AVideoCutMidStreamEndsTheStreamCleanly) {
  test::TempDir tmp("fvl-source");
  const fs::path avi = write_avi(tmp / "clip.avi", 30, 10);
  const auto size = fs::file_size(avi);
  fs::resize_file(avi, size * 6 / 10);
  SourceOptions o;
  o.spec = avi.string();
  auto s = FrameStream::open(o);
  int n = 0;
  while (auto f = s->next()) {
    EXPECT_EQ(f->bgr.cols, kRunW);
    ++n;
  }
  EXPECT_GT(n, 5);
  EXPECT_LT(n, 30);
}

TEST(Pipeline, TheConcurrentStagesGiveTheSequentialResultBitForBit) {
  // A rendered drive (noisy detections, the camera) with visual odometry: every frame's tracks,
  // filled gaps, O_t and pose, and the store the run ends with, are the same on the threads.
  test::TempDir tmp("fvl-pipeline");
  const VideoFolder folder{test::render_small_video(tmp.path(), 5)};
  perception::VideoInput in{"video", folder.frames(), folder.detections(), std::nullopt, folder.camera(), std::nullopt};
  PerceptionOptions o;
  o.extract.ego = perception::EgoSource::Vo;
  auto run_all = [&](bool concurrent) {
    o.concurrent = concurrent;
    LivePerception live(in, o);
    std::vector<Perceived> frames;
    while (auto p = live.next()) frames.push_back(std::move(*p));
    return std::make_pair(std::move(frames), live.finish());
  };
  const auto [a, xa] = run_all(false);
  const auto [b, xb] = run_all(true);
  ASSERT_EQ(a.size(), b.size());
  int boxes = 0, filled = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].frame.number, b[i].frame.number);
    ASSERT_EQ(a[i].tracks.size(), b[i].tracks.size()) << "frame " << a[i].frame.number;
    for (std::size_t k = 0; k < a[i].tracks.size(); ++k) {
      EXPECT_EQ(a[i].tracks[k].id, b[i].tracks[k].id);
      EXPECT_EQ(a[i].tracks[k].box, b[i].tracks[k].box);
      EXPECT_EQ(a[i].tracks[k].filled, b[i].tracks[k].filled);
      EXPECT_TRUE(a[i].tracks[k].flow == b[i].tracks[k].flow);
      filled += static_cast<int>(a[i].tracks[k].filled.size());
      ++boxes;
    }
    ASSERT_TRUE(a[i].pose && b[i].pose);
    EXPECT_EQ(a[i].pose->x, b[i].pose->x);
    EXPECT_EQ(a[i].pose->yaw, b[i].pose->yaw);
  }
  EXPECT_GT(boxes, 50);
  EXPECT_GT(filled, 0) << "the drive must have filled gaps";
  ASSERT_EQ(xa.tracks.size(), xb.tracks.size());
  for (std::size_t k = 0; k < xa.tracks.size(); ++k) {
    EXPECT_EQ(xa.tracks[k].frames, xb.tracks[k].frames);
    EXPECT_EQ(xa.tracks[k].boxes, xb.tracks[k].boxes);
    EXPECT_EQ(xa.tracks[k].interpolated, xb.tracks[k].interpolated);
    EXPECT_EQ(xa.tracks[k].flow, xb.tracks[k].flow);
    ASSERT_EQ(xa.tracks[k].ego.size(), xb.tracks[k].ego.size());
  }
}

TEST(Run, JsonLinesOneObjectPerFrameAsSoonAsItIsDone) {
  test::TempDir tmp("fvl-run");
  const Clip c = write_clip(tmp / "clip", 24);
  const double started =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  const auto r = test::run_cli(fmt::format("run --source {} --detections {} --min-hits 1 --model linear --jsonl {}",
                                           c.frames.string(), c.detections.string(), (tmp / "out.jsonl").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("24 frames in"), std::string::npos) << r.output;
  const auto lines = json_lines(tmp / "out.jsonl");
  ASSERT_EQ(lines.size(), 24u);
  int predicted = 0;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const auto& j = lines[i];
    EXPECT_EQ(j.at("frame").get<int>(), static_cast<int>(i) + 1);
    EXPECT_NEAR(j.at("time").get<double>(), (i + 1) / 10.0, 1e-9);
    EXPECT_GE(j.at("latency_ms").get<double>(), 0);
    // The wall-clock arrival: during the run, in the frames' order.
    EXPECT_GE(j.at("arrival").get<double>(), started - 0.01);
    EXPECT_LT(j.at("arrival").get<double>(), started + 600);
    if (i > 0) {
      EXPECT_GE(j.at("arrival").get<double>(), lines[i - 1].at("arrival").get<double>() - 0.002);
    }
    ASSERT_EQ(j.at("tracks").size(), 1u) << "frame " << i + 1;
    const auto& t = j.at("tracks")[0];
    EXPECT_EQ(t.at("box").size(), 4u);
    if (t.at("predictions").contains("Linear")) {
      const auto& p = t.at("predictions").at("Linear");
      EXPECT_EQ(p.at("boxes").size(), 10u);
      EXPECT_GE(p.at("observed").get<int>(), 10);
      // The box moves 2 px a frame: Linear's next box is 2 px on.
      EXPECT_NEAR(p.at("boxes")[0][0].get<double>() - t.at("box")[0].get<double>(), 2.0, 0.2);
      ++predicted;
    }
  }
  EXPECT_EQ(predicted, 24 - 9);
  // To standard output by default, with the log on standard error.
  const auto out = test::run_shell(fmt::format("'{}' --quiet run --source {} --detections {} --model linear 2>/dev/null",
                                               test::cli_path().string(), c.frames.string(), c.detections.string()));
  ASSERT_EQ(out.exit_code, 0);
  EXPECT_EQ(std::count(out.output.begin(), out.output.end(), '\n'), 24);
}

TEST(Run, ARealtimeReplayReportsTheFramesItDropped) {
  // 60 frames "delivered" at 200 frames/s: more than the pipeline takes, so frames are dropped,
  // each counted once (in the summary and in the JSON Lines), and the latency stays bounded. SORT
  // coasts over up to 3 dropped frames and the gap is filled: RNN-ED-XO reads O_t of every filled
  // box too, from the flow of the frame that ends the gap.
  test::TempDir tmp("fvl-run");
  const Clip c = write_clip(tmp / "clip", 60);
  const auto r = test::run_cli(fmt::format("run --source {} --detections {} --realtime --fps 200 --max-age 3 --model {} "
                                           "--model linear --jsonl {}",
                                           c.frames.string(), c.detections.string(),
                                           (models_dir() / "kitti" / "rnn-ed-xo.pt").string(),
                                           (tmp / "out.jsonl").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto lines = json_lines(tmp / "out.jsonl");
  int dropped = 0;
  for (const auto& j : lines) dropped += j.at("dropped").get<int>();
  EXPECT_GT(dropped, 0) << r.output;
  EXPECT_EQ(static_cast<int>(lines.size()) + dropped, 60) << r.output;
  EXPECT_NE(r.output.find(fmt::format("; {} dropped", dropped)), std::string::npos) << r.output;
}

TEST(Run, ACutVideoEndsTheRunWithEveryOutputWhole) {
  test::TempDir tmp("fvl-run");
  const fs::path avi = write_avi(tmp / "clip.avi", 40, 10);
  fs::resize_file(avi, fs::file_size(avi) / 2);
  int left = 0;
  {
    cv::VideoCapture v(avi.string());
    for (cv::Mat f; v.read(f);) ++left;
  }
  ASSERT_GT(left, 5);
  ASSERT_LT(left, 40);
  std::string mot;  // the detections of the frames that are left
  for (int i = 0; i < left; ++i) mot += fmt::format("{},-1,{},90,60,40,0.9,2,-1\n", i + 1, 20 + 2 * i);
  test::write_text(tmp / "detections.txt", mot);
  const auto r = test::run_cli(fmt::format("run --source {} --detections {} --model linear --jsonl {} --mp4 {}",
                                           avi.string(), (tmp / "detections.txt").string(),
                                           (tmp / "out.jsonl").string(), (tmp / "out.avi").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("the frames ended early"), std::string::npos) << r.output;
  const auto lines = json_lines(tmp / "out.jsonl");
  EXPECT_EQ(static_cast<int>(lines.size()), left);
  cv::VideoCapture v((tmp / "out.avi").string());
  ASSERT_TRUE(v.isOpened()) << r.output;
  int frames = 0;
  for (cv::Mat f; v.read(f);) ++frames;
  EXPECT_EQ(frames, static_cast<int>(lines.size()));
}

TEST(Run, CtrlCClosesEveryOutput) {
  test::TempDir tmp("fvl-run");
  const Clip c = write_clip(tmp / "clip", 200);
  test::CliProcess p({"run", "--source", c.frames.string(), "--detections", c.detections.string(), "--realtime",
                      "--model", "linear", "--jsonl", (tmp / "out.jsonl").string(), "--mp4",
                      (tmp / "out.avi").string(), "--store", (tmp / "store").string()},
                     tmp / "log.txt");
  ASSERT_TRUE(test::wait_until(p, [&] {
    std::ifstream in(tmp / "out.jsonl");
    return std::count(std::istreambuf_iterator<char>(in), {}, '\n') >= 5;
  }));
  p.signal(SIGINT);
  EXPECT_EQ(p.wait(60), 130) << p.output();
  EXPECT_NE(p.output().find("outputs are closed and whole"), std::string::npos) << p.output();
  const auto lines = json_lines(tmp / "out.jsonl");
  EXPECT_GE(lines.size(), 5u);
  EXPECT_LT(lines.size(), 200u);
  cv::VideoCapture v((tmp / "out.avi").string());
  ASSERT_TRUE(v.isOpened()) << p.output();
  int frames = 0;
  for (cv::Mat f; v.read(f);) ++frames;
  EXPECT_EQ(frames, static_cast<int>(lines.size()));
  // The tracks seen until the stop are stored: the box's one track, up to the last frame done.
  const TrackSet stored = read_track_store(tmp / "store");
  ASSERT_EQ(stored.tracks.size(), 1u) << p.output();
  EXPECT_GE(stored.tracks[0].frames.size(), 5u);
  EXPECT_LE(stored.tracks[0].frames.back(), lines.back().at("frame").get<int>());
}

TEST(Run, ABadDeviceOrUrlIsOneLineAndStatus2) {
  auto r = test::run_cli("run --source /dev/video97 --model linear");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("/dev/video97: no such camera device"), std::string::npos) << r.output;
  r = test::run_cli("run --source rtsp://127.0.0.1:9/front --timeout 2 --model linear");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("rtsp://127.0.0.1:9/front: cannot open the network stream"), std::string::npos) << r.output;
  r = test::run_cli("run --source /dev/video97 --model linear --show");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

TEST(Run, AStreamUrlServedOverHttp) {
  // A network stream, as a camera on the car's network would serve it: here a video file over
  // HTTP from Python's server on the loopback, through FFmpeg.
  const fs::path detector = default_detector_model();
  if (!fs::exists(detector)) GTEST_SKIP() << "needs the detector " << detector.string();
  test::TempDir tmp("fvl-run-url");
  write_avi(tmp / "clip.avi", 20, 10);
  test::CliProcess::Options server_options;
  server_options.program = "/bin/sh";
  test::CliProcess server({"-c", fmt::format("cd '{}' && exec python3 -u -m http.server 0 --bind 127.0.0.1",
                                             tmp.path().string())},
                          tmp / "server.txt", server_options);
  int port = 0;
  test::wait_until(server, [&] {
    const std::string log = server.output();
    const auto at = log.find("port ");
    if (at == std::string::npos) return false;
    port = std::atoi(log.c_str() + at + 5);
    return port > 0;
  }, 30);
  ASSERT_GT(port, 0) << server.output();
  const auto r = test::run_cli(fmt::format("run --source http://127.0.0.1:{}/clip.avi --detector {} --model linear "
                                           "--jsonl {}",
                                           port, detector.string(), (tmp / "out.jsonl").string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // A stream is live: the server sends faster than the pipeline takes, so some frames may be
  // dropped, each one counted in the next line and in the summary.
  const auto lines = json_lines(tmp / "out.jsonl");
  int dropped = 0;
  for (const auto& j : lines) dropped += j.at("dropped").get<int>();
  EXPECT_GE(lines.size(), 1u) << r.output;
  EXPECT_EQ(static_cast<int>(lines.size()) + dropped, 20) << r.output;
  EXPECT_NE(r.output.find(fmt::format("{} frames in", lines.size())), std::string::npos) << r.output;
}
