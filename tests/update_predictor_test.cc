// Tests of the update predictors dp = R dg (libaam/src/update_predictor.h)
// on the hand-made toy model of toy_model.h, whose instances are exact.
#include "update_predictor.h"

#include <cmath>
#include <iostream>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "aam/error.h"
#include "level_evaluator.h"
#include "test_util.h"
#include "toy_model.h"

namespace aam::internal {
namespace {

constexpr int kWidth = 168, kHeight = 128;
// One update removes at least two thirds of a known displacement within the
// training range (so repeated updates contract it geometrically): of the
// displaced parameter, and of the landmarks' RMS displacement in pixels
// (which also counts what the update did to the other parameters).
constexpr double kMaxRemaining = 1.0 / 3.0;
// Level 1 has a quarter of the samples, each from a 2x coarser 8-bit image:
// there one update must leave at most this (the bound model_builder_test
// holds the real cassette model to).
constexpr double kMaxRemainingCoarse = 0.6;

// An 8-bit image of the toy model's instance at (pose, c), as a pyramid.
struct Sample {
  Similarity pose;
  Eigen::VectorXd c;
  ImagePyramid pyramid;
  Sample(const Similarity& p, const Eigen::VectorXd& params) : pose(p), c(params) {
    cv::Mat img8;
    test::ToyImage(kWidth, kHeight, pose, c, test::ToyPattern).convertTo(img8, CV_8U);
    pyramid.Build(img8, 2, 1);
  }
};

struct Trained {
  ModelData model = test::ToyModel(2);
  std::vector<std::unique_ptr<Sample>> samples;
  std::vector<PredictorSample> predictor_samples;
  Trained() {
    samples.push_back(std::make_unique<Sample>(Similarity{22, 3, 80, 64}, Eigen::Vector2d(0.2, -0.1)));
    samples.push_back(std::make_unique<Sample>(Similarity{19, -5, 86, 60}, Eigen::Vector2d(-0.3, 0.25)));
    samples.push_back(std::make_unique<Sample>(Similarity{24, 0, 82, 66}, Eigen::Vector2d(0.0, 0.4)));
    for (const auto& s : samples) predictor_samples.push_back({&s->pyramid, s->pose, s->c});
  }
};

// The prediction for the sample displaced by pose increment `inc` and dc
// (the displacement the predictors are trained to report).
Eigen::VectorXf Predict(const ModelData& model, const Eigen::MatrixXf& r, int level, const Sample& s,
                        const double inc[4], const Eigen::VectorXd& dc) {
  LevelEvaluator ev(model, level);
  ev.Evaluate(s.pyramid.level(level), s.pose * PoseIncrement(inc, 1.0), Eigen::VectorXd(s.c + dc));
  return r * ev.residual();
}

// RMS distance in level-0 pixels of the landmarks of (pose, c) from the
// sample's true landmarks.
double LandmarkError(const ModelData& model, const Similarity& pose, const Eigen::VectorXd& c, const Sample& s) {
  const Eigen::Matrix2d shape = test::ToyShapeMap(c), truth = test::ToyShapeMap(s.c);
  double sum = 0;
  for (int i = 0; i < model.num_points; ++i) {
    const Eigen::Vector2d m = model.shape.mean.segment<2>(2 * i);
    sum += ((pose * Eigen::Vector2d(shape * m)) - (s.pose * Eigen::Vector2d(truth * m))).squaredNorm();
  }
  return std::sqrt(sum / model.num_points);
}

void ExpectRecoversKnownDisplacements(const ModelData& model, const Eigen::MatrixXf& r, int level,
                                      const Perturbations& pt, const char* what) {
  const Sample test_sample(Similarity{21, -2.5, 83, 63}, Eigen::Vector2d(0.1, 0.15));  // not trained on
  const double zero[4] = {0, 0, 0, 0};
  const Eigen::VectorXd no_dc = Eigen::VectorXd::Zero(2);
  // The prediction at the truth: the 8-bit image's own small residual.
  const Eigen::VectorXf at_truth = Predict(model, r, level, test_sample, zero, no_dc);
  const double sd[2] = {std::sqrt(model.shape.eigenvalues(0)), std::sqrt(model.shape.eigenvalues(1))};
  for (const double size : {1.0, 0.5}) {
    const double amount[6] = {pt.scale[0] * size, std::sin(pt.rotation[0]) * size, pt.translation[0] * size,
                              -pt.translation[0] * size, pt.params[0] * sd[0] * size, -pt.params[0] * sd[1] * size};
    for (int j = 0; j < 6; ++j) {
      double inc[4] = {0, 0, 0, 0};
      Eigen::VectorXd dc = Eigen::VectorXd::Zero(2);
      if (j < 4) inc[j] = amount[j];
      else dc(j - 4) = amount[j];
      const Eigen::VectorXf dp = Predict(model, r, level, test_sample, inc, dc) - at_truth;
      const double left = std::abs(amount[j] - dp(j)) / std::abs(amount[j]);
      // The landmarks before and after the update, as the fitter applies it.
      const Similarity displaced = test_sample.pose * PoseIncrement(inc, 1.0);
      const double step[4] = {dp(0), dp(1), dp(2), dp(3)};
      const Similarity updated = displaced * PoseIncrement(step, -1.0);
      const Eigen::Vector2d c_displaced = test_sample.c + dc;
      const Eigen::Vector2d c_updated = c_displaced - dp.tail<2>().cast<double>();
      const double landmarks_left = LandmarkError(model, updated, c_updated, test_sample) /
                                    LandmarkError(model, displaced, c_displaced, test_sample);
      std::cout << what << " level " << level << ": parameter " << j << " displaced by " << amount[j]
                << ", predicted " << dp(j) << " (leaves " << left << " of it, " << landmarks_left
                << " of the landmark error)\n";
      const double bound = level == 0 ? kMaxRemaining : kMaxRemainingCoarse;
      EXPECT_LT(left, bound) << what << " level " << level << " parameter " << j << " by " << amount[j];
      EXPECT_LT(landmarks_left, bound) << what << " level " << level << " parameter " << j << " by " << amount[j];
    }
  }
}

TEST(UpdatePredictor, JacobianPredictorRecoversKnownPoseAndShapeDisplacements) {
  const Trained t;
  for (int level = 0; level < 2; ++level) {
    const Perturbations pt = DefaultPerturbations(level);
    const Eigen::MatrixXf r = BuildJacobianPredictor(t.model, level, t.predictor_samples, pt, 1);
    ASSERT_EQ(r.rows(), 6);
    ASSERT_EQ(r.cols(), t.model.levels[static_cast<size_t>(level)].texture_mean.size());
    ExpectRecoversKnownDisplacements(t.model, r, level, pt, "Jacobian");
  }
}

TEST(UpdatePredictor, RegressionPredictorRecoversKnownPoseAndShapeDisplacements) {
  const Trained t;
  for (int level = 0; level < 2; ++level) {
    const Perturbations pt = DefaultPerturbations(level);
    const Eigen::MatrixXf r = BuildRegressionPredictor(t.model, level, t.predictor_samples, pt, 7, 1);
    ASSERT_EQ(r.rows(), 6);
    ASSERT_EQ(r.cols(), t.model.levels[static_cast<size_t>(level)].texture_mean.size());
    ExpectRecoversKnownDisplacements(t.model, r, level, pt, "regression");
  }
}

TEST(UpdatePredictor, RegressionPredictorIsTheSameForAnyThreadCount) {
  // Each sample's experiments come from its own seeded generator.
  const Trained t;
  const Perturbations pt = DefaultPerturbations(0);
  const Eigen::MatrixXf one = BuildRegressionPredictor(t.model, 0, t.predictor_samples, pt, 3, 1);
  const Eigen::MatrixXf two = BuildRegressionPredictor(t.model, 0, t.predictor_samples, pt, 3, 2);
  EXPECT_EQ(one, two);
}

TEST(UpdatePredictor, RegressionWithoutExperimentsOrVarianceIsAnError) {
  const Trained t;
  Perturbations none;  // no displacement of any kind
  EXPECT_NE(test::ErrorOf([&] { BuildRegressionPredictor(t.model, 0, {t.predictor_samples[0]}, none, 1, 1); })
                .find("no perturbation experiments"),
            std::string::npos);
}

}  // namespace
}  // namespace aam::internal
