// A final refinement of pose and shape alone, with the texture decoupled:
// the "project-out" error of Matthews & Baker (IJCV 60(2), 2004),
//   E(p) = || (I - Pg Pg^T) (g(p) - gbar) ||^2,
// where g(p) is the normalised image texture under the shape of p = (pose,
// b_s), gbar and Pg the mean and the modes of the texture model. Any texture
// the model can represent costs nothing, so the shape is not pulled towards
// where an unseen face's texture happens to resemble a training face under
// the combined model's coupling of shape and texture.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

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
  // The update: kInverseCompositional (the default) solves for the
  // increment with steepest-descent images computed once per model on the
  // reference frame, and composes its inverse with the current warp
  // (Matthews & Baker's project-out inverse compositional): one texture
  // sampling and one (4 + t_s) x m product per iteration.
  // kFiniteDifference differentiates the residual on the image at every
  // iteration (2 (4 + t_s) samplings), the stage's first form, kept as the
  // reference it is measured against.
  enum class Method { kInverseCompositional, kFiniteDifference };
  Method method = Method::kInverseCompositional;
  // After the inverse-compositional iterations, at most this many steps
  // whose gradient is E's own, J^T r with J the gradient of the image's
  // sampled texture on the reference frame times dW/dp (forward
  // compositional), and whose Hessian is still the fixed one. The
  // inverse-compositional fixed point is where the residual is orthogonal
  // to the mean face's steepest-descent images, which is not E's minimum
  // when the face is not the mean face; these steps go on to it. A
  // sampling of the start, then per step two m x (4 + t_s) matrix-vector
  // products and the line search's samplings (one when taken whole).
  // Ignored by kFiniteDifference, whose Jacobian is the image's already.
  int polish_iterations = 0;
  // Optional per-sample weights, 1 = inlier and 0 = outlier (the robust
  // fit's, ErrorNorm::kRobust): outliers leave the residual, its error and
  // (inverse compositional) the Hessian. Null = every sample counts. Must
  // outlive Refine() and match the level's texture length.
  const Eigen::VectorXf* weights = nullptr;
  // Optional: an evaluator of the same level whose last sampling was at
  // the start (pose, b) itself (the fitter's, on its accepted state). The
  // start then reuses that texture instead of sampling it again, unless
  // clamping b moved the start. Must outlive Refine().
  const LevelEvaluator* start_sampled = nullptr;
};

// Gauss-Newton on E over the 4 pose increments and the t_s shape
// parameters (ProjectOutOptions::method says how). Scratch memory and the
// steepest-descent images are made by Reset(); Refine() allocates nothing
// unless the count of texture modes projected out changes between calls.
class ProjectOutRefiner {
 public:
  // `gradient_sigma`: the Gaussian (reference pixels) that smooths the mean
  // texture before its gradient is taken for the steepest-descent images;
  // 0 = none, the exact derivative of the sampled mean texture. Smoothing
  // widens the basin on sharp textures (cassette frames started 4-6 px off:
  // 69 of 120 converge, against 35 without; fitter_test measures it).
  void Reset(const ModelData& model, int level, double gradient_sigma = 1.0);

  // Refines `pose` (model frame -> level-0 pixels) and `shape_params` (b_s)
  // in place on one level's image. Returns the iterations taken (0 when no
  // step lowered E). `error` (optional) receives E / m at the end.
  int Refine(const cv::Mat& level_image, const ProjectOutOptions& options, Similarity& pose,
             Eigen::VectorXd& shape_params, double* error = nullptr);

  // The shape of the last accepted state in this level's pixels.
  const Eigen::VectorXd& shape_in_level() const { return shape_level_; }

  // For the tests of the inverse-compositional parts: the steepest-descent
  // images (m x (4 + t_s), projected), and the state whose shape is the
  // warp of (pose, b) composed with the inverse of k * delta; `pose` and
  // `b` are replaced by it. Samples `img` at (pose, b) first.
  const Eigen::MatrixXf& steepest_descent() const { return sd_; }
  const Eigen::MatrixXf& projected_out_basis() const { return basis_; }
  void ComposeInverseIncrement(const cv::Mat& img, const Eigen::VectorXd& delta, double k, Similarity& pose,
                               Eigen::VectorXd& b) {
    Residual(img, pose, b, r_);
    shape_level_ = ev_.shape_in_level();
    motion_.noalias() = directions_ * delta;
    Compose(k, pose, b);
  }
  // The normalised texture sampled at (pose, b), for the same tests.
  const Eigen::VectorXf& SampledTexture(const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& b) {
    Residual(img, pose, b, r_);
    return ev_.image_texture();
  }

