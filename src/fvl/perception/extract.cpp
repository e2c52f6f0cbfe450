#include "fvl/perception/extract.hpp"

#include <algorithm>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/data/video_folder.hpp"

namespace fvl::perception {

namespace fs = std::filesystem;

EgoSource parse_ego_source(const std::string& s, const std::string& where) {
  if (s == "auto") return EgoSource::Auto;
  if (s == "odometry") return EgoSource::Odometry;
  if (s == "vo") return EgoSource::Vo;
  if (s == "none") return EgoSource::None;
  throw InputError(where, "unknown ego-motion source '" + s + "' (auto, odometry, vo, none)");
}

nlohmann::json extraction_settings(const ExtractOptions& o) {
  using nlohmann::json;
  json detector = nullptr;  // detection files
  if (o.detector) {
    const DetectorOptions& d = *o.detector;
    detector = {{"model", d.model.filename().string()}, {"layout", to_string(d.layout)},
                {"input_size", d.input_size},          {"num_classes", d.num_classes},
                {"score_threshold", d.score_threshold}, {"nms_iou", d.nms_iou},
                {"classes", d.classes},                 {"rect", d.rect}};
  }
  const VoOptions& v = o.vo;
  return {{"sort", {{"iou_threshold", o.sort.iou_threshold}, {"min_hits", o.sort.min_hits},
                    {"max_age", o.sort.max_age}, {"min_score", o.sort.min_score},
                    {"report_detection_box", o.sort.report_detection_box}}},
          {"backfill", o.backfill},
          {"min_track_frames", o.min_track_frames},
          {"fill_gaps", o.fill_gaps},
          {"flow", flow_spec(o.flow)},
          {"roi", {{"context", o.roi.context}, {"cells", o.roi.cells}, {"samples", o.roi.samples}}},
          {"vo", {{"method", vo_method_name(v)}, {"features", v.features}, {"ratio", v.ratio},
                  {"corners", v.corners}, {"ransac_threshold_px", v.ransac_threshold_px},
                  {"min_inliers", v.min_inliers}, {"still_px", v.still_px}, {"max_hold", v.max_hold},
                  {"camera_height_m", v.camera_height_m}, {"pitch_rad", v.pitch_rad}}},
          {"ego", static_cast<int>(o.ego)},
          {"detector", detector}};
}

std::vector<VideoInput> discover_videos(const fs::path& dir) {
  if (!fs::is_directory(dir)) throw InputError(dir.string(), "no such folder of videos");
  std::vector<VideoInput> out;
  std::vector<fs::path> subdirs;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) subdirs.push_back(e.path());
  std::sort(subdirs.begin(), subdirs.end());
  for (const fs::path& d : subdirs) {
    const VideoFolder folder{d};
    VideoInput v;
    v.name = d.filename().string();
    v.frames = folder.frames();
    if (!fs::is_directory(v.frames)) continue;  // not a video folder
    v.detections = folder.detections();
    v.odometry = folder.odometry();
    v.camera = folder.camera();
    v.flow_dir = folder.flow();
    out.push_back(std::move(v));
  }
  if (out.empty()) throw InputError(dir.string(), "no video folders (<video>/frames/) in it");
  return out;
}

}  // namespace fvl::perception
