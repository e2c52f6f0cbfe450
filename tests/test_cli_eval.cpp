// `fvl eval` end to end: the Table II layout on KITTI, JSON output, and errors on bad input; a
// tracker's results as the track source of eval, train and stats (--tracks), the metric point.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "support/test_support.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::run_cli;
using test::TempDir;

TEST(CliEval, KittiValidationBaselines) {
  if (!fs::exists(test::kitti_dir() / "label_02")) GTEST_SKIP() << test::missing_data("kitti-tracking/label_02");
  TempDir tmp;
  const auto json_path = tmp / "eval.json";
  const auto r = run_cli("eval --data '" + test::kitti_dir().string() + "' --models linear,constaccel --json '" + json_path.string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("Linear"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ConstAccel"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Challenging Cases"), std::string::npos) << r.output;
  std::ifstream in(json_path);
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["rows"].size(), 2u);
  EXPECT_GT(j["windows"].get<int>(), 5000);
  EXPECT_EQ(j["easy_windows"].get<int>() + j["challenging_windows"].get<int>(), j["windows"].get<int>());
  const double lin = j["rows"][0]["all"]["fde"], ca = j["rows"][1]["all"]["fde"];
  EXPECT_GT(lin, 0);
  EXPECT_GT(ca, 0);
  // The easy cases are easier than the challenging ones for both baselines.
  for (int k = 0; k < 2; ++k)
    EXPECT_LT(j["rows"][k]["easy"]["fde"].get<double>(), j["rows"][k]["challenging"]["fde"].get<double>());
}

TEST(CliEval, BadInputExitsNonZeroAndKeepsEarlierOutput) {
  TempDir tmp;
  const auto json_path = tmp / "eval.json";
  test::write_text(json_path, "{\"earlier\": true}\n");
  test::write_text(tmp / "kitti" / "label_02" / "0000.txt", "0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10\n");
  const auto r = run_cli("eval --data '" + (tmp / "kitti").string() + "' --json '" + json_path.string() + "'");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("0000.txt:1"), std::string::npos) << r.output;
  std::ifstream in(json_path);
  EXPECT_EQ(nlohmann::json::parse(in)["earlier"], true);

  const auto missing = run_cli("eval --data '" + (tmp / "nothing").string() + "'");
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("does not exist"), std::string::npos) << missing.output;

  const auto unknown = run_cli("eval --data '" + (tmp / "kitti").string() + "' --models bogus");
  EXPECT_NE(unknown.exit_code, 0);
}

std::string q(const fs::path& p) { return test::quoted(p); }

// A tracker's results for KITTI sequences 0000 (train side) and 0001 (validation side): cars
// moving and growing unevenly, in KITTI's results format (19 fields, as the shared trackers write
// it) and the same boxes as MOT Challenge results; plus lines the loader must skip and count.
void write_tracker_results(const fs::path& kitti_dir, const fs::path& mot_dir) {
  for (int seq = 0; seq < 2; ++seq) {
    std::string kitti, mot;
    for (int id = 1; id <= 6; ++id) {
      for (int f = 0; f < 40; ++f) {
        const double t = f / 10.0, x1 = 100 + 60 * id + 25 * t * t * (id % 3) + 4 * std::sin(3 * t + id);
        const double y1 = 150 + 5 * id + 3 * t, w = 40 + 6 * t * t + id, h = 30 + 3 * t + 2 * std::cos(2 * t);
        kitti += fmt::format("{} {} Car -1.000000 -1 -1 {} {} {} {} -1 -1 -1 -1 -1 -1 -1 -1 1\n", f, id, x1, y1, x1 + w,
                             y1 + h);
        mot += fmt::format("{},{},{},{},{},{},1,-1,-1,-1\n", f + 1, id, x1, y1, w, h);
      }
    }
    kitti += "3 9 Pedestrian -1 -1 -1 10 10 20 40 -1 -1 -1 -1 -1 -1 -1 -1 1\n";
    test::write_text(kitti_dir / fmt::format("{:04d}.txt", seq), kitti);
    test::write_text(mot_dir / fmt::format("{:04d}.txt", seq), mot);
  }
}

