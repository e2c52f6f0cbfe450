#pragma once
// Options several subcommands share (--data and its filters, the window shape), declared once so
// every command spells and documents them the same way.

#include <string>

#include <CLI/CLI.hpp>

#include "fvl/data/dataset.hpp"
#include "fvl/data/window.hpp"
#include "fvl/kernels/precision.hpp"
#include "fvl/perception/detector.hpp"

namespace fvl::cli {

struct DataOptions {
  std::string path;
  std::string classes = "Car,Van,Truck";
  double max_truncation = 2.0;
  int max_occlusion = 3;
  std::string sequences;
  std::vector<std::string> tracks;  ///< --tracks: folders of a tracker's results, instead of label_02/
  std::string oxts;                 ///< --oxts: the KITTI oxts folder, when not DATA/oxts
  /// The loader options these settings stand for.
  DatasetOptions dataset() const;
};

/// --data (required), --classes, --max-truncation, --max-occlusion, --sequences, --tracks, --oxts.
void add_data_options(CLI::App* cmd, DataOptions& o);
/// Loads --data as `o` says and prints what the KITTI reader kept and skipped (nothing for a store).
TrackSet load_data(const DataOptions& o, DatasetOptions options);
/// --past (tau) and --future (delta): the one declaration of the window shape's options, for every
/// command that takes them.
void add_horizon_options(CLI::App* cmd, int& past, int& future);
/// --past, --future (add_horizon_options), --stride.
void add_window_options(CLI::App* cmd, WindowSpec& spec);

/// --precision fp32|bf16: the operands of the learned models' matrix products (kernels/gemm.hpp).
void add_precision_option(CLI::App* cmd, std::string& precision);
/// The parsed --precision (an InputError naming it otherwise); for bf16 where the fp32 kernels
/// run instead (no AVX512-BF16, or FVL_NO_AVX512_BF16=1), says so once on stderr.
kernels::Precision precision_option(const std::string& precision);

/// The detector's settings as `fvl detect` and `fvl extract` take them.
struct DetectorCliOptions {
  std::string model;  ///< empty: the shipped YOLOX-Nano (core/paths.hpp)
  std::string layout = "auto";
  perception::DetectorOptions detector;
  /// The options with the model resolved (InputError when it is absent) and the layout parsed.
  perception::DetectorOptions resolve(const std::string& model_option) const;
};
/// `model_option` (e.g. --model, --detector), and --<prefix>score, --<prefix>nms-iou,
/// --<prefix>classes, --<prefix>layout, --<prefix>input-size.
void add_detector_options(CLI::App* cmd, DetectorCliOptions& o, const std::string& model_option,
                          const std::string& prefix);

/// Comma-separated list, trimmed, empty items dropped.
std::vector<std::string> split_list(const std::string& s);

}  // namespace fvl::cli
