#include "fvl/models/inputs.hpp"

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/data/track.hpp"

namespace fvl::model_inputs {

torch::Tensor box_scale(const torch::Tensor& image_size) {
  return image_size.to(torch::kFloat).repeat({1, 2}).unsqueeze(1);
}

torch::Tensor normalise_boxes(const torch::Tensor& boxes, const torch::Tensor& image_size) {
  return boxes / box_scale(image_size);
}

int box_feature_dim(BoxInput input) { return input == BoxInput::PositionVelocity ? 8 : 4; }

torch::Tensor box_features(const torch::Tensor& x, BoxInput input) {
  if (input == BoxInput::Position) return x;
  auto d = torch::zeros_like(x);
  const int64_t t = x.size(1);
  if (t > 1) d.narrow(1, 1, t - 1).copy_((x.narrow(1, 1, t - 1) - x.narrow(1, 0, t - 1)) * kVelocityScale);
  return torch::cat({x, d}, 2);
}

torch::Tensor box_features_step(const torch::Tensor& x, const torch::Tensor& x_before, const torch::Tensor& has_before) {
  // where(), not a product with the mask: a first frame's x_before may be anything.
  auto d = torch::where(has_before.unsqueeze(1), (x - x_before) * kVelocityScale, torch::zeros_like(x));
  return torch::cat({x, d}, 1);
}

torch::Tensor normalise_flow(const torch::Tensor& flow, const torch::Tensor& image_size) {
  // (u, v) interleaved per cell: divide u by W and v by H.
  auto per_unit = image_size.to(torch::kFloat).repeat({1, flow.size(-1) / 2}).unsqueeze(1);
  return flow * (kFlowScale / per_unit);
}

torch::Tensor normalise_ego(const torch::Tensor& ego) {
  auto scale = torch::tensor({1.0f, float(1.0 / kEgoMetres), float(1.0 / kEgoMetres)});
  return ego * scale;
}

namespace {

std::string shape_string(const torch::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

void check_tensor(const torch::Tensor& t, const char* field, int64_t batch, int64_t frames,
                  int64_t width, const std::string& model_name) {
  if (t.dim() != 3 || t.size(0) != batch || t.size(1) != frames || t.size(2) != width)
    throw InputError(model_name, fmt::format("{} has shape {}, expected [{}, {}, {}]", field,
                                             shape_string(t), batch, frames, width));
  if (t.scalar_type() != torch::kFloat)
    throw InputError(model_name, fmt::format("{} must be float32", field));
}

}  // namespace

void check_batch(const WindowBatch& batch, const Needs& needs, int past, int future,
                 const std::string& model_name) {
  if (!batch.past_boxes.defined())
    throw InputError(model_name, "the batch has no past boxes X (past_boxes)");
  const int64_t b = batch.past_boxes.size(0);
  check_tensor(batch.past_boxes, "past_boxes", b, past, 4, model_name);
  if (!batch.image_size.defined() || batch.image_size.dim() != 2 || batch.image_size.size(0) != b ||
      batch.image_size.size(1) != 2)
    throw InputError(model_name, "the batch has no image_size [B, 2]");
  if (needs.flow) {
    if (!batch.past_flow.defined())
      throw InputError(model_name,
                       "the batch has no flow feature O (past_flow); this model needs tracks with "
                       "flow (use a variant without O, or data with flow)");
    check_tensor(batch.past_flow, "past_flow", b, past, kFlowDim, model_name);
  }
  if (needs.planned_ego) {
    if (!batch.planned_ego.defined())
      throw InputError(model_name,
                       "the batch has no planned ego-motion E (planned_ego); this model needs tracks "
                       "with ego poses (use a variant without E, or data with ego-motion)");
    check_tensor(batch.planned_ego, "planned_ego", b, future, 3, model_name);
  }
  if (needs.past_ego) {
    if (!batch.past_ego.defined())
      throw InputError(model_name,
                       "the batch has no past ego-motion (past_ego); this model needs tracks with "
                       "ego poses");
    check_tensor(batch.past_ego, "past_ego", b, past, 3, model_name);
  }
}

}  // namespace fvl::model_inputs
