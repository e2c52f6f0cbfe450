// Writes the seed corpora of the fuzz targets: fuzz_make_seeds <out> [<data>] makes <out>/<target>/
// with inputs from each format's own writer in fvl (write_mot, write_pose_file, write_npz,
// write_track_store, write_flo) or, for formats fvl only reads, text in the layout its writers use
// (the simulator's ego_poses.txt and camera.json), and small samples (the first lines) of the real
// files in the data folder (docs/DATA.md). The corpus is made again on each `make fuzz`, never committed.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "fvl/core/io.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/flo.hpp"
#include "fvl/data/npz.hpp"
#include "fvl/data/store.hpp"
#include "fvl/perception/odometry.hpp"

namespace fs = std::filesystem;

namespace {

fs::path out_root;

void put(const std::string& target, const std::string& name, const std::string& bytes) {
  const fs::path p = out_root / target / name;
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

/// The first `lines` lines of a real file, when it is there.
void sample(const std::string& target, const fs::path& file, int lines, const std::string& name) {
  std::ifstream in(file);
  if (!in) return;
  std::string text, line;
  for (int i = 0; i < lines && std::getline(in, line); ++i) text += line + "\n";
  put(target, name, text);
}

fvl::Track make_track(int id, int n, bool flow, bool ego, bool gaps) {
  fvl::Track t;
  t.video = "0000";
  t.id = id;
  for (int f = 0; f < n; ++f) {
    t.frames.push_back(2 * f);
    t.boxes.push_back({300.0 + 3 * f, 180.0 + f, 40.0 + f, 30.0});
    if (flow) {
      fvl::FlowFeature o{};
      for (int k = 0; k < fvl::kFlowDim; ++k) o[k] = 0.1f * static_cast<float>(k % 7) - 0.2f * f;
      t.flow.push_back(o);
    }
    if (ego) t.ego.push_back({0.02 * f, 1.1 * f, -0.05 * f});
    if (gaps) t.interpolated.push_back(f % 3 == 1 ? 1 : 0);
  }
  return t;
}

cv::Mat make_flow(int w, int h) {
  cv::Mat f(h, w, CV_32FC2);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) f.at<cv::Vec2f>(y, x) = {0.5f * x - 1, -0.25f * y};
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: fuzz_make_seeds <out> [<data>]\n";
    return 2;
  }
  out_root = argv[1];
  const fs::path data = argc > 2 ? fs::path(argv[2]) : fs::path();
  const fs::path scratch = out_root / ".scratch";
  fs::create_directories(scratch);
  const fs::path kt = data / "kitti-tracking";

