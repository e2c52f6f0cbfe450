// Assignment (Hungarian), SORT, the track builder against the batch rule, and the MOT metrics on
// hand-made cases.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <random>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/io.hpp"
#include "fvl/perception/assignment.hpp"
#include "fvl/perception/mot_metrics.hpp"
#include "fvl/perception/track_builder.hpp"
#include "fvl/perception/tracker.hpp"
#include "support/test_support.hpp"

using namespace fvl;
using namespace fvl::perception;

namespace {

// Brute force over all injective maps of the smaller side into the larger.
double brute_force_min(const std::vector<double>& c, int rows, int cols) {
  const bool t = rows > cols;
  const int n = t ? cols : rows, m = t ? rows : cols;
  std::vector<int> perm(m);
  std::iota(perm.begin(), perm.end(), 0);
  double best = 1e300;
  do {
    double s = 0;
    for (int i = 0; i < n; ++i) s += t ? c[perm[i] * cols + i] : c[i * cols + perm[i]];
    best = std::min(best, s);
  } while (std::next_permutation(perm.begin(), perm.end()));
  return best;
}

}  // namespace

TEST(Assignment, HandWorkedSquare) {
  // Of the six permutations, (1, 0, 2) costs 1 + 2 + 2 = 5, the least.
  const std::vector<double> c = {4, 1, 3,  //
                                 2, 0, 5,  //
                                 3, 2, 2};
  const std::vector<int> a = solve_assignment(c, 3, 3);
  EXPECT_EQ(a, (std::vector<int>{1, 0, 2}));  // 1 + 2 + 2 = 5
  EXPECT_DOUBLE_EQ(assignment_cost(c, 3, 3, a), 5.0);
}

TEST(Assignment, RectangularBothWays) {
  const std::vector<double> wide = {9, 1, 8, 7,  //
                                    1, 9, 9, 9};
  EXPECT_EQ(solve_assignment(wide, 2, 4), (std::vector<int>{1, 0}));
  const std::vector<double> tall = {9, 1,  //
                                    1, 9,  //
                                    0, 0};
  const std::vector<int> a = solve_assignment(tall, 3, 2);
  EXPECT_EQ(std::count(a.begin(), a.end(), -1), 1);
  EXPECT_DOUBLE_EQ(assignment_cost(tall, 3, 2, a), 1.0);  // the zero row and one of the 1s
}

TEST(Assignment, MatchesBruteForceOnRandomMatrices) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-5, 5);
  for (int trial = 0; trial < 300; ++trial) {
    const int rows = 1 + trial % 6, cols = 1 + (trial / 6) % 6;
    std::vector<double> c(rows * cols);
    for (double& x : c) x = (trial % 3 == 0) ? std::round(u(rng)) : u(rng);  // ties too
    const std::vector<int> a = solve_assignment(c, rows, cols);
    ASSERT_EQ(static_cast<int>(a.size()), rows);
    std::vector<int> used(cols, 0);
    int assigned = 0;
    for (int x : a)
      if (x >= 0) {
        ASSERT_LT(x, cols);
        ASSERT_EQ(used[x]++, 0) << "column used twice";
        ++assigned;
      }
    ASSERT_EQ(assigned, std::min(rows, cols));
    EXPECT_NEAR(assignment_cost(c, rows, cols, a), brute_force_min(c, rows, cols), 1e-9)
        << rows << "x" << cols << " trial " << trial;
  }
}

