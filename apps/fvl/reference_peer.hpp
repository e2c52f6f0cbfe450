#pragma once
// The Python PyTorch peer our speed is measured against (bench/reference_rnn_ed.py, installed in share/fvl/bench),
// run by fvl bench and fvl bench online with Debian's python3 and python3-torch.

#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace fvl::cli {

/// What the peer is asked to time: its command-line options.
struct PeerRun {
  std::string script;
  int threads = 1, hidden = 512, batch = 64, past = 10, future = 10, repeats = 10;
};

/// Runs the peer `rounds` times (OpenBLAS on one thread, as ours) and returns its JSON figures,
/// the best of the rounds for each timing (lowest *_ms, highest *per_s); nullopt, with the
/// reason in `why`, when it cannot run (no python3, no torch, no script) or fails.
std::optional<nlohmann::json> run_reference_peer(const PeerRun& run, int rounds, std::string& why);

}  // namespace fvl::cli
