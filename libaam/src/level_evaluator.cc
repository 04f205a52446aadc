#include "level_evaluator.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "piecewise_affine_warp.h"
#include "texture.h"

namespace aam::internal {

void LevelEvaluator::Reset(const ModelData& model, int level) {
  model_ = &model;
  lm_ = &model.levels.at(level);
  level_ = level;
  level_scale_ = std::ldexp(1.0, -level);
  const Eigen::Index n2 = 2 * model.num_points;
  const Eigen::Index m = lm_->texture_mean.size();
  shape_model_.resize(n2);
  shape_level_.resize(n2);
  g_image_.resize(m);
  g_model_.resize(m);
  dg_.resize(m);
  weighted_.resize(m);
  cf_.resize(lm_->texture_from_params.cols());
}

void LevelEvaluator::PlaceShape(const Similarity& t, const Eigen::VectorXd& c) {
  const LevelModel& lm = *lm_;
  // Eq. (7): x = mean + Phi_s Ws^-1 Q_s c (model frame).
  shape_model_ = model_->shape.mean;
  if (c.size() == lm.shape_from_params.cols() && c.size() > 0)
    shape_model_.noalias() += lm.shape_from_params * c;
  ToLevel(t, shape_model_);
}

void LevelEvaluator::ToLevel(const Similarity& t, const Eigen::VectorXd& shape_in_model) {
  // Into this level's pixels: level-0 pixels scaled by 2^-level (pyrDown).
  const double a = t.a * level_scale_, b = t.b * level_scale_;
  const double tx = t.tx * level_scale_, ty = t.ty * level_scale_;
  for (Eigen::Index i = 0; i < shape_in_model.size(); i += 2) {
    const double x = shape_in_model(i), y = shape_in_model(i + 1);
    shape_level_(i) = a * x - b * y + tx;
    shape_level_(i + 1) = b * x + a * y + ty;
  }
}

double LevelEvaluator::Evaluate(const cv::Mat& level_image, const Similarity& t,
                                const Eigen::VectorXd& c) {
  const LevelModel& lm = *lm_;
  PlaceShape(t, c);
  Sample(level_image);
  // Eq. (8): g = mean + Phi_g Q_g c.
  g_model_ = lm.texture_mean;
  if (c.size() == lm.texture_from_params.cols() && c.size() > 0) {
    cf_ = c.cast<float>();
    g_model_.noalias() += lm.texture_from_params * cf_;
  }
  dg_ = g_image_ - g_model_;
  // Eq. (9), per sample.
  return static_cast<double>(dg_.squaredNorm()) / static_cast<double>(dg_.size());
}

double LevelEvaluator::SampleShape(const cv::Mat& level_image, const Similarity& t,
                                   const Eigen::VectorXd& shape_in_model) {
  ToLevel(t, shape_in_model);
  Sample(level_image);
  return inside_;
}

void LevelEvaluator::Sample(const cv::Mat& level_image) {
  inside_ = SampleTexture(lm_->warp, model_->triangles, shape_level_.data(), level_image,
                          g_image_.data());
  NormaliseTexture(g_image_.data(), static_cast<int>(g_image_.size()));
}

double LevelEvaluator::Error(ErrorNorm norm, double scale) {
  const Eigen::Index m = dg_.size();
  if (norm == ErrorNorm::kL2 || !(scale > 0)) {
    weighted_ = dg_;
    return static_cast<double>(dg_.squaredNorm()) / static_cast<double>(m);
  }
  const float k = static_cast<float>(scale), k2 = k * k;
  auto weight = [&](float r) {
    const float ar = std::abs(r);
    return norm == ErrorNorm::kHuber ? (ar <= k ? 1.f : k / ar) : 1.f / (1.f + r * r / k2);
  };
  // The sample's normalisation used its plain mean and sd, which an occluder
  // or a highlight skews for every pixel. Re-align the image texture to the
  // model by weighted least squares (g' = a g + b, IRLS weights of the
  // norm) so outlying pixels no longer shift the rest.
  for (int pass = 0; pass < 2; ++pass) {
    double sw = 0, sg = 0, sm = 0, sgg = 0, sgm = 0;
    for (Eigen::Index i = 0; i < m; ++i) {
      const double w = weight(dg_(i)), g = g_image_(i), mo = g_model_(i);
      sw += w;
      sg += w * g;
      sm += w * mo;
      sgg += w * g * g;
      sgm += w * g * mo;
    }
    const double det = sw * sgg - sg * sg;
    if (!(sw > 0) || !(std::abs(det) > 1e-12 * sw * sw)) break;
    const double a = (sw * sgm - sg * sm) / det, b = (sm - a * sg) / sw;
    if (!(a > 0.2 && a < 5) || !std::isfinite(b)) break;
    for (Eigen::Index i = 0; i < m; ++i)
      dg_(i) = static_cast<float>(a * g_image_(i) + b) - g_model_(i);
  }
  double sum = 0, wsum = 0;
  for (Eigen::Index i = 0; i < m; ++i) {
    const float r = dg_(i), ar = std::abs(r);
    sum += norm == ErrorNorm::kHuber ? (ar <= k ? r * r : 2 * k * ar - k2) : k2 * std::log1p(r * r / k2);
    const float w = weight(r);
    wsum += w;
    weighted_(i) = w * r;
  }
  // The fixed predictor R = (J^T J)^-1 J^T expects unweighted residuals;
  // the IRLS step is (J^T W J)^-1 J^T W dg, approximated by dividing by the
  // mean weight, so down-weighted outliers do not also shrink the step the
  // inliers ask for (the fixed point, J^T W dg = 0, is unchanged).
  if (wsum > 0) weighted_ *= static_cast<float>(static_cast<double>(m) / wsum);
  return sum / static_cast<double>(m);
}

double LevelEvaluator::InlierError(double cutoff, double min_fraction) const {
  const float c = static_cast<float>(cutoff);
  double sum = 0;
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < dg_.size(); ++i) {
    const float r = dg_(i);
    if (std::abs(r) <= c) {
      sum += static_cast<double>(r) * r;
      ++n;
    }
  }
  if (n == 0 || static_cast<double>(n) < min_fraction * static_cast<double>(dg_.size()))
    return std::numeric_limits<double>::infinity();
  return sum / static_cast<double>(n);
}

void ClampParams(const LevelModel& level, double limit_sigma, Eigen::VectorXd& c) {
  for (Eigen::Index i = 0; i < c.size() && i < level.combined_eigenvalues.size(); ++i) {
    const double lim = limit_sigma * std::sqrt(std::max(0.0, level.combined_eigenvalues(i)));
    if (!std::isfinite(c(i))) c(i) = 0;
    c(i) = std::clamp(c(i), -lim, lim);
  }
}

}  // namespace aam::internal