TEST(Assignment, EmptyAndBadInput) {
  EXPECT_TRUE(solve_assignment({}, 0, 3).empty());
  EXPECT_EQ(solve_assignment({}, 2, 0), (std::vector<int>{-1, -1}));
  const std::vector<double> bad = {1, std::nan("")};
  EXPECT_THROW(solve_assignment(bad, 1, 2), std::invalid_argument);
  EXPECT_THROW(solve_assignment(bad, 2, 2), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// SORT

namespace {

Detection det(int frame, double cx, double cy, double w = 40, double h = 30, double score = 1) {
  Detection d;
  d.frame = frame;
  d.box = {cx, cy, w, h};
  d.score = score;
  return d;
}

const Trajectory* find_starting(const std::vector<Trajectory>& ts, int frame) {
  for (const Trajectory& t : ts)
    if (!t.frames.empty() && t.frames.front() == frame) return &t;
  return nullptr;
}

}  // namespace

TEST(Sort, TwoObjectsKeepTheirIdentities) {
  std::vector<Detection> dets;
  for (int f = 1; f <= 20; ++f) {
    dets.push_back(det(f, 100 + 5 * f, 100));
    dets.push_back(det(f, 400 - 5 * f, 300));
  }
  const auto ts = track_detections(dets, 1, 20, SortOptions{}, false);
  ASSERT_EQ(ts.size(), 2u);
  for (const Trajectory& t : ts) {
    EXPECT_EQ(t.frames.size(), 20u);  // the first min_hits frames of a video are reported too
    // Filtered boxes stay on the true path.
    const bool upper = t.boxes.front().cy < 200;
    for (std::size_t k = 0; k < t.frames.size(); ++k) {
      const int f = t.frames[k];
      EXPECT_NEAR(t.boxes[k].cx, upper ? 100 + 5 * f : 400 - 5 * f, 2.0);
    }
  }
}

TEST(Sort, NewTrackReportedAtItsMinHitsthDetection) {
  std::vector<Detection> dets;
  for (int f = 1; f <= 15; ++f) dets.push_back(det(f, 100, 100));
  for (int f = 10; f <= 15; ++f) dets.push_back(det(f, 500, 300));
  SortOptions o;
  o.min_hits = 3;
  const auto online = track_detections(dets, 1, 15, o, false);
  ASSERT_EQ(online.size(), 2u);
  const Trajectory* late = find_starting(online, 12);
  ASSERT_NE(late, nullptr) << "the object appearing at frame 10 is confirmed at frame 12";
  EXPECT_EQ(late->frames.back(), 15);
  const auto filled = track_detections(dets, 1, 15, o, true);
  ASSERT_NE(find_starting(filled, 10), nullptr) << "backfill keeps the tentative frames 10, 11";
  EXPECT_EQ(find_starting(filled, 10)->frames.size(), 6u);
}

TEST(Sort, ConstantVelocityBridgesAMissedFrame) {
  // 40 px wide box moving 20 px a frame; frame 8 has no detection, so at frame 9 the box is 40 px
  // from where it was last seen: IoU 0 with it. Only the velocity of the Kalman filter matches it.
  std::vector<Detection> dets;
  for (int f = 1; f <= 12; ++f)
    if (f != 8) dets.push_back(det(f, 100 + 20 * f, 200));
  SortOptions o;
  o.max_age = 1;
  o.min_hits = 1;
  const auto ts = track_detections(dets, 1, 12, o, false);
  ASSERT_EQ(ts.size(), 1u) << "one identity across the gap";
  EXPECT_EQ(ts[0].frames.size(), 11u);
}

TEST(Sort, MaxAgeEndsATrack) {
  std::vector<Detection> dets;
  for (int f = 1; f <= 12; ++f)
    if (f != 6 && f != 7) dets.push_back(det(f, 200, 200));
  SortOptions o;
  o.max_age = 1;
  o.min_hits = 1;
  EXPECT_EQ(track_detections(dets, 1, 12, o, false).size(), 2u) << "two missed frames > max_age 1";
  o.max_age = 2;
  EXPECT_EQ(track_detections(dets, 1, 12, o, false).size(), 1u);
}

TEST(Sort, ScoreThresholdAndReportedBox) {
  std::vector<Detection> dets;
  for (int f = 1; f <= 5; ++f) {
    dets.push_back(det(f, 100, 100, 40, 30, 0.9));
    dets.push_back(det(f, 400, 100, 40, 30, 0.1));
  }
  SortOptions o;
  o.min_score = 0.5;
  o.report_detection_box = true;
  const auto ts = track_detections(dets, 1, 5, o, false);
  ASSERT_EQ(ts.size(), 1u);
  for (const Box& b : ts[0].boxes) EXPECT_EQ(b, (Box{100, 100, 40, 30}));
}

TEST(Sort, AssociationRejectsLowOverlap) {
  const std::vector<Box> dets = {{0, 0, 10, 10}, {100, 100, 10, 10}};
  const std::vector<Box> pred = {{101, 100, 10, 10}, {8, 0, 10, 10}};  // IoU 0.818 and 0.111
  EXPECT_EQ(associate_by_iou(dets, pred, 0.3), (std::vector<int>{-1, 0}));
  EXPECT_EQ(associate_by_iou(dets, pred, 0.1), (std::vector<int>{1, 0}));
}

TEST(Sort, RejectsBadOptions) {
  SortOptions o;
  o.iou_threshold = 1.5;
  EXPECT_THROW(Sort{o}, std::invalid_argument);
  Sort s;
  EXPECT_THROW(s.update({{0, 0, 1, 1}}, {0.5, 0.5}), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// The track builder: SORT's frames assembled as they come, against the batch rule over the whole
// video (every match of a confirmed id, or only the reported ones, then the gaps filled).

namespace {

// The batch rule, written out independently of the builder: SORT over all frames, the reported
// and the tentative matches of each id kept apart, merged for confirmed ids (backfill), then
// fill_track_gaps, then the short ones dropped.
struct Batch {
  std::vector<Trajectory> tracks;
  std::vector<std::vector<std::uint8_t>> interpolated;
};
Batch batch_rule(const std::vector<std::vector<Box>>& frames, const TrackBuilderOptions& o, int min_frames) {
  Sort sort(o.sort);
  std::map<int, std::map<int, Box>> reported, tentative;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const int frame = static_cast<int>(f) + 1;
    const auto out = sort.update(frames[f]);
    for (const TrackedObject& m : sort.matched()) {
      const bool is_reported =
          std::any_of(out.begin(), out.end(), [&](const TrackedObject& r) { return r.id == m.id; });
      (is_reported ? reported : tentative)[m.id][frame] = m.box;
    }
  }
  Batch b;
  for (auto& [id, boxes] : reported) {
    if (o.backfill) boxes.insert(tentative[id].begin(), tentative[id].end());
    Trajectory t{id, {}, {}};
    for (const auto& [f, box] : boxes) t.frames.push_back(f), t.boxes.push_back(box);
    auto flags = fill_track_gaps(t, o.fill_gaps);
    if (static_cast<int>(t.frames.size()) < std::max(1, min_frames)) continue;
    b.tracks.push_back(std::move(t));
    b.interpolated.push_back(std::move(flags));
  }
  return b;
}

// A busy scene: objects crossing at constant speed with box noise, detections missed at random
// (so tracks coast, break and restart), false positives.
std::vector<std::vector<Box>> random_scene(unsigned seed, int frames) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  struct Object {
    double cx, cy, vx, vy, w, h;
    int from, to;
  };
  std::vector<Object> objects;
  for (int k = 0; k < 7; ++k) {
    const int from = static_cast<int>(u(rng) * frames * 0.6) + 1;
    objects.push_back({100 + 700 * u(rng), 100 + 300 * u(rng), 8 * n(rng), 3 * n(rng), 40 + 60 * u(rng),
                       30 + 40 * u(rng), from, from + 10 + static_cast<int>(u(rng) * frames)});
  }
  std::vector<std::vector<Box>> out(static_cast<std::size_t>(frames));
  for (int f = 1; f <= frames; ++f) {
    for (const Object& o : objects) {
      if (f < o.from || f > o.to || u(rng) < 0.15) continue;
      const double t = f - o.from;
      out[f - 1].push_back({o.cx + o.vx * t + n(rng), o.cy + o.vy * t + n(rng), o.w + n(rng), o.h + n(rng)});
    }
    if (u(rng) < 0.2) out[f - 1].push_back({900 * u(rng) + 50, 400 * u(rng) + 50, 30, 25});
  }
  return out;
}

}  // namespace

TEST(TrackBuilder, FrameByFrameEqualsTheBatchRuleBoxForBox) {
  int compared = 0, filled = 0;
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const auto scene = random_scene(seed, 80);
    for (bool backfill : {true, false})
      for (int fill : {0, 1, 3})
        for (int min_hits : {1, 3})
          for (int max_age : {1, 3}) {
            TrackBuilderOptions o;
            o.sort.min_hits = min_hits;
            o.sort.max_age = max_age;
            o.backfill = backfill;
            o.fill_gaps = fill;
            TrackBuilder builder(o);
            for (std::size_t f = 0; f < scene.size(); ++f) builder.update(static_cast<int>(f) + 1, scene[f]);
            const std::vector<Track> built = builder.finish(2);
            const Batch ref = batch_rule(scene, o, 2);
            const std::string what = ::testing::PrintToString(std::make_tuple(seed, backfill, fill, min_hits, max_age));
            ASSERT_EQ(built.size(), ref.tracks.size()) << what;
            for (std::size_t k = 0; k < built.size(); ++k) {
              EXPECT_EQ(built[k].id, ref.tracks[k].id) << what;
              EXPECT_EQ(built[k].frames, ref.tracks[k].frames) << what;
              EXPECT_EQ(built[k].boxes, ref.tracks[k].boxes) << what;  // bit for bit
              const bool any = std::find(ref.interpolated[k].begin(), ref.interpolated[k].end(), 1) != ref.interpolated[k].end();
              EXPECT_EQ(built[k].interpolated, any ? ref.interpolated[k] : std::vector<std::uint8_t>{}) << what;
              filled += static_cast<int>(std::count(built[k].interpolated.begin(), built[k].interpolated.end(), 1));
              ++compared;
            }
          }
  }
  EXPECT_GT(compared, 300);
  EXPECT_GT(filled, 50) << "the scenes must have gaps to fill";
}

TEST(TrackBuilder, GapsAreFilledOnlyWhenTheTrackIsSeenAgain) {
  // One object, missed at frames 6 and 7, seen again at 8: the builder fills 6 and 7 at frame 8.
  TrackBuilderOptions o;
  o.sort.min_hits = 1;
  o.sort.max_age = 3;
  o.fill_gaps = 3;
  TrackBuilder b(o);
  for (int f = 1; f <= 10; ++f) {
    std::vector<Box> boxes;
    if (f != 6 && f != 7) boxes.push_back({100.0 + 10 * f, 200, 40, 30});
    const auto& u = b.update(f, boxes);
    if (f == 6 || f == 7) {
      EXPECT_TRUE(u.empty()) << "frame " << f;
      EXPECT_EQ(b.entries(1).back().frame, 5) << "nothing of a missed frame is known at it";
      continue;
    }
    ASSERT_EQ(u.size(), 1u);
    EXPECT_EQ(u[0].filled, f == 8 ? 2 : 0) << "frame " << f;
    EXPECT_TRUE(u[0].confirmed);
  }
  const auto& e = b.entries(1);
  ASSERT_EQ(e.size(), 10u);
  EXPECT_TRUE(e[5].interpolated && e[6].interpolated && !e[7].interpolated);
  // Linear between the boxes of frames 5 and 8 (the filtered boxes: SORT reports its estimate).
  EXPECT_EQ(e[5].box, interpolate_box(e[4].box, e[7].box, 1.0 / 3));
  EXPECT_EQ(e[6].box, interpolate_box(e[4].box, e[7].box, 2.0 / 3));
  b.set_flow(1, 6, FlowFeature{});
  EXPECT_TRUE(b.entries(1)[5].has_flow);
  EXPECT_THROW(b.set_flow(1, 11, FlowFeature{}), std::out_of_range);
  EXPECT_THROW(b.update(12, {}), std::invalid_argument) << "frames must be consecutive";
}

TEST(TrackBuilder, RetainBoundsTheMemoryOfAnEndlessDrive) {
  TrackBuilderOptions o;
  o.retain = 12;
  TrackBuilder b(o);
  const auto scene = random_scene(9, 400);
  std::size_t most = 0;
  for (std::size_t f = 0; f < scene.size(); ++f) {
    for (const TrackUpdate& u : b.update(static_cast<int>(f) + 1, scene[f])) most = std::max(most, b.entries(u.id).size());
  }
  EXPECT_LE(most, 12u);
  EXPECT_GE(most, 10u);
  // Tracks that ended long ago are forgotten.
  EXPECT_THROW(b.entries(1), std::out_of_range);
}

// ---------------------------------------------------------------------------------------------
// MOT metrics

namespace {

MotObject obj(int id, double cx, double cy = 50, double w = 20, double h = 20, bool ignore = false) {
  return {id, {cx, cy, w, h}, ignore};
}

}  // namespace

TEST(MotMetrics, PerfectTracking) {
  std::vector<MotFrame> fs(4);
  for (int f = 0; f < 4; ++f) {
    fs[f].truth = {obj(1, 10 + f), obj(2, 100 + f)};
    fs[f].hypotheses = {obj(7, 10 + f), obj(8, 100 + f)};
  }
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.truth, 8);
  EXPECT_EQ(c.matches, 8);
  EXPECT_DOUBLE_EQ(c.mota(), 1.0);
  EXPECT_DOUBLE_EQ(c.motp(), 1.0);
  EXPECT_DOUBLE_EQ(c.idf1(), 1.0);
  EXPECT_EQ(c.mostly_tracked, 2);
}

