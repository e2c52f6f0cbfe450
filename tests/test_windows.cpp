// Tracks, windows (gaps split runs), batches, and splits by video.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"
#include "fvl/data/window.hpp"

namespace fvl {
namespace {

Track make_track(std::vector<int> frames, bool with_flow = false, bool with_ego = false) {
  Track t;
  t.video = "v";
  t.id = 1;
  t.width = 100;
  t.height = 50;
  t.frames = frames;
  for (int f : frames) {
    t.boxes.push_back({10.0 + f, 20.0 + 2 * f, 5, 4});
    if (with_flow) {
      FlowFeature o;
      for (int k = 0; k < kFlowDim; ++k) o[k] = static_cast<float>(f * 100 + k);
      t.flow.push_back(o);
    }
    if (with_ego) t.ego.push_back({0.0, 2.0 * f, 0.0});
  }
  return t;
}

std::vector<int> range(int a, int b) {
  std::vector<int> r;
  for (int i = a; i < b; ++i) r.push_back(i);
  return r;
}

TEST(Horizon, OneTypeOneRule) {
  const Horizon h{8, 5};
  EXPECT_EQ(h.length(), 13);
  EXPECT_EQ(h.text(), "past 8 future 5");
  EXPECT_EQ(Horizon{}, (Horizon{10, 10}));
  // A WindowSpec is a horizon and a stride; brace-initialised as before.
  const WindowSpec spec{8, 5, 2};
  EXPECT_EQ(spec.horizon(), h);
  EXPECT_EQ(spec.stride, 2);
  const WindowSpec from_h{h, 3};
  EXPECT_EQ(from_h.past, 8);
  EXPECT_EQ(from_h.stride, 3);
  EXPECT_NO_THROW(check_horizon(h, spec, "m.pt", "checkpoint", "the evaluation"));
  try {
    check_horizon(h, Horizon{}, "m.pt", "checkpoint", "the evaluation");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "m.pt: checkpoint was trained on past 8 future 5, but the evaluation uses past 10 future 10");
  }
}

TEST(Windows, CountsOnOneRun) {
  const WindowSpec spec{10, 10, 1};
  const auto w = make_windows({make_track(range(0, 25))}, spec);
  EXPECT_EQ(w.size(), 6u);  // starts 0..5
  EXPECT_EQ(w.front().start, 0);
  EXPECT_EQ(w.back().start, 5);
  const auto w3 = make_windows({make_track(range(0, 25))}, WindowSpec{10, 10, 3});
  EXPECT_EQ(w3.size(), 2u);  // starts 0, 3
  EXPECT_TRUE(make_windows({make_track(range(0, 19))}, spec).empty());
  EXPECT_EQ(make_windows({make_track(range(0, 20))}, spec).size(), 1u);
}

TEST(Windows, AGapSplitsNeverBridges) {
  // Frames 0..14, then 16..40: a missing frame 15. Neither run alone... the second run has 25.
  std::vector<int> f = range(0, 15);
  for (int i = 16; i <= 40; ++i) f.push_back(i);
  const auto w = make_windows({make_track(f)}, WindowSpec{10, 10, 1});
  ASSERT_EQ(w.size(), 6u);
  for (const auto& win : w) {
    EXPECT_GE(win.start, 15);  // every window lies inside the second run (indices 15..39)
    EXPECT_LE(win.start + 20, 40);
  }
}

TEST(Windows, NoWindowEndsAtAnInterpolatedBox) {
  // Frames 0..24; boxes 12 and 13 were interpolated from frames 11 and 14 (a filled gap).
  Track t = make_track(range(0, 25));
  t.interpolated.assign(t.size(), 0);
  t.interpolated[12] = t.interpolated[13] = 1;
  const WindowSpec spec{10, 10, 1};
  const auto w = make_windows({t}, spec);
  std::set<int> ends;
  for (const Window& x : w) ends.insert(t.frames[x.start + spec.past - 1]);
  // t0 runs over 9..14 without the flags; 12 and 13 are left out, and windows may still hold
  // interpolated boxes as earlier inputs (t0 = 14) or as targets (t0 = 9).
  EXPECT_EQ(ends, (std::set<int>{9, 10, 11, 14}));
  t.interpolated.push_back(0);
  EXPECT_THROW(t.validate("unit"), InputError);  // one flag per frame
}

TEST(Batch, TensorsHoldThePastAndFuture) {
  const Track t = make_track(range(0, 22), true, true);
  const WindowSpec spec{4, 3, 1};
  const auto w = make_windows({t}, spec);
  const auto b = make_batch({t}, w, spec);
  ASSERT_EQ(b.size(), static_cast<std::int64_t>(w.size()));
  EXPECT_EQ(b.past_boxes.sizes(), (std::vector<std::int64_t>{16, 4, 4}));
  EXPECT_EQ(b.future_boxes.sizes(), (std::vector<std::int64_t>{16, 3, 4}));
  // Window 2: past frames 2..5, future 6..8.
  EXPECT_FLOAT_EQ(b.past_boxes[2][0][0].item<float>(), 12.0f);
  EXPECT_FLOAT_EQ(b.past_boxes[2][3][1].item<float>(), 30.0f);
  EXPECT_FLOAT_EQ(b.future_boxes[2][0][0].item<float>(), 16.0f);
  EXPECT_FLOAT_EQ(b.future_boxes[2][2][0].item<float>(), 18.0f);
  EXPECT_FLOAT_EQ(b.image_size[2][0].item<float>(), 100.0f);
  ASSERT_TRUE(b.has_flow());
  EXPECT_FLOAT_EQ(b.past_flow[2][1][7].item<float>(), 307.0f);
  ASSERT_TRUE(b.has_ego());
  // Ego moves 2 m per frame straight ahead: E_{t0+i} = [0, 2i, 0]; past pose at t0-3 is x = -6.
  EXPECT_NEAR(b.planned_ego[2][0][1].item<float>(), 2.0f, 1e-5);
  EXPECT_NEAR(b.planned_ego[2][2][1].item<float>(), 6.0f, 1e-5);
  EXPECT_NEAR(b.past_ego[2][0][1].item<float>(), -6.0f, 1e-5);
  EXPECT_NEAR(b.past_ego[2][3][1].item<float>(), 0.0f, 1e-5);
  const auto sel = b.select(torch::tensor({5, 2}, torch::kLong));
  EXPECT_FLOAT_EQ(sel.past_boxes[1][0][0].item<float>(), 12.0f);
  EXPECT_EQ(b.slice(3, 7).size(), 4);
}

TEST(Batch, FlowAndEgoOnlyWhenEveryTrackHasThem) {
  const Track a = make_track(range(0, 20), true, true), b = make_track(range(0, 20), false, true);
  const WindowSpec spec{10, 10, 1};
  const std::vector<Track> tracks{a, b};
  const auto batch = make_batch(tracks, make_windows(tracks, spec), spec);
  EXPECT_FALSE(batch.has_flow());
  EXPECT_TRUE(batch.has_ego());
}

TEST(Track, ValidateRejectsBadTracks) {
  Track empty = make_track({});
  EXPECT_THROW(empty.validate("x"), InputError);
  Track nan = make_track(range(0, 5));
  nan.boxes[3].cx = std::nan("");
  try {
    nan.validate("file.npz");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("file.npz"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("frame 3"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos);
  }
  Track order = make_track({1, 2, 2, 3});
  EXPECT_THROW(order.validate("x"), InputError);
  Track size = make_track(range(0, 3));
  size.boxes[1].w = 0;
  EXPECT_THROW(size.validate("x"), InputError);
  Track mismatch = make_track(range(0, 3), true);
  mismatch.flow.pop_back();
  EXPECT_THROW(mismatch.validate("x"), InputError);
}

TEST(Split, ByVideoIsSeededAndCoversBothSides) {
  TrackSet set;
  for (int i = 0; i < 10; ++i) set.videos.push_back({"video" + std::to_string(i), 10, 10, 10, "t", Split::Unassigned});
  TrackSet again = set;
  split_by_video(set, 0.7, 42);
  split_by_video(again, 0.7, 42);
  int train = 0;
  for (std::size_t i = 0; i < set.videos.size(); ++i) {
    EXPECT_EQ(set.videos[i].split, again.videos[i].split);
    train += set.videos[i].split == Split::Train;
    EXPECT_NE(set.videos[i].split, Split::Unassigned);
  }
  EXPECT_EQ(train, 7);
  TrackSet other = again;
  split_by_video(other, 0.7, 43);
  bool differs = false;
  for (std::size_t i = 0; i < set.videos.size(); ++i) differs |= other.videos[i].split != set.videos[i].split;
  EXPECT_TRUE(differs);
  TrackSet two;
  two.videos = {{"a", 1, 1, 10, "", Split::Unassigned}, {"b", 1, 1, 10, "", Split::Unassigned}};
  split_by_video(two, 0.99, 1);
  EXPECT_NE(two.videos[0].split, two.videos[1].split);
}

TEST(Split, SubsetKeepsWholeVideos) {
  TrackSet set;
  set.videos = {{"a", 100, 50, 10, "", Split::Train}, {"b", 100, 50, 10, "", Split::Test}};
  Track ta = make_track(range(0, 30)), tb = make_track(range(0, 30));
  ta.video = "a";
  tb.video = "b";
  set.tracks = {ta, tb, ta};
  set.tracks[2].id = 2;
  const auto train = set.subset(Split::Train), test = set.subset(Split::Test);
  EXPECT_EQ(train.tracks.size(), 2u);
  EXPECT_EQ(test.tracks.size(), 1u);
  for (const auto& t : train.tracks) EXPECT_EQ(t.video, "a");
}

}  // namespace
}  // namespace fvl
