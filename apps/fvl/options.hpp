#pragma once
// Options several subcommands share (--data and its filters, the window shape), declared once so
// every command spells and documents them the same way.

#include <string>

#include <CLI/CLI.hpp>

#include "fvl/data/dataset.hpp"
#include "fvl/data/window.hpp"

namespace fvl::cli {

struct DataOptions {
  std::string path;
  std::string classes = "Car,Van,Truck";
  double max_truncation = 2.0;
  int max_occlusion = 3;
  std::string sequences;
  /// The loader options these settings stand for.
  DatasetOptions dataset() const;
};

/// --data (required), --classes, --max-truncation, --max-occlusion, --sequences.
void add_data_options(CLI::App* cmd, DataOptions& o);
/// --past, --future, --stride.
void add_window_options(CLI::App* cmd, WindowSpec& spec);

/// Comma-separated list, trimmed, empty items dropped.
std::vector<std::string> split_list(const std::string& s);

}  // namespace fvl::cli