TEST(CliTrackSources, EvalTrainAndStatsReadTrackerResults) {
  TempDir tmp;
  fs::create_directories(tmp / "kitti");
  write_tracker_results(tmp / "tracker", tmp / "mot");
  const std::string data = " --data " + q(tmp / "kitti");
  auto r = run_cli("eval" + data + " --tracks " + q(tmp / "tracker") + " --models linear,constaccel --json " +
                   q(tmp / "centre.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2 files (KITTI tracking results), 482 lines: kept 480 boxes (480 Car); skipped 2 "
                          "(2 of class Pedestrian)"),
            std::string::npos)
      << r.output;
  // The same boxes as MOT Challenge results: the same table.
  r = run_cli("eval" + data + " --tracks " + q(tmp / "mot") + " --models linear,constaccel --json " +
              q(tmp / "mot.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("(MOT Challenge), 480 lines: kept 480 boxes (480 of unknown class)"), std::string::npos)
      << r.output;
  std::ifstream centre_in(tmp / "centre.json"), mot_in(tmp / "mot.json");
  const auto centre = nlohmann::json::parse(centre_in), mot = nlohmann::json::parse(mot_in);
  EXPECT_EQ(centre["windows"], 6 * 21);  // the validation sequence 0001: 6 tracks of 40 frames, 21 windows each
  EXPECT_EQ(centre["point"], "centre");
  for (int k = 0; k < 2; ++k)
    EXPECT_NEAR(centre["rows"][k]["all"]["fde"].get<double>(), mot["rows"][k]["all"]["fde"].get<double>(), 1e-6);

  // --point top-left: the corners' displacement, which adds the error of the size.
  r = run_cli("eval" + data + " --tracks " + q(tmp / "tracker") + " --models linear,constaccel --point top-left --json " +
              q(tmp / "corner.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("at the boxes' top-left corners"), std::string::npos) << r.output;
  std::ifstream corner_in(tmp / "corner.json");
  const auto corner = nlohmann::json::parse(corner_in);
  EXPECT_EQ(corner["point"], "top-left");
  for (int k = 0; k < 2; ++k) {
    const double c = centre["rows"][k]["all"]["fde"], t = corner["rows"][k]["all"]["fde"];
    EXPECT_GT(t, 0);
    EXPECT_GT(std::abs(t - c), 1e-3) << k;
    EXPECT_DOUBLE_EQ(centre["rows"][k]["all"]["fiou"].get<double>(), corner["rows"][k]["all"]["fiou"].get<double>());
  }

  // fvl train records the track folders (absolute), so --resume reads the same tracks.
  const fs::path run = tmp / "runs" / "x";
  const std::string small = " --hidden 8 --batch 16 --past 4 --future 3 --stride 4 --seed 1 --val-fraction 0";
  r = run_cli("train" + data + " --tracks " + q(tmp / "tracker") + "," + q(tmp / "mot") + " --model x --epochs 1 --out " +
              q(run) + small);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("tracks from " + (tmp / "mot").string()), std::string::npos) << r.output;
  std::ifstream config_in(run / "config.json");
  const auto config = nlohmann::json::parse(config_in);
  EXPECT_EQ(config["data_filter"]["tracks"].get<std::vector<std::string>>(),
            (std::vector<std::string>{(tmp / "tracker").string(), (tmp / "mot").string()}));
  r = run_cli("train --resume --epochs 2 --out " + q(run));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resumed after epoch 1"), std::string::npos) << r.output;

  r = run_cli("stats" + data + " --tracks " + q(tmp / "tracker") + " --out " + q(tmp / "stats"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("skipped 2 (2 of class Pedestrian)"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(tmp / "stats" / "stats.json"));

  // A malformed line: the file and line, what was expected, and nothing written.
  test::write_text(tmp / "broken" / "0000.txt", "0 1 Car -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1 -1 1\n0 2 Car -1 -1\n");
  test::write_text(tmp / "broken" / "0001.txt", "");
  r = run_cli("eval" + data + " --tracks " + q(tmp / "broken") + " --json " + q(tmp / "broken.json"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("0000.txt:2: expected 17 space-separated fields"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(tmp / "broken.json"));
}

// The real trackers' validation tracks of the data folder: every window of YOLOX-SORT's 11 sequences.
TEST(CliTrackSources, SharedTrackersValidationWindows) {
  const fs::path trackers = test::kitti_dir() / "trackers";
  if (!fs::is_directory(trackers / "YOLOX-SORT")) GTEST_SKIP() << test::missing_data("kitti-tracking/trackers/YOLOX-SORT");
  TempDir tmp;
  const auto r = run_cli("eval --data " + q(test::kitti_dir()) + " --tracks " + q(trackers / "YOLOX-SORT") +
                         " --models linear,constaccel --json " + q(tmp / "eval.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(tmp / "eval.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["windows"], 3678);
}

}  // namespace
}  // namespace fvl
