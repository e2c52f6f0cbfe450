#include "fvl/perception/mot_metrics.hpp"

#include <algorithm>
#include <map>
#include <set>

#include "fvl/perception/assignment.hpp"

namespace fvl::perception {

MotCounts& MotCounts::operator+=(const MotCounts& o) {
  frames += o.frames;
  truth += o.truth;
  hypotheses += o.hypotheses;
  matches += o.matches;
  misses += o.misses;
  false_positives += o.false_positives;
  id_switches += o.id_switches;
  fragmentations += o.fragmentations;
  iou_sum += o.iou_sum;
  idtp += o.idtp;
  idfp += o.idfp;
  idfn += o.idfn;
  targets += o.targets;
  mostly_tracked += o.mostly_tracked;
  mostly_lost += o.mostly_lost;
  return *this;
}

double fraction_inside(const Box& a, const Box& region) {
  const double area = a.area();
  if (area <= 0) return 0.0;
  const double w = std::min(a.x2(), region.x2()) - std::max(a.x1(), region.x1());
  const double h = std::min(a.y2(), region.y2()) - std::max(a.y1(), region.y1());
  return (w > 0 && h > 0) ? w * h / area : 0.0;
}

namespace {

// The largest number of pairs with IoU >= threshold, and among those the largest total IoU:
// invalid pairs cost more than any set of valid ones, so they are taken only when nothing else
// is left, and are then discarded. Returns, per row, the column or -1.
std::vector<int> match_by_iou(const std::vector<const Box*>& rows, const std::vector<const Box*>& cols,
                              double threshold) {
  const int n = static_cast<int>(rows.size()), m = static_cast<int>(cols.size());
  std::vector<int> out(n, -1);
  if (n == 0 || m == 0) return out;
  const double invalid = 1.0 + std::min(n, m);
  std::vector<double> overlap(static_cast<std::size_t>(n) * m), cost(overlap.size());
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) {
      const double o = iou(*rows[i], *cols[j]);
      overlap[i * m + j] = o;
      cost[i * m + j] = o >= threshold ? 1.0 - o : invalid;
    }
  const std::vector<int> a = solve_assignment(cost, n, m);
  for (int i = 0; i < n; ++i)
    if (a[i] >= 0 && overlap[i * m + a[i]] >= threshold) out[i] = a[i];
  return out;
}

struct TargetRecord {
  long present = 0, tracked = 0;
  bool was_tracked = false, ever_tracked = false;
};

}  // namespace

