#include "reference_peer.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>

namespace fvl::cli {

namespace fs = std::filesystem;
using nlohmann::json;

std::optional<json> run_reference_peer(const PeerRun& run, int rounds, std::string& why) {
  if (!fs::exists("/usr/bin/python3")) return why = "/usr/bin/python3 not found", std::nullopt;
  if (!fs::exists(run.script)) return why = run.script + " not found", std::nullopt;
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0)
    return why = "python3-torch is not installed (scripts/install-deps.sh installs it)", std::nullopt;
  const auto cmd = fmt::format(
      "OPENBLAS_NUM_THREADS=1 /usr/bin/python3 '{}' --threads {} --hidden {} --batch {} --past {} "
      "--future {} --repeats {} 2>&1",
      run.script, run.threads, run.hidden, run.batch, run.past, run.future, run.repeats);
  json best;
  for (int r = 0; r < std::max(1, rounds); ++r) {
    std::FILE* p = ::popen(cmd.c_str(), "r");
    if (!p) return why = "cannot start " + cmd, std::nullopt;
    std::string out;
    char buf[4096];
    while (std::fgets(buf, sizeof buf, p)) out += buf;
    const int rc = ::pclose(p);
    const auto brace = out.rfind('{');
    if (rc != 0 || brace == std::string::npos)
      return why = fmt::format("the reference failed (exit {}): {}", rc, out.substr(0, 400)), std::nullopt;
    json j = json::parse(out.substr(brace), nullptr, false);
    if (j.is_discarded()) return why = "unreadable reference output: " + out.substr(0, 400), std::nullopt;
    if (best.is_null()) {
      best = std::move(j);
      continue;
    }
    for (auto& [k, v] : j.items()) {
      if (!v.is_number() || !best.contains(k)) continue;
      const bool higher_better = k.find("per_s") != std::string::npos;
      const double a = best[k].get<double>(), b = v.get<double>();
      if (k.find("_ms") != std::string::npos || higher_better) best[k] = higher_better ? std::max(a, b) : std::min(a, b);
    }
  }
  return best;
}

}  // namespace fvl::cli
