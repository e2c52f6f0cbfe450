#pragma once
// What `fvl predict` reads of a recorded drive: the camera frames of a folder, the detection file
// (boxes with track ids), an optional ego-pose file, and the flow feature O_t computed from the
// frames. Library calls, so that the demo and the CLI share them.
//
// The frames are read as `fvl extract` reads them (perception/frame_source.hpp: a folder by
// perception::list_frame_images, gaps allowed, or a video file). Frame numbers: an image's number
// is the run of digits at the end of its file stem (000001.png -> 1, frame_0042.jpg -> 42), the
// numbering of the detection file (MOT files are 1-based like the simulator's frames/000001.png;
// KITTI's image_02/NNNN/000000.png and its label and detector files are 0-based).
//
// O_t follows the one convention of data/track.hpp, as the simulator and `fvl extract` do: the
// motion from frame t-1 to frame t on frame t's grid (perception::FlowEstimator::causal_flow, DIS
// medium as fvl extract's default), pooled at X_t over geometry/roi_grid.hpp's sample points, each
// cell the mean of its bilinear samples, (u, v) pixels per frame. It needs frames t-1 and t only;
// a frame without a predecessor (the first) reuses the map of the pair (t, t+1).

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/data/detections.hpp"
#include "fvl/data/track.hpp"
#include "fvl/geometry/roi_grid.hpp"
#include "fvl/online/pictures.hpp"

namespace fvl::perception {
class FrameSource;
}

namespace fvl {

class ProgressBar;

/// Tracks of one video from detections that carry track ids (MOT ground truth, a tracker's
/// output): one Track per id, frames in order, gaps kept (a window never bridges them). A
/// detection with id -1 needs a tracker first: an InputError naming `where` that says so. Two
/// boxes of one id in one frame are an InputError too.
std::vector<Track> tracks_from_detections(const std::vector<Detection>& detections, const VideoInfo& video,
                                          const std::string& where);

/// Sets every track's ego poses from `poses`; a track frame without a pose is an InputError
/// naming `where` and the frame.
void attach_ego_poses(std::vector<Track>& tracks, const std::map<int, Pose2>& poses, const std::string& where);

/// O_t of a box from a CV_32FC2 flow map of its frame: the mean flow of each ROI cell
/// (perception::roi_pool_feature, checked for the map type and grid first).
FlowFeature pool_flow(const cv::Mat& flow, const Box& box, const RoiGridSpec& spec = {});

/// Computes O_t for every box of `tracks` (one video, the frames of `frames`), as above. Frames of the tracks missing from `frames` are an InputError naming the folder.
void compute_flow_features(std::vector<Track>& tracks, const std::map<int, std::filesystem::path>& frames,
                           const std::filesystem::path& dir, ProgressBar* progress = nullptr);
/// The same from any frame source (a folder, a video file: perception/frame_source.hpp).
void compute_flow_features(std::vector<Track>& tracks, perception::FrameSource& frames,
                           ProgressBar* progress = nullptr);

/// The files of one recorded drive for `fvl predict`.
struct DriveFiles {
  std::filesystem::path frames;      ///< folder of images (perception::list_frame_images), or a video file (frames 1, 2, ...)
  /// A track store (`fvl extract --out`): the video's tracks with their O_t and ego poses as
  /// extracted, each track's own later boxes its true future. Replaces `detections` and `poses`.
  std::filesystem::path store;
  std::filesystem::path detections;  ///< boxes with track ids (MOT), or detections (id -1, KITTI detector) to track
  std::filesystem::path truth;       ///< optional: true boxes with track ids (MOT), drawn as the true future
  std::filesystem::path poses;       ///< optional: ego poses (perception::read_ego_poses_by_frame); needed by -E models and Conv1D
  std::string video;                 ///< the video's name; empty: the frames folder's (its parent's when it is "frames")
  double fps = 0;                    ///< frames per second; 0: the video file's, else 10
};

/// `fvl predict`: reads the drive, tracks the detections with SORT when they carry no ids
/// (perception/tracker.hpp, its online output), computes O_t when a model reads it, runs every model online
/// over the tracks and draws them (draw_predictions). `options.truth` is set from `files.truth`.
/// With `files.store`, the tracks, O_t and ego poses are the store's (its video `files.video`, or
/// its only video) and each track's own future is the truth. Missing inputs a model needs are an
/// InputError naming the option (--poses) or the store.
PictureResult predict_drive(const DriveFiles& files, const std::vector<std::shared_ptr<Predictor>>& models,
                            PictureOptions options, ProgressBar* progress = nullptr);

}  // namespace fvl
