#pragma once
// The options `fvl predict` and `fvl run` share: which models predict, where the -E models'
// future ego-motion comes from, the encoder history mode, and the perception settings of the
// pipeline (detector, SORT, gap filling, flow, visual odometry).

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "fvl/perception/extract.hpp"
#include "fvl/pipeline/run.hpp"
#include "options.hpp"

namespace fvl::cli {

struct ModelChoice {
  std::vector<std::string> models;  ///< checkpoints (files or run folders), linear, constaccel
  std::string ego = "auto", ego_model;
  std::string history = "window";
  std::string precision = "fp32";
  bool early = false;
  int samples = 0;
  std::uint64_t sample_seed = 1;
};
/// --model, --ego, --ego-model, --history, --precision, --early, --samples, --sample-seed.
void add_model_options(CLI::App* cmd, ModelChoice& o);

/// The models and their settings. No --model: the pretrained models shipped for KITTI's camera
/// (models/kitti), the paper's Fig. 4 pair (RNN-ED-XOE and Conv1D) when the car's ego-motion is
/// known (`ego_known`), else RNN-ED-XO and -X; the choice is printed to `log`.
pipeline::PredictOptions resolve_models(const ModelChoice& o, bool ego_known, std::FILE* log);

struct PerceptionCli {
  std::string camera;
  DetectorCliOptions detector;
  std::string flow = "dis", vo_method = "klt-plane";
  perception::ExtractOptions extract;  ///< SORT, filling, flow preset and scale

  /// The defaults of the live mode (fvl run, fvl bench pipeline): camera rate on 2 cores. The
  /// visual odometry follows its corners through the flow O_t is pooled from (flow-plane), the
  /// detector letterboxes to a rectangle (1242 x 375 -> 416 x 128, not 416 x 416) and the flow is
  /// computed at 0.75 of the frame size. docs/PIPELINE.md gives what each costs in accuracy.
  static PerceptionCli live();
};
/// --camera, the detector's options, --flow, --dis-preset, --flow-scale, --vo-method, SORT's
/// --iou-threshold, --min-hits, --max-age, --fill-gaps.
void add_perception_options(CLI::App* cmd, PerceptionCli& o);
/// The extraction options (the detector resolved when `detect`).
perception::ExtractOptions resolve_perception(const PerceptionCli& o, bool detect);

}  // namespace fvl::cli