TEST(MotMetrics, IdentitySwitchHalvesIdf1) {
  // One target over 4 frames, tracked by hypothesis 10 then 11.
  std::vector<MotFrame> fs(4);
  for (int f = 0; f < 4; ++f) {
    fs[f].truth = {obj(1, 10)};
    fs[f].hypotheses = {obj(f < 2 ? 10 : 11, 10)};
  }
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.id_switches, 1);
  EXPECT_DOUBLE_EQ(c.mota(), 0.75);  // 1 - 1/4
  EXPECT_EQ(c.idtp, 2);
  EXPECT_EQ(c.idfn, 2);
  EXPECT_EQ(c.idfp, 2);
  EXPECT_DOUBLE_EQ(c.idf1(), 0.5);
}

TEST(MotMetrics, SwitchBackCountsTwiceAndIdf1PicksTheLongerHypothesis) {
  // Hypotheses 10, 10, 11, 10, 10: two switches (10->11, 11->10); IDF1 matches target 1 to 10.
  std::vector<MotFrame> fs(5);
  for (int f = 0; f < 5; ++f) {
    fs[f].truth = {obj(1, 10)};
    fs[f].hypotheses = {obj(f == 2 ? 11 : 10, 10)};
  }
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.id_switches, 2);
  EXPECT_EQ(c.idtp, 4);
  EXPECT_DOUBLE_EQ(c.idf1(), 0.8);  // 2*4 / (5 + 5)
}

