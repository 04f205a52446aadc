#include "level_evaluator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "piecewise_affine_warp.h"
#include "texture.h"

namespace aam::internal {

namespace {
// A cell's expected mean square residual: kCellNoiseOfThreshold of the
// level's quality threshold E / m, plus kMisregistration2 (reference px^2)
// times its mean squared texture gradient. It is visible when its mean
// square residual is within kVisibleScore of that.
constexpr double kCellNoiseOfThreshold = 0.0625;
constexpr double kMisregistration2 = 0.1;
constexpr double kVisibleScore = 6.0;
// The reference frame is cut into square cells of about this many per level.
constexpr double kCellsPerLevel = 48;
constexpr double kOutlierSlope = 0.1;
// The update and the cost keep the cells within this many times the
// median cell score at the level's start (at least the visible ones).
constexpr double kCutOfMedian = 4.0;
constexpr double kMadToSd = 1.4826;
constexpr double kHuberK = 1.345;               // Huber's constant, in sd's
}  // namespace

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
  weights_.setOnes(m);
  visible_.setOnes(m);
  visible_fraction_ = 1;
  inlier_fraction_ = 1;
  near_count_.assign(static_cast<size_t>(model.num_points), 0);
  near_inliers_.assign(static_cast<size_t>(model.num_points), 0);
  cells_ready_ = false;  // PrepareCells(), on the first robust evaluation
}

void LevelEvaluator::PrepareCells() {
  const ModelData& model = *model_;
  const Eigen::Index m = lm_->texture_mean.size();
  // The regions of the robust error: square cells of the reference frame.
  const WarpTable& w = lm_->warp;
  const int side = std::max(2, static_cast<int>(std::lround(std::sqrt(w.num_pixels() / kCellsPerLevel))));
  const int cols = (w.width + side - 1) / side, rows = (w.height + side - 1) / side;
  cell_.resize(static_cast<size_t>(w.num_pixels()));
  cell_count_.assign(static_cast<size_t>(cols) * static_cast<size_t>(rows), 0);
  for (int p = 0; p < w.num_pixels(); ++p) {
    const size_t c = static_cast<size_t>(w.pixel_y[static_cast<size_t>(p)] / side) * static_cast<size_t>(cols) +
                     static_cast<size_t>(w.pixel_x[static_cast<size_t>(p)] / side);
    cell_[static_cast<size_t>(p)] = static_cast<int32_t>(c);
    ++cell_count_[c];
  }
  cell_sum_.assign(cell_count_.size(), 0.0);
  cell_out_.assign(cell_count_.size(), 0);
  // Each cell's expected mean square residual on a good fit: noise, plus
  // what a small misregistration leaves on its texture (the mean texture's
  // squared gradient, by central differences in the reference frame).
  {
    const int ch = model.channels;
    Eigen::MatrixXf ref = Eigen::MatrixXf::Constant(w.height, w.width * ch, std::numeric_limits<float>::quiet_NaN());
    for (int p = 0; p < w.num_pixels(); ++p)
      for (int k = 0; k < ch; ++k)
        ref(w.pixel_y[static_cast<size_t>(p)], w.pixel_x[static_cast<size_t>(p)] * ch + k) = lm_->texture_mean(static_cast<Eigen::Index>(p) * ch + k);
    std::vector<double> energy(cell_count_.size(), 0.0);
    auto diff = [&](int y0, int x0, int y1, int x1, int k, double h) {
      if (y0 < 0 || x0 < 0 || y1 >= w.height || x1 >= w.width) return 0.0;
      const float a = ref(y0, x0 * ch + k), b = ref(y1, x1 * ch + k);
      return std::isfinite(a) && std::isfinite(b) ? static_cast<double>(b - a) / h : 0.0;
    };
    for (int p = 0; p < w.num_pixels(); ++p) {
      const int x = w.pixel_x[static_cast<size_t>(p)], y = w.pixel_y[static_cast<size_t>(p)];
      double g2 = 0;
      for (int k = 0; k < ch; ++k) {
        const double gx = diff(y, x - 1, y, x + 1, k, 2), gy = diff(y - 1, x, y + 1, x, k, 2);
        g2 += gx * gx + gy * gy;
      }
      energy[static_cast<size_t>(cell_[static_cast<size_t>(p)])] += g2 / ch;
    }
    const double noise2 = kCellNoiseOfThreshold * std::max(lm_->error_threshold, 1e-12);
    cell_expect_.assign(cell_count_.size(), noise2);
    for (size_t c = 0; c < cell_count_.size(); ++c)
      if (cell_count_[c] > 0) cell_expect_[c] = noise2 + kMisregistration2 * energy[c] / cell_count_[c];
  }
  abs_.resize(std::max<Eigen::Index>(m, static_cast<Eigen::Index>(cell_count_.size())));
  cells_ready_ = true;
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


namespace {
// |v| at the median, over at most ~128 evenly strided entries (a scale
// estimate needs no more); `scratch` holds them.
float MedianAbs(const Eigen::VectorXf& v, Eigen::VectorXf& scratch) {
  const Eigen::Index m = v.size();
  const Eigen::Index stride = std::max<Eigen::Index>(1, m / 128);
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < m; i += stride) scratch(n++) = std::abs(v(i));
  float* mid = scratch.data() + n / 2;
  std::nth_element(scratch.data(), mid, scratch.data() + n);
  return *mid;
}
}  // namespace

