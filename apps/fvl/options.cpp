#include "options.hpp"
#include "wording.hpp"

#include <cstdio>

#include "fvl/kernels/gemm.hpp"
#include "fvl/models/precision.hpp"

namespace fvl::cli {

void add_precision_option(CLI::App* cmd, std::string& precision) {
  cmd->add_option("--precision", precision,
                  "Matrix products of the learned models: fp32, or bf16 (bf16 operands, fp32 accumulation; weights, "
                  "checkpoints and gate nonlinearities stay fp32; runs as fp32 on a CPU without AVX512-BF16)")
      ->capture_default_str();
}

kernels::Precision precision_option(const std::string& precision) {
  const kernels::Precision p = parse_precision(precision, "--precision");
  if (p == kernels::Precision::Bf16 && kernels::effective(p) != p) {
    static bool said = false;
    if (!said) std::fprintf(stderr, "note: --precision %s\n", precision_summary(p).c_str());
    said = true;
  }
  return p;
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::string item;
  auto flush = [&] {
    const auto b = item.find_first_not_of(" \t"), e = item.find_last_not_of(" \t");
    if (b != std::string::npos) out.push_back(item.substr(b, e - b + 1));
    item.clear();
  };
  for (char c : s) {
    if (c == ',') flush();
    else item += c;
  }
  flush();
  return out;
}

DatasetOptions DataOptions::dataset() const {
  DatasetOptions d;
  d.kitti.filter.classes.clear();
  for (const auto& c : split_list(classes)) d.kitti.filter.classes.insert(c);
  d.kitti.filter.max_truncation = max_truncation;
  d.kitti.filter.max_occlusion = max_occlusion;
  d.kitti.sequences = split_list(sequences);
  for (const auto& t : tracks) d.kitti.tracks.push_back(t);
  d.kitti.oxts = oxts;
  return d;
}

TrackSet load_data(const DataOptions& o, DatasetOptions options) {
  kitti::LoadSummary summary;
  TrackSet set = load_dataset(o.path, options, &summary);
  std::fputs(cli_wording(summary.text()).c_str(), stdout);
  std::fflush(stdout);  // before the progress bars of what follows, on stderr
  return set;
}

void add_data_options(CLI::App* cmd, DataOptions& o) {
  cmd->add_option("--data", o.path, "A track store folder (store.json) or a KITTI tracking folder (label_02/)")->required();
  cmd->add_option("--classes", o.classes, "KITTI: object classes to keep, comma separated")->capture_default_str();
  cmd->add_option("--max-truncation", o.max_truncation, "KITTI: drop labels truncated more than this (0 not, 1 partly, 2 heavily truncated)")
      ->check(CLI::Range(0.0, 2.0))->capture_default_str();
  cmd->add_option("--max-occlusion", o.max_occlusion, "KITTI: drop labels occluded more than this (0 visible .. 3 unknown)")
      ->check(CLI::Range(0, 3))->capture_default_str();
  cmd->add_option("--sequences", o.sequences, "KITTI: sequences to read, comma separated (default: every <sequence>.txt of label_02/ or --tracks)");
  cmd->add_option("--tracks", o.tracks,
                  "KITTI: take the boxes from a tracker's results instead of label_02/: a folder of <sequence>.txt "
                  "in KITTI's tracking format (17 fields; 18 with the score, 19 with one more) or MOT Challenge's "
                  "(frames from 1), told apart by content; several folders (comma-separated): each sequence's "
                  "tracks of all of them")
      ->delimiter(',');
  cmd->add_option("--oxts", o.oxts,
                  "KITTI: the folder of the sequences' oxts (<sequence>.txt, as KITTI's data_tracking_oxts), when "
                  "they are not in --data's oxts/: the ego poses of the sequences found there");
}

void add_horizon_options(CLI::App* cmd, int& past, int& future) {
  // Two frames at least: one frame has no motion for any model to extend.
  cmd->add_option("--past", past, "tau: observed frames per window")->check(CLI::Range(2, 1000))->capture_default_str();
  cmd->add_option("--future", future, "delta: predicted frames per window")->check(CLI::Range(1, 1000))->capture_default_str();
}

void add_window_options(CLI::App* cmd, WindowSpec& spec) {
  add_horizon_options(cmd, spec.past, spec.future);
  cmd->add_option("--stride", spec.stride, "Frames between window starts")->check(CLI::PositiveNumber)->capture_default_str();
}

perception::DetectorOptions DetectorCliOptions::resolve(const std::string& model_option) const {
  perception::DetectorOptions o = detector;
  o.model = perception::resolve_detector_model(model, model_option);
  o.layout = perception::parse_yolo_layout(layout, model_option == "--model" ? "--layout" : "--det-layout");
  return o;
}

void add_detector_options(CLI::App* cmd, DetectorCliOptions& o, const std::string& model_option,
                          const std::string& prefix) {
  cmd->add_option(model_option, o.model,
                  "Detector: ONNX model, a YOLOX, YOLOv5/v7 or YOLOv8/v11 export (default: the shipped YOLOX-Nano, models/yolox-nano)");
  cmd->add_option("--" + prefix + "score", o.detector.score_threshold,
                  "Detector: keep boxes scoring (objectness x class) at least this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--" + prefix + "nms-iou", o.detector.nms_iou,
                  "Detector: non-maximum suppression of boxes of one class overlapping more than this IoU")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--" + prefix + "classes", o.detector.classes,
                  "Detector: COCO class ids kept (2 car, 3 motorcycle, 5 bus, 7 truck)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--" + prefix + "layout", o.layout,
                  "Detector output layout: auto (by the output's shape), yolox, yolov5, yolov8")
      ->capture_default_str();
  cmd->add_option("--" + prefix + "input-size", o.detector.input_size,
                  "Detector: square network input (0: 416 for YOLOX, else 640)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--" + prefix + "rect", o.detector.rect,
                  "Detector: letterbox to the smallest rectangle of whole strides that holds the frame (true) or "
                  "to the square (false)")
      ->capture_default_str();
}

}  // namespace fvl::cli
