#pragma once
// The fixed input normalisation of the learned models. Fixed scales rather than learned
// statistics, so a checkpoint needs no dataset statistics and a model trained on one camera
// resolution reads boxes and flow of another one in the same units.
//
//   boxes  X:  (cx, cy, w, h) / (W, H, W, H)              -> [0, 1]
//   flow   O:  (u, v) / (W, H) * kFlowScale                -> percent of the image size per frame
//   ego    E:  (yaw, x, z) * (1, 1 / kEgoMetres, 1 / kEgoMetres)
//
// Flow: KITTI / HEV-I vehicles move 0 .. 30 px per frame at 10 fps on 1242 x 375 / 1280 x 640
// images, i.e. 0 .. 3 % of the image size per frame, so percent makes O(1) values (the network
// sees 0.01 .. 0.03 otherwise, and its first layer would need weights 100x those of the other
// streams). Dividing by the image size, as for the boxes, keeps the unit independent of the
// camera resolution.
// Ego-motion: over the 1 s horizon the camera car turns by at most ~1.5 rad (already O(1)) and
// moves 0 .. 30 m forward; 10 m (1 s at 36 km/h) makes the translation O(1). The same scale for
// x and z keeps the ground plane isotropic.
// Box velocity (BoxInput::PositionVelocity, model.hpp): dX_t = kVelocityScale * (X_t - X_{t-1})
// in the units of X, i.e. percent of the image size per frame, as for the flow; dX = 0 at the
// first frame of a window (training windows hold tau frames and nothing before them). A car
// standing still reads exactly 0, a car at 10 px per frame on a 1242 px wide image 0.8.
// Output: normalised offsets (Y - X_{t0}) / (W, H, W, H) (model.hpp). Predicting them 20x larger
// (so that Adam's fixed-size steps move a box less) was measured and did not help: with 140
// training videos the first-step error is 2.2 px either way (docs/METHODS.md, "Training choices").

#include <string>

#include <torch/torch.h>

#include "fvl/data/window.hpp"
#include "fvl/models/model.hpp"

namespace fvl::model_inputs {

inline constexpr double kFlowScale = 100.0;  ///< normalised image units per frame -> percent
inline constexpr double kEgoMetres = 10.0;   ///< metres of ego translation per unit
inline constexpr double kVelocityScale = 100.0;  ///< normalised image units per frame -> percent

/// (W, H, W, H) per window, [B, 1, 4], from image_size [B, 2].
torch::Tensor box_scale(const torch::Tensor& image_size);
/// Boxes [B, T, 4] in pixels -> [0, 1] units.
torch::Tensor normalise_boxes(const torch::Tensor& boxes, const torch::Tensor& image_size);
/// RNN-ED's box encoder input from normalised boxes x [B, T, 4]: x itself (Position), or
/// [x, dX] [B, T, 8] (PositionVelocity; dX of the first frame 0: header comment).
torch::Tensor box_features(const torch::Tensor& x, BoxInput input);
/// The width of box_features(): 4 or 8.
int box_feature_dim(BoxInput input);
/// One frame's [x, dX] [N, 8] from normalised boxes x and the frame before, x_before [N, 4];
/// has_before [N] (bool): where false (a track's or window's first frame) dX = 0.
torch::Tensor box_features_step(const torch::Tensor& x, const torch::Tensor& x_before, const torch::Tensor& has_before);
/// Flow features [B, T, 50] (u, v interleaved, pixels per frame) -> percent of the image size.
torch::Tensor normalise_flow(const torch::Tensor& flow, const torch::Tensor& image_size);
/// Ego poses [B, T, 3] (yaw rad, x, z metres) -> O(1) units.
torch::Tensor normalise_ego(const torch::Tensor& ego);

/// What a model reads from a WindowBatch.
struct Needs {
  bool flow = false;         ///< past_flow
  bool planned_ego = false;  ///< planned_ego
  bool past_ego = false;     ///< past_ego
};
/// Throws InputError(model_name, ...) naming the missing or mis-shaped input of `batch`
/// (e.g. "RNN-ED-XO: the batch has no flow feature O (past_flow); ..."), for `past` and `future`
/// frames per window.
void check_batch(const WindowBatch& batch, const Needs& needs, int past, int future,
                 const std::string& model_name);

}  // namespace fvl::model_inputs
