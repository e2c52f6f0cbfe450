#include "fvl/perception/roi_pool.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fvl::perception {

cv::Vec2f bilinear(const cv::Mat& map, double x, double y) {
  const int x0 = std::clamp(static_cast<int>(std::floor(x)), 0, map.cols - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(y)), 0, map.rows - 1);
  const int x1 = std::min(x0 + 1, map.cols - 1), y1 = std::min(y0 + 1, map.rows - 1);
  const float ax = static_cast<float>(std::clamp(x - x0, 0.0, 1.0));
  const float ay = static_cast<float>(std::clamp(y - y0, 0.0, 1.0));
  const cv::Vec2f* r0 = map.ptr<cv::Vec2f>(y0);
  const cv::Vec2f* r1 = map.ptr<cv::Vec2f>(y1);
  const cv::Vec2f top = r0[x0] * (1 - ax) + r0[x1] * ax;
  const cv::Vec2f bottom = r1[x0] * (1 - ax) + r1[x1] * ax;
  return top * (1 - ay) + bottom * ay;
}

std::vector<float> roi_pool(const cv::Mat& motion, const Box& box, const RoiGridSpec& spec) {
  if (motion.type() != CV_32FC2 || motion.empty()) throw std::invalid_argument("roi_pool: expected a CV_32FC2 map");
  if (spec.cells <= 0 || spec.samples <= 0) throw std::invalid_argument("roi_pool: cells and samples must be positive");
  const auto points = roi_sample_points(box, spec, motion.cols, motion.rows);
  const int per_cell = spec.samples * spec.samples, cells = spec.cells * spec.cells;
  std::vector<float> out(static_cast<std::size_t>(cells) * 2, 0.0f);
  for (int c = 0; c < cells; ++c) {
    double su = 0, sv = 0;
    int n = 0;
    for (int k = 0; k < per_cell; ++k) {
      const auto& p = points[static_cast<std::size_t>(c) * per_cell + k];
      const cv::Vec2f m = bilinear(motion, p[0], p[1]);
      if (!std::isfinite(m[0]) || !std::isfinite(m[1]) || std::abs(m[0]) > 1e9f || std::abs(m[1]) > 1e9f) continue;
      su += m[0];
      sv += m[1];
      ++n;
    }
    if (n > 0) {
      out[2 * c] = static_cast<float>(su / n);
      out[2 * c + 1] = static_cast<float>(sv / n);
    }
  }
  return out;
}

FlowFeature roi_pool_feature(const cv::Mat& motion, const Box& box, const RoiGridSpec& spec) {
  if (spec.cells != kFlowGrid) throw std::invalid_argument("roi_pool_feature: O_t needs a 5x5 grid");
  const std::vector<float> v = roi_pool(motion, box, spec);
  FlowFeature f;
  std::copy(v.begin(), v.end(), f.begin());
  return f;
}

}  // namespace fvl::perception
