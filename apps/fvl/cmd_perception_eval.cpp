// fvl perception-eval: the extracted features against the simulator's truth (perception/accuracy.hpp):
// dense flow EPE against motion/*.flo, the O_t error at the true boxes, flow fps; visual odometry's
// yaw and translation errors against ego_poses.txt, per frame, at the 1 s horizon, the drift over
// the video and KITTI's translational error. A real sequence with true poses but no true motion
// field (KITTI odometry: image_0/, poses.txt, calib.txt) gets the ego-motion table only.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <cstdio>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/plot/plot.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/version.hpp"
#include "fvl/data/video_folder.hpp"
#include "fvl/perception/accuracy.hpp"
#include "fvl/perception/extract.hpp"

namespace cmd_perception_eval {
namespace {

namespace fs = std::filesystem;
using namespace fvl::perception;

struct Args {
  std::string videos, json, table;
  std::vector<std::string> names, flows{"dis"}, vo_methods{"klt-plane"};
  std::string dis_preset = "medium";
  int max_videos = 0, max_frames = 0, horizon = 10;
  bool no_vo = false;
};

std::string flow_label(const FlowOptions& f) { return flow_spec(f); }

nlohmann::json flow_json(const FlowErrorStats& s) {
  return {{"pairs", s.frames},        {"epe", s.epe()},           {"epe_vehicles", s.box_epe()},
          {"fl", s.fl()},             {"feature_epe", s.feature_epe()}, {"feature_magnitude", s.feature_magnitude()},
          {"seconds", s.seconds},     {"fps", s.fps()}};
}

nlohmann::json ego_json(const EgoErrorStats& s) {
  return {{"steps", s.steps},
          {"step_yaw_deg", s.step_yaw_deg()},
          {"step_translation_m", s.step_trans_m()},
          {"path_m", s.path_m},
          {"horizon", s.horizon},
          {"horizon_windows", s.windows},
          {"horizon_yaw_deg", s.horizon_yaw_deg()},
          {"horizon_position_m", s.horizon_pos_m()},
          {"horizon_position_relative", s.horizon_pos_relative()},
          {"drift_relative", s.drift_relative()},
          {"kitti_segments", s.segments},
          {"kitti_translation_error", s.kitti_translation_error()}};
}

std::vector<std::string> flow_row(const std::string& video, const std::string& method, const FlowErrorStats& s) {
  return {video,
          method,
          std::to_string(s.frames),
          fmt::format("{:.3f}", s.epe()),
          fmt::format("{:.3f}", s.box_epe()),
          fmt::format("{:.2f}%", 100 * s.fl()),
          fmt::format("{:.3f}", s.feature_epe()),
          fmt::format("{:.3f}", s.feature_magnitude()),
          fmt::format("{:.2f}", s.fps())};
}

std::vector<std::string> ego_row(const std::string& video, const std::string& source, const EgoErrorStats& s) {
  return {video,
          source,
          std::to_string(s.steps),
          fmt::format("{:.1f}", s.path_m),
          fmt::format("{:.4f}", s.step_yaw_deg()),
          fmt::format("{:.4f}", s.step_trans_m()),
          fmt::format("{:.3f}", s.horizon_yaw_deg()),
          fmt::format("{:.3f}", s.horizon_pos_m()),
          fmt::format("{:.1f}%", 100 * s.horizon_pos_relative()),
          fmt::format("{:.1f}%", 100 * s.drift_relative()),
          s.segments > 0 ? fmt::format("{:.1f}% ({})", 100 * s.kitti_translation_error(), s.segments) : std::string("-")};
}

void print_rows(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::vector<std::size_t> w(header.size());
  for (std::size_t c = 0; c < header.size(); ++c) {
    w[c] = header[c].size();
    for (const auto& r : rows) w[c] = std::max(w[c], r[c].size());
  }
  auto line = [&](const std::vector<std::string>& r) {
    std::string s;
    for (std::size_t c = 0; c < r.size(); ++c) s += c < 2 ? fmt::format("{:<{}}  ", r[c], w[c]) : fmt::format("{:>{}}  ", r[c], w[c]);
    std::printf("%s\n", s.c_str());
  };
  line(header);
  for (const auto& r : rows) line(r);
}

void run(const Args& a) {
  AccuracyOptions opt;
  opt.flows.clear();
  for (const std::string& name : a.flows) opt.flows.push_back(parse_flow_spec(name, a.dis_preset));
  opt.vo = !a.no_vo;
  opt.vo_methods.clear();
  for (const std::string& m : a.vo_methods) opt.vo_methods.push_back(parse_vo_method(m, {}, "--vo"));
  if (opt.vo && opt.vo_methods.empty()) throw fvl::InputError("--vo", "give at least one VO method");
  opt.horizon = a.horizon;
  opt.max_frames = a.max_frames;

  std::vector<fs::path> dirs;
  if (!fs::is_directory(a.videos)) throw fvl::InputError(a.videos, "no such folder of videos");
  if (!a.names.empty()) {
    for (const auto& n : a.names) dirs.push_back(fs::path(a.videos) / n);
  } else {
    for (const VideoInput& v : discover_videos(a.videos)) dirs.push_back(v.frames.parent_path());  // frames/, image_0/
    if (a.max_videos > 0 && static_cast<int>(dirs.size()) > a.max_videos) dirs.resize(a.max_videos);
  }

  std::printf("%zu videos in %s; OpenCV threads %d\n", dirs.size(), a.videos.c_str(), cv::getNumThreads());
  std::vector<FlowErrorStats> flow_total(opt.flows.size());
  std::vector<EgoErrorStats> vo_total(opt.vo_methods.size());
  std::vector<double> vo_seconds(opt.vo_methods.size(), 0.0);
  std::vector<long> held(opt.vo_methods.size(), 0);
  EgoErrorStats vo_odo_total, odo_total;
  long vo_frames = 0;
  bool any_odometry = false, any_flow = false;
  std::vector<std::string> no_flow;
  std::vector<std::vector<std::string>> flow_rows, ego_rows;
  nlohmann::json per_video = nlohmann::json::object();
  const auto label = [](const std::string& method) { return "VO " + method; };
  for (const fs::path& d : dirs) {
    fvl::Progress bar(d.filename().string(), 0, "frames");
    const VideoAccuracy r = evaluate_video_accuracy(d, opt, &bar);
    bar.finish();
    nlohmann::json j = {{"frames", r.frames}, {"width", r.width}, {"height", r.height}, {"has_flow", r.has_flow}};
    if (r.has_flow) {
      any_flow = true;
      for (std::size_t m = 0; m < opt.flows.size(); ++m) {
        flow_total[m] += r.flow[m];
        flow_rows.push_back(flow_row(r.name, flow_label(opt.flows[m]), r.flow[m]));
        j["flow"][flow_label(opt.flows[m])] = flow_json(r.flow[m]);
      }
    } else {
      no_flow.push_back(r.name);
    }
    if (r.has_vo) {
      vo_frames += r.frames;
      for (std::size_t k = 0; k < r.vo_methods.size(); ++k) {
        const auto& v = r.vo_methods[k];
        vo_total[k] += v.errors;
        vo_seconds[k] += v.seconds;
        held[k] += v.held_frames;
        ego_rows.push_back(ego_row(r.name, label(v.name), v.errors));
        nlohmann::json& jv = j["vo_methods"][v.name];
        jv = ego_json(v.errors);
        jv["held_frames"] = v.held_frames;
        jv["fps"] = v.seconds > 0 ? r.frames / v.seconds : 0.0;
      }
      j["vo"] = j["vo_methods"][r.vo_methods.front().name];
      if (r.has_odometry) {
        any_odometry = true;
        vo_odo_total += r.vo_odometry;
        odo_total += r.odometry;
        ego_rows.push_back(ego_row(r.name, label(r.vo_methods.front().name) + " (odometry scale)", r.vo_odometry));
        ego_rows.push_back(ego_row(r.name, fvl::VideoFolder::kOdometry, r.odometry));
        j["vo_odometry_scale"] = ego_json(r.vo_odometry);
        j["odometry"] = ego_json(r.odometry);
      }
    }
    per_video[r.name] = j;
  }

  nlohmann::json all = nlohmann::json::object();
  const std::vector<std::string> flow_header = {"video", "flow",   "pairs", "EPE",  "EPE veh.",
                                                "Fl",    "O_t EPE", "|O_t|", "fps"};
  if (!no_flow.empty())
    std::printf("\nNo true motion field (motion/*.flo) in %s: %s\n", fmt::format("{}", fmt::join(no_flow, ", ")).c_str(),
                any_flow ? "their flow is not measured" : "the ego-motion table only");
  if (any_flow) {
    std::printf("\nDense flow against the true motion field (EPE px/frame; O_t: 5x5 cells at the true boxes)\n");
    for (std::size_t m = 0; m < opt.flows.size(); ++m) {
      flow_rows.push_back(flow_row("all", flow_label(opt.flows[m]), flow_total[m]));
      all["flow"][flow_label(opt.flows[m])] = flow_json(flow_total[m]);
    }
    print_rows(flow_header, flow_rows);
  }
  std::vector<std::string> ego_header;
  if (opt.vo) {
    for (std::size_t k = 0; k < opt.vo_methods.size(); ++k) {
      const std::string name = vo_method_name(opt.vo_methods[k]);
      ego_rows.push_back(ego_row("all", label(name), vo_total[k]));
      nlohmann::json& jv = all["vo_methods"][name];
      jv = ego_json(vo_total[k]);
      jv["held_frames"] = held[k];
      jv["fps"] = vo_seconds[k] > 0 ? vo_frames / vo_seconds[k] : 0.0;
    }
    all["vo"] = all["vo_methods"][vo_method_name(opt.vo_methods.front())];
    if (any_odometry) {
      ego_rows.push_back(ego_row("all", label(vo_method_name(opt.vo_methods.front())) + " (odometry scale)", vo_odo_total));
      ego_rows.push_back(ego_row("all", fvl::VideoFolder::kOdometry, odo_total));
      all["vo_odometry_scale"] = ego_json(vo_odo_total);
      all["odometry"] = ego_json(odo_total);
    }
    std::printf("\nEgo-motion against the true poses (per step t -> t+1, E at +%d frames, the drift over the whole "
                "video, KITTI's translational error over 100-800 m (segments))\n",
                opt.horizon);
    ego_header = {"video",         "source",  "steps", "path m", "yaw/step deg", "T/step m",
                  fmt::format("yaw@{} deg", opt.horizon), fmt::format("pos@{} m", opt.horizon),
                  fmt::format("pos@{} rel", opt.horizon), "drift", "KITTI t_err"};
    print_rows(ego_header, ego_rows);
    for (std::size_t k = 0; k < opt.vo_methods.size(); ++k)
      std::printf("VO %s: %.2f frames/s, %ld of %ld frames held\n", vo_method_name(opt.vo_methods[k]).c_str(),
                  vo_seconds[k] > 0 ? vo_frames / vo_seconds[k] : 0.0, held[k], vo_frames);
  }

  if (!a.json.empty()) {
    nlohmann::json j = {{"videos", a.videos}, {"opencv_threads", cv::getNumThreads()}, {"max_frames", a.max_frames},
                        {"per_video", per_video}, {"all", all}};
    fvl::write_result_json(a.json, j);
    std::printf("wrote %s\n", a.json.c_str());
  }
  if (!a.table.empty()) {
    if (any_flow) {
      fvl::plot::save_table(a.table, "Dense flow vs the true motion field (" + a.videos + ")", flow_header, flow_rows);
      std::printf("wrote %s\n", a.table.c_str());
    }
    if (opt.vo) {
      fs::path ego_table = a.table;
      ego_table.replace_filename(ego_table.stem().string() + "-ego" + ego_table.extension().string());
      fvl::plot::save_table(ego_table, "Ego-motion vs the true poses (" + a.videos + ")", ego_header, ego_rows);
      std::printf("wrote %s\n", ego_table.string().c_str());
    }
  }
}

fvl::cli::RegisterCommand reg(46, [](CLI::App& app) {
  auto a = std::make_shared<Args>();
  auto* c = app.add_subcommand(
      "perception-eval",
      "Flow EPE vs the true motion field, O_t error, flow fps, VO yaw/translation error vs the true ego poses,\n"
      "on videos with truth as `fvl simulate --write-motion` writes them (OUT/videos), or real sequences with true\n"
      "poses but no motion field (KITTI odometry: <seq>/{image_0/, poses.txt, calib.txt}; the ego-motion table only)");
  c->add_option("--videos", a->videos,
                "Folder of <video>/{frames/, gt.txt, ego_poses.txt, motion/*.flo, camera.json} or "
                "<seq>/{image_0/, poses.txt, calib.txt} (data/video_folder.hpp)")
      ->required();
  c->add_option("--video", a->names, "Only these videos (names of sub-folders)");
  c->add_option("--max-videos", a->max_videos, "At most this many videos (first by name; 0 = all)");
  c->add_option("--max-frames", a->max_frames, "The first frames of each video only (0 = all)");
  c->add_option("--flow", a->flows,
                "Flow methods to measure: dis, farneback, tvl1, dis-fast (a DIS preset), dis@0.5 (computed at half "
                "the image size, as fvl extract --flow-scale 0.5); several: side by side")
      ->capture_default_str();
  c->add_option("--dis-preset", a->dis_preset, "DIS preset: ultrafast, fast, medium")->capture_default_str();
  c->add_option("--horizon", a->horizon, "Frames ahead for the ego-motion feature error")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  c->add_option("--vo", a->vo_methods,
                "VO methods to measure side by side: klt-plane (the default: KLT tracks, road plane fitted over frames), "
                "klt-homography, orb-plane, orb-homography (ORB matches, one pair's road homography: the first version), "
                "flow-plane, flow-homography (corners followed through DIS flow)")
      ->capture_default_str();
  c->add_flag("--no-vo", a->no_vo, "Measure the flow only");
  c->add_option("--json", a->json, "Also write the figures as JSON to this file (with the fvl version and commit)");
  c->add_option("--table", a->table, "Also draw the tables as pictures (.png or .svg; the ego table gets -ego)");
  c->callback([a] { run(*a); });
});

}  // namespace
}  // namespace cmd_perception_eval
