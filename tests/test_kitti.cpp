// The KITTI tracking reader on the real files of the data folder (docs/DATA.md), and on small files made here.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fvl/core/error.hpp"
#include "fvl/data/kitti.hpp"
#include "fvl/data/window.hpp"
#include "support/test_support.hpp"

namespace fvl {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

#define REQUIRE_KITTI() \
  if (!fs::exists(test::kitti_dir() / "label_02")) GTEST_SKIP() << test::missing_data("kitti-tracking/label_02")

TEST(Kitti, ReadsRealLabels) {
  REQUIRE_KITTI();
  const auto labels = kitti::read_labels(test::kitti_dir() / "label_02" / "0001.txt");
  ASSERT_FALSE(labels.empty());
  EXPECT_EQ(labels[0].frame, 0);
  EXPECT_EQ(labels[0].type, "DontCare");
  EXPECT_EQ(labels[0].track_id, -1);
  EXPECT_NEAR(labels[0].box.x1(), 356.4, 1e-9);
  EXPECT_NEAR(labels[0].box.y2(), 216.65, 1e-9);
}

TEST(Kitti, ReadsRealCalib) {
  REQUIRE_KITTI();
  const auto c = kitti::read_calib(test::kitti_dir() / "calib" / "0001.txt");
  const auto cam = c.camera(1242, 375);
  EXPECT_NEAR(cam.fx, 721.5377, 1e-9);
  EXPECT_NEAR(cam.cx, 609.5593, 1e-9);
  EXPECT_NEAR(cam.cy, 172.854, 1e-9);
}

TEST(Kitti, LoadsTheStandardSplitWithVehicleClasses) {
  REQUIRE_KITTI();
  const TrackSet set = kitti::load(test::kitti_dir());
  EXPECT_EQ(set.videos.size(), 21u);
  int train = 0, test = 0;
  for (const auto& v : set.videos) (v.split == Split::Train ? train : test)++;
  EXPECT_EQ(train, 10);
  EXPECT_EQ(test, 11);
  for (const auto& t : set.tracks) {
    EXPECT_TRUE(t.label == "Car" || t.label == "Van" || t.label == "Truck") << t.label;
    EXPECT_FALSE(t.has_ego());  // no oxts in the data folder's kitti-tracking
  }
  // The README: about 20,000 windows of 10 + 10 frames at stride 1 over all sequences.
  const auto windows = make_windows(set.tracks, WindowSpec{});
  EXPECT_GT(windows.size(), 15000u);
  EXPECT_LT(windows.size(), 25000u);
  kitti::LoadOptions only_cars;
  only_cars.filter.classes = {"Car"};
  only_cars.sequences = {"0001"};
  const TrackSet cars = kitti::load(test::kitti_dir(), only_cars);
  EXPECT_EQ(cars.videos.size(), 1u);
  for (const auto& t : cars.tracks) EXPECT_EQ(t.label, "Car");
}

TEST(Kitti, MalformedLineNamesFileAndLine) {
  TempDir tmp;
  const std::string good = "0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n";
  test::write_text(tmp / "label_02" / "0000.txt", good + good.substr(0, 30) + "\n");
  try {
    kitti::load(tmp.path());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("0000.txt:2"), std::string::npos) << e.what();
  }
  test::write_text(tmp / "label_02" / "0000.txt", good + "1 1 Car 0 0 -1.5 100 abc 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n");
  try {
    kitti::load(tmp.path());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("0000.txt:2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("y1"), std::string::npos) << e.what();
  }
  test::write_text(tmp / "label_02" / "0000.txt", good + "1 1 Car 0 0 -1.5 100 nan 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n");
  EXPECT_THROW(kitti::load(tmp.path()), InputError);
}

TEST(Kitti, FiltersTruncationAndOcclusion) {
  TempDir tmp;
  test::write_text(tmp / "label_02" / "0000.txt",
                   "0 1 Car 0.00 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n"
                   "1 1 Car 0.60 2 -1.5 101 100 201 180 1.5 1.6 4.0 1 1.5 10 0.1\n"
                   "2 1 Car 0.00 1 -1.5 102 100 202 180 1.5 1.6 4.0 1 1.5 10 0.1\n"
                   "0 2 Pedestrian 0 0 -1.5 10 10 20 40 1.5 1.6 4.0 1 1.5 10 0.1\n"
                   "0 -1 DontCare -1 -1 -10 5 5 6 6 -1000 -1000 -1000 -10 -1 -1 -1\n");
  const TrackSet all = kitti::load(tmp.path());
  ASSERT_EQ(all.tracks.size(), 1u);
  EXPECT_EQ(all.tracks[0].frames, (std::vector<int>{0, 1, 2}));
  kitti::LoadOptions strict;
  strict.filter.max_truncation = 0.5;
  strict.filter.max_occlusion = 1;
  const TrackSet s = kitti::load(tmp.path(), strict);
  ASSERT_EQ(s.tracks.size(), 1u);
  EXPECT_EQ(s.tracks[0].frames, (std::vector<int>{0, 2}));  // frame 1 dropped: a gap, not bridged
}

TEST(Kitti, OxtsBecomeEgoPosesInThePapersFrame) {
  TempDir tmp;
  // A car driving north (oxts yaw = pi/2, counter-clockwise from east) about 11 m per frame of
  // latitude (1e-4 degrees), then turning: yaw increases (a left turn).
  std::string oxts;
  for (int i = 0; i < 3; ++i) {
    const double lat = 49.0 + 1e-4 * i, yaw = std::numbers::pi / 2 + 0.1 * i;
    oxts += std::to_string(lat) + " 8.4 110 0 0 " + std::to_string(yaw);
    for (int k = 6; k < 30; ++k) oxts += " 0";
    oxts += "\n";
  }
  test::write_text(tmp / "oxts" / "0000.txt", oxts);
  const auto poses = kitti::oxts_to_poses(kitti::read_oxts(tmp / "oxts" / "0000.txt"));
  ASSERT_EQ(poses.size(), 3u);
  EXPECT_NEAR(poses[0].x, 0, 1e-9);
  EXPECT_NEAR(poses[1].x, 0, 1e-3);      // no eastward motion
  EXPECT_LT(poses[1].z, -10.0);          // north is -z (z points south)
  EXPECT_GT(poses[1].z, -12.0);
  // In the car's own frame the motion is straight ahead: +x, and the yaw change is a left turn.
  const auto e = planned_ego_motion(poses);
  EXPECT_GT(e[0].x, 10.0);
  EXPECT_NEAR(e[0].z, 0.0, 1e-3);
  EXPECT_NEAR(e[0].yaw, 0.1, 1e-9);
  // And the loader attaches them to the tracks, frame by frame.
  test::write_text(tmp / "label_02" / "0000.txt",
                   "0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n"
                   "2 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n");
  const TrackSet set = kitti::load(tmp.path());
  ASSERT_TRUE(set.tracks[0].has_ego());
  EXPECT_NEAR(set.tracks[0].ego[1].z, poses[2].z, 1e-9);
  // Labels beyond the oxts records are an error naming the oxts file.
  test::write_text(tmp / "label_02" / "0000.txt", "5 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n");
  EXPECT_THROW(kitti::load(tmp.path()), InputError);
}

TEST(Kitti, MissingFolderOrBadCalib) {
  TempDir tmp;
  EXPECT_THROW(kitti::load(tmp.path()), InputError);
  test::write_text(tmp / "calib.txt", "P0: 1 2 3\n");
  EXPECT_THROW(kitti::read_calib(tmp / "calib.txt"), InputError);
  test::write_text(tmp / "calib2.txt", "P2: 1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_THROW(kitti::read_calib(tmp / "calib2.txt"), InputError);
}

}  // namespace
}  // namespace fvl
