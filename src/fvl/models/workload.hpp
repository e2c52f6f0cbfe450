#pragma once
// What the speed benchmarks run (fvl bench, fvl bench online, bench/bench_models): random windows
// shaped as real ones, and RNN-ED's operation count, to quote a kernel as a share of the CPU's
// peak.

#include <cstdint>

#include "fvl/data/window.hpp"
#include "fvl/models/model.hpp"

namespace fvl {

/// `n` random windows of tau = `past` and delta = `future` frames in a `width` x `height` image
/// (default: KITTI's): boxes anywhere in it, flow, planned and past ego-motion standard normal
/// (flow x 5), future boxes near the last past box. Draws from torch's generator: seed it
/// (torch::manual_seed) for the same batch.
WindowBatch random_windows(std::int64_t n, int past, int future, float width = 1242, float height = 375);

/// Floating-point operations (2 per multiply-add) of RNN-ED's GRU products for one window with
/// `encoder_steps` steps of each encoder (tau offline and in window mode; 1 for a streaming
/// online frame) and delta decoder steps: per step 12 H^2 per GRU, plus phi_H and phi_Y's 2 H^2.
/// The embeddings of 4, 50 and 3 inputs and phi_out are negligible and left out.
double rnn_ed_flop(const ModelConfig& c, int encoder_steps);

}  // namespace fvl
