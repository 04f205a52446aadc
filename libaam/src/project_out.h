// A final refinement of pose and shape alone, with the texture decoupled:
// the "project-out" error of Matthews & Baker (IJCV 60(2), 2004),
//   E(p) = || (I - Pg Pg^T) (g(p) - gbar) ||^2,
// where g(p) is the normalised image texture under the shape of p = (pose,
// b_s), gbar and Pg the mean and the modes of the texture model. Any texture
// the model can represent costs nothing, so the shape is not pulled towards
// where an unseen face's texture happens to resemble a training face under
// the combined model's coupling of shape and texture.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "aam/shape.h"
#include "level_evaluator.h"
#include "model_data.h"

namespace aam::internal {

struct ProjectOutOptions {
  int max_iterations = 10;
  int texture_modes = -1;             // modes projected out; -1 = all of the level's
  // Weight k of the Gaussian shape prior: E + k s^2 sum_i b_i^2 / lambda_i,
  // s^2 the per-sample residual variance at the start (k = 1 is the MAP
  // estimate for independent pixel noise).
  double shape_prior = 0;
  double shape_limit_sigma = 3.0;     // clamp |b_i| <= limit sqrt(lambda_i)
  double min_relative_decrease = 1e-4;
};

// Gauss-Newton on E over the 4 pose increments and the t_s shape
// parameters, with the Jacobian by central differences at every iteration
// (2 (4 + t_s) texture samplings). Scratch memory is sized by Reset();
// Refine() allocates nothing.
class ProjectOutRefiner {
 public:
  void Reset(const ModelData& model, int level);

  // Refines `pose` (model frame -> level-0 pixels) and `shape_params` (b_s)
  // in place on one level's image. Returns the iterations taken (0 when no
  // step lowered E). `error` (optional) receives E / m at the end.
  int Refine(const cv::Mat& level_image, const ProjectOutOptions& options, Similarity& pose,
             Eigen::VectorXd& shape_params, double* error = nullptr);

  // The shape of the last accepted state in this level's pixels.
  const Eigen::VectorXd& shape_in_level() const { return shape_level_; }

 private:
  // E / m (without the prior) at (pose, b); leaves the residual in `out`.
  double Residual(const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& b,
                  Eigen::VectorXf& out);

  const ModelData* model_ = nullptr;
  const LevelModel* lm_ = nullptr;
  int level_ = 0;
  LevelEvaluator ev_;
  int modes_ = 0;                    // texture modes projected out (this call)
  Eigen::VectorXd shape_model_, shape_level_, b_trial_, x_, grad_, step_, inv_lambda_;
  Eigen::VectorXf r_, r_plus_, r_minus_, proj_, d_;
  Eigen::MatrixXf jacobian_;         // m x (4 + t_s)
  Eigen::MatrixXd hessian_;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_;
};

}  // namespace aam::internal
