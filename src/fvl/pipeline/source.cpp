#include "fvl/pipeline/source.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <map>
#include <mutex>
#include <regex>
#include <thread>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/perception/frame_source.hpp"

namespace fvl::pipeline {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const char* to_string(SourceKind kind) {
  switch (kind) {
    case SourceKind::Folder: return "folder";
    case SourceKind::File: return "file";
    case SourceKind::Device: return "device";
    case SourceKind::Stream: return "stream";
  }
  return "?";
}

SourceKind classify_source(const std::string& spec) {
  static const std::regex url(R"(^[A-Za-z][A-Za-z0-9+.-]*://.+)");
  static const std::regex device(R"(^(/dev/video[0-9]+|[0-9]+)$)");
  if (std::regex_match(spec, url)) return SourceKind::Stream;
  if (std::regex_match(spec, device)) return SourceKind::Device;
  if (perception::is_video_file(spec)) return SourceKind::File;
  return SourceKind::Folder;
}

FrameStream::~FrameStream() = default;

std::string FrameStream::describe(const Frame& frame) const { return fmt::format("{} frame {}", spec_, frame.number); }

namespace {

cv::Mat to_gray(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, bgr.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return g;
}

// --- Recorded sources: every frame, on demand --------------------------------------------------

class FolderStream : public FrameStream {
 public:
  explicit FolderStream(const SourceOptions& o) : gray_(o.gray) {
    kind_ = SourceKind::Folder;
    spec_ = o.spec;
    const auto list = perception::list_frames(o.spec);
    for (std::size_t i = 0; i < list.files.size(); ++i) files_.emplace(list.numbers[i], list.files[i]);
    next_ = files_.begin();
    fps_ = o.fps.value_or(10.0);
    fps_stated_ = o.fps.has_value();
    frame_count_ = static_cast<int>(files_.size());
    const cv::Mat first = cv::imread(files_.begin()->second.string(), cv::IMREAD_UNCHANGED);
    if (first.empty()) throw InputError(files_.begin()->second.string(), "cannot read the image");
    width_ = first.cols;
    height_ = first.rows;
  }

  std::optional<Frame> next() override {
    if (stopped_ || next_ == files_.end()) return std::nullopt;
    const auto [number, file] = *next_++;
    Frame f;
    f.index = index_++;
    f.number = number;
    f.bgr = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (f.bgr.empty()) throw InputError(file.string(), "cannot read the image");
    if (gray_) f.gray = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
    if (f.bgr.cols != width_ || f.bgr.rows != height_)
      throw InputError(file.string(), fmt::format("image is {} x {}, the first frame {} x {}", f.bgr.cols, f.bgr.rows,
                                                  width_, height_));
    f.arrival = Clock::now();
    return f;
  }
  void stop() override { stopped_ = true; }
  std::string describe(const Frame& frame) const override {
    const auto it = files_.find(frame.number);
    return it != files_.end() ? it->second.string() : FrameStream::describe(frame);
  }

 private:
  std::map<int, fs::path> files_;
  std::map<int, fs::path>::const_iterator next_;
  bool gray_;
  bool stopped_ = false;
  int index_ = 0;
};

// A cv::VideoCapture read frame by frame: a file, a camera, a network stream.
class CaptureStream : public FrameStream {
 public:
  CaptureStream(const SourceOptions& o, SourceKind kind) : gray_(o.gray) {
    kind_ = kind;
    spec_ = o.spec;
    const int ms = static_cast<int>(std::lround(o.timeout_seconds * 1000));
    bool opened = false;
    // One backend each: on a file it cannot open, CAP_ANY goes on to V4L2, GStreamer and gphoto2,
    // which probes the USB bus for a camera (half a second, warnings, a leak).
    if (kind == SourceKind::Device) {
      const std::string path = std::isdigit(static_cast<unsigned char>(spec_.front())) ? "/dev/video" + spec_ : spec_;
      std::error_code ec;
      if (!fs::exists(path, ec)) throw InputError(spec_, "no such camera device");
      opened = capture_.open(path, cv::CAP_V4L2);
    } else if (kind == SourceKind::Stream) {
      opened = capture_.open(spec_, cv::CAP_FFMPEG, {cv::CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv::CAP_PROP_READ_TIMEOUT_MSEC, ms});
    } else {
      opened = capture_.open(spec_, cv::CAP_FFMPEG);
    }
    if (!opened || !capture_.isOpened())
      throw InputError(spec_, kind == SourceKind::Device   ? "cannot open the camera device (V4L2)"
                              : kind == SourceKind::Stream ? "cannot open the network stream (FFmpeg)"
                                                           : "cannot open the video (OpenCV VideoCapture, FFmpeg)");
    const double fps = capture_.get(cv::CAP_PROP_FPS);
    const bool stated = std::isfinite(fps) && fps > 0;
    fps_ = o.fps.value_or(stated ? fps : 10.0);
    fps_stated_ = o.fps.has_value() || stated;
    if (kind == SourceKind::File) {
      const double n = capture_.get(cv::CAP_PROP_FRAME_COUNT);
      if (std::isfinite(n) && n > 0) frame_count_ = static_cast<int>(n);
    }
    if (!capture_.read(first_) || first_.empty())
      throw InputError(spec_, kind == SourceKind::File ? "no frame could be decoded from the video"
                                                       : "opened, but delivered no frame");
    width_ = first_.cols;
    height_ = first_.rows;
    first_arrival_ = Clock::now();
  }