bool LevelEvaluator::AlignPhotometry(bool inliers_only, double huber_k) {
  // g' = a g + b minimising sum w (a g + b - g_model)^2, w the inlier
  // weights or Huber's at huber_k (the sample's own mean and sd were skewed
  // by whatever covers the object). Vectorised; weighted_ is scratch here.
  Eigen::VectorXf& w = weighted_;
  if (inliers_only) w = weights_;
  else w = (static_cast<float>(huber_k) / dg_.array().abs().max(1e-30f)).min(1.f).matrix();
  const double sw = w.sum();
  if (!(sw > 0)) return false;
  const double sg = w.dot(g_image_), sm = w.dot(g_model_);
  const double sgg = w.cwiseProduct(g_image_).dot(g_image_), sgm = w.cwiseProduct(g_image_).dot(g_model_);
  const double det = sw * sgg - sg * sg;
  if (!(std::abs(det) > 1e-12 * sw * sw)) return false;
  const double a = (sw * sgm - sg * sm) / det, b = (sm - a * sg) / sw;
  if (!(a > 0.2 && a < 5) || !std::isfinite(b)) return false;
  dg_ = (static_cast<float>(a) * g_image_.array() + static_cast<float>(b)).matrix() - g_model_;
  return true;
}

void LevelEvaluator::CellErrors() {
  const Eigen::Index m = dg_.size();
  const int ch = model_->channels;
  std::fill(cell_sum_.begin(), cell_sum_.end(), 0.0);
  const int32_t* cell = cell_.data();
  const float* r = dg_.data();
  if (ch == 1) {
    for (Eigen::Index i = 0; i < m; ++i) cell_sum_[static_cast<size_t>(cell[i])] += r[i] * r[i];
  } else {
    for (Eigen::Index i = 0; i < m; ++i) cell_sum_[static_cast<size_t>(cell[i / ch])] += r[i] * r[i];
  }
  for (size_t c = 0; c < cell_sum_.size(); ++c)
    if (cell_count_[c] > 0) cell_sum_[c] /= static_cast<double>(cell_count_[c]) * ch;  // now the cell's mse
}

Eigen::Index LevelEvaluator::ClassifyCells(double cut, double visible_cut, double* cost) {
  CellErrors();
  const Eigen::Index m = dg_.size();
  const int ch = model_->channels;
  double sum = 0;
  for (size_t c = 0; c < cell_sum_.size(); ++c) {
    if (cell_count_[c] == 0) continue;
    const double n = static_cast<double>(cell_count_[c]) * ch, mse = cell_sum_[c];
    const double e = cell_expect_[c], score = mse / e;
    cell_out_[c] = static_cast<uint8_t>((score > cut ? 1 : 0) | (score > visible_cut ? 2 : 0));
    // Truncated, with a small slope beyond the cut so that a fit every
    // cell of which is off still sees which way is better.
    sum += n * (score <= cut ? mse : e * (cut + kOutlierSlope * (score - cut)));
  }
  Eigen::Index inliers = 0, visible = 0;
  const int32_t* cell = cell_.data();
  float* w = weights_.data();
  float* v = visible_.data();
  for (Eigen::Index i = 0; i < m; ++i) {
    const uint8_t f = cell_out_[static_cast<size_t>(cell[ch == 1 ? i : i / ch])];
    w[i] = (f & 1) ? 0.f : 1.f;
    v[i] = (f & 2) ? 0.f : 1.f;
    inliers += (f & 1) == 0;
    visible += (f & 2) == 0;
  }
  if (cost) *cost = sum / static_cast<double>(m);
  visible_fraction_ = static_cast<double>(visible) / static_cast<double>(m);
  return inliers;
}

