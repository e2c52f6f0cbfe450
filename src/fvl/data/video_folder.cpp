#include "fvl/data/video_folder.hpp"

#include <initializer_list>

namespace fvl {

namespace fs = std::filesystem;

namespace {

std::optional<fs::path> first_file(const fs::path& dir, std::initializer_list<const char*> names) {
  for (const char* name : names)
    if (fs::exists(dir / name)) return dir / name;
  return std::nullopt;
}

}  // namespace

fs::path VideoFolder::frames() const {
  for (const char* name : {kFrames, kMotFrames, kKittiOdometryFrames})
    if (fs::is_directory(dir / name)) return dir / name;
  return dir / kFrames;
}

fs::path VideoFolder::detections() const {
  return first_file(dir, {kDetections, "det.txt", "det/det.txt"}).value_or(dir / kDetections);
}

std::optional<fs::path> VideoFolder::ego_poses() const { return first_file(dir, {kEgoPoses, "poses.txt"}); }

std::optional<fs::path> VideoFolder::odometry() const { return first_file(dir, {kOdometry, "can.csv"}); }

std::optional<fs::path> VideoFolder::camera() const { return first_file(dir, {kCamera, "calib.txt"}); }

std::optional<fs::path> VideoFolder::flow() const {
  if (fs::is_directory(dir / kFlow)) return dir / kFlow;
  return std::nullopt;
}

}  // namespace fvl