  // KITTI tracking labels, calib; oxts (30 numbers a line, as the raw data's oxts/data/*.txt).
  for (const char* seq : {"0000", "0001", "0013"}) sample("kitti_labels", kt / "label_02" / (std::string(seq) + ".txt"), 40, seq);
  put("kitti_labels", "scored", "3 7 Car 0 1 -1.5 100 120 220 200 1.5 1.6 3.9 1 1.6 20 -1.57 0.93\n");
  put("kitti_labels", "class-ids", "0 2 1 0 0 -1 10 20 50 60 -1 -1 -1 -1 -1 -1 -1 0.8 1\n1 2 car 0 0 -1 11 20 51 60 -1 -1 -1 -1 -1 -1 -1\n");
  // Track files: labels, both shared trackers' results (19 fields), MOT results (write_mot's and MOT's 10 fields).
  sample("kitti_tracks", kt / "label_02/0001.txt", 30, "labels-0001");
  for (const char* tracker : {"YOLOX-SORT", "YOLOv3-SORT"})
    sample("kitti_tracks", kt / "trackers" / tracker / "0001.txt", 30, tracker);
  put("kitti_tracks", "class-ids", "0 2 1 -1 -1 -1 10 20 50 60 -1 -1 -1 -1 -1 -1 -1 0.8 1\n1 2 9 -1 -1 -1 11 20 51 60 -1 -1 -1 -1 -1 -1 -1 -1\n");
  put("kitti_tracks", "mot-10", "1,3,794.2,47.5,71.2,174.8,0.9,-1,-1,-1\n2,3,796.0,47.9,71.0,174.1,0.8,-1,-1,-1\n1,4,10,20,30,40,1,-1,-1,-1\n");
  put("kitti_tracks", "mot-gt", "1,1,10,20,30,40,1,3,0.9\n2,1,11,20,30,40,1,3,1\n3,2,50,60,10,20,0,1,0.2\n");
  for (const char* seq : {"0000", "0019"}) sample("kitti_calib", kt / "calib" / (std::string(seq) + ".txt"), 20, seq);
  sample("kitti_calib", data / "kitti-raw/avenue-91/calib.txt", 20, "raw-avenue");
  sample("kitti_calib", data / "kitti-odometry/01/calib.txt", 20, "odometry-01");
  put("kitti_calib", "no-colon", "P2 721.5 0 609.5 44.8 0 721.5 172.8 0.2 0 0 1 0.003\n");
  {
    std::string oxts;
    for (int i = 0; i < 4; ++i) {
      oxts += fmt::format("{:.10f} {:.10f} {:.4f} {:.6f} {:.6f} {:.6f}", 49.011212804408 + 1e-5 * i, 8.4228850417969 + 2e-5 * i,
                          112.83 + 0.01 * i, 0.022447, 1e-05, -1.2219096732051 + 0.01 * i);
      for (int k = 6; k < 30; ++k) oxts += fmt::format(" {:.4f}", 0.1 * k - i);
      oxts += "\n";
    }
    put("kitti_oxts", "four", oxts);
    put("kitti_oxts", "short", "49.0 8.4 112.8 0.02 0.0 -1.2\n");
  }

  // Detections: write_mot (the simulator's detections.txt and gt.txt) and PointRCNN's lines.
  {
    std::vector<fvl::Detection> det;
    for (int f = 1; f <= 3; ++f)
      for (int id : {-1, 4}) det.push_back({f, id, {100.0 + 5 * f, 80.0, 30.0, 20.0}, 0.9, 1, id < 0 ? -1 : 0.75});
    fvl::write_mot(scratch / "det.txt", det);
    put("detections", "mot", fvl::read_file(scratch / "det.txt"));
    put("detections", "mot-6", "1,-1,10,20,30,40\n2,-1,11,21,30,40\n");
    put("detections", "mot-10", "1,-1,794.2,47.5,71.2,174.8,67.5,-1,-1,-1\n");
    sample("detections", kt / "pointrcnn_car/0000.txt", 30, "pointrcnn-0000");
  }

