#include "fvl/data/box_noise.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fvl/core/error.hpp"
#include "fvl/core/quantile.hpp"
#include "fvl/geometry/box.hpp"

namespace fvl {
using nlohmann::json;

namespace {

// 1.4826 x the median absolute deviation: the std of a Gaussian, blind to the tails.
double box_noise_robust_std(const std::vector<double>& v) {
  const double m = quantile(v, 0.5);
  std::vector<double> d;
  d.reserve(v.size());
  for (double x : v) d.push_back(std::abs(x - m));
  return 1.4826 * quantile(std::move(d), 0.5);
}

std::array<double, 4> residual(const Box& t, const Box& r) {
  return {(t.cx - r.cx) / r.w, (t.cy - r.cy) / r.h, std::log(t.w / r.w), std::log(t.h / r.h)};
}

struct BoxAt {
  int track;  // index in its TrackSet
  Box box;
};

// The observed boxes of `set` by (video, frame).
std::map<std::pair<std::string, int>, std::vector<BoxAt>> boxes_by_frame(const TrackSet& set) {
  std::map<std::pair<std::string, int>, std::vector<BoxAt>> out;
  for (std::size_t k = 0; k < set.tracks.size(); ++k) {
    const Track& t = set.tracks[k];
    for (std::size_t i = 0; i < t.size(); ++i)
      if (!t.is_interpolated(i)) out[{t.video, t.frames[i]}].push_back({static_cast<int>(k), t.boxes[i]});
  }
  return out;
}

}  // namespace

BoxNoise measure_box_noise(const TrackSet& tracked, const TrackSet& reference, const std::string& where,
                           double min_iou) {
  const auto ref = boxes_by_frame(reference);
  // (tracker track, frame) -> (reference track, residual)
  std::map<std::pair<int, int>, std::pair<int, std::array<double, 4>>> matches;
  for (const auto& [key, boxes] : boxes_by_frame(tracked)) {
    const auto r = ref.find(key);
    if (r == ref.end()) continue;
    std::vector<std::tuple<double, std::size_t, std::size_t>> pairs;  // IoU, tracker box, reference box
    for (std::size_t i = 0; i < boxes.size(); ++i)
      for (std::size_t j = 0; j < r->second.size(); ++j)
        if (const double o = iou(boxes[i].box, r->second[j].box); o >= min_iou) pairs.emplace_back(o, i, j);
    std::sort(pairs.begin(), pairs.end(), [](const auto& a, const auto& b) {
      return std::get<0>(a) != std::get<0>(b) ? std::get<0>(a) > std::get<0>(b) : a < b;
    });
    std::vector<bool> used_t(boxes.size()), used_r(r->second.size());
    for (const auto& [o, i, j] : pairs) {
      if (used_t[i] || used_r[j]) continue;
      used_t[i] = used_r[j] = true;
      matches[{boxes[i].track, key.second}] = {r->second[j].track, residual(boxes[i].box, r->second[j].box)};
    }
  }
  if (matches.empty())
    throw InputError(where, fmt::format("no tracker box overlaps a reference box of its frame by IoU {} or more (are "
                                        "they of the same videos?)",
                                        min_iou));
  BoxNoise n;
  n.min_iou = min_iou;
  n.matched = matches.size();
  std::array<std::vector<double>, 4> res, diff;
  for (const auto& [key, m] : matches) {
    for (int c = 0; c < 4; ++c) res[c].push_back(m.second[c]);
    const auto prev = matches.find({key.first, key.second - 1});
    if (prev == matches.end() || prev->second.first != m.first) continue;
    for (int c = 0; c < 4; ++c) diff[c].push_back(m.second[c] - prev->second.second[c]);
  }
  n.pairs = diff[0].size();
  for (int c = 0; c < 4; ++c) {
    n.median[c] = quantile(res[c], 0.5);
    n.spread[c] = box_noise_robust_std(res[c]);
    const double d = box_noise_robust_std(diff[c]), centre = quantile(diff[c], 0.5);
    n.jitter[c] = d / std::sqrt(2.0);
    n.lag1[c] = 1 - (n.jitter[c] * n.jitter[c]) / (n.spread[c] * n.spread[c]);
    double beyond = 0, squares = 0;
    for (double x : diff[c])
      if (std::abs(x - centre) > 3 * d) ++beyond, squares += (x - centre) * (x - centre);
    n.tails[c] = diff[c].empty() ? std::nan("") : beyond / static_cast<double>(diff[c].size());
    n.tail_rms[c] = beyond > 0 ? std::sqrt(squares / beyond) / d : std::nan("");
  }
  return n;
}

std::string BoxNoise::train_options() const {
  return fmt::format("--jitter {:.2g} --jitter-size {:.2g} --jitter-outliers {:.2g}", (jitter[0] + jitter[1]) / 2,
                     (jitter[2] + jitter[3]) / 2, std::min(tails[0], tails[1]));
}

std::string BoxNoise::format_text() const {
  std::string s = fmt::format("box noise against the reference: {} boxes matched (IoU >= {:g}), {} consecutive pairs\n",
                              matched, min_iou, pairs);
  s += fmt::format("  {:<34}{:>12}{:>12}{:>12}{:>12}\n", "", "centre x/w", "centre y/h", "log w", "log h");
  const auto row = [&](const char* name, const std::array<double, 4>& v, double scale, const char* spec) {
    s += fmt::format("  {:<34}", name);
    for (double x : v) s += fmt::format(fmt::runtime(spec), scale * x);
    s += "\n";
  };
  row("median residual (bias)", median, 1, "{:>12.4f}");
  row("robust std of the residual", spread, 1, "{:>12.4f}");
  row("frame to frame (per-frame std)", jitter, 1, "{:>12.4f}");
  row("lag-1 autocorrelation", lag1, 1, "{:>12.2f}");
  row("differences beyond 3 std, %", tails, 100, "{:>12.1f}");
  row("  their rms / std", tail_rms, 1, "{:>12.1f}");
  s += "as fvl train options: " + train_options() + "\n";
  return s;
}

json BoxNoise::to_json() const {
  const auto nums = [](const std::array<double, 4>& v) {
    json a = json::array();
    for (double x : v) a.push_back(std::isfinite(x) ? json(x) : json(nullptr));
    return a;
  };
  return {{"min_iou", min_iou},       {"matched", matched},         {"pairs", pairs},
          {"coordinates", {"cx/w", "cy/h", "log w", "log h"}},
          {"median", nums(median)},   {"robust_std", nums(spread)}, {"frame_to_frame", nums(jitter)},
          {"lag1", nums(lag1)},       {"tails", nums(tails)},       {"tail_rms", nums(tail_rms)},
          {"train_options", train_options()}};
}

}  // namespace fvl
