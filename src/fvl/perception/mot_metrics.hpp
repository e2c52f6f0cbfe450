#pragma once
// Multi-object tracking metrics of a tracker's output against ground truth, computed as TrackEval
// (Luiten et al., the reference implementation of the MOTChallenge and KITTI tracking benchmarks)
// computes them, so the figures compare with published ones:
// - Preprocessing per frame: every ground-truth box (targets and ignored ones) is matched to the
//   hypotheses by the Hungarian method, maximising the total IoU over pairs with IoU >= the
//   threshold. A hypothesis matched to an ignored object (KITTI: a Van when evaluating Cars, a
//   truncated or occluded Car) is dropped; an unmatched one is dropped when it is no higher than
//   `min_height` or lies more than `region_fraction` of its area inside an ignore region (KITTI
//   DontCare). Ignored objects are then removed; nothing dropped is counted anywhere.
// - CLEAR MOT (Bernardin and Stiefelhagen, "Evaluating Multiple Object Tracking Performance: The
//   CLEAR MOT Metrics", 2008): per frame, targets and hypotheses are matched by the Hungarian
//   method on IoU >= threshold, a pair that was matched in the previous frame outweighing any
//   other; a target matched to another hypothesis than at its last match (however long ago) is
//   an identity switch. MOTA = 1 - (FN + FP + IDSW) / GT, MOTP = mean IoU of the matches.
//   Mostly tracked: matched in more than 80% of its frames; mostly lost: in less than 20%.
// - Identity metrics (Ristani et al., "Performance Measures and a Data Set for Multi-Target,
//   Multi-Camera Tracking", 2016): the one-to-one matching of whole ground-truth trajectories to
//   whole hypothesis trajectories that maximises the frames where both are present and overlap
//   (IDTP); IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN) = 2 IDTP / (GT + hypotheses).

#include <string>
#include <vector>

#include "fvl/data/kitti.hpp"
#include "fvl/geometry/box.hpp"
#include "fvl/perception/tracker.hpp"

namespace fvl::perception {

struct MotObject {
  int id = -1;  ///< identity, unique within a sequence
  Box box;
  bool ignore = false;  ///< ground truth only: counted neither as a miss nor as a target
};

/// One frame's ground truth and hypotheses, and regions (KITTI DontCare) where unmatched
/// hypotheses are not counted.
struct MotFrame {
  std::vector<MotObject> truth, hypotheses;
  std::vector<Box> ignore_regions;
};

struct MotOptions {
  double iou_threshold = 0.5;    ///< the overlap a match needs (0.5 in MOTChallenge and KITTI)
  double region_fraction = 0.5;  ///< unmatched hypotheses more inside an ignore region are dropped
  double min_height = 0;         ///< unmatched hypotheses this high or lower (px) are dropped
};

struct MotCounts {
  long frames = 0;
  long truth = 0;       ///< non-ignored ground-truth boxes (GT)
  long hypotheses = 0;  ///< counted hypothesis boxes (after dropping the ignored ones)
  long matches = 0;     ///< true positives
  long misses = 0;      ///< false negatives (FN)
  long false_positives = 0;
  long id_switches = 0;
  long fragmentations = 0;  ///< a target's matched runs after its first (matched, lost, matched again)
  double iou_sum = 0;       ///< over matches, for MOTP
  long idtp = 0, idfp = 0, idfn = 0;
  long targets = 0, mostly_tracked = 0, mostly_lost = 0;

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

/// Evaluates one sequence, frames in order.
MotCounts evaluate_sequence(const std::vector<MotFrame>& frames, const MotOptions& options = {});

/// Intersection of `a` with `region` over the area of `a` (0 when `a` has no area).
double fraction_inside(const Box& a, const Box& region);

/// The KITTI tracking benchmark's protocol for one class (TrackEval's Kitti2DBox, the devkit's
/// defaults): objects of `target` type are targets unless truncated (> max_truncation) or of
/// unknown occlusion (> max_occlusion), which are ignored, as are the `distractor` class (Van
/// for Car); DontCare boxes are ignore regions; unmatched hypotheses of at most 25 px height are
/// dropped; IoU 0.5.
struct KittiMotProtocol {
  std::string target = "Car";
  std::string distractor = "Van";
  double max_truncation = 0;
  int max_occlusion = 2;
  double min_height = 25;
  MotOptions options() const { return {0.5, 0.5, min_height}; }
};

/// A KITTI sequence's frames 0..frames-1 for evaluate_sequence: its label_02 ground truth under
/// `protocol`, and the tracker's trajectories as hypotheses.
std::vector<MotFrame> kitti_mot_frames(const std::vector<kitti::Label>& labels, const std::vector<Trajectory>& tracks,
                                       int frames, const KittiMotProtocol& protocol = {});

}  // namespace fvl::perception
