#include "project_out.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "level_evaluator.h"

namespace aam::internal {

void ProjectOutRefiner::Reset(const ModelData& model, int level) {
  model_ = &model;
  lm_ = &model.levels.at(static_cast<size_t>(level));
  level_ = level;
  ev_.Reset(model, level);
  const Eigen::Index n2 = 2 * model.num_points;
  const Eigen::Index ts = model.shape.modes.cols();
  const Eigen::Index m = lm_->texture_mean.size();
  const Eigen::Index np = 4 + ts;
  shape_model_.resize(n2);
  shape_level_.setZero(n2);
  b_trial_.resize(ts);
  x_.resize(np);
  grad_.resize(np);
  step_.resize(np);
  inv_lambda_.resize(ts);
  for (Eigen::Index i = 0; i < ts; ++i)
    inv_lambda_(i) = 1.0 / std::max(model.shape.eigenvalues(i), 1e-300);
  r_.resize(m);
  r_plus_.resize(m);
  r_minus_.resize(m);
  d_.resize(m);
  proj_.resize(lm_->texture_modes.cols());
  jacobian_.resize(m, np);
  hessian_.resize(np, np);
  // Sized by a first factorisation (not by assigning LDLT(np): that copies
  // its not-yet-computed status field, which UBSan rightly flags).
  ldlt_.compute(Eigen::MatrixXd::Identity(np, np));
}

double ProjectOutRefiner::Residual(const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& b,
                                   Eigen::VectorXf& out) {
  shape_model_ = model_->shape.mean;
  if (b.size() > 0) shape_model_.noalias() += model_->shape.modes * b;
  const double inside = ev_.SampleShape(img, pose, shape_model_);
  if (inside < 0.5) return std::numeric_limits<double>::infinity();
  // (I - Pg Pg^T)(g - gbar): the modes are orthonormal, so this is the part
  // of the texture the model cannot explain.
  out = ev_.image_texture() - lm_->texture_mean;
  if (modes_ > 0) {
    proj_.head(modes_).noalias() = lm_->texture_modes.leftCols(modes_).transpose() * out;
    out.noalias() -= lm_->texture_modes.leftCols(modes_) * proj_.head(modes_);
  }
  return static_cast<double>(out.squaredNorm()) / static_cast<double>(out.size());
}

int ProjectOutRefiner::Refine(const cv::Mat& img, const ProjectOutOptions& o, Similarity& pose,
                              Eigen::VectorXd& b, double* error) {
  const Eigen::Index ts = b.size();
  const Eigen::Index np = 4 + ts;
  const Eigen::Index m = r_.size();
  const int tg = static_cast<int>(lm_->texture_modes.cols());
  modes_ = o.texture_modes < 0 ? tg : std::min(o.texture_modes, tg);
  auto clamp_b = [&](Eigen::VectorXd& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      const double lim = o.shape_limit_sigma * std::sqrt(std::max(0.0, model_->shape.eigenvalues(i)));
      v(i) = std::isfinite(v(i)) ? std::clamp(v(i), -lim, lim) : 0.0;
    }
  };
  clamp_b(b);
  const double md = static_cast<double>(m);
  double e = Residual(img, pose, b, r_);
  if (!std::isfinite(e)) {
    if (error) *error = e;
    return 0;
  }
  shape_level_ = ev_.shape_in_level();
  // The prior's weight in units of the residual: k s^2 with s^2 = E / m at
  // the start (what the texture model leaves unexplained per sample).
  const double prior = o.shape_prior * e;
  auto total = [&](double e_per_sample, const Eigen::VectorXd& bb) {
    double p = 0;
    for (Eigen::Index i = 0; i < bb.size(); ++i) p += bb(i) * bb(i) * inv_lambda_(i);
    return e_per_sample * md + prior * p;
  };
  double cost = total(e, b);
  // Differences of about one pixel of this level per parameter: small enough
  // for the linearisation, large enough to average over the image's noise.
  int it = 0;
  bool jacobian_ok = true;
  for (; it < o.max_iterations; ++it) {
    const double h_pixel = std::ldexp(1.0, level_) / std::max(pose.scale(), 1e-12);
    for (Eigen::Index j = 0; j < np; ++j) {
      double h;
      Similarity plus = pose, minus = pose;
      if (j < 4) {
        h = h_pixel;
        double inc[4] = {0, 0, 0, 0};
        inc[j] = h;
        plus = pose * PoseIncrement(inc, 1.0);
        minus = pose * PoseIncrement(inc, -1.0);
        jacobian_ok = std::isfinite(Residual(img, plus, b, r_plus_)) &&
                      std::isfinite(Residual(img, minus, b, r_minus_));
      } else {
        h = h_pixel * std::sqrt(static_cast<double>(model_->num_points));
        b_trial_ = b;
        b_trial_(j - 4) += h;
        jacobian_ok = std::isfinite(Residual(img, pose, b_trial_, r_plus_));
        b_trial_(j - 4) -= 2 * h;
        jacobian_ok = jacobian_ok && std::isfinite(Residual(img, pose, b_trial_, r_minus_));
      }
      // A difference that left the image has no residual to difference:
      // stop at the last accepted state rather than step on a stale column.
      if (!jacobian_ok) break;
      jacobian_.col(j) = (r_plus_ - r_minus_) / static_cast<float>(2 * h);
    }
    if (!jacobian_ok) break;
    // Normal equations column by column (no GEMM, so no blocking buffers).
    for (Eigen::Index i = 0; i < np; ++i) {
      grad_(i) = static_cast<double>(jacobian_.col(i).dot(r_));
      for (Eigen::Index k = i; k < np; ++k)
        hessian_(i, k) = hessian_(k, i) = static_cast<double>(jacobian_.col(i).dot(jacobian_.col(k)));
    }
    for (Eigen::Index i = 0; i < ts; ++i) {
      hessian_(4 + i, 4 + i) += prior * inv_lambda_(i);
      grad_(4 + i) += prior * inv_lambda_(i) * b(i);
    }
    hessian_.diagonal().array() += 1e-9 * hessian_.diagonal().maxCoeff() + 1e-300;
    ldlt_.compute(hessian_);
    step_ = ldlt_.solve(grad_);
    if (!step_.allFinite()) break;
    bool accepted = false;
    double rel = 0;
    double k = 1.0;
    for (int s = 0; s < 4 && !accepted; ++s, k *= 0.5) {
      double inc[4] = {-step_(0), -step_(1), -step_(2), -step_(3)};
      const Similarity trial_pose = pose * PoseIncrement(inc, k);
      b_trial_ = b - k * step_.tail(ts);
      clamp_b(b_trial_);
      const double et = Residual(img, trial_pose, b_trial_, r_plus_);
      const double ct = total(et, b_trial_);
      if (std::isfinite(ct) && ct < cost) {
        rel = (cost - ct) / std::max(cost, 1e-300);
        pose = trial_pose;
        b.swap(b_trial_);
        r_.swap(r_plus_);
        cost = ct;
        e = et;
        shape_level_ = ev_.shape_in_level();
        accepted = true;
      }
    }
    if (!accepted) break;
    if (rel < o.min_relative_decrease) { ++it; break; }
  }
  if (error) *error = e;
  return it;
}

}  // namespace aam::internal
