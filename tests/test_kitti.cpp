// The KITTI tracking reader on the real files of the data folder (docs/DATA.md), and on small files made here.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <set>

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

// A tracker's results in KITTI's format: 18 fields with the score, 19 with one more (the shared
// trackers' files), class names in any case or TrackEval's class ids.
TEST(Kitti, ReadsTrackerResultsWithScoresAndClassIds) {
  TempDir tmp;
  test::write_text(tmp / "r.txt",
                   "0 6 Car -1.000000 -1 -1 791.77 125.94 890.67 210.84 -1 -1 -1 -1 -1 -1 -1 -1 1\n"
                   "0 5 car -1 -1 -1 496.3 187.4 526.2 210.7 -1 -1 -1 -1 -1 -1 -1 0.75\n"
                   "# a comment\n"
                   "1 5 2 -1 -1 -1 497.3 187.4 527.2 210.7 -1 -1 -1 -1 -1 -1 -1 0.5 0\n"
                   "1 8 PEDESTRIAN 0 0 -1 10 10 20 40 -1 -1 -1 -1 -1 -1 -1\n");
  const auto labels = kitti::read_labels(tmp / "r.txt");
  ASSERT_EQ(labels.size(), 4u);
  EXPECT_EQ(labels[0].type, "Car");
  EXPECT_DOUBLE_EQ(labels[0].score, -1);
  EXPECT_EQ(labels[1].type, "Car");  // canonical spelling
  EXPECT_DOUBLE_EQ(labels[1].score, 0.75);
  EXPECT_EQ(labels[2].type, "Van");  // class id 2
  EXPECT_EQ(labels[2].line, 4);
  EXPECT_EQ(labels[3].type, "Pedestrian");
  EXPECT_TRUE(std::isnan(labels[3].score));
  EXPECT_NEAR(labels[0].box.x1(), 791.77, 1e-9);
  EXPECT_NEAR(labels[0].box.y2(), 210.84, 1e-9);
  // What was expected, at the line.
  test::write_text(tmp / "bad.txt", "0 6 Car -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1 -1 1 7\n");
  std::string e = test::input_error([&] { kitti::read_labels(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:1"), std::string::npos) << e;
  EXPECT_NE(e.find("expected 17"), std::string::npos) << e;
  EXPECT_NE(e.find("got 20"), std::string::npos) << e;
  test::write_text(tmp / "bad.txt", "0 6 0 -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1\n");
  e = test::input_error([&] { kitti::read_labels(tmp / "bad.txt"); });
  EXPECT_NE(e.find("class id 0"), std::string::npos) << e;
  test::write_text(tmp / "bad.txt", "0 6 Car -1 -1 -1 1 1 9 9 -1 -1 -1 -1 -1 -1 -1 high\n");
  e = test::input_error([&] { kitti::read_labels(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:1"), std::string::npos) << e;
  EXPECT_NE(e.find("score"), std::string::npos) << e;
}

TEST(Kitti, TrackFilesAreRecognisedByContent) {
  TempDir tmp;
  // MOT Challenge results (10 fields, frames from 1), in id order as some trackers write them.
  test::write_text(tmp / "mot.txt",
                   "1,3,100,50,40,20,0.9,-1,-1,-1\n2,3,102,50,40,20,0.8,-1,-1,-1\n"
                   "1,4,300,60,30,30,0.7,-1,-1,-1\n");
  const auto mot = kitti::read_track_file(tmp / "mot.txt");
  EXPECT_EQ(mot.format, kitti::TrackFormat::Mot);
  ASSERT_EQ(mot.labels.size(), 3u);
  EXPECT_EQ(mot.labels[0].frame, 0);  // MOT frame 1 is KITTI frame 0
  EXPECT_EQ(mot.labels[1].frame, 1);
  EXPECT_EQ(mot.labels[0].track_id, 3);
  EXPECT_EQ(mot.labels[0].type, "");  // MOT results carry no class
  EXPECT_DOUBLE_EQ(mot.labels[0].box.x1(), 100);
  EXPECT_DOUBLE_EQ(mot.labels[0].box.cy, 60);
  EXPECT_DOUBLE_EQ(mot.labels[0].score, 0.9);
  EXPECT_EQ(mot.labels[2].line, 3);
  // MOT ground truth's class (9 fields): 3 is a car.
  test::write_text(tmp / "gt.txt", "1,1,10,20,30,40,1,3,0.9\n1,2,10,20,30,40,1,1,0.9\n");
  const auto gt = kitti::read_track_file(tmp / "gt.txt");
  ASSERT_EQ(gt.labels.size(), 2u);
  EXPECT_EQ(gt.labels[0].type, "Car");
  EXPECT_EQ(gt.labels[1].type, "Pedestrian");
  // KITTI labels and results.
  test::write_text(tmp / "k.txt", "0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n");
  EXPECT_EQ(kitti::read_track_file(tmp / "k.txt").format, kitti::TrackFormat::KittiLabels);
  test::write_text(tmp / "k.txt", "\n0 1 Car 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1 0.9\n");
  EXPECT_EQ(kitti::read_track_file(tmp / "k.txt").format, kitti::TrackFormat::KittiResults);
  test::write_text(tmp / "empty.txt", "\n");
  EXPECT_TRUE(kitti::read_track_file(tmp / "empty.txt").labels.empty());
  // Errors at the line, saying what was expected.
  test::write_text(tmp / "bad.txt", "1,-1,100,50,40,20,0.9,-1,-1,-1\n");
  std::string e = test::input_error([&] { kitti::read_track_file(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:1"), std::string::npos) << e;
  EXPECT_NE(e.find("track id -1"), std::string::npos) << e;
  test::write_text(tmp / "bad.txt", "1,3,100,50,40,20,0.9,-1,-1,-1\n0,3,100,50,40,20,0.9,-1,-1,-1\n");
  e = test::input_error([&] { kitti::read_track_file(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:2"), std::string::npos) << e;
  EXPECT_NE(e.find("count from 1"), std::string::npos) << e;
  test::write_text(tmp / "bad.txt", "1 2 3 4 5 6 7 8 9 10 11 12\n");
  e = test::input_error([&] { kitti::read_track_file(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:1"), std::string::npos) << e;
  EXPECT_NE(e.find("got 12 fields"), std::string::npos) << e;
  test::write_text(tmp / "bad.txt", "1,3,100,50,40,20,0.9,-1,-1,-1\n2,3,100,50,40\n");
  e = test::input_error([&] { kitti::read_track_file(tmp / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt:2"), std::string::npos) << e;
}

// --tracks: the boxes from tracker folders beside the KITTI folder, every line kept or counted.
TEST(Kitti, LoadsTrackFoldersAndCountsWhatItSkips) {
  TempDir tmp;
  fs::create_directories(tmp / "kitti");
  test::write_text(tmp / "a" / "0000.txt",
                   "0 6 Car -1 -1 -1 100 100 200 180 -1 -1 -1 -1 -1 -1 -1 -1 1\n"
                   "1 6 Car -1 -1 -1 102 100 202 180 -1 -1 -1 -1 -1 -1 -1 -1 1\n"
                   "0 7 Pedestrian -1 -1 -1 10 10 20 40 -1 -1 -1 -1 -1 -1 -1 -1 1\n"
                   "0 -1 DontCare -1 -1 -10 5 5 6 6 -1 -1 -1 -1 -1 -1 -1\n");
  test::write_text(tmp / "a" / "0001.txt", "");
  test::write_text(tmp / "b" / "0001.txt", "2,6,100,50,40,20,0.9,-1,-1,-1\n1,6,98,50,40,20,0.9,-1,-1,-1\n");
  kitti::LoadOptions opt;
  opt.tracks = {tmp / "a"};
  kitti::LoadSummary summary;
  const TrackSet one = kitti::load(tmp / "kitti", opt, &summary);
  ASSERT_EQ(one.videos.size(), 2u);
  ASSERT_EQ(one.tracks.size(), 1u);
  EXPECT_EQ(one.tracks[0].frames, (std::vector<int>{0, 1}));
  EXPECT_EQ(one.videos[0].split, Split::Train);  // the standard split, by sequence
  EXPECT_EQ(one.videos[1].split, Split::Test);
  ASSERT_EQ(summary.sources.size(), 1u);
  EXPECT_EQ(summary.sources[0].files, 2u);
  EXPECT_EQ(summary.sources[0].lines, 4u);
  EXPECT_EQ(summary.sources[0].kept_total(), 2u);
  EXPECT_EQ(summary.sources[0].skipped.at("of class Pedestrian"), 1u);
  EXPECT_EQ(summary.sources[0].skipped.at("DontCare"), 1u);
  const std::string text = summary.text();
  EXPECT_NE(text.find("skipped 2 (1 DontCare, 1 of class Pedestrian)"), std::string::npos) << text;
  EXPECT_NE(text.find("KITTI tracking results"), std::string::npos) << text;
  // Two folders: a sequence's tracks of both form one video; the second folder's ids are offset.
  opt.tracks = {tmp / "a", tmp / "b"};
  opt.sequences = {"0001"};
  const TrackSet two = kitti::load(tmp / "kitti", opt, &summary);
  ASSERT_EQ(two.tracks.size(), 1u);
  EXPECT_EQ(two.tracks[0].video, "0001");
  EXPECT_EQ(two.tracks[0].id, kitti::kTrackIdStride + 6);
  EXPECT_EQ(two.tracks[0].frames, (std::vector<int>{0, 1}));  // MOT frames 1, 2; sorted
  EXPECT_DOUBLE_EQ(two.tracks[0].boxes[0].x1(), 98);
  EXPECT_NE(summary.text().find("kept 2 boxes (2 of unknown class)"), std::string::npos) << summary.text();
  // A folder without a sequence the others have is an error naming the missing file.
  opt.sequences.clear();
  std::string e = test::input_error([&] { kitti::load(tmp / "kitti", opt); });
  EXPECT_NE(e.find((tmp / "b" / "0000.txt").string()), std::string::npos) << e;
  // Two boxes of one track in one frame: both lines named.
  test::write_text(tmp / "c" / "0000.txt", "1,6,98,50,40,20,0.9,-1,-1,-1\n2,6,99,50,40,20,0.9,-1,-1,-1\n"
                                          "1,6,97,50,40,20,0.9,-1,-1,-1\n");
  opt.tracks = {tmp / "c"};
  e = test::input_error([&] { kitti::load(tmp / "kitti", opt); });
  EXPECT_NE(e.find("0000.txt:3"), std::string::npos) << e;
  EXPECT_NE(e.find("line 1"), std::string::npos) << e;
  opt.tracks = {tmp / "missing"};
  e = test::input_error([&] { kitti::load(tmp / "kitti", opt); });
  EXPECT_NE(e.find("missing"), std::string::npos) << e;
}

// --oxts: the oxts kept apart from the labels, as KITTI distributes them.
TEST(Kitti, OxtsFromAFolderOfTheirOwn) {
  TempDir tmp;
  std::string oxts;
  for (int i = 0; i < 3; ++i) {
    oxts += std::to_string(49.0 + 1e-4 * i) + " 8.4 110 0 0 1.5";
    for (int k = 6; k < 30; ++k) oxts += " 0";
    oxts += "\n";
  }
  test::write_text(tmp / "elsewhere" / "0001.txt", oxts);
  const std::string box = " 0 0 -1.5 100 100 200 180 1.5 1.6 4.0 1 1.5 10 0.1\n";
  test::write_text(tmp / "kitti" / "label_02" / "0001.txt", "0 1 Car" + box + "1 1 Car" + box);
  test::write_text(tmp / "kitti" / "label_02" / "0002.txt", "0 1 Car" + box);
  kitti::LoadOptions opt;
  opt.oxts = tmp / "elsewhere";
  kitti::LoadSummary summary;
  const TrackSet set = kitti::load(tmp / "kitti", opt, &summary);
  ASSERT_EQ(set.tracks.size(), 2u);
  EXPECT_TRUE(set.tracks[0].has_ego());   // 0001
  EXPECT_FALSE(set.tracks[1].has_ego());  // 0002: no oxts there
  EXPECT_EQ(summary.ego_sequences, (std::vector<std::string>{"0001"}));
  EXPECT_NE(summary.text().find("`sequences=0001`"), std::string::npos) << summary.text();
  // An oxts folder with none of the sequences read is a mistake, not a quiet "no ego-motion".
  opt.sequences = {"0002"};
  std::string e = test::input_error([&] { kitti::load(tmp / "kitti", opt); });
  EXPECT_NE(e.find("elsewhere"), std::string::npos) << e;
  opt.oxts = tmp / "elsewhere" / "0001.txt";
  e = test::input_error([&] { kitti::load(tmp / "kitti", opt); });
  EXPECT_NE(e.find("not a folder"), std::string::npos) << e;
}

// The shared trackers' output: 19 fields a line, every line a Car box kept.
TEST(Kitti, ReadsTheSharedTrackersResults) {
  REQUIRE_KITTI();
  for (const char* tracker : {"YOLOX-SORT", "YOLOv3-SORT"}) {
    const fs::path dir = test::kitti_dir() / "trackers" / tracker;
    if (!fs::is_directory(dir)) GTEST_SKIP() << test::missing_data(fs::path("kitti-tracking/trackers") / tracker);
    kitti::LoadOptions opt;
    opt.tracks = {dir};
    kitti::LoadSummary summary;
    const TrackSet set = kitti::load(test::kitti_dir(), opt, &summary);
    EXPECT_EQ(set.videos.size(), 21u) << tracker;
    EXPECT_GT(set.tracks.size(), 300u) << tracker;
    EXPECT_EQ(summary.sources[0].files, 21u);
    EXPECT_EQ(summary.sources[0].skipped_total(), 0u) << summary.text();
    EXPECT_EQ(summary.sources[0].kept_total(), summary.sources[0].lines) << summary.text();
    EXPECT_EQ(summary.sources[0].formats, std::set<kitti::TrackFormat>{kitti::TrackFormat::KittiResults});
  }
  // And the oxts of sequence 0001, from their own folder.
  const fs::path oxts = test::data_dir() / "kitti-tracking-oxts";
  if (!fs::exists(oxts / "0001.txt")) GTEST_SKIP() << test::missing_data("kitti-tracking-oxts/0001.txt");
  kitti::LoadOptions opt;
  opt.oxts = oxts;
  opt.sequences = {"0001"};
  const TrackSet set = kitti::load(test::kitti_dir(), opt);
  ASSERT_FALSE(set.tracks.empty());
  for (const auto& t : set.tracks) EXPECT_TRUE(t.has_ego());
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
