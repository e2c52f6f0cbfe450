#include "fvl/perception/frame_source.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"
#include "fvl/data/video_folder.hpp"

namespace fvl::perception {

namespace fs = std::filesystem;

struct FrameSource::Video {
  cv::VideoCapture capture;
  int next = 0;        ///< index of the frame the next capture.read() gives
  int cached = -1;     ///< index of `frame`
  cv::Mat frame;       ///< BGR

  void reopen(const fs::path& file) {
    capture.release();
    // FFmpeg alone: on a file it cannot open, CAP_ANY goes on to V4L2, GStreamer and gphoto2,
    // which probes the USB bus for a camera (half a second, warnings, and gphoto2 leaks).
    if (!capture.open(file.string(), cv::CAP_FFMPEG) || !capture.isOpened())
      throw InputError(file.string(), "cannot open the video (OpenCV VideoCapture)");
    next = 0;
  }
};

std::map<int, fs::path> list_frame_images(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir.string(), "no such folder of frames");
  static const std::set<std::string> kImage{".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff", ".webp"};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string ext = lowercase(e.path().extension().string());
    if (e.is_regular_file() && kImage.count(ext)) files.push_back(e.path());
  }
  if (files.empty()) throw InputError(dir.string(), "no images (png, jpg, bmp, ppm, pgm, tif, webp) in the folder");
  std::sort(files.begin(), files.end());
  // The number ending each name, or none.
  std::vector<std::optional<int>> numbers;
  for (const fs::path& f : files) {
    const std::string stem = f.stem().string();
    std::size_t b = stem.size();
    while (b > 0 && std::isdigit(static_cast<unsigned char>(stem[b - 1]))) --b;
    int number = 0;
    const auto r = std::from_chars(stem.data() + b, stem.data() + stem.size(), number);
    numbers.push_back(b < stem.size() && r.ec == std::errc() ? std::optional<int>(number) : std::nullopt);
  }
  std::map<int, fs::path> frames;
  if (std::none_of(numbers.begin(), numbers.end(), [](const auto& n) { return n.has_value(); })) {
    for (std::size_t i = 0; i < files.size(); ++i) frames.emplace(static_cast<int>(i) + 1, files[i]);
    return frames;
  }
  for (std::size_t i = 0; i < files.size(); ++i) {
    if (!numbers[i])
      throw InputError(files[i].string(), "an image without a frame number at the end of its name (000001.png)");
    const auto [it, inserted] = frames.emplace(*numbers[i], files[i]);
    if (!inserted)
      throw InputError(dir.string(), fmt::format("frame {} twice: {} and {}", *numbers[i], it->second.filename().string(),
                                                 files[i].filename().string()));
  }
  return frames;
}

FrameList list_frames(const fs::path& dir) {
  FrameList out;
  for (const auto& [number, file] : list_frame_images(dir)) {
    if (!out.numbers.empty() && number != out.numbers.back() + 1)
      throw InputError(file.string(), fmt::format("frame {} follows frame {}: frames must be consecutive", number,
                                                  out.numbers.back()));
    out.numbers.push_back(number);
    out.files.push_back(file);
  }
  return out;
}

FrameSource::FrameSource() = default;
FrameSource::FrameSource(FrameSource&&) noexcept = default;
FrameSource& FrameSource::operator=(FrameSource&&) noexcept = default;
FrameSource::~FrameSource() = default;

bool is_video_file(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec) && !fs::is_directory(path, ec);
}

FrameSource FrameSource::open(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path.string(), "no such folder of frames or video file");
  if (is_video_file(path)) return from_video(path);
  const FrameList list = list_frames(path);
  std::map<int, fs::path> files;
  for (std::size_t i = 0; i < list.files.size(); ++i) files.emplace(list.numbers[i], list.files[i]);
  return from_files(files, path);
}

