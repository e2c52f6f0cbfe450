#pragma once
// Where the camera frames come from, one at a time, in order: a folder of images, a video file
// (whatever OpenCV's FFmpeg backend decodes), a camera device (/dev/videoN through V4L2) or a
// network stream (rtsp://, http://, udp:// ...). The first two are recorded: every frame is
// delivered, as fast as it is taken, unless `realtime` replays them at their own frame rate, as a
// camera would deliver them. The last two are live, and so is a realtime replay: frames arrive on
// their own clock, and a frame not taken before the next one arrives is dropped (counted), so a
// slow consumer sees the latest frame, never a queue that grows without bound.
//
// Frame numbers: a folder's from its file names (perception::list_frames: consecutive), the
// others 1, 2, ... in capture order, dropped frames counted, so a dropped frame is a jump in the
// numbers the consumer sees.
//
// A stream that stops delivering (a camera unplugged, a network stream cut, a file truncated
// mid-stream) ends the stream: next() returns nothing and ended_early() says why; frames already
// delivered stay valid. A source that cannot be opened at all is an InputError naming it.

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

namespace fvl::pipeline {

enum class SourceKind { Folder, File, Device, Stream };
const char* to_string(SourceKind kind);

/// What `spec` names: a URL (scheme://...) is a Stream, /dev/videoN or a bare number a Device,
/// an existing file a File, anything else a Folder (which open() then checks).
SourceKind classify_source(const std::string& spec);

struct SourceOptions {
  std::string spec;
  /// Folder or File: deliver the frames at the frame rate (dropping those not taken in time).
  bool realtime = false;
  /// Frames per second: overrides the source's own (a folder states none: 10 then).
  std::optional<double> fps;
  /// Also give every frame in grey (Frame::gray): decoded as grey from a folder's images, as
  /// cv::imread does, converted from BGR otherwise.
  bool gray = true;
  /// Device and Stream: how long opening and each read may take before the source is given up.
  double timeout_seconds = 10;
};

struct Frame {
  int index = 0;       ///< 0, 1, ... among the frames delivered
  int number = 0;      ///< the frame's number (see above)
  /// When the frame was there to take (a live source: captured; a realtime replay: due; a
  /// recorded one: decoded).
  std::chrono::steady_clock::time_point arrival{};
  cv::Mat bgr;         ///< 8-bit BGR
  cv::Mat gray;        ///< 8-bit grey (SourceOptions::gray)
};

class FrameStream {
 public:
  /// Opens the source; InputError naming it when it cannot be opened or holds no frame.
  static std::unique_ptr<FrameStream> open(const SourceOptions& options);
  virtual ~FrameStream();

  /// The next frame, waiting for it; none at the end of the stream (or once stop() was called).
  /// An unreadable image of a folder is an InputError naming it (a folder is not a stream that
  /// ends on a bad file); a frame of another size than the first one too.
  virtual std::optional<Frame> next() = 0;
  /// Ends the stream: next() returns nothing from now on (a capture thread stops).
  virtual void stop() = 0;

  SourceKind kind() const { return kind_; }
  /// Frames arrive on their own clock (Device, Stream, a realtime replay).
  bool live() const { return kind_ == SourceKind::Device || kind_ == SourceKind::Stream || realtime_; }
  const std::string& spec() const { return spec_; }
  /// Frames per second: SourceOptions::fps, else the source's own, else 10.
  double fps() const { return fps_; }
  /// Whether fps() came from SourceOptions::fps or the source itself (a folder states none).
  bool fps_stated() const { return fps_stated_; }
  int width() const { return width_; }
  int height() const { return height_; }
  /// The number of frames, when known before reading them (a folder; a file's container count,
  /// which may be off by a few).
  std::optional<int> frame_count() const { return frame_count_; }
  /// Frames that arrived and were replaced by a later one before being taken.
  virtual int dropped() const { return 0; }
  /// Why the stream ended before its end, once it has ("" when it reached its end or runs on).
  virtual std::string ended_early() const { return ""; }
  /// "000042.png", "drive.mp4 frame 42", "/dev/video0 frame 42": for messages.
  virtual std::string describe(const Frame& frame) const;

 protected:
  SourceKind kind_ = SourceKind::Folder;
  std::string spec_;
  bool realtime_ = false;
  double fps_ = 10;
  bool fps_stated_ = false;
  int width_ = 0, height_ = 0;
  std::optional<int> frame_count_;
};

}  // namespace fvl::pipeline