MotCounts evaluate_sequence(const std::vector<MotFrame>& frames, double iou_threshold) {
  MotCounts c;
  std::map<int, int> last_match;  // ground-truth id -> hypothesis id of its last match
  std::map<int, TargetRecord> targets;
  // For the identity metrics: the counted boxes per frame and the overlapping pairs.
  std::map<std::pair<int, int>, long> pair_overlaps;  // (truth id, hypothesis id) -> frames
  std::map<int, long> truth_boxes, hyp_boxes;          // per id

  for (const MotFrame& f : frames) {
    ++c.frames;
    std::vector<int> truth_of_hyp(f.hypotheses.size(), -1);  // index into f.truth
    std::vector<char> hyp_dropped(f.hypotheses.size(), 0);
    std::vector<int> hyp_of_truth(f.truth.size(), -1);

    // 1. Correspondences still valid from earlier frames are kept.
    for (std::size_t g = 0; g < f.truth.size(); ++g) {
      if (f.truth[g].ignore) continue;
      auto lm = last_match.find(f.truth[g].id);
      if (lm == last_match.end()) continue;
      for (std::size_t h = 0; h < f.hypotheses.size(); ++h)
        if (f.hypotheses[h].id == lm->second && truth_of_hyp[h] < 0 &&
            iou(f.truth[g].box, f.hypotheses[h].box) >= iou_threshold) {
          hyp_of_truth[g] = static_cast<int>(h);
          truth_of_hyp[h] = static_cast<int>(g);
          break;
        }
    }
    // 2. The other targets and hypotheses by the Hungarian method; a target now matched to
    // another hypothesis than at its last match is an identity switch.
    {
      std::vector<int> gi, hi;
      std::vector<const Box*> gb, hb;
      for (std::size_t g = 0; g < f.truth.size(); ++g)
        if (!f.truth[g].ignore && hyp_of_truth[g] < 0) {
          gi.push_back(static_cast<int>(g));
          gb.push_back(&f.truth[g].box);
        }
      for (std::size_t h = 0; h < f.hypotheses.size(); ++h)
        if (truth_of_hyp[h] < 0) {
          hi.push_back(static_cast<int>(h));
          hb.push_back(&f.hypotheses[h].box);
        }
      const std::vector<int> a = match_by_iou(gb, hb, iou_threshold);
      for (std::size_t k = 0; k < gi.size(); ++k) {
        if (a[k] < 0) continue;
        const int g = gi[k], h = hi[a[k]];
        hyp_of_truth[g] = h;
        truth_of_hyp[h] = g;
        auto lm = last_match.find(f.truth[g].id);
        if (lm != last_match.end() && lm->second != f.hypotheses[h].id) ++c.id_switches;
      }
    }
    // 3. Hypotheses on ignored objects or inside ignored regions are dropped.
    {
      std::vector<const Box*> gb, hb;
      std::vector<int> hi;
      for (const MotObject& g : f.truth)
        if (g.ignore) gb.push_back(&g.box);
      for (std::size_t h = 0; h < f.hypotheses.size(); ++h)
        if (truth_of_hyp[h] < 0) {
          hi.push_back(static_cast<int>(h));
          hb.push_back(&f.hypotheses[h].box);
        }
      const std::vector<int> a = match_by_iou(hb, gb, iou_threshold);
      for (std::size_t k = 0; k < hi.size(); ++k) {
        bool drop = a[k] >= 0;
        for (const Box& r : f.ignore_regions)
          if (!drop && fraction_inside(*hb[k], r) >= 0.5) drop = true;
        hyp_dropped[hi[k]] = drop;
      }
    }
    // 4. Counts.
    for (std::size_t g = 0; g < f.truth.size(); ++g) {
      const MotObject& t = f.truth[g];
      if (t.ignore) continue;
      ++c.truth;
      ++truth_boxes[t.id];
      TargetRecord& r = targets[t.id];
      ++r.present;
      const bool tracked = hyp_of_truth[g] >= 0;
      if (tracked) {
        const MotObject& h = f.hypotheses[hyp_of_truth[g]];
        ++c.matches;
        c.iou_sum += iou(t.box, h.box);
        last_match[t.id] = h.id;
        ++r.tracked;
        if (!r.was_tracked && r.ever_tracked) ++c.fragmentations;
        r.ever_tracked = true;
      } else {
        ++c.misses;
      }
      r.was_tracked = tracked;
    }
    for (std::size_t h = 0; h < f.hypotheses.size(); ++h) {
      if (hyp_dropped[h]) continue;
      ++c.hypotheses;
      ++hyp_boxes[f.hypotheses[h].id];
      if (truth_of_hyp[h] < 0) ++c.false_positives;
    }
    // Identity overlaps: every counted (target, hypothesis) pair that overlaps enough.
    for (const MotObject& t : f.truth) {
      if (t.ignore) continue;
      for (std::size_t h = 0; h < f.hypotheses.size(); ++h)
        if (!hyp_dropped[h] && iou(t.box, f.hypotheses[h].box) >= iou_threshold)
          ++pair_overlaps[{t.id, f.hypotheses[h].id}];
    }
  }

  for (const auto& [id, r] : targets) {
    ++c.targets;
    const double ratio = r.present > 0 ? double(r.tracked) / r.present : 0.0;
    if (ratio >= 0.8) ++c.mostly_tracked;
    if (ratio <= 0.2) ++c.mostly_lost;
  }

  // Identity matching: trajectories to trajectories, maximising the overlapping frames.
  std::map<int, int> row_of, col_of;
  for (const auto& [id, n] : truth_boxes) row_of.emplace(id, static_cast<int>(row_of.size()));
  for (const auto& [id, n] : hyp_boxes) col_of.emplace(id, static_cast<int>(col_of.size()));
  const int rows = static_cast<int>(row_of.size()), cols = static_cast<int>(col_of.size());
  std::vector<double> cost(static_cast<std::size_t>(rows) * cols, 0.0);
  for (const auto& [key, n] : pair_overlaps) cost[row_of[key.first] * cols + col_of[key.second]] = -double(n);
  const std::vector<int> a = solve_assignment(cost, rows, cols);
  long idtp = 0;
  for (int i = 0; i < rows; ++i)
    if (a[i] >= 0) idtp += static_cast<long>(-cost[static_cast<std::size_t>(i) * cols + a[i]]);
  c.idtp = idtp;
  c.idfn = c.truth - idtp;
  c.idfp = c.hypotheses - idtp;
  return c;
}

}  // namespace fvl::perception
