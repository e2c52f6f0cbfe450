#include "fvl/perception/mot_metrics.hpp"

#include <algorithm>
#include <map>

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

// Per row, its column or -1: the Hungarian method on score, pairs below `threshold` IoU scoring
// nothing (and discarded), so the total score of the valid pairs is maximal.
std::vector<int> match_max_score(int n, int m, const std::vector<double>& overlap, const std::vector<double>& score,
                                 double threshold) {
  std::vector<int> out(n, -1);
  if (n == 0 || m == 0) return out;
  double top = 0;
  for (double v : score) top = std::max(top, v);
  std::vector<double> cost(score.size());
  for (std::size_t k = 0; k < cost.size(); ++k) cost[k] = overlap[k] >= threshold ? top - score[k] : top;
  const std::vector<int> a = solve_assignment(cost, n, m);
  for (int i = 0; i < n; ++i)
    if (a[i] >= 0 && overlap[static_cast<std::size_t>(i) * m + a[i]] >= threshold) out[i] = a[i];
  return out;
}

std::vector<double> iou_matrix(const std::vector<const Box*>& rows, const std::vector<const Box*>& cols) {
  std::vector<double> o(rows.size() * cols.size());
  for (std::size_t i = 0; i < rows.size(); ++i)
    for (std::size_t j = 0; j < cols.size(); ++j) o[i * cols.size() + j] = iou(*rows[i], *cols[j]);
  return o;
}

struct TargetRecord {
  long present = 0, tracked = 0, runs = 0;
};

}  // namespace

