#pragma once
// Pictures of predictions, in the manner of the paper's qualitative figure (Fig. 4): on a camera
// frame, per vehicle, the observed past (the trail of box centres and the current box), each
// model's predicted future (the path of predicted centres and the box at the last predicted
// frame) and, when known, the true future, in distinct colours with a legend. The paper draws its
// best model in green and Conv1D in blue; the first two model colours here are the same. A
// sampling model's many futures are drawn as a fan of thin paths around its best guess.
// Frames go to PNG files and to an MP4 video (H.264 where this OpenCV can write it).

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "fvl/plot/plot.hpp"
#include "fvl/geometry/box.hpp"

namespace fvl::draw {

using Color = plot::Color;  ///< RGB

struct Style {
  Color past{255, 210, 0};    ///< yellow: the observed trail and the current box
  Color truth{235, 50, 50};   ///< red: the true future
  /// One per model, in the order given (the paper: best model green, Conv1D blue).
  std::vector<Color> models{{40, 205, 70}, {40, 125, 255}, {225, 80, 225}, {0, 215, 215}, {255, 145, 0}, {150, 150, 150}};
  /// Also draw the boxes of the intermediate future frames (thin), not only the last one.
  bool intermediate_boxes = false;
  /// Line widths and text size relative to a 1280-pixel-wide frame; 0: from the image width.
  double scale = 0;

  Color model_color(std::size_t m) const { return models.empty() ? truth : models[m % models.size()]; }
};

/// One model's prediction for one track: Y_{t+1..t+delta}.
struct ModelBoxes {
  std::size_t model = 0;       ///< index into Scene::models
  std::vector<Box> boxes;
  bool warming_up = false;     ///< predicted from fewer than tau frames: drawn thinner
  /// A sampling model's further futures (each Y_{t+1..t+delta}): thin translucent paths of
  /// centres with a dot where each ends, under the best guess `boxes`.
  std::vector<std::vector<Box>> samples = {};
};

/// What a frame shows of one track.
struct TrackScene {
  int id = 0;
  std::vector<Box> past;   ///< observed boxes, oldest first; the last one is the current box X_t
  std::vector<Box> truth;  ///< the true X_{t+1..}, as many as are known (may be empty)
  std::vector<ModelBoxes> predictions;
};

struct Scene {
  std::vector<std::string> models;  ///< legend names, in colour order
  std::vector<TrackScene> tracks;
  std::string caption;              ///< a line of text at the top (video, frame, time)
  double horizon_seconds = 1.0;     ///< the legend's "next 1.0 s"
  double past_seconds = 1.0;
};

/// Draws the scene onto a BGR 8-bit image, in place.
void draw_scene(cv::Mat& bgr, const Scene& scene, const Style& style = {});

/// Where draw_scene writes each track's id ("#12"): at a corner of its current box (above left
/// first), covering neither the legend nor an id already placed, nearest vehicle (tallest box)
/// first. A track with no free corner gets no label; its boxes are drawn all the same.
std::vector<std::pair<int, cv::Rect>> place_labels(const Scene& scene, cv::Size image, const Style& style = {});

/// The legend alone: its size in pixels for an image of width `width` (for tests and layout).
cv::Size legend_size(const Scene& scene, int width, const Style& style = {});

/// Writes `bgr` as a PNG atomically (temporary file beside it, then renamed).
void write_png(const std::filesystem::path& path, const cv::Mat& bgr);

/// A video file written frame by frame, committed (renamed into place) by close(): an
/// interrupted run leaves no half-written video under `path`. The codec is the first of H.264
/// ("avc1"), MPEG-4 part 2 ("mp4v") that this OpenCV / FFmpeg writes for .mp4; MJPG for .avi.
class VideoFile {
 public:
  VideoFile(const std::filesystem::path& path, cv::Size size, double fps);
  ~VideoFile();
  VideoFile(const VideoFile&) = delete;
  VideoFile& operator=(const VideoFile&) = delete;

  /// A frame of exactly the opened size, BGR 8-bit.
  void write(const cv::Mat& bgr);
  /// Finishes and moves the file into place; an error if no frame was written.
  void close();
  /// "avc1", "mp4v", "MJPG".
  const std::string& codec() const { return codec_; }
  int frames() const { return frames_; }

 private:
  struct Writer;
  std::unique_ptr<Writer> writer_;
  std::filesystem::path path_, temp_;
  cv::Size size_;
  std::string codec_;
  int frames_ = 0;
  bool closed_ = false;
};

}  // namespace fvl::draw