TEST(MotMetrics, MissesFalsePositivesAndFragmentation) {
  // Target 1 in frames 0..3, missed in frame 1 (a fragmentation); a false positive in frame 2.
  std::vector<MotFrame> fs(4);
  for (int f = 0; f < 4; ++f) {
    fs[f].truth = {obj(1, 10), obj(2, 100)};
    if (f != 1) fs[f].hypotheses.push_back(obj(5, 10));
    fs[f].hypotheses.push_back(obj(6, 100));
    if (f == 2) fs[f].hypotheses.push_back(obj(9, 300));
  }
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.truth, 8);
  EXPECT_EQ(c.misses, 1);
  EXPECT_EQ(c.false_positives, 1);
  EXPECT_EQ(c.id_switches, 0);
  EXPECT_EQ(c.fragmentations, 1);
  EXPECT_DOUBLE_EQ(c.mota(), 1.0 - 2.0 / 8.0);
  // IDF1: IDTP = 3 + 4 = 7 of 8 truth and 8 hypothesis boxes.
  EXPECT_DOUBLE_EQ(c.idf1(), 14.0 / 16.0);
}

TEST(MotMetrics, KeepsAValidCorrespondenceOverABetterNewOne) {
  // Frame 0: hypothesis 1 overlaps the target (IoU 0.6). Frame 1: hypothesis 1 still overlaps
  // enough (IoU 0.53) and hypothesis 2 overlaps better: CLEAR MOT keeps 1, 2 is a false positive.
  std::vector<MotFrame> fs(2);
  fs[0].truth = {obj(1, 50, 50, 20, 20)};
  fs[0].hypotheses = {obj(1, 55, 50, 20, 20)};  // IoU 15*20/(2*400-300) = 0.6
  fs[1].truth = {obj(1, 50, 50, 20, 20)};
  fs[1].hypotheses = {obj(1, 56, 50, 20, 20), obj(2, 50.5, 50, 20, 20)};
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.id_switches, 0);
  EXPECT_EQ(c.false_positives, 1);
  EXPECT_EQ(c.matches, 2);
}

