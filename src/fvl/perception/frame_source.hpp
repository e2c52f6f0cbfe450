#pragma once
// A video's frames, from a folder of images or a video file (MP4, AVI, MKV: whatever OpenCV's
// VideoCapture opens), behind one interface, so that `fvl detect`, `fvl extract` and
// `fvl predict` take `--frames DIR` and `--video FILE` alike.
//
// Frames are addressed by index (0, 1, ... in order) and carry a frame number, the numbering of
// the detection files: a folder's from its file names (list_frame_images below), a video's 1, 2, ... (MOT's 1-based numbering, as `fvl detect --video` writes it).
// A video decodes forward only: reading indices in increasing order costs one decode each, the
// last frame read is kept, and going back re-opens the file and decodes from the start.

#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace fvl::perception {

/// The images of a folder by frame number: the one listing rule of every command that reads a
/// folder of frames (fvl extract, vo, perception-eval, predict). Files with an image extension
/// (.png .jpg .jpeg .bmp .ppm .pgm .tif .tiff .webp, any case), each numbered by the digits that
/// end its name (000001.png -> 1, frame_0042.jpg -> 42, KITTI's 000000.png -> 0); a folder where
/// no name ends in digits is numbered 1, 2, ... in name order. Gaps are allowed. InputError naming
/// the folder or the file: no such folder, no image, an image without a number among numbered
/// ones, two images with one number.
std::map<int, std::filesystem::path> list_frame_images(const std::filesystem::path& dir);

/// The images of a folder as consecutive frames, what extraction and VO need (their flow and
/// motion run over each pair t-1, t): list_frame_images, and a gap is an InputError naming the
/// file after it.
struct FrameList {
  std::vector<std::filesystem::path> files;
  std::vector<int> numbers;  ///< strictly increasing, consecutive
};
FrameList list_frames(const std::filesystem::path& dir);

class FrameSource {
 public:
  /// A folder of images (list_frames: consecutive frames) or a video file. InputError naming the
  /// path when it is neither, cannot be opened, or holds no frame.
  static FrameSource open(const std::filesystem::path& path);
  /// The images of a folder as the caller listed them, by frame number (list_frame_images, which
  /// allows gaps, for fvl predict). `dir` names the folder in errors.
  static FrameSource from_files(const std::map<int, std::filesystem::path>& files, const std::filesystem::path& dir);
  /// A video file; its frames are counted by decoding it once (container frame counts are not
  /// always right).
  static FrameSource from_video(const std::filesystem::path& file);

  FrameSource(FrameSource&&) noexcept;
  FrameSource& operator=(FrameSource&&) noexcept;
  ~FrameSource();

  bool is_video() const;
  const std::filesystem::path& path() const;
  int size() const { return static_cast<int>(numbers_.size()); }
  /// Frame numbers by index, strictly increasing.
  const std::vector<int>& numbers() const { return numbers_; }
  /// Index of a frame number, or -1.
  int index_of(int number) const;
  /// The first frame's size (every frame must have it: read() checks).
  int width() const { return width_; }
  int height() const { return height_; }
  /// The file's frame rate (videos that state one); none for a folder.
  std::optional<double> fps() const { return fps_; }

  /// Frame `index` as BGR 8-bit, or grey 8-bit with `gray` (a folder's images are then decoded as
  /// grey, as cv::imread does). InputError naming the file (and the frame of a video) when it
  /// cannot be read or differs in size from the first frame.
  cv::Mat read(int index, bool gray = false);
  /// The frame with number `number`; InputError naming the source when there is none.
  cv::Mat read_number(int number, bool gray = false);
  /// "000042.png" for a folder, "drive.mp4 frame 42" for a video: for messages.
  std::string describe(int index) const;
  /// A file stem per frame: the image's (folder), the number as 6 digits (video). Precomputed
  /// flow files are looked up by it.
  std::string stem(int index) const;

 private:
  FrameSource();
  struct Video;
  std::filesystem::path path_;
  std::vector<std::filesystem::path> files_;  ///< folder: one per frame
  std::vector<int> numbers_;
  std::unique_ptr<Video> video_;              ///< set for a video file
  int width_ = 0, height_ = 0;
  std::optional<double> fps_;
};

/// True when `path` names a file (not a folder): FrameSource::open then reads it as a video.
bool is_video_file(const std::filesystem::path& path);

/// The name a video gets when none is given: a video file's stem, a frames folder's name, or its
/// parent's when the folder is called frames/ (the simulator's), img1/ (MOT's) or image_02/ (KITTI's).
std::string default_video_name(const std::filesystem::path& frames);

}  // namespace fvl::perception
