// The detection noise model: measured miss rate, jitter and false-positive rate match the
// settings; bad settings name themselves.
#include <cmath>

#include <gtest/gtest.h>

#include "fvl/core/error.hpp"
#include "fvl/sim/camera_rig.hpp"
#include "fvl/sim/detection_noise.hpp"

using namespace fvl;
using namespace fvl::sim;

namespace {
std::vector<Observation> grid_of_boxes() {
  std::vector<Observation> obs;
  for (int i = 0; i < 20; ++i) {
    Observation o;
    o.id = i + 1;
    o.box = {200.0 + 45 * i, 300.0, 40.0 + i, 30.0 + i};  // well inside 1280 x 640: no clipping
    o.full = o.box;
    o.visible = 0.9;
    o.kept = true;
    obs.push_back(o);
  }
  return obs;
}
}  // namespace

TEST(SimNoise, MeasuredRatesMatchTheSettings) {
  const PinholeCamera K = CameraRigSpec{}.intrinsics();
  DetectionNoise noise;
  noise.jitter = 0.05;
  noise.miss = 0.12;
  noise.false_positives = 0.0;
  Rng rng(77);
  const auto truth = grid_of_boxes();
  const int frames = 2000;
  std::size_t detected = 0;
  double sx = 0, sxx = 0, sw = 0, sww = 0;
  std::size_t n = 0;
  for (int f = 1; f <= frames; ++f) {
    const auto dets = detect(truth, f, K, noise, rng);
    detected += dets.size();
    // Match detections to their true box by nearest centre (boxes are 45 px apart).
    for (const Detection& d : dets) {
      EXPECT_EQ(d.id, -1);
      EXPECT_EQ(d.frame, f);
      EXPECT_GE(d.score, 0.3);
      EXPECT_LE(d.score, 1.0);
      const int i = static_cast<int>(std::lround((d.box.cx - 200) / 45));
      ASSERT_GE(i, 0);
      ASSERT_LT(i, 20);
      const Box& t = truth[static_cast<std::size_t>(i)].box;
      const double ex = (d.box.cx - t.cx) / t.w, ew = std::log(d.box.w / t.w);
      sx += ex, sxx += ex * ex, sw += ew, sww += ew * ew;
      ++n;
    }
  }
  const double total = 20.0 * frames;
  const double miss = 1 - detected / total;
  // Binomial standard error sqrt(p (1-p) / n) = 0.0016: 4 sigma.
  EXPECT_NEAR(miss, 0.12, 0.0065);
  const double sd_x = std::sqrt(sxx / n - (sx / n) * (sx / n)), sd_w = std::sqrt(sww / n - (sw / n) * (sw / n));
  EXPECT_NEAR(sd_x, 0.05, 0.0015);
  EXPECT_NEAR(sd_w, 0.05, 0.0015);
  EXPECT_NEAR(sx / n, 0, 0.002);

  // False positives only: the measured mean per frame.
  noise.miss = 0;
  noise.false_positives = 0.4;
  std::size_t fp = 0;
  for (int f = 1; f <= frames; ++f) fp += detect({}, f, K, noise, rng).size();
  // Poisson: standard error sqrt(0.4 / 2000) = 0.014.
  EXPECT_NEAR(static_cast<double>(fp) / frames, 0.4, 0.06);
}

TEST(SimNoise, NoNoiseReproducesTheTruth) {
  const PinholeCamera K = CameraRigSpec{}.intrinsics();
  DetectionNoise noise{0.0, 0.0, 0.0};
  Rng rng(1);
  const auto truth = grid_of_boxes();
  const auto dets = detect(truth, 3, K, noise, rng);
  ASSERT_EQ(dets.size(), truth.size());
  for (std::size_t i = 0; i < dets.size(); ++i) EXPECT_EQ(dets[i].box, truth[i].box);
}

TEST(SimNoise, BadSettingsNameThemselves) {
  DetectionNoise n;
  n.miss = 1.5;
  try {
    n.validate("simulate");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "simulate:det-miss");
  }
  n = {};
  n.jitter = -0.1;
  EXPECT_THROW(n.validate("x"), InputError);
  n = {};
  n.false_positives = -1;
  EXPECT_THROW(n.validate("x"), InputError);
}
