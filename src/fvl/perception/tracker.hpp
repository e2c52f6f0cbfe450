#pragma once
// SORT (Bewley et al., "Simple Online and Realtime Tracking", ICIP 2016), the tracker of the
// paper's data pipeline (Experiments, "Dataset"): one constant-velocity Kalman filter per object
// on z = [cx, cy, s, r] (centre, area s = w h, aspect r = w / h), state [cx, cy, s, r, cx', cy', s']
// (the aspect is taken as constant), detections assigned to the predicted boxes by the Hungarian
// method on IoU. The filter's noise matrices are those of the reference implementation.

#include <memory>
#include <vector>

#include "fvl/data/detections.hpp"
#include "fvl/geometry/box.hpp"

namespace fvl::perception {

struct SortOptions {
  /// A match needs IoU >= this between the detection and the track's predicted box.
  double iou_threshold = 0.3;
  /// A track is reported once it has been matched in this many consecutive frames (and in every
  /// frame of the first min_hits frames of the video, as in the reference).
  int min_hits = 3;
  /// A track that has missed this many consecutive frames is deleted (frames of coasting).
  int max_age = 1;
  /// Detections with a lower score are ignored (-inf keeps all).
  double min_score = -1e300;
  /// Report the Kalman filter's corrected box (SORT) or the matched detection's own box.
  bool report_detection_box = false;
};

/// One reported object in one frame.
struct TrackedObject {
  int id = 0;          ///< track id, from 1, unique within the tracker's life
  Box box;             ///< the filtered box (or the detection's, see SortOptions)
  int detection = -1;  ///< index of the matched detection in the frame's input
};

/// SORT, frame by frame. Not thread-safe; one instance per video.
class Sort {
 public:
  explicit Sort(SortOptions options = {});
  ~Sort();
  Sort(Sort&&) noexcept;
  Sort& operator=(Sort&&) noexcept;

  /// Advances one frame with its detections (possibly none: call it for every frame, so tracks
  /// age). Returns the confirmed tracks matched in this frame.
  std::vector<TrackedObject> update(const std::vector<Box>& detections, const std::vector<double>& scores = {});

  /// Every track matched in the last update, confirmed or still tentative (for back-filling).
  const std::vector<TrackedObject>& matched() const { return matched_; }

  const SortOptions& options() const { return options_; }
  int frame_count() const { return frame_count_; }

 private:
  struct Filter;
  SortOptions options_;
  std::vector<std::unique_ptr<Filter>> filters_;
  std::vector<TrackedObject> matched_;
  int frame_count_ = 0, next_id_ = 1;
};

/// Matches detections to predicted boxes as SORT does: IoU matrix, Hungarian on -IoU, pairs
/// below the threshold rejected. Returns, for each detection, the index of its box or -1.
std::vector<int> associate_by_iou(const std::vector<Box>& detections, const std::vector<Box>& predicted,
                                  double iou_threshold);

/// A trajectory: one id's boxes over the frames where it was reported.
struct Trajectory {
  int id = 0;
  std::vector<int> frames;  ///< increasing
  std::vector<Box> boxes;
};

}  // namespace fvl::perception