TEST(MotMetrics, CorrespondencesCarryOnlyFromThePreviousFrame) {
  // Frame 0: hypothesis 1 on the target; frame 1: nothing; frame 2: hypothesis 1 (IoU 0.53) and
  // 2 (IoU 0.95). With no match in frame 1, nothing carries: the better hypothesis 2 wins, an
  // identity switch (1 -> 2), and 1 is a false positive.
  std::vector<MotFrame> fs(3);
  for (auto& f : fs) f.truth = {obj(1, 50, 50, 20, 20)};
  fs[0].hypotheses = {obj(1, 50, 50, 20, 20)};
  fs[2].hypotheses = {obj(1, 56, 50, 20, 20), obj(2, 50.5, 50, 20, 20)};
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.matches, 2);
  EXPECT_EQ(c.misses, 1);
  EXPECT_EQ(c.id_switches, 1);
  EXPECT_EQ(c.false_positives, 1);
  EXPECT_EQ(c.fragmentations, 1);  // two matched runs
}

TEST(MotMetrics, IgnoredObjectsAndRegions) {
  std::vector<MotFrame> fs(1);
  fs[0].truth = {obj(1, 10), obj(2, 100, 50, 20, 20, /*ignore=*/true)};
  // 5 on the target, 6 on the ignored object, 7 nowhere, 8 three quarters inside the region, 9
  // exactly half inside (kept: more than half is needed).
  fs[0].hypotheses = {obj(5, 10), obj(6, 100), obj(7, 300), obj(8, 500, 50, 10, 10), obj(9, 700, 50, 10, 10)};
  fs[0].ignore_regions = {Box{507.5, 50, 20, 20}, Box{710, 50, 20, 20}};
  EXPECT_DOUBLE_EQ(fraction_inside(fs[0].hypotheses[3].box, fs[0].ignore_regions[0]), 0.75);
  MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.truth, 1);
  EXPECT_EQ(c.hypotheses, 3);  // 5, 7, 9
  EXPECT_EQ(c.false_positives, 2);
  EXPECT_EQ(c.misses, 0);
  // A missed ignored object is no miss.
  fs[0].hypotheses = {obj(5, 10)};
  c = evaluate_sequence(fs);
  EXPECT_EQ(c.misses, 0);
  EXPECT_DOUBLE_EQ(c.mota(), 1.0);
}

