#include "fvl/data/window.hpp"

#include <torch/torch.h>

#include "fvl/core/error.hpp"

namespace fvl {

std::string Horizon::text() const { return "past " + std::to_string(past) + " future " + std::to_string(future); }

void check_horizon(const Horizon& trained, const Horizon& asked, const std::string& where, const std::string& what,
                   const std::string& asker) {
  if (trained == asked) return;
  throw InputError(where, what + " was trained on " + trained.text() + ", but " + asker + " uses " + asked.text());
}

std::vector<Window> make_windows(const std::vector<Track>& tracks, const WindowSpec& spec) {
  if (spec.past < 1 || spec.future < 1 || spec.stride < 1)
    throw InputError("", "window past, future and stride must be at least 1");
  const int len = spec.length();
  std::vector<Window> out;
  for (std::size_t ti = 0; ti < tracks.size(); ++ti) {
    const auto& f = tracks[ti].frames;
    // Runs of consecutive frame ids: [run_begin, i).
    std::size_t run_begin = 0;
    for (std::size_t i = 1; i <= f.size(); ++i) {
      if (i < f.size() && f[i] == f[i - 1] + 1) continue;
      const long run = static_cast<long>(i - run_begin);
      for (long s = 0; s + len <= run; s += spec.stride) {
        const auto start = static_cast<std::size_t>(run_begin + s);
        // X_{t0} must be an observation: an interpolated box was made from a later frame.
        if (tracks[ti].is_interpolated(start + spec.past - 1)) continue;
        out.push_back({static_cast<int>(ti), static_cast<int>(start)});
      }
      run_begin = i;
    }
  }
  return out;
}

WindowBatch WindowBatch::select(const torch::Tensor& index) const {
  auto pick = [&](const torch::Tensor& t) { return t.defined() ? t.index_select(0, index) : t; };
  return {pick(past_boxes), pick(past_flow), pick(planned_ego), pick(past_ego), pick(future_boxes), pick(image_size)};
}

WindowBatch WindowBatch::slice(std::int64_t begin, std::int64_t end) const {
  auto cut = [&](const torch::Tensor& t) { return t.defined() ? t.slice(0, begin, end) : t; };
  return {cut(past_boxes), cut(past_flow), cut(planned_ego), cut(past_ego), cut(future_boxes), cut(image_size)};
}

WindowBatch make_batch(const std::vector<Track>& tracks, std::span<const Window> windows, const WindowSpec& spec) {
  const auto n = static_cast<std::int64_t>(windows.size());
  const int tau = spec.past, delta = spec.future;
  bool all_flow = n > 0, all_ego = n > 0;
  for (const Window& w : windows) {
    all_flow = all_flow && tracks.at(w.track).has_flow();
    all_ego = all_ego && tracks.at(w.track).has_ego();
  }
  const auto opts = torch::TensorOptions().dtype(torch::kFloat32);
  WindowBatch b;
  b.past_boxes = torch::empty({n, tau, 4}, opts);
  b.future_boxes = torch::empty({n, delta, 4}, opts);
  b.image_size = torch::empty({n, 2}, opts);
  if (all_flow) b.past_flow = torch::empty({n, tau, kFlowDim}, opts);
  if (all_ego) {
    b.planned_ego = torch::empty({n, delta, 3}, opts);
    b.past_ego = torch::empty({n, tau, 3}, opts);
  }
  float* X = b.past_boxes.data_ptr<float>();
  float* Y = b.future_boxes.data_ptr<float>();
  float* S = b.image_size.data_ptr<float>();
  float* O = all_flow ? b.past_flow.data_ptr<float>() : nullptr;
  float* E = all_ego ? b.planned_ego.data_ptr<float>() : nullptr;
  float* P = all_ego ? b.past_ego.data_ptr<float>() : nullptr;
  for (std::int64_t k = 0; k < n; ++k) {
    const Window& w = windows[k];
    const Track& t = tracks[w.track];
    if (w.start < 0 || w.start + spec.length() > static_cast<int>(t.size()))
      throw InputError("video " + t.video + ", track " + std::to_string(t.id), "window runs past the track's end");
    for (int i = 0; i < tau; ++i) put_floats(t.boxes[w.start + i], X + (k * tau + i) * 4);
    for (int i = 0; i < delta; ++i) put_floats(t.boxes[w.start + tau + i], Y + (k * delta + i) * 4);
    S[k * 2] = static_cast<float>(t.width);
    S[k * 2 + 1] = static_cast<float>(t.height);
    if (O)
      for (int i = 0; i < tau; ++i) std::copy(t.flow[w.start + i].begin(), t.flow[w.start + i].end(), O + (k * tau + i) * kFlowDim);
    if (E) {
      const int t0 = w.start + tau - 1;
      // Future: E_{t0+i}, i = 1..delta, by the paper's composition of pairwise motions.
      const std::vector<Pose2> future(t.ego.begin() + t0, t.ego.begin() + t0 + delta + 1);
      const auto e = planned_ego_motion(future);
      for (int i = 0; i < delta; ++i) put_floats(e[i], E + (k * delta + i) * 3);
      // Past: the pose at t0-tau+1+i in the frame at t0, i.e. the inverse of its motion to t0.
      for (int i = 0; i < tau; ++i) put_floats(relative_motion(t.ego[t0], t.ego[w.start + i]), P + (k * tau + i) * 3);
    }
  }
  return b;
}

}  // namespace fvl