MotCounts evaluate_sequence(const std::vector<MotFrame>& frames, const MotOptions& options) {
  const double thr = options.iou_threshold;
  MotCounts c;
  std::map<int, int> last_match;  // target id -> hypothesis id of its last match, however old
  std::map<int, int> prev_frame;  // target id -> hypothesis id matched in the previous frame
  std::map<int, TargetRecord> targets;
  // For the identity metrics: the counted boxes per id and the overlapping pairs.
  std::map<std::pair<int, int>, long> pair_overlaps;  // (truth id, hypothesis id) -> frames
  std::map<int, long> truth_boxes, hyp_boxes;

  for (const MotFrame& f : frames) {
    ++c.frames;
    // 1. Preprocessing: all ground truth against all hypotheses; what goes with ignored objects,
    // and the unmatched hypotheses too small or inside an ignore region, is dropped.
    std::vector<const MotObject*> truth, hyps;
    {
      std::vector<const Box*> gb, hb;
      for (const MotObject& g : f.truth) gb.push_back(&g.box);
      for (const MotObject& h : f.hypotheses) hb.push_back(&h.box);
      const std::vector<double> o = iou_matrix(gb, hb);
      const std::vector<int> a = match_max_score(static_cast<int>(gb.size()), static_cast<int>(hb.size()), o, o, thr);
      std::vector<char> matched(hb.size(), 0), dropped(hb.size(), 0);
      for (std::size_t g = 0; g < gb.size(); ++g) {
        if (a[g] < 0) continue;
        matched[a[g]] = 1;
        if (f.truth[g].ignore) dropped[a[g]] = 1;
      }
      for (std::size_t h = 0; h < hb.size(); ++h) {
        if (matched[h]) continue;
        if (hb[h]->h <= options.min_height) dropped[h] = 1;
        for (const Box& r : f.ignore_regions)
          if (fraction_inside(*hb[h], r) > options.region_fraction) dropped[h] = 1;
      }
      for (const MotObject& g : f.truth)
        if (!g.ignore) truth.push_back(&g);
      for (std::size_t h = 0; h < hb.size(); ++h)
        if (!dropped[h]) hyps.push_back(&f.hypotheses[h]);
    }
    // 2. Targets to hypotheses: IoU, plus a weight above any sum of IoUs for the pairs matched in
    // the previous frame, so correspondences carry on while they stay valid.
    const int n = static_cast<int>(truth.size()), m = static_cast<int>(hyps.size());
    std::vector<const Box*> gb, hb;
    for (const MotObject* g : truth) gb.push_back(&g->box);
    for (const MotObject* h : hyps) hb.push_back(&h->box);
    const std::vector<double> o = iou_matrix(gb, hb);
    std::vector<double> score = o;
    const double carry = 1.0 + std::min(n, m);
    for (int i = 0; i < n; ++i) {
      auto p = prev_frame.find(truth[i]->id);
      if (p == prev_frame.end()) continue;
      for (int j = 0; j < m; ++j)
        if (hyps[j]->id == p->second) score[static_cast<std::size_t>(i) * m + j] += carry;
    }
    const std::vector<int> a = match_max_score(n, m, o, score, thr);
    // 3. Counts.
    std::map<int, int> this_frame;
    std::vector<char> hyp_matched(m, 0);
    for (int i = 0; i < n; ++i) {
      const int id = truth[i]->id;
      ++c.truth;
      ++truth_boxes[id];
      TargetRecord& r = targets[id];
      ++r.present;
      if (a[i] < 0) {
        ++c.misses;
        continue;
      }
      const int hid = hyps[a[i]]->id;
      hyp_matched[a[i]] = 1;
      ++c.matches;
      c.iou_sum += o[static_cast<std::size_t>(i) * m + a[i]];
      auto lm = last_match.find(id);
      if (lm != last_match.end() && lm->second != hid) ++c.id_switches;
      last_match[id] = hid;
      this_frame[id] = hid;
      ++r.tracked;
      if (!prev_frame.count(id)) ++r.runs;
    }
    prev_frame = std::move(this_frame);
    for (int j = 0; j < m; ++j) {
      ++c.hypotheses;
      ++hyp_boxes[hyps[j]->id];
      if (!hyp_matched[j]) ++c.false_positives;
    }
    // Identity overlaps: every counted (target, hypothesis) pair that overlaps enough.
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j)
        if (o[static_cast<std::size_t>(i) * m + j] >= thr) ++pair_overlaps[{truth[i]->id, hyps[j]->id}];
  }

  for (const auto& [id, r] : targets) {
    ++c.targets;
    const double ratio = r.present > 0 ? double(r.tracked) / r.present : 0.0;
    if (ratio > 0.8) ++c.mostly_tracked;
    if (ratio < 0.2) ++c.mostly_lost;
    if (r.runs > 1) c.fragmentations += r.runs - 1;
  }

  // Identity matching: trajectories to trajectories, maximising the overlapping frames.
  std::map<int, int> row_of, col_of;
  for (const auto& [id, k] : truth_boxes) row_of.emplace(id, static_cast<int>(row_of.size()));
  for (const auto& [id, k] : hyp_boxes) col_of.emplace(id, static_cast<int>(col_of.size()));
  const int rows = static_cast<int>(row_of.size()), cols = static_cast<int>(col_of.size());
  std::vector<double> cost(static_cast<std::size_t>(rows) * cols, 0.0);
  for (const auto& [key, k] : pair_overlaps) cost[row_of[key.first] * cols + col_of[key.second]] = -double(k);
  const std::vector<int> a = solve_assignment(cost, rows, cols);
  long idtp = 0;
  for (int i = 0; i < rows; ++i)
    if (a[i] >= 0) idtp += static_cast<long>(-cost[static_cast<std::size_t>(i) * cols + a[i]]);
  c.idtp = idtp;
  c.idfn = c.truth - idtp;
  c.idfp = c.hypotheses - idtp;
  return c;
}

std::vector<MotFrame> kitti_mot_frames(const std::vector<kitti::Label>& labels, const std::vector<Trajectory>& tracks,
                                       int frames, const KittiMotProtocol& protocol) {
  std::vector<MotFrame> out(std::max(0, frames));
  for (const kitti::Label& l : labels) {
    if (l.frame < 0 || l.frame >= frames) continue;
    MotFrame& f = out[l.frame];
    if (l.type == "DontCare") {
      f.ignore_regions.push_back(l.box);
    } else if (l.type == protocol.target) {
      const bool ignored = l.truncated > protocol.max_truncation || l.occluded > protocol.max_occlusion;
      f.truth.push_back({l.track_id, l.box, ignored});
    } else if (l.type == protocol.distractor) {
      f.truth.push_back({l.track_id, l.box, true});
    }
  }
  for (const Trajectory& t : tracks)
    for (std::size_t k = 0; k < t.frames.size(); ++k)
      if (t.frames[k] >= 0 && t.frames[k] < frames) out[t.frames[k]].hypotheses.push_back({t.id, t.boxes[k], false});
  return out;
}

}  // namespace fvl::perception
