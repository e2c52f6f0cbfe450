// Dataset statistics on a hand-made TrackSet: hand-computed track lengths, ego yaw and
// trajectory lengths, split train / test; the box noise of tracks against reference boxes.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fvl/data/box_noise.hpp"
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

// Box noise (data/box_noise.hpp): tracker boxes made from reference boxes with a known bias and
// known independent per-frame noise; the measurement finds both, and the tails when some frames
// are outliers.
namespace {
TrackSet noisy_copy(const TrackSet& reference, double centre, double size, double outliers, unsigned seed) {
  TrackSet t = reference;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  for (Track& track : t.tracks) {
    track.id += 100;  // the tracker's own ids
    for (Box& b : track.boxes) {
      const double k = u(rng) < outliers ? 6 : 1;
      b = {b.cx + b.w * (0.01 + k * centre * n(rng)), b.cy + b.h * k * centre * n(rng), b.w * std::exp(-0.05 + k * size * n(rng)),
           b.h * std::exp(k * size * n(rng))};
    }
  }
  return t;
}
}  // namespace

TEST(BoxNoise, FindsTheBiasAndThePerFrameNoise) {
  TrackSet reference;
  reference.videos = {{"a", 1280, 640, 10, "test", Split::Train}};
  for (int k = 0; k < 40; ++k) reference.tracks.push_back(straight_track("a", k, 200, 2.0 + 0.1 * k));
  for (std::size_t k = 0; k < reference.tracks.size(); ++k)  // apart, so each box overlaps its own only
    for (Box& b : reference.tracks[k].boxes) b.cy = 20 + 15.0 * static_cast<double>(k);
  for (Track& t : reference.tracks)
    for (Box& b : t.boxes) b.h = 12;
  const BoxNoise n = measure_box_noise(noisy_copy(reference, 0.01, 0.02, 0, 5), reference, "test");
  EXPECT_EQ(n.matched, 8000u);
  EXPECT_EQ(n.pairs, 40u * 199u);
  EXPECT_NEAR(n.median[0], 0.01, 0.0005);
  EXPECT_NEAR(n.median[2], -0.05, 0.001);
  EXPECT_NEAR(n.median[1], 0.0, 0.0005);
  for (int c = 0; c < 4; ++c) {
    const double s = c < 2 ? 0.01 : 0.02;
    EXPECT_NEAR(n.jitter[c], s, 0.05 * s) << c;
    EXPECT_NEAR(n.spread[c], s, 0.05 * s) << c;
    EXPECT_NEAR(n.lag1[c], 0.0, 0.1) << c;  // independent frame to frame
    EXPECT_LT(n.tails[c], 0.006) << c;      // Gaussian: 0.27%
  }
  // 10% outlier frames, 6x: about 2 x 10% x P(|N| > 3 / 6) of the differences beyond 3 std.
  const BoxNoise o = measure_box_noise(noisy_copy(reference, 0.01, 0.02, 0.1, 6), reference, "test");
  EXPECT_GT(o.tails[0], 0.06);
  EXPECT_GT(o.tail_rms[0], 3.5);
  EXPECT_NE(o.format_text().find("differences beyond 3 std, %"), std::string::npos);
  EXPECT_EQ(o.to_json().at("matched"), 8000);

  // The options: the centre's and the size's mean jitter, the smaller tail share of the centre.
  BoxNoise fitted;
  fitted.jitter = {0.0139, 0.0115, 0.0193, 0.0136};
  fitted.tails = {0.052, 0.072, 0.092, 0.061};
  EXPECT_EQ(fitted.train_options(), "--jitter 0.013 --jitter-size 0.016 --jitter-outliers 0.052");

  // Nothing overlaps: an error naming the place.
  TrackSet far = reference;
  for (Track& t : far.tracks)
    for (Box& b : t.boxes) b.cx += 500;
  EXPECT_NE(test::input_error([&] { measure_box_noise(far, reference, "label_02"); }).find("label_02"), std::string::npos);
}
