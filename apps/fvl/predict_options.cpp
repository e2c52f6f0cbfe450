#include "predict_options.hpp"

#include <algorithm>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "fvl/core/error.hpp"
#include "fvl/core/paths.hpp"
#include "fvl/models/registry.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/precision.hpp"

namespace fvl::cli {

namespace fs = std::filesystem;

void add_model_options(CLI::App* cmd, ModelChoice& o) {
  cmd->add_option("--model", o.models,
                  "A checkpoint (file or run folder), or " + model_name_list({ModelRole::Baseline}, " / ") +
                      "; repeat to compare models, each in its own colour (default: the pretrained KITTI-camera models of models/kitti, RNN-ED-XOE and Conv1D "
                  "when the car's ego-motion is known, else RNN-ED-XO and -X)");
  cmd->add_option("--ego", o.ego,
                  "Future ego-motion E of the -E models: auto = predicted (from the past poses, by --ego-model, else "
                  "by constant velocity and yaw rate), planned (the recorded future poses: an oracle, only where they "
                  "are on record), none (zeros). Printed, and in the legend")
      ->check(CLI::IsMember({"auto", "planned", "predicted", "none"}))
      ->capture_default_str();
  cmd->add_option("--ego-model", o.ego_model,
                  "The ego-motion predictor for --ego predicted: a checkpoint or run folder (fvl train --model ego), "
                  "or constvel (constant velocity and yaw rate)");
  cmd->add_option("--history", o.history,
                  "RNN-ED encoder history: window (exactly the offline tau-frame window, the paper's model) or "
                  "streaming (one state per track, cheaper, drifts from the window model: fvl eval --online-drift)")
      ->check(CLI::IsMember({"streaming", "window"}))
      ->capture_default_str();
  add_precision_option(cmd, o.precision);
  cmd->add_flag("--early", o.early, "Also predict for tracks seen fewer than tau frames (drawn thinner)");
  cmd->add_option("--samples", o.samples,
                  "Futures a sampling model (cvae-*) draws per vehicle and frame beside its best guess: drawn as a "
                  "fan of thin paths, written to samples.csv and the JSON lines (0: its best guess only)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--sample-seed", o.sample_seed, "Seed of the sampled futures")->capture_default_str();
}

namespace {

std::shared_ptr<Predictor> model_of(const std::string& name) {
  if (const auto m = find_model(name); m && m->cli() == name && m->family->role() == ModelRole::Baseline)
    return m->family->make_baseline(m->member);
  return std::shared_ptr<Predictor>(load_predictor(name));
}

}  // namespace

pipeline::PredictOptions resolve_models(const ModelChoice& o, bool ego_known, std::FILE* log) {
  std::vector<std::string> names = o.models;
  if (names.empty()) {
    // The pretrained models shipped for KITTI's camera (scripts/train-kitti-models.sh).
    const fs::path dir = models_dir() / "kitti";
    for (const char* n : ego_known ? std::vector<const char*>{"rnn-ed-xoe", "conv1d"}
                                   : std::vector<const char*>{"rnn-ed-xo", "rnn-ed-x"}) {
      const fs::path f = dir / (std::string(n) + ".pt");
      if (!fs::exists(f))
        throw InputError(f.string(), "no --model given, and the pretrained model is missing (FVL_MODELS_DIR sets "
                                     "where they are; scripts/train-kitti-models.sh trains them)");
      names.push_back(f.string());
    }
    std::fprintf(log,
                 "no --model: the pretrained models for KITTI's camera (1242 x 375, fx 721.5, 1.65 m above the road), "
                 "%s\n  %s\n",
                 ego_known ? "with ego-motion" : "without ego-motion", fmt::format("{}", fmt::join(names, "\n  ")).c_str());
  }
  const kernels::Precision precision = precision_option(o.precision);
  pipeline::PredictOptions p;
  for (const auto& n : names) p.models.push_back(model_of(n));
  p.precision = precision;
  if (precision != kernels::Precision::Fp32)
    std::fprintf(log, "learned models' matrix products: %s\n", precision_summary(precision).c_str());
  p.history = parse_history_mode(o.history);
  p.warm_up = o.early ? WarmUp::Early : WarmUp::Wait;
  p.samples = o.samples;
  p.sample_seed = o.sample_seed;
  if (o.samples > 0 && std::none_of(p.models.begin(), p.models.end(), [](const auto& m) { return m->stochastic(); }))
    std::fprintf(log, "--samples %d: none of the models draws samples (the CVAE models do); each gives its single future\n",
                 o.samples);
  // E of the -E models: a recorded drive has no plan, so by default E is predicted from the past
  // poses, by --ego-model or else by constant velocity and yaw rate (on the real KITTI videos'
  // visual odometry it beat the Ego-GRU trained on the simulator's true poses); planned = the
  // recorded future poses (an oracle).
  const bool reads_e = std::any_of(p.models.begin(), p.models.end(), [](const auto& m) { return m->uses_planned_ego(); });
  const std::string ego_file = o.ego_model.empty() ? kConstantVelocityEgoName : o.ego_model;
  p.ego = o.ego == "auto" ? EgoSource::Predicted : parse_ego_source(o.ego, "--ego");
  if (p.ego == EgoSource::Predicted) p.ego_model = load_ego_predictor(ego_file);
  if (reads_e) {
    if (p.ego == EgoSource::Predicted)
      std::fprintf(log, "future ego-motion E: predicted from the past poses by %s (%s)\n", p.ego_model->name().c_str(),
                   ego_file.c_str());
    else if (p.ego == EgoSource::Planned)
      std::fprintf(log, "future ego-motion E: planned = the recorded future poses (an oracle: a car without a planner "
                        "has no such plan)\n");
    else
      std::fprintf(log, "future ego-motion E: none (zeros: the -E models predict as if the car stood still)\n");
  }
  return p;
}

PerceptionCli PerceptionCli::live() {
  PerceptionCli o;
  o.vo_method = "flow-plane";
  o.detector.detector.rect = true;
  o.extract.flow.scale = 0.75;
  return o;
}

void add_perception_options(CLI::App* cmd, PerceptionCli& o) {
  cmd->add_option("--camera", o.camera,
                  "The camera (camera.json or KITTI calib) for the visual odometry (default: 80 deg horizontal field "
                  "of view, 1.5 m above the road)");
  add_detector_options(cmd, o.detector, "--detector", "det-");
  cmd->add_option("--flow", o.flow, "Dense flow: dis, farneback, tvl1")->capture_default_str();
  cmd->add_option("--dis-preset", o.extract.flow.dis_preset, "DIS preset: ultrafast, fast, medium")->capture_default_str();
  cmd->add_option("--flow-scale", o.extract.flow.scale, "Compute flow on images resized by this factor (speed)")
      ->capture_default_str();
  cmd->add_option("--vo-method", o.vo_method,
                  "Visual odometry: klt-plane, klt-homography, orb-plane, orb-homography, flow-plane, flow-homography "
                  "(the corners followed through the dense flow already computed)")
      ->capture_default_str();
  cmd->add_option("--iou-threshold", o.extract.sort.iou_threshold, "SORT: IoU a match needs")->capture_default_str();
  cmd->add_option("--min-hits", o.extract.sort.min_hits, "SORT: matched frames before a track is reported")
      ->capture_default_str();
  cmd->add_option("--max-age", o.extract.sort.max_age, "SORT: frames a track survives without a match")
      ->capture_default_str();
  cmd->add_option("--fill-gaps", o.extract.fill_gaps,
                  "Fill up to this many frames a track missed by interpolating its box, once it is seen again "
                  "(0: keep the gaps)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

perception::ExtractOptions resolve_perception(const PerceptionCli& o, bool detect) {
  perception::ExtractOptions x = o.extract;
  x.flow.method = perception::parse_flow_method(o.flow);
  x.vo = perception::parse_vo_method(o.vo_method, x.vo, "--vo-method");
  if (detect) x.detector = o.detector.resolve("--detector");
  return x;
}

}  // namespace fvl::cli
