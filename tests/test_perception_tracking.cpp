// Assignment (Hungarian), SORT and the MOT metrics on hand-made cases.
#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>

#include "fvl/perception/assignment.hpp"
#include "fvl/perception/mot_metrics.hpp"
#include "fvl/perception/tracker.hpp"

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

TEST(MotMetrics, IgnoredObjectsAndRegions) {
  std::vector<MotFrame> fs(1);
  fs[0].truth = {obj(1, 10), obj(2, 100, 50, 20, 20, /*ignore=*/true)};
  fs[0].hypotheses = {obj(5, 10), obj(6, 100), obj(7, 300), obj(8, 500, 50, 10, 10)};
  fs[0].ignore_regions = {Box{510, 50, 20, 20}};  // holds half of hypothesis 8
  MotCounts c = evaluate_sequence(fs);
  EXPECT_EQ(c.truth, 1);
  EXPECT_EQ(c.hypotheses, 2);  // 6 is on an ignored object, 8 in an ignored region
  EXPECT_EQ(c.false_positives, 1);
  EXPECT_EQ(c.misses, 0);
  // A missed ignored object is no miss.
  fs[0].hypotheses = {obj(5, 10)};
  c = evaluate_sequence(fs);
  EXPECT_EQ(c.misses, 0);
  EXPECT_DOUBLE_EQ(c.mota(), 1.0);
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
