#pragma once
// How far the Streaming history mode of the online predictor drifts from the paper's model (the
// Window mode, exactly the offline tau-frame window; online_predictor.hpp). Both modes replay the
// same recorded videos frame by frame (online/replay.hpp); at every frame where both predict a
// track whose true future of delta frames is known, the predictions are scored against it and
// against each other.

#include <cstdint>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "fvl/data/track.hpp"
#include "fvl/models/predictor.hpp"

namespace fvl {

class Progress;

struct OnlineDrift {
  std::string model;             ///< Predictor::name()
  std::int64_t predictions = 0;  ///< predictions scored (both modes, a whole true future)
  double window_fde = 0, window_ade = 0;        ///< pixels, Window mode against the truth
  double streaming_fde = 0, streaming_ade = 0;  ///< pixels, Streaming mode against the truth
  /// Centre distance between the two modes' boxes at t0 + delta: mean and largest, pixels.
  double gap_final_mean = 0, gap_final_max = 0;

  nlohmann::json to_json() const;
};

/// Replays every video of `set` through `model` in both modes. Predictions at a frame whose box
/// was interpolated (Track::interpolated: made from a later frame) are not scored. Tracks need the
/// inputs the model reads (flow, ego poses); an InputError names what is missing.
OnlineDrift measure_online_drift(const std::shared_ptr<Predictor>& model, const TrackSet& set,
                                 Progress* progress = nullptr);

}  // namespace fvl