 private:
  // E / m (without the prior) at (pose, b); leaves the residual in `out`.
  double Residual(const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& b,
                  Eigen::VectorXf& out);
  // Residual's second half, on the texture ev_ holds, `inside` the
  // fraction of its samples in the image.
  double ProjectResidual(double inside, Eigen::VectorXf& out);
  int RefineFiniteDifference(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                             Eigen::VectorXd& b, double* error);
  int RefineInverseCompositional(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                                 Eigen::VectorXd& b, double* error);
  // ProjectOutOptions::polish_iterations from the current state (after
  // Start); returns the iterations taken.
  int PolishForwardCompositional(const cv::Mat& img, int iterations, Similarity& pose, Eigen::VectorXd& b);
  // Clamps b, samples the start, sets the prior's weight and the cost;
  // false (with *error = inf) when the start is outside the image.
  bool Start(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose, Eigen::VectorXd& b, double* error);
  void ClampShape(Eigen::VectorXd& b) const;           // |b_i| <= limit sqrt(lambda_i)
  double Cost(double e_per_sample, const Eigen::VectorXd& b) const;  // E + prior
  // Tries 1, 1/2, 1/4 and 1/8 of the step that make_trial(k, pose, b)
  // applies and takes the first that lowers the cost: returns its relative
  // decrease, or -1 (state unchanged) when none does.
  template <typename MakeTrial>
  double LineSearch(const cv::Mat& img, Similarity& pose, Eigen::VectorXd& b, MakeTrial make_trial);
  // texture_gx_, texture_gy_: the gradient of a texture of the reference
  // frame (sample i ch + k: pixel i, channel k) by neighbours_.
  void TextureGradient(const Eigen::VectorXf& g);
  // The step ldlt_^-1 grad_ composed with the current warp (Compose) under
  // the line search: its relative decrease, or -1 (state unchanged) when it
  // is not finite, moves no vertex by kMinStepReferencePx, or lowers nothing.
  double ComposedStep(const cv::Mat& img, Similarity& pose, Eigen::VectorXd& b);
  // The steepest-descent images of the reference frame with the constant,
  // the mean texture and the first `modes` texture modes projected out, and
  // their Gauss-Newton Hessian.
  void PrepareSteepestDescent(int modes);
  // The state whose shape is the current warp composed with the inverse of
  // the increment k * delta, delta the step whose vertex motion is motion_.
  void Compose(double k, Similarity& pose, Eigen::VectorXd& b);

  const ModelData* model_ = nullptr;
  const LevelModel* lm_ = nullptr;
  int level_ = 0;
  LevelEvaluator ev_;
  int modes_ = 0;                    // texture modes projected out (this call)
  double limit_sigma_ = 3, prior_ = 0, e_ = 0, cost_ = 0;  // this call's limit, prior weight, E / m, cost
  Eigen::VectorXd shape_model_, shape_level_, b_trial_, x_, grad_, step_, inv_lambda_;
  Eigen::VectorXf r_, r_plus_, r_minus_, proj_, d_;
  Eigen::MatrixXf jacobian_;         // m x (4 + t_s)
  Eigen::MatrixXd hessian_;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_;

  // Inverse compositional: fixed per model level.
  Eigen::Matrix2Xd gradient_;        // 2 x (m) image gradient of the mean texture, per sample and channel
  Eigen::MatrixXd directions_;       // 2n x (4 + t_s): vertex motion per unit parameter, reference pixels
  Eigen::MatrixXf sd_;               // m x (4 + t_s) steepest-descent images (projected)
  Eigen::MatrixXf basis_;            // m x q orthonormal: constant, mean texture, modes
  Eigen::MatrixXd hessian_sd_;       // sd_^T sd_
  // Per reference pixel, its neighbours for a texture's gradient (lo, hi
  // per axis; the pixel itself at the mask's edge) and the differences'
  // factor (TextureGradient). The polish (forward compositional gradient):
  // per sample, the vertex motion's x and y per unit parameter
  // (m x (4 + t_s)); scratch for the texture's gradient and J^T r.
  Eigen::MatrixXf sample_dx_, sample_dy_;
  std::vector<std::array<int32_t, 4>> neighbours_;
  std::vector<std::array<float, 2>> neighbour_scale_;
  Eigen::VectorXf texture_gx_, texture_gy_, polish_grad_;
  Eigen::MatrixXf outlier_rows_, outlier_outer_;  // m x (4 + t_s), (4 + t_s)^2: the weighted Hessian's downdate
  const Eigen::VectorXf* weights_ = nullptr;      // this call's (ProjectOutOptions::weights)
  // The weighted projection (Residual): this call's outliers, their rows of
  // basis_, B^T W B and its factorisation, the coefficients, and S = B^T W
  // sd with (B^T W B)^-1 S for the Hessian. Made by PrepareWeights().
  void PrepareWeights();
  Eigen::Index outliers_ = 0, basis_kept_ = 0;
  std::vector<int32_t> outlier_index_;
  Eigen::MatrixXf basis_out_, gram_f_, coupling_f_;  // gathered rows; the products, before double
  Eigen::MatrixXd gram_, coupling_, coupling_solved_;
  Eigen::LDLT<Eigen::MatrixXd> gram_ldlt_;
  Eigen::VectorXd theta_;
  Eigen::VectorXf theta_f_;
  int sd_modes_ = -2;                // modes projected out of sd_ (-2: not prepared)
  std::vector<std::array<double, 4>> ref_inverse_;   // per triangle: inverse of [r1-r0, r2-r0]
  std::vector<int> vertex_triangles_, vertex_triangle_begin_;
  Eigen::VectorXd motion_;           // 2n: vertex motion of this iteration's step, reference pixels
  Shape composed_, instance_;        // 2 x n: the composed shape (level-0 pixels); a model instance
};

}  // namespace aam::internal
