#pragma once
// SORT's frame-by-frame output assembled into tracks, as they grow: the one place where the
// tracker's matches become the boxes X_t of a track (data/track.hpp), for the track store and for
// the online predictor alike.
//
// Each frame the builder runs SORT (perception/tracker.hpp) on the frame's detections and appends
// to each matched track its box at this frame:
//  - back-filling (`backfill`): a track also keeps the frames where it was matched while SORT
//    still held it tentative (the min_hits frames before its confirmation, and those after a
//    missed frame reset its hit streak). These boxes are each the match of their own frame, so
//    they are causal; without back-filling only the frames SORT reported are kept, SORT's exact
//    online output.
//  - gap filling (`fill_gaps`): when a track is matched again after missing at most `fill_gaps`
//    frames, the missed frames get boxes interpolated linearly between the last box before and
//    this one. They are filled *now*, at the frame that ends the gap, since they use its box: an
//    interpolated box is never seen before the frame that ended its gap (Track::interpolated). A
//    longer gap stays: the track is then two runs, never bridged.
// The final tracks (finish()) are the tracks SORT confirmed at some frame, with every kept box,
// longer than a minimum: what the batch rule (track_detections() with back-filling, then
// fill_track_gaps()) gives over the whole video, box for box.
//
// Each kept box has a slot for its O_t (set_flow), which the caller pools from the flow map of
// the box's own frame: the current frame's map for the boxes appended now, the maps of the gap's
// frames for the filled ones (so the caller keeps the maps of the last fill_gaps frames).

#include <cstdint>
#include <map>
#include <vector>

#include "fvl/data/detections.hpp"
#include "fvl/data/track.hpp"
#include "fvl/perception/tracker.hpp"

namespace fvl::perception {

struct TrackBuilderOptions {
  SortOptions sort;
  bool backfill = true;  ///< keep a track's tentative frames (see above)
  /// Frames a track missed filled by interpolation, up to this many in a row; 0 keeps the gaps.
  int fill_gaps = 3;
  /// Boxes kept per track; 0 keeps all (a track store needs them). A live predictor needs only
  /// the last few, and with a limit the builder also forgets tracks SORT can no longer match, so
  /// its memory stays bounded over an endless drive.
  int retain = 0;
};

/// One kept box of a track.
struct TrackEntry {
  int frame = 0;
  Box box;
  bool interpolated = false;  ///< filled in a gap (see above)
  bool has_flow = false;
  FlowFeature flow{};         ///< O_t, once set_flow() gave it
};

/// What one frame added to one track: its box at this frame, and the boxes filled in now for
/// the frames it missed just before (the last `filled` entries before the current one).
struct TrackUpdate {
  int id = 0;
  Box box;
  /// SORT has reported the track at this frame or an earlier one (a track that was never
  /// confirmed is dropped by finish(); a live predictor should not show it yet).
  bool confirmed = false;
  int filled = 0;
};

class TrackBuilder {
 public:
  explicit TrackBuilder(TrackBuilderOptions options = {});

  /// Advances one frame. Frames must be consecutive (call it for frames without detections too,
  /// so that tracks age). Returns the tracks that got a box at this frame, by increasing id; valid
  /// until the next call.
  const std::vector<TrackUpdate>& update(int frame, const std::vector<Box>& boxes,
                                         const std::vector<double>& scores = {});

  /// The kept boxes of track `id`, oldest first (with `retain`, the last ones only).
  const std::vector<TrackEntry>& entries(int id) const;
  /// Sets O_t of track `id`'s box at `frame` (an entry kept and still retained).
  void set_flow(int id, int frame, const FlowFeature& flow);

  /// The tracks SORT confirmed, with at least `min_frames` boxes (1 if less), by increasing id.
  /// Their boxes, interpolated flags and, when every box has one, O_t; ego poses and video
  /// fields are the caller's.
  std::vector<Track> finish(int min_frames) const;

  int last_frame() const { return last_frame_; }
  const TrackBuilderOptions& options() const { return options_; }

 private:
  struct Built {
    bool confirmed = false;
    std::vector<TrackEntry> entries;
    int dropped = 0;  ///< entries forgotten under `retain`
  };
  TrackBuilderOptions options_;
  Sort sort_;
  std::map<int, Built> tracks_;
  std::vector<TrackUpdate> updates_;
  int last_frame_ = 0;
  bool started_ = false;
};

/// The box a fraction `s` of the way from `a` to `b` (each of cx, cy, w, h linearly): the gap
/// filling's interpolation.
Box interpolate_box(const Box& a, const Box& b, double s);

/// SORT over a whole video's detections, frames `first_frame`..`last_frame` (frames without
/// detections still advance the tracker): the builder's tracks without gap filling. With
/// `backfill`, a confirmed track also keeps the frames where it was matched while still tentative;
/// without, the output is exactly SORT's online output.
std::vector<Trajectory> track_detections(const std::vector<Detection>& detections, int first_frame,
                                         int last_frame, const SortOptions& options, bool backfill);

/// The batch gap filling of a whole trajectory: linearly interpolated boxes where `t` skips at
/// most `max_gap` frames in a row (longer gaps stay: the track is then two runs, never bridged).
/// Returns, per frame of the filled trajectory, 1 where the box was interpolated. The builder
/// fills the same boxes frame by frame.
std::vector<std::uint8_t> fill_track_gaps(Trajectory& t, int max_gap);

}  // namespace fvl::perception