TEST(MotMetrics, IgnoredObjectsTakePartInTheFirstMatching) {
  // Hypothesis 5 overlaps the target (IoU 0.6) and, better, an ignored object (IoU 1): the joint
  // matching gives it to the ignored object, so it is dropped and the target is missed.
  std::vector<MotFrame> fs(1);
  fs[0].truth = {obj(1, 50, 50, 20, 20), obj(2, 55, 50, 20, 20, /*ignore=*/true)};
  fs[0].hypotheses = {obj(5, 55, 50, 20, 20)};
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.hypotheses, 0);
  EXPECT_EQ(c.misses, 1);
  EXPECT_EQ(c.false_positives, 0);
}

TEST(MotMetrics, MinHeightDropsOnlyUnmatchedHypotheses) {
  std::vector<MotFrame> fs(1);
  fs[0].truth = {obj(1, 50, 50, 20, 20)};
  fs[0].hypotheses = {obj(5, 50, 50, 20, 20), obj(6, 300, 50, 20, 20), obj(7, 500, 50, 30, 30)};
  MotOptions o;
  o.min_height = 20;  // 5 and 6 are 20 px high; 5 is matched, so it counts
  const MotCounts c = evaluate_sequence(fs, o);
  EXPECT_EQ(c.matches, 1);
  EXPECT_EQ(c.hypotheses, 2);  // 5 and 7
  EXPECT_EQ(c.false_positives, 1);
}

