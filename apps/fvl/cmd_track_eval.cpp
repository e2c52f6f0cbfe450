// fvl track-eval: SORT on KITTI detections (the PointRCNN car detections by default) against the
// label_02 ground truth under the KITTI benchmark's protocol (perception/mot_metrics.hpp): CLEAR
// MOT (MOTA, MOTP, ID switches, fragmentations, MT/ML) and IDF1, per sequence and overall.
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>

#include "command.hpp"
#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/plot/plot.hpp"
#include "fvl/core/progress.hpp"
#include "fvl/core/version.hpp"
#include "fvl/data/detections.hpp"
#include "fvl/data/kitti.hpp"
#include "fvl/perception/mot_metrics.hpp"
#include "fvl/perception/track_builder.hpp"

namespace cmd_track_eval {
namespace {

namespace fs = std::filesystem;
using namespace fvl::perception;

struct Args {
  std::string kitti, detections, split = "val", json, table, write_tracks;
  std::vector<std::string> sequences;
  SortOptions sort;
  KittiMotProtocol protocol;
};

// SORT's tracks in KITTI's tracking format (17 fields, as label_02: the 3-D fields unknown), by
// frame then track: what `fvl eval --tracks` and `fvl train --tracks` read.
std::string kitti_tracks_text(const std::vector<Trajectory>& tracks) {
  std::vector<std::pair<int, std::string>> lines;
  for (const Trajectory& t : tracks)
    for (std::size_t i = 0; i < t.frames.size(); ++i) {
      const fvl::Box& b = t.boxes[i];
      lines.emplace_back(t.frames[i], fmt::format("{} {} Car -1 -1 -10 {:.2f} {:.2f} {:.2f} {:.2f} -1 -1 -1 -1000 -1000 -1000 -10\n",
                                                  t.frames[i], t.id, b.cx - b.w / 2, b.cy - b.h / 2, b.cx + b.w / 2,
                                                  b.cy + b.h / 2));
    }
  std::stable_sort(lines.begin(), lines.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  std::string text;
  for (const auto& l : lines) text += l.second;
  return text;
}

std::vector<std::string> sequences_of(const Args& a) {
  if (!a.sequences.empty()) return a.sequences;
  if (a.split == "val") return fvl::kitti::standard_validation_sequences();
  if (a.split == "train") return fvl::kitti::standard_train_sequences();
  std::vector<std::string> s = fvl::kitti::standard_train_sequences();
  for (const auto& v : fvl::kitti::standard_validation_sequences()) s.push_back(v);
  std::sort(s.begin(), s.end());
  return s;
}

nlohmann::json to_json(const MotCounts& c) {
  return {{"frames", c.frames},         {"mota", c.mota()},           {"motp", c.motp()},
          {"idf1", c.idf1()},           {"idp", c.idp()},             {"idr", c.idr()},
          {"id_switches", c.id_switches}, {"fragmentations", c.fragmentations},
          {"false_positives", c.false_positives}, {"misses", c.misses}, {"matches", c.matches},
          {"truth", c.truth},           {"hypotheses", c.hypotheses}, {"targets", c.targets},
          {"mostly_tracked", c.mostly_tracked}, {"mostly_lost", c.mostly_lost},
          {"recall", c.recall()},       {"precision", c.precision()}};
}

std::vector<std::string> row_of(const std::string& name, const MotCounts& c) {
  return {name,
          std::to_string(c.frames),
          fmt::format("{:.4f}", c.mota()),
          fmt::format("{:.4f}", c.motp()),
          fmt::format("{:.4f}", c.idf1()),
          std::to_string(c.id_switches),
          std::to_string(c.false_positives),
          std::to_string(c.misses),
          std::to_string(c.fragmentations),
          fmt::format("{}/{}", c.mostly_tracked, c.targets),
          fmt::format("{}/{}", c.mostly_lost, c.targets)};
}

void run(const Args& a) {
  const fs::path root = a.kitti;
  if (!fvl::kitti::is_kitti_folder(root)) throw fvl::InputError(a.kitti, "not a KITTI tracking folder (no label_02/)");
  const fs::path det_dir = a.detections.empty() ? root / "pointrcnn_car" : fs::path(a.detections);
  const std::vector<std::string> seqs = sequences_of(a);
  const KittiMotProtocol& p = a.protocol;
  const std::string setting =
      fmt::format("SORT iou_threshold {} min_hits {} max_age {} min_score {}", a.sort.iou_threshold, a.sort.min_hits,
                  a.sort.max_age, a.sort.min_score);
  const std::string protocol =
      fmt::format("KITTI {} protocol (TrackEval Kitti2DBox): IoU >= 0.5; ignored: {}, truncated > {}, occluded > {}; "
                  "unmatched hypotheses <= {} px high or > 50% inside DontCare dropped",
                  p.target, p.distractor, p.max_truncation, p.max_occlusion, p.min_height);
  std::printf("%s\n%s\n", setting.c_str(), protocol.c_str());
  const std::vector<std::string> header = {"seq", "frames", "MOTA", "MOTP", "IDF1", "IDSW", "FP", "FN", "Frag", "MT", "ML"};
  auto print_row = [](const std::vector<std::string>& r) {
    std::printf("%-6s %6s %7s %7s %7s %5s %6s %6s %5s %9s %9s\n", r[0].c_str(), r[1].c_str(), r[2].c_str(),
                r[3].c_str(), r[4].c_str(), r[5].c_str(), r[6].c_str(), r[7].c_str(), r[8].c_str(), r[9].c_str(),
                r[10].c_str());
  };
  print_row(header);

  if (!a.write_tracks.empty()) fs::create_directories(a.write_tracks);
  MotCounts total;
  std::vector<std::vector<std::string>> rows;
  nlohmann::json per_sequence = nlohmann::json::object();
  fvl::Progress bar("track-eval", static_cast<std::int64_t>(seqs.size()), "sequences");
  for (const auto& s : seqs) {
    const fs::path label_file = root / "label_02" / (s + ".txt"), det_file = det_dir / (s + ".txt");
    if (!fs::exists(label_file)) throw fvl::InputError(label_file.string(), "no label file for sequence " + s);
    if (!fs::exists(det_file)) throw fvl::InputError(det_file.string(), "no detections for sequence " + s);
    const auto labels = fvl::kitti::read_labels(label_file);
    const auto dets = fvl::read_detections(det_file);
    int frames = 0;
    for (const auto& l : labels) frames = std::max(frames, l.frame + 1);
    for (const auto& d : dets) frames = std::max(frames, d.frame + 1);
    const auto tracks = track_detections(dets, 0, frames - 1, a.sort, /*backfill=*/false);
    if (!a.write_tracks.empty()) fvl::write_file_atomic(fs::path(a.write_tracks) / (s + ".txt"), kitti_tracks_text(tracks));
    const MotCounts c = evaluate_sequence(kitti_mot_frames(labels, tracks, frames, p), p.options());
    total += c;
    rows.push_back(row_of(s, c));
    per_sequence[s] = to_json(c);
    bar.advance(1, s);
  }
  bar.finish();
  for (const auto& r : rows) print_row(r);
  rows.push_back(row_of("all", total));
  print_row(rows.back());
  std::printf("targets %ld (GT boxes %ld), hypotheses %ld, recall %.4f, precision %.4f, IDP %.4f, IDR %.4f\n",
              total.targets, total.truth, total.hypotheses, total.recall(), total.precision(), total.idp(), total.idr());

  if (!a.json.empty()) {
    const nlohmann::json j = {{"detections", det_dir.string()},
                              {"sequences", seqs},
                              {"sort",
                               {{"iou_threshold", a.sort.iou_threshold},
                                {"min_hits", a.sort.min_hits},
                                {"max_age", a.sort.max_age},
                                {"min_score", a.sort.min_score}}},
                              {"protocol", protocol},
                              {"per_sequence", per_sequence},
                              {"all", to_json(total)}};
    fvl::write_result_json(a.json, j);
    std::printf("wrote %s\n", a.json.c_str());
  }
  if (!a.table.empty()) {
    fvl::plot::save_table(a.table, "SORT on " + det_dir.filename().string() + " vs KITTI label_02 (" + setting + ")",
                          header, rows);
    std::printf("wrote %s\n", a.table.c_str());
  }
}

fvl::cli::RegisterCommand reg(45, [](CLI::App& app) {
  auto a = std::make_shared<Args>();
  auto* c = app.add_subcommand("track-eval",
                               "SORT on KITTI detections vs label_02 (KITTI Car protocol): MOTA, ID switches, IDF1");
  c->add_option("--kitti", a->kitti, "KITTI tracking folder (label_02/, pointrcnn_car/)")->required();
  c->add_option("--detections", a->detections, "Folder of NNNN.txt detections (default: <kitti>/pointrcnn_car)");
  c->add_option("--split", a->split, "val, train or all (the standard split)")
      ->check(CLI::IsMember({"val", "train", "all"}))
      ->capture_default_str();
  c->add_option("--sequences", a->sequences, "Sequence names instead of a split");
  c->add_option("--iou-threshold", a->sort.iou_threshold, "SORT: IoU a match needs")->capture_default_str();
  c->add_option("--min-hits", a->sort.min_hits, "SORT: matched frames before a track is reported")->capture_default_str();
  c->add_option("--max-age", a->sort.max_age, "SORT: frames a track survives without a match")->capture_default_str();
  c->add_option("--min-score", a->sort.min_score, "Ignore detections scoring below this");
  c->add_option("--min-height", a->protocol.min_height, "Unmatched hypotheses this high or lower (px) are dropped")
      ->capture_default_str();
  c->add_option("--json", a->json, "Also write the figures as JSON to this file (with the fvl version and commit)");
  c->add_option("--table", a->table, "Also draw the table as a picture (.png or .svg)");
  c->add_option("--write-tracks", a->write_tracks,
                "Also write SORT's tracks here, one <sequence>.txt each in KITTI's tracking format (what fvl eval "
                "--tracks and fvl train --tracks read)");
  c->callback([a] { run(*a); });
});

}  // namespace
}  // namespace cmd_track_eval