FrameSource FrameSource::from_files(const std::map<int, fs::path>& files, const fs::path& dir) {
  if (files.empty()) throw InputError(dir.string(), "no images in the folder");
  FrameSource s;
  s.path_ = dir;
  for (const auto& [number, file] : files) {
    s.numbers_.push_back(number);
    s.files_.push_back(file);
  }
  // The size from the first image's header would do, but decoding it also checks it is one.
  const cv::Mat first = cv::imread(s.files_.front().string(), cv::IMREAD_UNCHANGED);
  if (first.empty()) throw InputError(s.files_.front().string(), "cannot read the image");
  s.width_ = first.cols;
  s.height_ = first.rows;
  return s;
}

FrameSource FrameSource::from_video(const fs::path& file) {
  FrameSource s;
  s.path_ = file;
  s.video_ = std::make_unique<Video>();
  Video& v = *s.video_;
  v.reopen(file);
  const double fps = v.capture.get(cv::CAP_PROP_FPS);
  if (std::isfinite(fps) && fps > 0) s.fps_ = fps;
  // Count by decoding: MP4 headers may state a rounded or missing count. Keep frame 0.
  cv::Mat frame;
  int n = 0;
  while (v.capture.read(frame)) {
    if (n == 0) {
      v.frame = frame.clone();
      v.cached = 0;
    }
    ++n;
  }
  if (n == 0) throw InputError(file.string(), "no frame could be decoded from the video");
  s.width_ = v.frame.cols;
  s.height_ = v.frame.rows;
  for (int i = 0; i < n; ++i) s.numbers_.push_back(i + 1);
  v.reopen(file);
  return s;
}

bool FrameSource::is_video() const { return video_ != nullptr; }
const fs::path& FrameSource::path() const { return path_; }

int FrameSource::index_of(int number) const {
  const auto it = std::lower_bound(numbers_.begin(), numbers_.end(), number);
  return it != numbers_.end() && *it == number ? static_cast<int>(it - numbers_.begin()) : -1;
}

std::string FrameSource::describe(int index) const {
  if (video_) return fmt::format("{} frame {}", path_.string(), numbers_.at(std::size_t(index)));
  return files_.at(std::size_t(index)).string();
}

std::string FrameSource::stem(int index) const {
  if (video_) return fmt::format("{:06d}", numbers_.at(std::size_t(index)));
  return files_.at(std::size_t(index)).stem().string();
}

cv::Mat FrameSource::read(int index, bool gray) {
  if (index < 0 || index >= size())
    throw InputError(path_.string(), fmt::format("no frame at position {} ({} frames)", index, size()));
  cv::Mat img;
  if (!video_) {
    img = cv::imread(files_[std::size_t(index)].string(), gray ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
    if (img.empty()) throw InputError(describe(index), "cannot read the image");
  } else {
    Video& v = *video_;
    if (v.cached != index) {
      if (index < v.next) v.reopen(path_);
      cv::Mat frame;
      while (v.next <= index) {
        if (!v.capture.read(frame) || frame.empty())
          throw InputError(describe(index), "cannot decode the frame (the video ends early or is damaged)");
        ++v.next;
      }
      v.frame = frame;
      v.cached = index;
    }
    img = v.frame;
    if (gray) {
      cv::Mat g;
      cv::cvtColor(img, g, img.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
      img = g;
    } else {
      img = img.clone();  // the caller may draw on it; the cache stays clean
    }
  }
  if (img.cols != width_ || img.rows != height_)
    throw InputError(describe(index), fmt::format("image is {} x {}, the first frame {} x {}", img.cols, img.rows,
                                                  width_, height_));
  return img;
}

cv::Mat FrameSource::read_number(int number, bool gray) {
  const int i = index_of(number);
  if (i < 0) throw InputError(path_.string(), fmt::format("no image of frame {}", number));
  return read(i, gray);
}

std::string default_video_name(const std::filesystem::path& frames) {
  std::filesystem::path dir = std::filesystem::absolute(frames).lexically_normal();
  if (dir.filename().empty()) dir = dir.parent_path();
  if (is_video_file(dir)) return dir.stem().string();
  const std::string name = dir.filename().string();
  return name == VideoFolder::kFrames || name == VideoFolder::kMotFrames || name == "image_02"
             ? dir.parent_path().filename().string()
             : name;
}

}  // namespace fvl::perception