TEST(MotMetrics, MostlyTrackedAndLostAreStrict) {
  // Target 1 matched in 4 of 5 frames (80%: not mostly tracked), target 2 in 1 of 5 (20%: not
  // mostly lost), target 3 in none.
  std::vector<MotFrame> fs(5);
  for (int f = 0; f < 5; ++f) {
    fs[f].truth = {obj(1, 10), obj(2, 100), obj(3, 200)};
    if (f < 4) fs[f].hypotheses.push_back(obj(1, 10));
    if (f == 0) fs[f].hypotheses.push_back(obj(2, 100));
  }
  const MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.targets, 3);
  EXPECT_EQ(c.mostly_tracked, 0);
  EXPECT_EQ(c.mostly_lost, 1);
}

TEST(MotMetrics, KittiProtocolOfTheLabels) {
  using kitti::Label;
  auto label = [](int frame, int id, const char* type, double trunc, int occl, Box b) {
    Label l;
    l.frame = frame;
    l.track_id = id;
    l.type = type;
    l.truncated = trunc;
    l.occluded = occl;
    l.box = b;
    return l;
  };
  const std::vector<Label> labels = {
      label(0, 1, "Car", 0, 0, {50, 50, 40, 40}),      // target
      label(0, 2, "Car", 1, 0, {150, 50, 40, 40}),     // truncated: ignored
      label(0, 3, "Car", 0, 3, {250, 50, 40, 40}),     // occlusion unknown: ignored
      label(0, 4, "Van", 0, 0, {350, 50, 40, 40}),     // distractor: ignored
      label(0, 5, "Pedestrian", 0, 0, {450, 50, 20, 40}),  // other class: absent
      label(0, -1, "DontCare", -1, -1, {600, 50, 100, 100}),
      label(1, 1, "Car", 0, 2, {52, 50, 40, 40}),      // largely occluded is still a target
  };
  Trajectory t1{10, {0, 1}, {{50, 50, 40, 40}, {52, 50, 40, 40}}};
  Trajectory t2{11, {0}, {{150, 50, 40, 40}}};   // on the truncated car: dropped
  Trajectory t3{12, {0}, {{450, 50, 20, 40}}};   // on the pedestrian: a false positive
  Trajectory t4{13, {0}, {{600, 50, 30, 30}}};   // in DontCare: dropped
  Trajectory t5{14, {1}, {{800, 50, 20, 20}}};   // 20 px high, unmatched: dropped
  const auto frames = kitti_mot_frames(labels, {t1, t2, t3, t4, t5}, 3);
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0].truth.size(), 4u);
  EXPECT_EQ(frames[0].ignore_regions.size(), 1u);
  const KittiMotProtocol p;
  const MotCounts c = evaluate_sequence(frames, p.options());
  EXPECT_EQ(c.truth, 2);
  EXPECT_EQ(c.matches, 2);
  EXPECT_EQ(c.hypotheses, 3);
  EXPECT_EQ(c.false_positives, 1);
  EXPECT_DOUBLE_EQ(c.mota(), 0.5);
}