  // Pose files: write_pose_file (3x4), KITTI odometry's poses.txt, 4x4 and TUM lines.
  {
    std::vector<fvl::perception::CameraPose> poses(3);
    for (int i = 0; i < 3; ++i) {
      const double a = 0.05 * i;
      poses[i].R << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
      poses[i].C = {0.1 * i, 0.0, 1.0 * i};
    }
    fvl::perception::write_pose_file(scratch / "poses.txt", poses);
    put("pose_file", "written", fvl::read_file(scratch / "poses.txt"));
    sample("pose_file", data / "kitti-odometry/01/poses.txt", 5, "kitti-odometry-01");
    put("pose_file", "4x4", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0.1 0 1 0 0 0 0 1 1.2 0 0 0 1\n");
    put("pose_file", "tum", "# timestamp tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 0.01 0 1.0 0 0.0249974 0 0.9996875\n");
  }

  // Ground-pose files, as the simulator's ego_poses.txt.
  {
    std::string text = "# frame yaw x z: camera ground pose\n";
    for (int k = 1; k <= 4; ++k) text += fmt::format("{} {:.9g} {:.9g} {:.9g}\n", k, 0.01 * k, 1.3 * k, -0.02 * k);
    put("ground_pose", "ego_poses", text);
    put("ground_pose", "commas", "0,0.0,0.0,0.0\n1,0.1,1.0,0.0\n");
  }

  // Slurm host lists, as srun sets SLURM_STEP_NODELIST.
  put("slurm_nodelist", "one", "node17");
  put("slurm_nodelist", "ranges", "gpu[007-008,011],cpu5,rack[2-3]-ib");
  put("slurm_nodelist", "list", "a,b,c");

  // CAN logs, each header spelling read_can_csv knows.
  put("can_csv", "mps", "time,speed,yaw_rate\n0.0,10.0,0.0\n0.1,10.5,0.01\n0.2,11.0,0.02\n");
  put("can_csv", "kmh-deg", "# logged\ntimestamp,speed_kmh,yaw_rate_deg,gear\n100.0,36,1.5,3\n100.05,36.2,1.4,3\n");
  put("can_csv", "mph", "t,speed_mph,yaw_rate_rad\n0,20,0\n1,21,-0.1\n");

  // Camera files: the simulator's camera.json, and KITTI calib (read_camera's other format).
  {
    const nlohmann::json camera{{"fx", 721.5377}, {"fy", 721.5377}, {"cx", 609.5593}, {"cy", 172.854},
                                {"width", 1242},  {"height", 375},  {"fps", 10},      {"camera_height_m", 1.65},
                                {"pitch_deg", 0}, {"horizontal_fov_deg", 81.4}};
    put("camera_json", "simulator", camera.dump(2) + "\n");
    put("camera_json", "minimal", R"({"fx": 500, "fy": 500, "cx": 320, "cy": 240})");
    sample("camera_json", kt / "calib/0000.txt", 20, "kitti-calib");
  }

  // Track files and a store: write_npz / write_track_store.
  {
    fvl::write_npz(scratch / "full.npz", fvl::track_to_npz(make_track(3, 4, true, true, true)));
    put("npz", "full", fvl::read_file(scratch / "full.npz"));
    fvl::write_npz(scratch / "boxes.npz", fvl::track_to_npz(make_track(5, 2, false, false, false)));
    put("npz", "boxes", fvl::read_file(scratch / "boxes.npz"));
    fvl::NpzArchive mixed;
    mixed["frame_id"] = fvl::NpyArray::from_int64({0, 1}, {2});
    mixed["bbox"] = fvl::NpyArray::from_doubles({1, 2, 3, 4, 5, 6, 7, 8}, {2, 4});
    fvl::write_npz(scratch / "f8.npz", mixed);
    put("npz", "f8", fvl::read_file(scratch / "f8.npz"));

    // The store target reads store.json beside its own tracks/0000_000001.npz (4 frames) and
    // 0000_000002.npz (5 frames); these seeds list them as a written store does.
    fvl::TrackSet set;
    set.videos.push_back({"0000", 1242, 375, 10, "kitti", fvl::Split::Train});
    for (int id : {1, 2}) {
      fvl::Track t = make_track(id, 3 + id, false, true, false);
      for (int f = 0; f < 3 + id; ++f) t.frames[f] = f;
      t.width = 1242;
      t.height = 375;
      set.tracks.push_back(t);
    }
    fvl::write_track_store(scratch / "store", set);
    put("store", "two-tracks", fvl::read_file(scratch / "store/store.json"));
    set.tracks.pop_back();
    fvl::write_track_store(scratch / "store", set);
    put("store", "one-track", fvl::read_file(scratch / "store/store.json"));
  }

  // .flo, from its writer.
  fvl::write_flo(scratch / "a.flo", make_flow(5, 3));
  put("flo", "5x3", fvl::read_file(scratch / "a.flo"));
  fvl::write_flo(scratch / "b.flo", make_flow(4, 4));
  put("flo", "4x4", fvl::read_file(scratch / "b.flo"));
  put("flo", "1x1", fvl::read_file(scratch / "b.flo").substr(0, 12) + std::string(8, '\0'));

  fs::remove_all(scratch);
  std::cout << "fuzz_make_seeds: wrote the seed corpora under " << out_root.string() << "\n";
  return 0;
}