double LevelEvaluator::RobustError(double* cut) {
  const Eigen::Index m = dg_.size();
  if (m == 0) return 0;
  if (!cells_ready_) PrepareCells();
  // 1. A robust photometric alignment: Huber IRLS on (a, b), its scale
  //    the residual's median absolute deviation (convex, so it finds the
  //    visible part's alignment even from a normalisation an occluder
  //    skewed).
  const double mad = kMadToSd * static_cast<double>(MedianAbs(dg_, abs_));
  for (int it = 0; it < 2 && mad > 1e-9; ++it)
    if (!AlignPhotometry(false, kHuberK * mad)) break;
  // 2. Cells, not samples, are classified, by their score: mean square
  //    residual over the cell's expected one (Reset). The model's own
  //    residual is far from white on sharp textures, so one sample cannot
  //    tell an occluder from a fine texture the model misses; a region's
  //    mean, against what that region leaves on a good fit, can. A cell is
  //    visible with a score within kVisibleScore. The update and the cost
  //    use the cells within the cut: the larger of that and kCutOfMedian x
  //    the median score at the level's start, held by the caller over the
  //    level's iterations (costs stay comparable, and a start a few pixels
  //    off, every cell of which scores above the visible cut, is still
  //    moved by its better part).
  if (!(*cut > 0)) {
    CellErrors();
    Eigen::Index n = 0;
    for (size_t c = 0; c < cell_sum_.size(); ++c)
      if (cell_count_[c] > 0) abs_(n++) = static_cast<float>(cell_sum_[c] / cell_expect_[c]);
    float* mid = abs_.data() + n / 2;
    std::nth_element(abs_.data(), mid, abs_.data() + n);
    *cut = std::max(kVisibleScore, kCutOfMedian * (n > 0 ? static_cast<double>(*mid) : 0.0));
  }
  // 3. The alignment redone on the inlying cells, and the cells again.
  double cost = 0;
  Eigen::Index inliers = ClassifyCells(*cut, kVisibleScore, &cost);
  if (inliers >= 8 && AlignPhotometry(true, 0)) inliers = ClassifyCells(*cut, kVisibleScore, &cost);
  inlier_fraction_ = static_cast<double>(inliers) / static_cast<double>(m);
  weighted_ = dg_.cwiseProduct(weights_);
  return cost;
}

double LevelEvaluator::RobustInlierError(double min_fraction) const {
  if (!(visible_fraction_ >= min_fraction) || visible_fraction_ <= 0) return std::numeric_limits<double>::infinity();
  double sum = 0, n = 0;
  for (Eigen::Index i = 0; i < dg_.size(); ++i)
    if (visible_(i) != 0.f) {
      sum += static_cast<double>(dg_(i)) * dg_(i);
      n += 1;
    }
  return n > 0 ? sum / n : std::numeric_limits<double>::infinity();
}

void LevelEvaluator::PointVisibility(bool robust, std::vector<uint8_t>& visible) const {
  const size_t n = static_cast<size_t>(model_->num_points);
  visible.resize(n);
  if (!robust) {
    std::fill(visible.begin(), visible.end(), uint8_t{1});
    return;
  }
  // Samples "near" a landmark: those of its triangles whose barycentric
  // weight for it is at least 0.5.
  std::fill(near_count_.begin(), near_count_.end(), 0);
  std::fill(near_inliers_.begin(), near_inliers_.end(), 0);
  std::vector<int32_t>& count = near_count_;
  std::vector<int32_t>& inl = near_inliers_;
  const int ch = model_->channels;
  const WarpTable& w = lm_->warp;
  for (size_t t = 0; t + 1 < w.triangle_begin.size(); ++t) {
    const std::array<int, 3>& tri = model_->triangles[t];
    for (int32_t p = w.triangle_begin[t]; p < w.triangle_begin[t + 1]; ++p)
      for (int v = 0; v < 3; ++v) {
        if (w.barycentric[3 * static_cast<size_t>(p) + static_cast<size_t>(v)] < 0.5f) continue;
        const size_t k = static_cast<size_t>(tri[static_cast<size_t>(v)]);
        ++count[k];
        inl[k] += visible_(static_cast<Eigen::Index>(p) * ch) != 0.f;
      }
  }
  for (size_t k = 0; k < n; ++k) visible[k] = count[k] == 0 ? uint8_t{1} : uint8_t(2 * inl[k] >= count[k]);
}

void ClampParams(const LevelModel& level, double limit_sigma, Eigen::VectorXd& c) {
  for (Eigen::Index i = 0; i < c.size() && i < level.combined_eigenvalues.size(); ++i) {
    const double lim = limit_sigma * std::sqrt(std::max(0.0, level.combined_eigenvalues(i)));
    if (!std::isfinite(c(i))) c(i) = 0;
    c(i) = std::clamp(c(i), -lim, lim);
  }
}

}  // namespace aam::internal
