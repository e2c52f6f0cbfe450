// fvl vo: the monocular visual odometry alone (perception/visual_odometry.hpp) over frames or a
// video -> the camera poses as KITTI odometry writes them (12 numbers a line, camera-to-world,
// the first camera's frame), or with --ground the ground poses "frame yaw x z" (the paper's
// frame, as the simulator's ego_poses.txt), so they can be checked against any ground truth and
// used by other tools.
#include <fmt/format.h>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/perception/frame_source.hpp"
#include "fvl/perception/odometry.hpp"
#include "fvl/perception/visual_odometry.hpp"

namespace fvl::cli {
namespace cmd_vo {
namespace {

struct VoArgs {
  std::string frames, video, camera, out, method = "klt-plane";
  bool ground = false;
  double camera_height = 0, pitch_deg = 0;
  bool pitch_given = false;
};

void run(const VoArgs& a) {
  if (a.frames.empty() == a.video.empty()) throw InputError("fvl vo", "give either --frames DIR or --video FILE");
  perception::FrameSource frames = perception::FrameSource::open(a.frames.empty() ? a.video : a.frames);
  if (!a.video.empty() && !frames.is_video()) throw InputError(a.video, "--video takes a video file, not a folder");
  if (!a.frames.empty() && frames.is_video()) throw InputError(a.frames, "--frames takes a folder (--video for a file)");
  if (frames.size() < 2) throw InputError(frames.path().string(), "needs at least two frames");
  perception::CameraInfo cam = perception::read_camera(a.camera, frames.width(), frames.height());
  if (a.camera_height > 0) cam.height_m = a.camera_height;
  if (a.pitch_given) cam.pitch_deg = a.pitch_deg;
  perception::VoOptions o = perception::parse_vo_method(a.method, {}, "--method");
  o.camera_height_m = cam.height_m;
  o.pitch_rad = cam.pitch_deg * M_PI / 180.0;
  fmt::print("{} frames from {}; camera {} ({:.2f} m above the road, pitch {:.2f} deg); VO {}\n", frames.size(),
             frames.path().string(), cam.source, cam.height_m, cam.pitch_deg, a.method);
  perception::VisualOdometry vo(cam.camera, o);
  Progress bar("vo", frames.size(), "frames");
  for (int i = 0; i < frames.size(); ++i) {
    vo.add_frame(frames.read(i, /*gray=*/true));
    bar.advance(1);
  }
  int held = 0, still = 0;
  for (const auto& s : vo.status()) held += s.kind == perception::VoFrameStatus::Held, still += s.kind == perception::VoFrameStatus::Still;
  bar.finish(fmt::format("{} held, {} at rest", held, still));
  if (a.ground) perception::write_ground_pose_file(a.out, vo.ground_poses(), frames.numbers().front());
  else perception::write_pose_file(a.out, vo.poses());
  const auto g = vo.ground_poses();
  fmt::print("{} poses ({}) -> {}; the last {:.2f} m ahead, {:.2f} m right, yaw {:.2f} deg; {} frames held, {} at rest; "
             "{:.1f} ms a frame\n",
             g.size(), a.ground ? "frame yaw x z" : "KITTI 3x4", a.out, g.back().x, g.back().z,
             g.back().yaw * 180 / M_PI, held, still, 1000 * bar.elapsed_seconds() / frames.size());
}

RegisterCommand reg(36, [](CLI::App& app) {
  auto a = std::make_shared<VoArgs>();
  auto* c = app.add_subcommand(
      "vo",
      "Monocular visual odometry alone, metric from the camera's height above the road -> camera poses\n"
      "(KITTI odometry's 12 numbers a line) or, with --ground, ground poses 'frame yaw x z'.");
  c->add_option("--frames", a->frames, "Folder of the video's images (frame numbers from the file names)");
  c->add_option("--video", a->video, "Video file (MP4, AVI, ...; frames numbered 1, 2, ...)");
  c->add_option("--camera", a->camera,
                "Camera file: camera.json (fx, fy, cx, cy, camera_height_m, pitch_deg) or a KITTI calib file "
                "(P2, or P0; 1.65 m above the road)")
      ->required();
  c->add_option("--out", a->out, "Poses file to write")->required();
  c->add_flag("--ground", a->ground, "Write ground poses 'frame yaw x z' (x forward, z right, m; yaw left, rad)");
  c->add_option("--method", a->method, "klt-plane, klt-homography, orb-plane, orb-homography")->capture_default_str();
  c->add_option("--camera-height", a->camera_height, "Camera height above the road, m (replaces the camera file's)")
      ->check(CLI::PositiveNumber);
  c->add_option("--pitch-deg", a->pitch_deg, "Camera pitch, degrees looking down (replaces the camera file's)")
      ->each([a](const std::string&) { a->pitch_given = true; });
  c->callback([a] { run(*a); });
});

}  // namespace
}  // namespace cmd_vo
}  // namespace fvl::cli
