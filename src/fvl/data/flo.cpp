#include "fvl/data/flo.hpp"

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <opencv2/video/tracking.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"

namespace fvl {

namespace fs = std::filesystem;

namespace {
constexpr float kFloTag = 202021.25f;  // "PIEH" read as a little-endian float32
constexpr std::int32_t kMaxSide = 100000;
}  // namespace

cv::Mat read_flo(const fs::path& path) {
  const std::string where = path.string();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(where, "no such .flo file");
  const std::uintmax_t size = fs::file_size(path, ec);
  std::ifstream in(path, std::ios::binary);
  if (ec || !in) throw InputError(where, "cannot read the file");
  if (size < 12) throw InputError(where, fmt::format("too short for a .flo header ({} bytes)", size));
  float tag;
  std::int32_t w, h;
  char header[12];
  in.read(header, 12);
  if (!in) throw InputError(where, "cannot read the .flo header");
  std::memcpy(&tag, header, 4);
  std::memcpy(&w, header + 4, 4);
  std::memcpy(&h, header + 8, 4);
  if (tag != kFloTag) throw InputError(where, "not a Middlebury .flo file (bad PIEH tag)");
  if (w <= 0 || h <= 0 || w > kMaxSide || h > kMaxSide) throw InputError(where, fmt::format("bad image size {} x {}", w, h));
  const std::uintmax_t need = 12 + static_cast<std::uintmax_t>(w) * static_cast<std::uintmax_t>(h) * 8;
  if (size != need)
    throw InputError(where, fmt::format("{} x {} flow needs {} bytes, the file has {}", w, h, need, size));
  const cv::Mat flow = cv::readOpticalFlow(path.string());
  if (flow.rows != h || flow.cols != w || flow.type() != CV_32FC2) throw InputError(where, "cannot read the flow");
  return flow;
}

void write_flo(const fs::path& path, const cv::Mat& flow) {
  if (flow.type() != CV_32FC2 || flow.empty()) throw std::invalid_argument("write_flo: expected a CV_32FC2 map");
  cv::Mat out = flow.clone();
  out.forEach<cv::Vec2f>([](cv::Vec2f& p, const int*) {
    for (int c = 0; c < 2; ++c)
      if (!std::isfinite(p[c])) p[c] = 1e10f;
  });
  if (!path.parent_path().empty()) fs::create_directories(path.parent_path());
  const fs::path temp = temp_path_beside(path);
  errno = 0;
  const bool written = cv::writeOpticalFlow(temp.string(), out);
  const int e = errno;
  // OpenCV does not check the stream's close, where a full disk may show first: the length does.
  std::error_code ec;
  const std::uintmax_t need = 12 + static_cast<std::uintmax_t>(out.total()) * 8;
  if (!written || fs::file_size(temp, ec) != need || ec) {
    fs::remove(temp, ec);
    throw InputError(path.string(), std::string("cannot write: ") +
                                        (e ? std::strerror(e) : "the file came out short (a full disk?)") +
                                        "; the previous file, if any, is kept");
  }
  commit_file(temp, path);
}

}  // namespace fvl
