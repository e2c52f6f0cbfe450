// CV-Scale (models/cv_scale.hpp), added through the model registry alone: found by its name,
// exact on the motion it assumes, causal, and listed and run by fvl eval.
#include <cmath>

#include <gtest/gtest.h>

#include "fvl/models/cv_scale.hpp"
#include "fvl/models/registry.hpp"
#include "support/test_support.hpp"

using namespace fvl;

namespace {

// Boxes moving at (4, -2) px per frame and growing by 5% per frame in width, shrinking by 3% in
// height: `frames` of them from s = first.
torch::Tensor boxes(int first, int frames) {
  auto b = torch::empty({1, frames, 4});
  for (int k = 0; k < frames; ++k) {
    const double s = first + k;
    b[0][k][0] = 300 + 4 * s;
    b[0][k][1] = 200 - 2 * s;
    b[0][k][2] = 40 * std::pow(1.05, s);
    b[0][k][3] = 30 * std::pow(0.97, s);
  }
  return b;
}

}  // namespace

TEST(CvScale, RegisteredAsABaselineByItsNames) {
  const auto m = find_model("cvscale");
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->family->role(), ModelRole::Baseline);
  EXPECT_EQ(m->display(), "CV-Scale");
  EXPECT_EQ(find_model("CV-Scale")->cli(), "cvscale");
  const auto p = m->family->make_baseline(m->member);
  EXPECT_EQ(p->name(), "CV-Scale");
  EXPECT_EQ(p->min_past(), 2);
  EXPECT_FALSE(p->uses_flow());
  EXPECT_FALSE(p->uses_ego());
  EXPECT_NE(model_name_list({ModelRole::Baseline}).find("cvscale"), std::string::npos);
}

TEST(CvScale, ContinuesConstantVelocityAndConstantScaleRateExactly) {
  ConstVelocityScaleBaseline p;
  for (int tau : {2, 10}) {
    WindowBatch b;
    b.past_boxes = boxes(-(tau - 1), tau);
    b.future_boxes = torch::full({1, 7, 4}, NAN);  // never read
    const auto y = p.predict(b, 7);
    ASSERT_EQ(y.sizes(), (std::vector<int64_t>{1, 7, 4}));
    EXPECT_TRUE(torch::allclose(y, boxes(1, 7), 1e-5, 1e-3)) << "tau " << tau << "\n" << y << "\n" << boxes(1, 7);
  }
}

TEST(CvScale, ReadsOnlyTheFirstAndLastObservedBoxes) {
  // Its estimate is the mean velocity of the observed second; the frames between change nothing.
  ConstVelocityScaleBaseline p;
  WindowBatch a;
  a.past_boxes = boxes(-9, 10);
  WindowBatch b = a;
  b.past_boxes = a.past_boxes.clone();
  b.past_boxes.narrow(1, 1, 8).mul_(1.1);
  EXPECT_TRUE(torch::equal(p.predict(a, 5), p.predict(b, 5)));
}

TEST(CvScale, BadSizesAndTooShortAPastSayWhat) {
  ConstVelocityScaleBaseline p;
  WindowBatch b;
  b.past_boxes = boxes(-4, 5);
  b.past_boxes[0][2][3] = 0.f;
  EXPECT_EQ(test::input_error([&] { p.predict(b, 3); }),
            "CV-Scale: a past box has a zero, negative or non-finite width or height");
  b.past_boxes = boxes(0, 1);
  EXPECT_EQ(test::input_error([&] { p.predict(b, 3); }), "CV-Scale: needs at least 2 past frames");
}

TEST(CvScale, EvalAndPredictListIt) {
  const auto eval = test::run_cli("eval --help");
  EXPECT_NE(eval.output.find("cvscale"), std::string::npos) << eval.output;
  const auto predict = test::run_cli("predict --help");
  EXPECT_NE(predict.output.find("cvscale"), std::string::npos) << predict.output;
}
