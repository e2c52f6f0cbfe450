#pragma once
// Multi-object tracking metrics of a tracker's output against ground truth:
// - CLEAR MOT (Bernardin and Stiefelhagen, "Evaluating Multiple Object Tracking Performance: The
//   CLEAR MOT Metrics", 2008): per frame, correspondences of the previous frames are kept while
//   still valid (IoU >= threshold), the rest are matched by the Hungarian method on IoU; a ground
//   truth object matched to another hypothesis than at its last match is an identity switch.
//   MOTA = 1 - (FN + FP + IDSW) / GT, MOTP = mean IoU of the matches.
// - Identity metrics (Ristani et al., "Performance Measures and a Data Set for Multi-Target,
//   Multi-Camera Tracking", 2016): the one-to-one matching of whole ground-truth trajectories to
//   whole hypothesis trajectories that maximises the frames where both are present and overlap
//   (IDTP); IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN) = 2 IDTP / (GT + hypotheses).
// Ignored ground truth (KITTI's neighbouring classes, DontCare regions, too small boxes): a
// hypothesis that overlaps one is neither a true nor a false positive and is dropped from every
// count; an ignored object that is missed is not a false negative.

#include <map>
#include <string>
#include <vector>

#include "fvl/geometry/box.hpp"

namespace fvl::perception {

struct MotObject {
  int id = -1;  ///< identity, unique within a sequence
  Box box;
  bool ignore = false;  ///< ground truth only: counted neither as a miss nor as a target
};

/// One frame's ground truth and hypotheses, and regions (KITTI DontCare) where hypotheses are
/// not counted: a hypothesis with at least half its area inside one is dropped.
struct MotFrame {
  std::vector<MotObject> truth, hypotheses;
  std::vector<Box> ignore_regions;
};

struct MotCounts {
  long frames = 0;
  long truth = 0;       ///< non-ignored ground-truth boxes (GT)
  long hypotheses = 0;  ///< counted hypothesis boxes (after dropping the ignored ones)
  long matches = 0;     ///< true positives
  long misses = 0;      ///< false negatives (FN)
  long false_positives = 0;
  long id_switches = 0;
  long fragmentations = 0;  ///< a tracked target lost and tracked again
  double iou_sum = 0;       ///< over matches, for MOTP
  long idtp = 0, idfp = 0, idfn = 0;
  long targets = 0, mostly_tracked = 0, mostly_lost = 0;  ///< targets tracked >= 80% / <= 20% of their frames

  double mota() const { return truth > 0 ? 1.0 - double(misses + false_positives + id_switches) / truth : 0.0; }
  double motp() const { return matches > 0 ? iou_sum / matches : 0.0; }
  double idf1() const { return (2 * idtp + idfp + idfn) > 0 ? 2.0 * idtp / double(2 * idtp + idfp + idfn) : 0.0; }
  double idp() const { return (idtp + idfp) > 0 ? double(idtp) / (idtp + idfp) : 0.0; }
  double idr() const { return (idtp + idfn) > 0 ? double(idtp) / (idtp + idfn) : 0.0; }
  double recall() const { return truth > 0 ? double(matches) / truth : 0.0; }
  double precision() const { return hypotheses > 0 ? double(matches) / hypotheses : 0.0; }

  /// Sums the counts of another sequence (identities stay per sequence).
  MotCounts& operator+=(const MotCounts& o);
};

/// Evaluates one sequence, frames in order. `iou_threshold` is the overlap a match needs (0.5 in
/// the MOT and KITTI benchmarks).
MotCounts evaluate_sequence(const std::vector<MotFrame>& frames, double iou_threshold = 0.5);

/// Intersection of `a` with `region` over the area of `a` (0 when `a` has no area).
double fraction_inside(const Box& a, const Box& region);

}  // namespace fvl::perception
