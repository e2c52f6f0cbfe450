#include "fvl/models/workload.hpp"

#include <torch/torch.h>

namespace fvl {

WindowBatch random_windows(std::int64_t n, int past, int future, float width, float height) {
  WindowBatch w;
  w.image_size = torch::tensor({width, height}).repeat({n, 1});
  w.past_boxes = torch::rand({n, past, 4}) * torch::tensor({width, height, 300.f, 150.f}) + 10;
  w.past_flow = torch::randn({n, past, 50}) * 5;
  w.planned_ego = torch::randn({n, future, 3});
  w.past_ego = torch::randn({n, past, 3});
  w.future_boxes = w.past_boxes.select(1, -1).unsqueeze(1) + torch::randn({n, future, 4}) * 10;
  return w;
}

double rnn_ed_flop(const ModelConfig& c, int encoder_steps) {
  const double h = c.hidden, gru = 2 * (h * 3 * h + h * 3 * h);
  const int streams = uses_flow(c.variant) ? 2 : 1;
  return streams * encoder_steps * gru + 2 * h * h + c.future * (2 * h * h + gru);
}

}  // namespace fvl
