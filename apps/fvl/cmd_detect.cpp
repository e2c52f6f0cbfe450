// fvl detect: a YOLO ONNX model (YOLOX-Nano by default) over frames or a video -> MOT text, the
// detections `fvl extract --detections` and `fvl predict --detections` read.
#include <algorithm>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/perception/detector.hpp"
#include "fvl/perception/frame_source.hpp"
#include "options.hpp"

namespace fvl::cli {
namespace cmd_detect {
namespace {

struct DetectArgs {
  std::string frames, video, out;
  DetectorCliOptions detector;
};

void run(const DetectArgs& a) {
  if (a.frames.empty() == a.video.empty()) throw InputError("fvl detect", "give either --frames DIR or --video FILE");
  perception::FrameSource frames = perception::FrameSource::open(a.frames.empty() ? a.video : a.frames);
  if (!a.video.empty() && !frames.is_video()) throw InputError(a.video, "--video takes a video file, not a folder");
  if (!a.frames.empty() && frames.is_video()) throw InputError(a.frames, "--frames takes a folder (--video for a file)");
  perception::Detector detector(a.detector.resolve("--model"));
  const auto& o = detector.options();
  fmt::print("{}: {} at {} x {}, score >= {}, NMS IoU {}, classes {}\n", o.model.string(),
             perception::to_string(o.layout), o.input_size, o.input_size, o.score_threshold, o.nms_iou,
             o.classes.empty() ? std::string("all") : fmt::format("{}", fmt::join(o.classes, ",")));
  Progress bar("detect", frames.size(), "frames");
  const auto detections = perception::detect_frames(detector, frames, &bar);
  bar.finish(fmt::format("{} detections", detections.size()));
  write_mot(a.out, detections);
  fmt::print("{} detections in {} frames ({:.1f} ms a frame, reading included) -> {}\n", detections.size(),
             frames.size(), 1000 * bar.elapsed_seconds() / std::max(1, frames.size()), a.out);
}

RegisterCommand reg(35, [](CLI::App& app) {
  auto a = std::make_shared<DetectArgs>();
  auto* c = app.add_subcommand(
      "detect",
      "Vehicle detection with a YOLO ONNX model (YOLOX-Nano by default) on frames or a video -> MOT text\n"
      "(frame,-1,x,y,w,h,score,class,-1; COCO classes 2 car, 5 bus, 7 truck), for fvl extract/predict --detections.");
  c->add_option("--frames", a->frames, "Folder of the video's images (frame numbers from the file names)");
  c->add_option("--video", a->video, "Video file (MP4, AVI, ...; frames numbered 1, 2, ...)");
  c->add_option("--out", a->out, "Detections file to write (MOT text)")->required();
  add_detector_options(c, a->detector, "--model", "");
  c->callback([a] { run(*a); });
});

}  // namespace
}  // namespace cmd_detect
}  // namespace fvl::cli
