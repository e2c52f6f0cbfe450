#pragma once
// A moving scene codecs and optical flow can both work on: a smooth random texture (blurred
// noise: video codecs keep it, DIS matches it) sliding 2 px a frame, with a bright "car" box
// moving `box_step` px a frame from `box_x` on top.

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace fvl::test {

/// Frame `i` (0-based) of a scene of at most `frames` frames of `size`.
inline cv::Mat sliding_texture_frame(int i, cv::Size size, int frames, int box_x, int box_step) {
  static thread_local cv::Mat m;
  const cv::Size texture(size.width + 2 * frames, size.height);
  if (m.size() != texture) {
    m.create(texture, CV_8UC3);
    cv::RNG rng(7);
    rng.fill(m, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(m, m, {0, 0}, 4);
    cv::normalize(m, m, 20, 235, cv::NORM_MINMAX);
  }
  cv::Mat img = m(cv::Rect(2 * i, 0, size.width, size.height)).clone();
  cv::rectangle(img, cv::Rect(box_x + box_step * i, 90, 60, 40), cv::Scalar(250, 250, 250), cv::FILLED);
  return img;
}

}  // namespace fvl::test
