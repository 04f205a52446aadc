// Tests of the project-out Gauss-Newton refinement (libaam/src/project_out.h)
// on the hand-made toy model of toy_model.h, whose instances are exact.
#include "project_out.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "toy_model.h"

namespace aam::internal {
namespace {

constexpr int kWidth = 168, kHeight = 128;
// From a start a few pixels, degrees and percent off, with both shape
// modes displaced, the refinement lands this close (RMS over the landmarks,
// level-0 pixels). The float image of the smooth pattern is exact but for
// bilinear interpolation; the start is ~4 px off.
constexpr double kTolPx = 0.05;
// At a coarser level each pixel is 2^level level-0 pixels.
constexpr double kTolPxPerLevelPixel = 0.05;

const Similarity kTruePose{21.5, 4.0, 84.0, 63.0};
const Eigen::Vector2d kTrueShape(0.25, -0.3);

double LandmarkError(const ModelData& model, const Similarity& pose, const Eigen::VectorXd& b) {
  const Eigen::Matrix2d shape = test::ToyShapeMap(b), truth = test::ToyShapeMap(kTrueShape);
  double sum = 0;
  for (int i = 0; i < model.num_points; ++i) {
    const Eigen::Vector2d m = model.shape.mean.segment<2>(2 * i);
    sum += ((pose * Eigen::Vector2d(shape * m)) - (kTruePose * Eigen::Vector2d(truth * m))).squaredNorm();
  }
  return std::sqrt(sum / model.num_points);
}

// The true pose displaced by (2, -1.5) px, 3 degrees and 4 % in scale, both
// shape modes by a third of a standard deviation.
void Offset(const ModelData& model, Similarity& pose, Eigen::VectorXd& b) {
  pose = kTruePose * Similarity::FromScaleRotation(1.04, 3.0 * 3.14159265358979 / 180);
  pose.tx += 2.0;
  pose.ty -= 1.5;
  b = kTrueShape;
  b(0) += std::sqrt(model.shape.eigenvalues(0)) / 3;
  b(1) -= std::sqrt(model.shape.eigenvalues(1)) / 3;
}

TEST(ProjectOutRefiner, RecoversAKnownSmallPoseAndShapeOffset) {
  const ModelData model = test::ToyModel(2);
  for (const ProjectOutOptions::Method method :
       {ProjectOutOptions::Method::kInverseCompositional, ProjectOutOptions::Method::kFiniteDifference})
  for (int level = 0; level < 2; ++level) {
    SCOPED_TRACE("level " + std::to_string(level));
    const cv::Mat img =
        test::ToyImage(kWidth >> level, kHeight >> level, kTruePose, kTrueShape, test::ToyPattern, level);
    Similarity pose;
    Eigen::VectorXd b;
    Offset(model, pose, b);
    const double start = LandmarkError(model, pose, b);
    ProjectOutRefiner refiner;
    refiner.Reset(model, level);
    ProjectOutOptions o;
    o.max_iterations = 20;
    o.method = method;
    double error = -1;
    const int iterations = refiner.Refine(img, o, pose, b, &error);
    const double end = LandmarkError(model, pose, b);
    std::cout << (method == ProjectOutOptions::Method::kFiniteDifference ? "finite differences" : "inverse compositional")
              << ", level " << level << ": landmark error " << start << " px -> " << end << " px in "
              << iterations << " iterations, E/m " << error << "\n";
    EXPECT_GT(start, 2.0) << "the start must be well off";
    // The inverse-compositional stage descends along the smoothed mean
    // texture's gradient, a little off the exact one on this 8-px-per-unit
    // level-1 frame, so it converges more slowly there (measured 0.14 px
    // after 20 iterations; 0.03 px with the exact gradient).
    const bool smoothed = method == ProjectOutOptions::Method::kInverseCompositional && level > 0;
    EXPECT_LT(end, level == 0 ? kTolPx : (smoothed ? 2 : 1) * kTolPxPerLevelPixel * std::ldexp(1.0, level));
    EXPECT_GE(iterations, 1);
    EXPECT_LE(iterations, o.max_iterations);
    EXPECT_GE(error, 0.0);
    // shape_in_level() is the accepted state's shape in this level's pixels.
    const Eigen::Matrix2d shape = test::ToyShapeMap(b);
    double worst = 0;
    for (int i = 0; i < model.num_points; ++i) {
      const Eigen::Vector2d p =
          std::ldexp(1.0, -level) * (pose * Eigen::Vector2d(shape * model.shape.mean.segment<2>(2 * i)));
      worst = std::max(worst, (refiner.shape_in_level().segment<2>(2 * i) - p).norm());
    }
    EXPECT_LT(worst, 1e-9);
  }
}

// The inverse-compositional parts against finite differences on the image:
// composing the warp at the truth with W(+h e_j) and W(-h e_j) (through
// ComposeInverseIncrement with k = -/+h) changes the sampled texture by
// +-h times steepest-descent image j, once both are projected onto what the
// stage sees. Checks the analytic warp Jacobian (vertex directions blended
// by barycentric weights), the gradient of the mean texture and the
// composition together.
TEST(ProjectOutRefiner, SteepestDescentImagesAgreeWithFiniteDifferences) {
  const ModelData model = test::ToyModel(1);
  const cv::Mat img = test::ToyImage(kWidth, kHeight, kTruePose, Eigen::Vector2d::Zero(), test::ToyPattern);
  ProjectOutRefiner refiner;
  refiner.Reset(model, 0, /*gradient_sigma=*/0);  // the exact derivative
  const Eigen::MatrixXf sd = refiner.steepest_descent();
  const Eigen::MatrixXf basis = refiner.projected_out_basis();
  ASSERT_EQ(sd.cols(), 4 + 2);
  // Measured: cosines >= 0.997, relative norm errors <= 3.4 % (the analytic
  // side differentiates the sampled mean texture between pixels).
  constexpr double kMinCosine = 0.99, kMaxNormError = 0.1;
  const double h = 1e-3;
  for (Eigen::Index j = 0; j < sd.cols(); ++j) {
    SCOPED_TRACE("parameter " + std::to_string(j));
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(sd.cols());
    delta(j) = j < 4 ? 1.0 : 1.0 / test::kToyRefScale;  // comparable vertex motion
    Eigen::VectorXf texture[2];
    for (int side = 0; side < 2; ++side) {
      Similarity pose = kTruePose;
      Eigen::VectorXd b = Eigen::Vector2d::Zero();
      refiner.ComposeInverseIncrement(img, delta, side == 0 ? -h : h, pose, b);
      texture[side] = refiner.SampledTexture(img, pose, b);
    }
    Eigen::VectorXf fd = (texture[0] - texture[1]) / static_cast<float>(2 * h);
    fd -= basis * (basis.transpose() * fd);
    const Eigen::VectorXf analytic = sd.col(j) * static_cast<float>(delta(j));
    const double cosine = fd.dot(analytic) / (fd.norm() * analytic.norm());
    const double norm_error = std::abs(fd.norm() - analytic.norm()) / analytic.norm();
    std::cout << "parameter " << j << ": cosine " << cosine << ", norm error " << norm_error << "\n";
    EXPECT_GT(analytic.norm(), 0.0);
    EXPECT_GT(cosine, kMinCosine);
    EXPECT_LT(norm_error, kMaxNormError);
  }
}

// The polish (ProjectOutOptions::polish_iterations) against what it should
// reach, E's minimum, where E's gradient vanishes: measured by central
// differences of E itself (0.001 reference pixels of vertex motion per
// parameter, independent of the stage's Jacobians). The image holds a
// pattern the model cannot represent, so the residual is not zero at the
// minimum and its direction matters: the inverse-compositional steps, which
// use the mean texture's gradient, stop where the residual is orthogonal to
// its steepest-descent images; the finite-difference method, which
// differentiates E on the image, is the reference it is compared with.
TEST(ProjectOutRefiner, ThePolishEndsWhereTheGradientOfEVanishes) {
  const ModelData model = test::ToyModel(1);
  auto unmodelled = [](double u, double v) {
    return test::ToyPattern(u, v) + 12 * std::sin(4.1 * u + 0.7) * std::cos(3.3 * v - 0.4);
  };
  const cv::Mat img = test::ToyImage(kWidth, kHeight, kTruePose, kTrueShape, unmodelled);
  ProjectOutRefiner refiner;
  refiner.Reset(model, 0);
  auto energy = [&](Similarity pose, Eigen::VectorXd b) {
    ProjectOutOptions zero;
    zero.max_iterations = 0;
    double e = 0;
    refiner.Refine(img, zero, pose, b, &e);
    return e;
  };
  // |dE/dp| per unit of vertex motion, relative to E.
  auto gradient = [&](const Similarity& pose, const Eigen::VectorXd& b) {
    const double h = 1e-3;
    double sum = 0;
    for (int j = 0; j < 6; ++j) {
      Eigen::VectorXd delta = Eigen::VectorXd::Zero(6);
      delta(j) = j < 4 ? 1.0 : 1.0 / test::kToyRefScale;
      double e[2];
      for (int side = 0; side < 2; ++side) {
        Similarity p = pose;
        Eigen::VectorXd c = b;
        refiner.ComposeInverseIncrement(img, delta, side == 0 ? h : -h, p, c);
        e[side] = energy(p, c);
      }
      sum += std::pow((e[1] - e[0]) / (2 * h), 2);
    }
    return std::sqrt(sum) / energy(pose, b);
  };
  ProjectOutOptions o;
  o.max_iterations = 100;
  o.min_relative_decrease = 0;
  double grad[3], e[3];
  const char* names[3] = {"inverse compositional", "with the polish", "finite differences"};
  for (int k = 0; k < 3; ++k) {
    Similarity pose;
    Eigen::VectorXd b;
    Offset(model, pose, b);
    o.polish_iterations = k == 1 ? 100 : 0;
    o.method = k == 2 ? ProjectOutOptions::Method::kFiniteDifference : ProjectOutOptions::Method::kInverseCompositional;
    refiner.Refine(img, o, pose, b, &e[k]);
    grad[k] = gradient(pose, b);
    std::cout << names[k] << ": E/m " << e[k] << ", |grad E| / E " << grad[k] << " per reference pixel\n";
  }
  // Measured: |grad E| / E 1.42 -> 0.14 per reference pixel (finite
  // differences 0.05); the polish closes 99.5 % of the gap in E between
  // the inverse-compositional end and the finite-difference one.
  EXPECT_GT(grad[0], 0.5) << "the inverse-compositional fixed point should be off the minimum here";
  EXPECT_LT(grad[1], 0.15 * grad[0]);
  EXPECT_LT(e[1], e[0]);
  EXPECT_LT((e[1] - e[2]) / (e[0] - e[2]), 0.02);
}

TEST(ProjectOutRefiner, ZeroIterationsLeaveTheStateAndReportItsError) {
  const ModelData model = test::ToyModel(1);
  const cv::Mat img = test::ToyImage(kWidth, kHeight, kTruePose, kTrueShape, test::ToyPattern);
  ProjectOutRefiner refiner;
  refiner.Reset(model, 0);
  ProjectOutOptions o;
  o.max_iterations = 0;
  Similarity pose;
  Eigen::VectorXd b;
  Offset(model, pose, b);
  const Similarity start_pose = pose;
  const Eigen::VectorXd start_b = b;
  double error = -1;
  EXPECT_EQ(refiner.Refine(img, o, pose, b, &error), 0);
  EXPECT_EQ(pose.a, start_pose.a);
  EXPECT_EQ(pose.tx, start_pose.tx);
  EXPECT_EQ(b, start_b);
  EXPECT_GT(error, 0.0);
  // From the truth the error is the interpolation residue only, far smaller.
  Similarity true_pose = kTruePose;
  Eigen::VectorXd true_b = kTrueShape;
  double at_truth = -1;
  refiner.Refine(img, o, true_pose, true_b, &at_truth);
  EXPECT_LT(at_truth, 0.01 * error);
}

TEST(ProjectOutRefiner, ClampsTheShapeToItsLimitAndStopsOutsideTheImage) {
  const ModelData model = test::ToyModel(1);
  const cv::Mat img = test::ToyImage(kWidth, kHeight, kTruePose, kTrueShape, test::ToyPattern);
  ProjectOutRefiner refiner;
  refiner.Reset(model, 0);
  ProjectOutOptions o;
  o.max_iterations = 0;
  o.shape_limit_sigma = 2.0;
  Similarity pose = kTruePose;
  Eigen::VectorXd b = Eigen::Vector2d(10.0, -std::numeric_limits<double>::infinity());
  refiner.Refine(img, o, pose, b);
  EXPECT_DOUBLE_EQ(b(0), 2.0 * std::sqrt(model.shape.eigenvalues(0)));
  EXPECT_EQ(b(1), 0.0) << "a non-finite parameter restarts from the mean";
  // Entirely outside the image: no residual, no step, infinite error.
  o.max_iterations = 10;
  pose = kTruePose;
  pose.tx += 1000;
  const Similarity outside = pose;
  b = kTrueShape;
  double error = 0;
  EXPECT_EQ(refiner.Refine(img, o, pose, b, &error), 0);
  EXPECT_EQ(error, std::numeric_limits<double>::infinity());
  EXPECT_EQ(pose.tx, outside.tx);
}

// ProjectOutOptions::start_sampled: the start's texture is taken from an
// evaluator that sampled it (the fitter's), the same fit as sampling it
// again; a start that clamping moves is sampled again.
TEST(ProjectOutRefiner, ReusesTheStartsSamplingOnlyWhereTheStartIsThatShape) {
  const ModelData model = test::ToyModel(2);
  const cv::Mat img = test::ToyImage(kWidth, kHeight, kTruePose, kTrueShape, test::ToyPattern);
  const cv::Mat blank = cv::Mat::zeros(img.size(), img.type());
  auto shape_of = [&](const Eigen::VectorXd& b) {
    Eigen::VectorXd s = model.shape.mean;
    s.noalias() += model.shape.modes * b;
    return s;
  };
  ProjectOutOptions o;
  o.max_iterations = 5;
  auto refine = [&](Similarity& pose, Eigen::VectorXd& b, const LevelEvaluator* sampled) {
    ProjectOutRefiner refiner;
    refiner.Reset(model, 0);
    ProjectOutOptions with = o;
    with.start_sampled = sampled;
    double e = -1;
    refiner.Refine(img, with, pose, b, &e);
    return e;
  };
  Similarity start_pose;
  Eigen::VectorXd start_b;
  Offset(model, start_pose, start_b);
  Similarity p0 = start_pose, p1 = start_pose, p2 = start_pose;
  Eigen::VectorXd b0 = start_b, b1 = start_b, b2 = start_b;
  const double e0 = refine(p0, b0, nullptr);
  LevelEvaluator ev(model, 0);
  ev.SampleShape(img, start_pose, shape_of(start_b));
  const double e1 = refine(p1, b1, &ev);
  EXPECT_NEAR(e1, e0, 1e-12 * std::max(1.0, e0));
  EXPECT_NEAR(p1.tx, p0.tx, 1e-9);
  EXPECT_NEAR((b1 - b0).norm(), 0.0, 1e-9);
  // The wiring: a texture of the same shape on another image is used as
  // the start, and changes the fit.
  LevelEvaluator other(model, 0);
  other.SampleShape(blank, start_pose, shape_of(start_b));
  const double e2 = refine(p2, b2, &other);
  EXPECT_GT(std::abs(e2 - e0) + std::abs(p2.tx - p0.tx) + (b2 - b0).norm(), 1e-6);
  // A start beyond the shape limit is clamped, so moved: sampled again.
  Eigen::VectorXd far = start_b;
  far(0) = 10 * std::sqrt(model.shape.eigenvalues(0));
  Similarity q0 = start_pose, q1 = start_pose;
  Eigen::VectorXd c0 = far, c1 = far;
  const double f0 = refine(q0, c0, nullptr);
  LevelEvaluator unclamped(model, 0);
  unclamped.SampleShape(img, start_pose, shape_of(far));
  const double f1 = refine(q1, c1, &unclamped);
  EXPECT_NEAR(f1, f0, 1e-12 * std::max(1.0, f0));
  EXPECT_NEAR((c1 - c0).norm(), 0.0, 1e-9);
}

}  // namespace
}  // namespace aam::internal
