// One evaluation of the AAM at one pyramid level: the model instance of
// Eq. (7)-(8), the image texture under its shape, and the residual of Eq. (9).
// Shared by the fitter and by the model builder's perturbation experiments.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "aam/fitter.h"
#include "aam/shape.h"
#include "model_data.h"

namespace aam::internal {

// Scratch buffers sized for one level; Evaluate() allocates nothing.
class LevelEvaluator {
 public:
  LevelEvaluator() = default;
  LevelEvaluator(const ModelData& model, int level) { Reset(model, level); }
  void Reset(const ModelData& model, int level);

  // Evaluates parameters (pose maps the model frame to level-0 pixels).
  // Fills shape_in_level(), image_texture(), model_texture(), residual()
  // (= g_image - g_model) and returns E / m under the L2 norm.
  double Evaluate(const cv::Mat& level_image, const Similarity& image_from_model,
                  const Eigen::VectorXd& c);
  // Only the shape part of Evaluate(): fills shape_in_level(), leaves the
  // textures and residuals as they were.
  void PlaceShape(const Similarity& image_from_model, const Eigen::VectorXd& c);

  // The image part of Evaluate() alone: samples and normalises the texture
  // under a shape given in the model frame (2n, interleaved). Fills
  // shape_in_level() and image_texture() (model_texture() and residual()
  // are left as they were); returns the fraction of samples inside the image.
  double SampleShape(const cv::Mat& level_image, const Similarity& image_from_model,
                     const Eigen::VectorXd& shape_in_model);

  // E / m of the last residual under a norm; for robust norms the residual
  // scale is `scale` (in normalised texture units) and small residuals cost
  // r^2 as under L2. Also writes the IRLS-weighted residual w .* dg into
  // weighted_residual() (equal to residual() for L2).
  double Error(ErrorNorm norm, double scale);

  // The presence statistic of a robust fit: E / m over the samples whose
  // last residual is within `cutoff` (outliers, e.g. an occluder, left
  // out), or infinity when fewer than `min_fraction` of them are. A
  // saturating norm's own error cannot tell a wrong fit from an occluded
  // right one; this can, because a wrong fit's inliers still fit badly.
  double InlierError(double cutoff, double min_fraction) const;

  const Eigen::VectorXd& shape_in_level() const { return shape_level_; }
  const Eigen::VectorXf& image_texture() const { return g_image_; }
  const Eigen::VectorXf& model_texture() const { return g_model_; }
  const Eigen::VectorXf& residual() const { return dg_; }
  const Eigen::VectorXf& weighted_residual() const { return weighted_; }
  double inside_fraction() const { return inside_; }
  int level() const { return level_; }

 private:
  // shape_level_ from a model-frame shape; the image texture under it.
  void ToLevel(const Similarity& image_from_model, const Eigen::VectorXd& shape_in_model);
  void Sample(const cv::Mat& level_image);

  const ModelData* model_ = nullptr;
  const LevelModel* lm_ = nullptr;
  int level_ = 0;
  double level_scale_ = 1;
  Eigen::VectorXd shape_model_, shape_level_;
  Eigen::VectorXf g_image_, g_model_, dg_, weighted_;
  Eigen::VectorXf cf_;
  double inside_ = 0;
};

// Pose increment dp[0..3] = (a - 1, b, tx, ty) as a similarity, scaled by k.
inline Similarity PoseIncrement(const double* dp, double k) {
  return Similarity{1 + k * dp[0], k * dp[1], k * dp[2], k * dp[3]};
}

// Clamps c_i to +- limit * sigma_i of the level's combined modes.
void ClampParams(const LevelModel& level, double limit_sigma, Eigen::VectorXd& c);

}  // namespace aam::internal
