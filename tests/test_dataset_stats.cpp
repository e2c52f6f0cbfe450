// Dataset statistics on a hand-made TrackSet: hand-computed track lengths, ego yaw and
// trajectory lengths, split train / test.
#include <gtest/gtest.h>

#include "fvl/data/dataset_stats.hpp"
#include "support/test_support.hpp"

using namespace fvl;

namespace {
Track straight_track(const std::string& video, int id, int n, double dx) {
  Track t;
  t.video = video;
  t.id = id;
  t.width = 1280;
  t.height = 640;
  for (int i = 0; i < n; ++i) {
    t.frames.push_back(i + 1);
    t.boxes.push_back({100 + dx * i, 300, 40, 30});
    t.ego.push_back({0.01 * i, 1.0 * i, 0});  // turning left at 0.01 rad per frame
  }
  return t;
}
}  // namespace

TEST(DatasetStats, HandComputed) {
  TrackSet set;
  set.videos = {{"a", 1280, 640, 10, "test", Split::Train}, {"b", 1280, 640, 10, "test", Split::Test}};
  set.tracks = {straight_track("a", 1, 25, 3.0), straight_track("b", 2, 20, -4.0), straight_track("b", 3, 5, 1.0)};
  const DatasetStats st = compute_dataset_stats(set);
  EXPECT_EQ(st.videos, 2u);
  EXPECT_EQ(st.tracks, 3u);
  EXPECT_EQ(st.boxes, 50u);
  EXPECT_EQ(st.track_lengths, (std::vector<double>{25, 20, 5}));
  // Windows of 20 frames: 6 in track 1 (train), 1 in track 2 (test), none in track 3.
  EXPECT_EQ(st.train_windows, 6u);
  EXPECT_EQ(st.test_windows, 1u);
  ASSERT_EQ(st.train_trajectory.size(), 6u);
  for (double l : st.train_trajectory) EXPECT_NEAR(l, 30.0, 1e-9);  // 10 steps of 3 px
  ASSERT_EQ(st.test_trajectory.size(), 1u);
  EXPECT_NEAR(st.test_trajectory[0], 40.0, 1e-9);
  // Yaw over 10 frames: 0.1 rad, positive (left), at every frame with a pose 10 frames later:
  // video a frames 1..15, video b frames 1..10.
  ASSERT_EQ(st.ego_yaw.size(), 25u);
  for (double y : st.ego_yaw) EXPECT_NEAR(y, 0.1, 1e-12);
  EXPECT_NE(st.format_text().find("25"), std::string::npos);
  test::TempDir dir("stats");
  st.save(dir.path());
  for (const char* f : {"track_lengths.png", "ego_yaw.svg", "trajectory_train.png", "trajectory_test.svg", "stats.json"})
    EXPECT_TRUE(std::filesystem::exists(dir / f)) << f;
}