TEST(MotMetrics, SumsOverSequences) {
  std::vector<MotFrame> a(1), b(1);
  a[0].truth = {obj(1, 10)};
  a[0].hypotheses = {obj(1, 10)};
  b[0].truth = {obj(1, 10)};
  MotCounts c = evaluate_sequence(a);
  c += evaluate_sequence(b);
  EXPECT_EQ(c.truth, 2);
  EXPECT_DOUBLE_EQ(c.mota(), 0.5);
  EXPECT_DOUBLE_EQ(c.idf1(), 2.0 / 3.0);
}

// ---------------------------------------------------------------------------------------------
// fvl track-eval

TEST(TrackEval, CliOnAKittiSequence) {
  const auto kitti = test::kitti_dir();
  if (!std::filesystem::exists(kitti / "label_02/0001.txt") || !std::filesystem::exists(kitti / "pointrcnn_car/0001.txt"))
    GTEST_SKIP() << test::missing_data("kitti-tracking");
  test::TempDir dir;
  const auto r = test::run_cli("--quiet track-eval --kitti " + kitti.string() + " --sequences 0001 --json " +
                               (dir / "e.json").string() + " --write-tracks " + (dir / "sort").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // SORT's tracks, written in KITTI's tracking format, are a track source of fvl eval.
  const std::string tracks = read_file(dir / "sort/0001.txt");
  const long lines = static_cast<long>(std::count(tracks.begin(), tracks.end(), '\n'));
  ASSERT_GT(lines, 0);
  EXPECT_EQ(tracks.rfind("0 ", 0), 0u) << tracks.substr(0, 80);  // by frame, from KITTI's frame 0
  const auto e = test::run_cli("eval --data " + kitti.string() + " --tracks " + (dir / "sort").string() +
                               " --sequences 0001 --models constaccel");
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_NE(e.output.find(fmt::format("{} lines: kept {} boxes ({} Car)", lines, lines, lines)), std::string::npos)
      << e.output;
  EXPECT_NE(r.output.find("KITTI Car protocol"), std::string::npos) << r.output;
  const auto j = nlohmann::json::parse(read_file(dir / "e.json"));
  const auto& all = j.at("all");
  ASSERT_EQ(j.at("sequences").size(), 1u);
  EXPECT_EQ(all.at("frames").get<long>(), j.at("per_sequence").at("0001").at("frames").get<long>());
  const double truth = all.at("truth").get<double>();
  ASSERT_GT(truth, 0);
  EXPECT_NEAR(all.at("mota").get<double>(),
              1 - (all.at("misses").get<double>() + all.at("false_positives").get<double>() +
                   all.at("id_switches").get<double>()) / truth,
              1e-12);
  EXPECT_EQ(all.at("matches").get<long>() + all.at("misses").get<long>(), all.at("truth").get<long>());
  EXPECT_GT(all.at("matches").get<long>(), 0);
}

TEST(TrackEval, CliErrorsNameTheFolder) {
  test::TempDir dir;
  auto r = test::run_cli("--quiet track-eval --kitti " + (dir / "nokitti").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("nokitti"), std::string::npos) << r.output;
  test::write_text(dir / "k/label_02/0001.txt", "");
  r = test::run_cli("--quiet track-eval --kitti " + (dir / "k").string() + " --sequences 0001 --json ''");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("pointrcnn_car/0001.txt"), std::string::npos) << r.output;
}