  std::optional<Frame> next() override {
    if (stopped_ || ended_) return std::nullopt;
    Frame f;
    if (!first_.empty()) {
      f.bgr = std::move(first_);
      first_ = cv::Mat();
      f.arrival = first_arrival_;
    } else if (!capture_.read(f.bgr) || f.bgr.empty()) {
      ended_ = true;
      if (kind_ != SourceKind::File)
        why_ = fmt::format("{} stopped delivering frames after {} frames", kind_ == SourceKind::Device ? "the camera" : "the stream", captured_);
      else if (frame_count_ && captured_ < *frame_count_ - 1)
        why_ = fmt::format("the video could not be decoded past frame {} of the {} its container states (truncated or "
                           "damaged)", captured_, *frame_count_);
      return std::nullopt;
    } else {
      f.arrival = Clock::now();
    }
    ++captured_;
    f.index = index_++;
    f.number = captured_;
    if (f.bgr.channels() == 4) cv::cvtColor(f.bgr, f.bgr, cv::COLOR_BGRA2BGR);
    if (f.bgr.cols != width_ || f.bgr.rows != height_)
      throw InputError(describe(f), fmt::format("image is {} x {}, the first frame {} x {}", f.bgr.cols, f.bgr.rows,
                                                width_, height_));
    if (gray_) f.gray = to_gray(f.bgr);
    return f;
  }
  void stop() override { stopped_ = true; }
  std::string ended_early() const override { return why_; }

 private:
  cv::VideoCapture capture_;
  cv::Mat first_;
  Clock::time_point first_arrival_;
  bool gray_;
  bool stopped_ = false, ended_ = false;
  int index_ = 0, captured_ = 0;
  std::string why_;
};

// --- Live: frames on their own clock, the latest one kept ---------------------------------------

// A capture thread reads `inner` (a camera or stream as fast as it delivers; a recorded source at
// its frame rate) into a one-frame mailbox; a frame still in the mailbox when the next arrives is
// dropped. Frame numbers and arrival times are the capture's, so a drop shows as a jump.
class LiveStream : public FrameStream {
 public:
  LiveStream(std::unique_ptr<FrameStream> inner, bool paced) : inner_(std::move(inner)), paced_(paced) {
    kind_ = inner_->kind();
    spec_ = inner_->spec();
    realtime_ = paced;
    fps_ = inner_->fps();
    fps_stated_ = inner_->fps_stated();
    width_ = inner_->width();
    height_ = inner_->height();
    frame_count_ = inner_->frame_count();
  }
  ~LiveStream() override {
    stop();
    if (thread_.joinable()) thread_.join();
  }

  std::optional<Frame> next() override {
    // The capture starts when the consumer is ready for its first frame (a model to load, a
    // detector to build): a realtime replay is then not behind before it began.
    if (!thread_.joinable() && !stopping_) thread_ = std::thread([this] { capture(); });
    std::unique_lock lock(mutex_);
    ready_.wait(lock, [&] { return slot_.has_value() || done_ || (stopping_ && !thread_.joinable()); });
    if (!slot_) {
      if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
      return std::nullopt;
    }
    Frame f = std::move(*slot_);
    slot_.reset();
    f.index = index_++;
    return f;
  }
  void stop() override {
    stopping_ = true;
    inner_->stop();
  }
  int dropped() const override { return dropped_.load(); }
  std::string ended_early() const override {
    std::lock_guard lock(mutex_);
    return why_;
  }
  std::string describe(const Frame& frame) const override { return inner_->describe(frame); }

 private:
  void capture() {
    const auto start = Clock::now();
    try {
      while (!stopping_) {
        std::optional<Frame> f = inner_->next();
        if (!f) break;
        if (paced_) {
          // Frame i is due i / fps after the start; it is not there before.
          const auto due = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(f->index / fps_));
          std::this_thread::sleep_until(due);
          f->arrival = due;  // when a camera would have delivered it
        }
        std::lock_guard lock(mutex_);
        if (slot_) ++dropped_;
        slot_ = std::move(f);
        ready_.notify_one();
      }
      std::lock_guard lock(mutex_);
      why_ = inner_->ended_early();
    } catch (...) {
      std::lock_guard lock(mutex_);
      error_ = std::current_exception();
    }
    std::lock_guard lock(mutex_);
    done_ = true;
    ready_.notify_all();
  }

  std::unique_ptr<FrameStream> inner_;
  bool paced_;
  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::optional<Frame> slot_;
  bool done_ = false;
  std::exception_ptr error_;
  std::string why_;
  std::atomic<bool> stopping_{false};
  std::atomic<int> dropped_{0};
  int index_ = 0;
};

}  // namespace

std::unique_ptr<FrameStream> FrameStream::open(const SourceOptions& o) {
  if (o.spec.empty()) throw InputError("source", "no frames given (a folder of images, a video file, /dev/videoN or a URL)");
  if (o.fps && !(*o.fps > 0 && std::isfinite(*o.fps)))
    throw InputError(setting("fps"), fmt::format("the frame rate must be positive, got {}", *o.fps));
  const SourceKind kind = classify_source(o.spec);
  std::unique_ptr<FrameStream> s;
  if (kind == SourceKind::Folder) {
    std::error_code ec;
    if (!fs::exists(o.spec, ec)) throw InputError(o.spec, "no such folder of frames, video file, camera device or URL");
    s = std::make_unique<FolderStream>(o);
  } else {
    s = std::make_unique<CaptureStream>(o, kind);
  }
  const bool live = kind == SourceKind::Device || kind == SourceKind::Stream;
  if (live || o.realtime) return std::make_unique<LiveStream>(std::move(s), /*paced=*/!live);
  return s;
}

}  // namespace fvl::pipeline
