// A hand-made model whose every number is known, for the unit tests of the
// per-level algorithms (level_evaluator, update_predictor, project_out).
//
// Shape: a 3 x 3 grid (centred, RMS radius 1) with two shape modes that are
// global linear maps orthogonal to every similarity: a stretch [x, -y] and a
// shear [y, x]. Any instance is therefore one affine map S_c of the mean, so
// the piecewise-affine warp is a single affine map and an image rendered as
// f((image_from_model * S_c)^-1 x) samples to f at each reference pixel's
// model point. Combined parameters are the shape parameters (Q = I, Ws = 1).
// Texture: the normalised pattern f over the reference frame, one texture
// mode. Header-only; nothing here calls the code under test except the warp
// table and the triangulation the model needs.
#pragma once

#include <cmath>
#include <functional>

#include <Eigen/Core>
#include <Eigen/LU>
#include <opencv2/core.hpp>

#include "aam/shape.h"
#include "model_data.h"
#include "piecewise_affine_warp.h"
#include "triangulation.h"

namespace aam::test {

// Intensity over the model frame (RMS radius 1): smooth, with structure in
// every direction, so position, scale, rotation and shape are all visible.
inline double ToyPattern(double u, double v) {
  return 120 + 45 * std::sin(2.3 * u + 0.4) * std::cos(1.9 * v - 0.2) + 30 * std::sin(3.1 * v - 1.3 * u);
}

// A second pattern, for the texture mode.
inline double ToyPattern2(double u, double v) { return std::cos(2.7 * u + 1.1 * v) + 0.5 * u * v; }

// The shape modes' eigenvalues (model units squared, per unit-norm mode).
constexpr double kToyLambda[2] = {0.5, 0.3};
// Reference pixels per model unit at level 0.
constexpr double kToyRefScale = 16.0;

inline Eigen::VectorXd ToyMean() {
  Eigen::VectorXd mean(18);
  const double s = std::sqrt(0.75);  // RMS radius of the {-1, 0, 1}^2 grid is sqrt(4/3)
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      mean(2 * (3 * j + i)) = s * (i - 1);
      mean(2 * (3 * j + i) + 1) = s * (j - 1);
    }
  return mean;
}

// S_c: the linear map of the model frame that the shape parameters apply to
// the mean (modes [x, -y] / k and [y, x] / k, k their norm over the grid).
inline Eigen::Matrix2d ToyShapeMap(const Eigen::VectorXd& c) {
  const double k = std::sqrt(ToyMean().squaredNorm());
  const double c0 = c.size() > 0 ? c(0) : 0, c1 = c.size() > 1 ? c(1) : 0;
  Eigen::Matrix2d m;
  m << 1 + c0 / k, c1 / k, c1 / k, 1 - c0 / k;
  return m;
}

// The model point of each sample of a level's reference frame.
inline Eigen::Matrix2Xd ToySampleModelPoints(const internal::LevelModel& lm) {
  Eigen::Matrix2Xd p(2, lm.warp.num_pixels());
  for (int i = 0; i < lm.warp.num_pixels(); ++i)
    p.col(i) = (Eigen::Vector2d(lm.warp.pixel_x[static_cast<size_t>(i)], lm.warp.pixel_y[static_cast<size_t>(i)]) -
                lm.ref_offset) / lm.ref_scale;
  return p;
}

// f at each sample's model point, normalised to zero mean and unit variance
// (computed here in double, independently of texture.cc).
inline Eigen::VectorXf ToyNormalisedTexture(const internal::LevelModel& lm,
                                            const std::function<double(double, double)>& f) {
  const Eigen::Matrix2Xd p = ToySampleModelPoints(lm);
  Eigen::VectorXd g(p.cols());
  for (Eigen::Index i = 0; i < p.cols(); ++i) g(i) = f(p(0, i), p(1, i));
  g.array() -= g.mean();
  g /= std::sqrt(g.squaredNorm() / static_cast<double>(g.size()));
  return g.cast<float>();
}

inline internal::ModelData ToyModel(int levels) {
  internal::ModelData d;
  d.num_points = 9;
  d.channels = 1;
  d.num_samples = 1;
  d.shape.mean = ToyMean();
  const Eigen::VectorXd& mean = d.shape.mean;
  const double k = std::sqrt(mean.squaredNorm());
  d.shape.modes.resize(18, 2);
  for (int i = 0; i < 9; ++i) {
    const double x = mean(2 * i), y = mean(2 * i + 1);
    d.shape.modes.row(2 * i) << x / k, y / k;
    d.shape.modes.row(2 * i + 1) << -y / k, x / k;
  }
  d.shape.eigenvalues = Eigen::Vector2d(kToyLambda[0], kToyLambda[1]);
  d.shape.total_variance = kToyLambda[0] + kToyLambda[1];
  const Shape mean_shape = Eigen::Map<const Shape>(mean.data(), 2, 9);
  d.triangles = internal::DelaunayTriangulation(mean_shape);
  d.mean_size = kToyRefScale;
  for (int l = 0; l < levels; ++l) {
    internal::LevelModel lm;
    lm.ref_scale = std::ldexp(kToyRefScale, -l);
    const Box b = BoundingBox(mean_shape);
    lm.ref_offset = Eigen::Vector2d(1.0 - lm.ref_scale * b.x, 1.0 - lm.ref_scale * b.y);
    const Shape verts = (lm.ref_scale * mean_shape).colwise() + lm.ref_offset;
    const int w = static_cast<int>(std::ceil(lm.ref_scale * b.width)) + 3;
    const int h = static_cast<int>(std::ceil(lm.ref_scale * b.height)) + 3;
    lm.warp = internal::BuildWarpTable(verts, d.triangles, w, h);
    lm.texture_mean = ToyNormalisedTexture(lm, ToyPattern);
    // One texture mode: the second pattern, orthogonalised against the mean
    // (and the constant), unit norm.
    Eigen::VectorXf mode = ToyNormalisedTexture(lm, ToyPattern2);
    mode -= (mode.dot(lm.texture_mean) / lm.texture_mean.squaredNorm()) * lm.texture_mean;
    mode.normalize();
    lm.texture_modes = mode;
    lm.texture_eigenvalues = Eigen::VectorXd::Constant(1, 1.0);
    lm.texture_total_variance = 1.0;
    lm.combined_modes = Eigen::MatrixXd::Identity(3, 2);
    lm.combined_eigenvalues = d.shape.eigenvalues;
    lm.combined_total_variance = d.shape.total_variance;
    lm.shape_from_params = d.shape.modes;
    lm.texture_from_params = Eigen::MatrixXf::Zero(lm.texture_mean.size(), 2);
    d.levels.push_back(std::move(lm));
  }
  return d;
}

// A float image of f seen through image_from_model * S_c at pyramid level
// `level` (pixel x of the level is level-0 pixel 2^level x).
inline cv::Mat ToyImage(int width, int height, const Similarity& image_from_model, const Eigen::VectorXd& c,
                        const std::function<double(double, double)>& f, int level = 0) {
  const Similarity model_from_image = Inverse(image_from_model);
  const Eigen::Matrix2d mean_from_instance = ToyShapeMap(c).inverse();
  const double up = std::ldexp(1.0, level);
  cv::Mat img(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const Eigen::Vector2d u = mean_from_instance * (model_from_image * Eigen::Vector2d(up * x, up * y));
      img.at<float>(y, x) = static_cast<float>(f(u.x(), u.y()));
    }
  return img;
}

}  // namespace aam::test
