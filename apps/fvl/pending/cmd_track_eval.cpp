// fvl track-eval: SORT on KITTI's PointRCNN car detections against the label_02 ground truth:
// CLEAR MOT (MOTA, MOTP, ID switches), IDF1, per sequence and overall.
#include <fmt/format.h>

#include <map>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/kitti.hpp"
#include "fvl/perception/mot_metrics.hpp"
#include "fvl/perception/tracker.hpp"

namespace {

namespace fs = std::filesystem;
using namespace fvl::perception;

struct Args {
  std::string kitti, detections, split = "val";
  std::vector<std::string> sequences;
  double min_height = 25, overlap = 0.5;
  fvl::perception::SortOptions sort;
};

// The KITTI devkit's protocol for the Car class: Car boxes are targets; Vans (the neighbouring
// class) and boxes under min_height pixels are ignored objects; DontCare boxes are ignored
// regions; hypotheses under min_height are dropped.
std::vector<MotFrame> kitti_frames(const std::vector<fvl::kitti::Label>& labels, const std::vector<Trajectory>& tracks,
                                   int frames, double min_height) {
  std::vector<MotFrame> out(frames);
  for (const auto& l : labels) {
    if (l.frame < 0 || l.frame >= frames) continue;
    MotFrame& f = out[l.frame];
    if (l.type == "DontCare") f.ignore_regions.push_back(l.box);
    else if (l.type == "Car") f.truth.push_back({l.track_id, l.box, l.box.h < min_height});
    else if (l.type == "Van") f.truth.push_back({l.track_id, l.box, true});
  }
  for (const auto& t : tracks)
    for (std::size_t k = 0; k < t.frames.size(); ++k)
      if (t.frames[k] >= 0 && t.frames[k] < frames && t.boxes[k].h >= min_height)
        out[t.frames[k]].hypotheses.push_back({t.id, t.boxes[k], false});
  return out;
}

void run(const Args& a) {
  const fs::path root = a.kitti;
  if (!fvl::kitti::is_kitti_folder(root)) throw fvl::InputError(a.kitti, "not a KITTI tracking folder (no label_02/)");
  const fs::path det_dir = a.detections.empty() ? root / "pointrcnn_car" : fs::path(a.detections);
  std::vector<std::string> seqs = a.sequences;
  if (seqs.empty()) {
    if (a.split == "val") seqs = fvl::kitti::standard_validation_sequences();
    else if (a.split == "train") seqs = fvl::kitti::standard_train_sequences();
    else if (a.split == "all") {
      seqs = fvl::kitti::standard_train_sequences();
      for (const auto& s : fvl::kitti::standard_validation_sequences()) seqs.push_back(s);
      std::sort(seqs.begin(), seqs.end());
    } else {
      throw fvl::InputError("--split", "expected val, train or all, got '" + a.split + "'");
    }
  }
  fmt::print("SORT iou_threshold {} min_hits {} max_age {} min_score {}; KITTI Car protocol: IoU >= {}, "
             "Van and boxes < {} px ignored, DontCare regions\n",
             a.sort.iou_threshold, a.sort.min_hits, a.sort.max_age, a.sort.min_score, a.overlap, a.min_height);
  fmt::print("{:<6} {:>6} {:>7} {:>7} {:>7} {:>5} {:>6} {:>6} {:>5} {:>5} {:>5}\n", "seq", "frames", "MOTA", "MOTP",
             "IDF1", "IDSW", "FP", "FN", "Frag", "MT", "ML");
  MotCounts total;
  fvl::ProgressBar bar("track-eval", static_cast<std::int64_t>(seqs.size()), "sequences");
  for (const auto& s : seqs) {
    const auto labels = fvl::kitti::read_labels(root / "label_02" / (s + ".txt"));
    const auto dets = fvl::read_detections(det_dir / (s + ".txt"), fvl::DetectionFormat::KittiDetector);
    int frames = 0;
    for (const auto& l : labels) frames = std::max(frames, l.frame + 1);
    for (const auto& d : dets) frames = std::max(frames, d.frame + 1);
    const auto tracks = track_detections(dets, 0, frames - 1, a.sort, /*backfill=*/false);
    const MotCounts c = evaluate_sequence(kitti_frames(labels, tracks, frames, a.min_height), a.overlap);
    total += c;
    fmt::print("{:<6} {:>6} {:>7.4f} {:>7.4f} {:>7.4f} {:>5} {:>6} {:>6} {:>5} {:>5} {:>5}\n", s, frames, c.mota(),
               c.motp(), c.idf1(), c.id_switches, c.false_positives, c.misses, c.fragmentations, c.mostly_tracked,
               c.mostly_lost);
    bar.advance(1, s);
  }
  bar.finish();
  fmt::print("{:<6} {:>6} {:>7.4f} {:>7.4f} {:>7.4f} {:>5} {:>6} {:>6} {:>5} {:>5} {:>5}\n", "all", total.frames,
             total.mota(), total.motp(), total.idf1(), total.id_switches, total.false_positives, total.misses,
             total.fragmentations, total.mostly_tracked, total.mostly_lost);
  fmt::print("targets {} (GT boxes {}), hypotheses {}, recall {:.4f}, precision {:.4f}, IDP {:.4f}, IDR {:.4f}\n",
             total.targets, total.truth, total.hypotheses, total.recall(), total.precision(), total.idp(), total.idr());
}

fvl::cli::RegisterCommand reg(45, [](CLI::App& app) {
  auto a = std::make_shared<Args>();
  auto* c = app.add_subcommand("track-eval", "SORT on KITTI detections vs label_02: MOTA, ID switches, IDF1");
  c->add_option("--kitti", a->kitti, "KITTI tracking folder (label_02/, pointrcnn_car/)")->required();
  c->add_option("--detections", a->detections, "Folder of NNNN.txt detections (default: <kitti>/pointrcnn_car)");
  c->add_option("--split", a->split, "val, train or all (the standard split)")->capture_default_str();
  c->add_option("--sequences", a->sequences, "Sequence names instead of a split");
  c->add_option("--iou-threshold", a->sort.iou_threshold, "SORT: IoU a match needs")->capture_default_str();
  c->add_option("--min-hits", a->sort.min_hits, "SORT: matched frames before a track is reported")->capture_default_str();
  c->add_option("--max-age", a->sort.max_age, "SORT: frames a track survives without a match")->capture_default_str();
  c->add_option("--min-score", a->sort.min_score, "Ignore detections scoring below this");
  c->add_option("--min-height", a->min_height, "Boxes lower than this (px) are ignored (KITTI: 25)")->capture_default_str();
  c->callback([a] { run(*a); });
});

}  // namespace
