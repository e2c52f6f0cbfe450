#pragma once
// Per-frame object detections (or ground-truth boxes) in the text formats users hold:
// - MOT Challenge: `frame,id,x,y,w,h,score,cls,vis[,...]`, comma separated, 1-based frames,
//   (x, y) the top-left corner; detections have id -1, ground truth a track id.
// - KITTI-style detector output as in kitti-tracking/pointrcnn_car (docs/DATA.md):
//   `frame,type,x1,y1,x2,y2,score,h,w,l,X,Y,Z,rotation_y,alpha`, 0-based frames.

#include <filesystem>
#include <string>
#include <vector>

#include "fvl/data/track.hpp"
#include "fvl/geometry/box.hpp"

namespace fvl {

struct Detection {
  int frame = 0;           ///< frame number as in the file
  int id = -1;             ///< track id (ground truth), -1 for a detection
  Box box;                 ///< pixels
  double score = 1.0;      ///< detector confidence
  int class_id = -1;       ///< MOT class / KITTI type code, -1 unknown
  double visibility = -1;  ///< visible fraction 0..1 (ground truth), -1 unknown
  long line = 0;           ///< line of the file it was read from (0: not read from a file)
};

enum class DetectionFormat { Auto, Mot, KittiDetector };

/// Reads a detection file; Auto picks the format from the first data line's field count (6 to 10:
/// MOT, 15: KITTI detector) and every later line must have as many. Empty lines and lines
/// starting with '#' are skipped. A malformed line, NaN or a box of non-positive size is an
/// InputError "<file>:<line>: ..." (and nothing is returned), with one exception: a KITTI-detector
/// box of exactly zero width or height (x1 == x2 or y1 == y2, a 3-D box projected outside the
/// image and clipped to its border, as on 5 PointRCNN lines) is skipped. The accepted MOT
/// variants (6, 7, 9 and 10 fields, MOT15/16/17/20) are listed in detections.cpp.
std::vector<Detection> read_detections(const std::filesystem::path& file,
                                       DetectionFormat format = DetectionFormat::Auto);

/// Writes MOT Challenge text atomically: `frame,id,x,y,w,h,score,class,visibility` per line,
/// sorted by frame then id.
void write_mot(const std::filesystem::path& file, std::vector<Detection> detections);

/// Tracks of one video from boxes that carry track ids (MOT ground truth, a tracker's output):
/// one Track per id, frames in order, gaps kept (a window never bridges them). A box with id -1
/// needs a tracker first: an InputError naming `where` that says so. Two boxes of one id in one
/// frame are an InputError too.
std::vector<Track> tracks_from_detections(const std::vector<Detection>& detections, const VideoInfo& video,
                                          const std::string& where);

}  // namespace fvl
