// Tests of one evaluation of the AAM at one level (libaam/src/level_evaluator.h)
// on the hand-made toy model of toy_model.h.
#include "level_evaluator.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "toy_model.h"

namespace aam::internal {
namespace {

using test::ToyImage;
using test::ToyModel;
using test::ToyNormalisedTexture;

// Bilinear sampling of a linear image is exact; float intensities of a few
// hundred and their normalisation leave errors far below this (per sample,
// in units of the texture's sd).
constexpr double kTextureTol = 1e-4;
// E / m of float textures that agree to kTextureTol.
constexpr double kZeroErrorTol = 1e-8;
// Shapes are computed in double.
constexpr double kShapeTolPx = 1e-9;

// An intensity linear in the model frame (hence in the image, whose map to
// the model frame is affine): sampled exactly by bilinear interpolation.
double Ramp(double u, double v) { return 90 + 35 * u - 12 * v; }

const Similarity kImageFromModel{21.5, 6.0, 82.25, 63.5};
constexpr int kWidth = 168, kHeight = 128;

Eigen::VectorXd Params(double c0, double c1) { return Eigen::Vector2d(c0, c1); }

TEST(LevelEvaluator, SamplesALinearRampUnderAKnownShapeToItsNormalisedValues) {
  const ModelData model = ToyModel(2);
  const Eigen::VectorXd c = Params(0.4, -0.3);
  for (int level = 0; level < 2; ++level) {
    SCOPED_TRACE("level " + std::to_string(level));
    const cv::Mat img = ToyImage(kWidth >> level, kHeight >> level, kImageFromModel, c, Ramp, level);
    LevelEvaluator ev(model, level);
    ev.Evaluate(img, kImageFromModel, c);
    // The shape: mean mapped by S_c, then by the pose, in this level's pixels.
    const Eigen::Matrix2d shape_map = test::ToyShapeMap(c);
    const double to_level = std::ldexp(1.0, -level);
    for (int i = 0; i < model.num_points; ++i) {
      const Eigen::Vector2d expected =
          to_level * (kImageFromModel * Eigen::Vector2d(shape_map * model.shape.mean.segment<2>(2 * i)));
      EXPECT_NEAR(ev.shape_in_level()(2 * i), expected.x(), kShapeTolPx) << "point " << i;
      EXPECT_NEAR(ev.shape_in_level()(2 * i + 1), expected.y(), kShapeTolPx) << "point " << i;
    }
    // The texture: the ramp at each sample's model point, normalised.
    const Eigen::VectorXf expected = ToyNormalisedTexture(model.levels[static_cast<size_t>(level)], Ramp);
    ASSERT_EQ(ev.image_texture().size(), expected.size());
    EXPECT_LT((ev.image_texture() - expected).cwiseAbs().maxCoeff(), kTextureTol);
    EXPECT_EQ(ev.inside_fraction(), 1.0);
    // SampleShape on the same shape given explicitly gives the same texture.
    LevelEvaluator other(model, level);
    Eigen::VectorXd shape = model.shape.mean;
    for (int i = 0; i < model.num_points; ++i) shape.segment<2>(2 * i) = shape_map * shape.segment<2>(2 * i);
    EXPECT_EQ(other.SampleShape(img, kImageFromModel, shape), 1.0);
    EXPECT_LT((other.image_texture() - expected).cwiseAbs().maxCoeff(), kTextureTol);
  }
}

TEST(LevelEvaluator, ResidualVanishesAtTheModelsOwnInstanceOnly) {
  // With the ramp as the model's mean texture, an image of the ramp under
  // (pose, c) is the model instance at (pose, c).
  ModelData model = ToyModel(1);
  model.levels[0].texture_mean = ToyNormalisedTexture(model.levels[0], Ramp);
  const Eigen::VectorXd c = Params(-0.5, 0.35);
  const cv::Mat img = ToyImage(kWidth, kHeight, kImageFromModel, c, Ramp);
  LevelEvaluator ev(model, 0);
  const double e = ev.Evaluate(img, kImageFromModel, c);
  EXPECT_LT(e, kZeroErrorTol);
  EXPECT_LT(ev.residual().cwiseAbs().maxCoeff(), kTextureTol);
  // A wrong shape tilts the ramp in the reference frame: a visible residual.
  const double sd0 = std::sqrt(model.levels[0].combined_eigenvalues(0));
  const double wrong_shape = ev.Evaluate(img, kImageFromModel, Params(c(0) + 0.5 * sd0, c(1)));
  EXPECT_GT(wrong_shape, 1e4 * kZeroErrorTol);
  // So does a rotated pose; a translated or scaled one does not, because
  // normalisation removes the offset and gain that they change on a ramp.
  const Similarity rotated = kImageFromModel * Similarity::FromScaleRotation(1.0, 0.1);
  EXPECT_GT(ev.Evaluate(img, rotated, c), 1e4 * kZeroErrorTol);
  const Similarity shifted = Similarity{1, 0, 7, -4} * kImageFromModel;
  EXPECT_LT(ev.Evaluate(img, shifted, c), kZeroErrorTol);
}

TEST(LevelEvaluator, ModelTextureAndResidualFollowEquationsEightAndNine) {
  // g_model = g_mean + T c (Eq. (8)), residual = g_image - g_model and the
  // return value is |residual|^2 / m (Eq. (9)).
  ModelData model = ToyModel(1);
  LevelModel& lm = model.levels[0];
  lm.texture_from_params.col(0) = 0.8f * lm.texture_modes.col(0);
  lm.texture_from_params.col(1) = -0.3f * lm.texture_mean;
  const Eigen::VectorXd c = Params(0.2, 0.6);
  const cv::Mat img = ToyImage(kWidth, kHeight, kImageFromModel, c, test::ToyPattern);
  LevelEvaluator ev(model, 0);
  const double e = ev.Evaluate(img, kImageFromModel, c);
  const Eigen::VectorXf expected_model =
      lm.texture_mean + 0.8f * 0.2f * lm.texture_modes.col(0) - 0.3f * 0.6f * lm.texture_mean;
  EXPECT_LT((ev.model_texture() - expected_model).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(ev.residual(), Eigen::VectorXf(ev.image_texture() - ev.model_texture()));
  EXPECT_NEAR(e, ev.residual().squaredNorm() / static_cast<double>(ev.residual().size()), 1e-9 * e);
  // Error(kL2) is the same number and its weighted residual is the residual.
  EXPECT_NEAR(ev.Error(ErrorNorm::kL2, 0.1), e, 1e-9 * e);
  EXPECT_EQ(ev.weighted_residual(), ev.residual());
}

TEST(LevelEvaluator, RobustNormsRealignAnOccludedTextureOnItsInliers) {
  // The ramp with a bright occluder over a strip of the object (about a tenth). The plain
  // normalisation rescales and shifts every unoccluded sample; the robust
  // norms' re-alignment (g' = a g + b by IRLS) puts them back on the model.
  ModelData model = ToyModel(1);
  const LevelModel& lm = model.levels[0];
  model.levels[0].texture_mean = ToyNormalisedTexture(lm, Ramp);
  const Eigen::VectorXd c = Params(0.1, 0.2);
  cv::Mat img = ToyImage(kWidth, kHeight, kImageFromModel, c, Ramp);
  const cv::Rect occluder(60, 0, 6, kHeight);
  img(occluder).setTo(cv::Scalar(200));
  // The samples whose bilinear footprint misses the occluder, from their
  // known image points.
  const Eigen::Matrix2Xd u = test::ToySampleModelPoints(lm);
  const Eigen::Matrix2d shape_map = test::ToyShapeMap(c);
  std::vector<bool> clean(static_cast<size_t>(u.cols()));
  int num_clean = 0;
  for (Eigen::Index i = 0; i < u.cols(); ++i) {
    const double x = (kImageFromModel * Eigen::Vector2d(shape_map * u.col(i))).x();
    clean[static_cast<size_t>(i)] = x < occluder.x - 1 || x > occluder.x + occluder.width;
    num_clean += clean[static_cast<size_t>(i)];
  }
  const int m = static_cast<int>(u.cols());
  ASSERT_GT(m - num_clean, m / 20) << "the occluder must cover part of the object";
  ASSERT_LT(m - num_clean, m / 3);
  auto clean_error = [&](const Eigen::VectorXf& r) {
    double sum = 0;
    for (int i = 0; i < m; ++i)
      if (clean[static_cast<size_t>(i)]) sum += static_cast<double>(r(i)) * r(i);
    return sum / num_clean;
  };
  constexpr double kScale = 0.5;    // robust residual scale, in sd
  constexpr double kCutoff = 0.1;   // inlier cutoff of the presence statistic
  LevelEvaluator ev(model, 0);
  ev.Evaluate(img, kImageFromModel, c);
  const double before = clean_error(ev.residual());
  // Huber bounds an outlier's influence but keeps some of it (weight
  // k / |r|): the realignment helps, by at least half. The Lorentzian
  // redescends (weight ~ k^2 / r^2): the outliers all but vanish from it.
  const struct { ErrorNorm norm; const char* name; double at_most; } cases[] = {
      {ErrorNorm::kHuber, "Huber", 0.5}, {ErrorNorm::kLorentzian, "Lorentzian", 0.01}};
  for (const auto& k : cases) {
    SCOPED_TRACE(k.name);
    ev.Evaluate(img, kImageFromModel, c);
    ev.Error(k.norm, kScale);
    const double after = clean_error(ev.residual());
    std::cout << "occluded ramp: E/m of the unoccluded samples " << before << " after plain normalisation, "
              << after << " after the " << k.name << " re-alignment\n";
    EXPECT_LT(after, k.at_most * before);
  }
  // The presence statistic after the Lorentzian re-alignment: the inliers
  // are the unoccluded samples, and it refuses when asked for more inliers
  // than there are.
  const double fraction_clean = static_cast<double>(num_clean) / m;
  EXPECT_LT(ev.InlierError(kCutoff, 0.95 * fraction_clean), 0.01 * before);
  EXPECT_EQ(ev.InlierError(kCutoff, fraction_clean + 0.5 * (1 - fraction_clean)),
            std::numeric_limits<double>::infinity());
}

TEST(ClampParams, ClampsToTheSigmaLimitAndZeroesNonFiniteValues) {
  const ModelData model = ToyModel(1);
  const LevelModel& lm = model.levels[0];
  const double lim0 = 3 * std::sqrt(lm.combined_eigenvalues(0)), lim1 = 3 * std::sqrt(lm.combined_eigenvalues(1));
  Eigen::VectorXd c = Params(10, -10);
  ClampParams(lm, 3.0, c);
  EXPECT_DOUBLE_EQ(c(0), lim0);
  EXPECT_DOUBLE_EQ(c(1), -lim1);
  c = Params(0.5 * lim0, std::numeric_limits<double>::quiet_NaN());
  ClampParams(lm, 3.0, c);
  EXPECT_EQ(c(0), 0.5 * lim0);
  EXPECT_EQ(c(1), 0.0);
}

}  // namespace
}  // namespace aam::internal
