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
// PointVisibility's second test: the samples closest to a landmark (its
// barycentric weight above kCloseWeight), scored as a cell is, against
// kCloseScore. A cell is about a sixth of the object's side, so an
// occluder's edge just past a landmark leaves its cells visible: at 20 %
// textured clutter on the validation seeds 9-24 the cells alone flagged
// 82.8 % of the hidden landmarks, with this test 92.2 % (visible
// landmarks flagged at 20 %: black 0.1 -> 1.7 %, hand 1.9 -> 2.4 %;
// shadow 1.5 -> 2.8 %, highlight 6.1 -> 7.1 %). Chosen on seeds 9-24,
// not the tests' 1-5, among scores 6, 8 and 10 and weights 0.5 and 0.75;
// the expected residual of the samples' own gradient instead of their
// cell's flagged 90.0 %. The tracker's drift check keeps the cells' flags
// alone (FitResult::point_supported): with these it let 4 wrong frames
// through on clutter 40 % seed 2.
constexpr float kCloseWeight = 0.75f;
constexpr double kCloseScore = 8.0;
// The reference frame is cut into square cells of about this many per level.
constexpr double kCellsPerLevel = 48;
constexpr double kOutlierSlope = 0.1;
// The update and the cost keep the cells within this many times the
// median cell score at the level's start (at least the visible ones).
constexpr double kCutOfMedian = 4.0;
// The robust normalisation: passes of fitting (a, b) on the better half of
// the cells; the gains it accepts.
constexpr int kAlignPasses = 4;
constexpr double kMinGain = 0.2, kMaxGain = 5.0;
// A second light (a shadow edge): its gain over the first's is within
// [kMinRelight, 1 / kMinRelight]; only cells with at least this contrast
// (the mean texture's variance over the cell; the texture has unit
// variance) may take it.
constexpr double kMinRelight = 0.25;
constexpr double kMinRelightContrast = 0.15;
// ... and when it leaves at most this fraction of the cell's model texture
// variance unexplained.
constexpr double kMaxRelightUnexplained = 0.5;
// With a prior, the first light is fitted on the cells seen under it
// before, unless those seen under the second outnumber them (in samples)
// by more than this: then on those. A shadow sweeping on past half of the
// object keeps its first light, but once the lit part is a small strip at
// the edge (the shadow edge's last frames), a light fitted on it alone is
// poorly determined and the shadowed rest is hidden. Chosen on the
// occlusion validation seeds 9-24 (bench_occlusion_seeds): the shadow
// lost 0 frames instead of 24, black 40 % 315 instead of 564, nothing else
// moved; 1.5 gave the same lighting figures.
constexpr double kSwapLights = 2.0;
// Additive light over part of the object (a highlight's halo, which neither
// light models: a bump, not a gain). On a fit whose cut is not raised, a
// cell still hidden under its light whose residual a brightening plane over
// the cell explains, leaving at most kHaloUnexplained of its mse and within
// the visible score, is seen with the plane taken out (HaloCells). A
// textured cell must also be left with at most kHaloTextureLeft of the
// model texture's variance over it; a flat cell joins from a neighbour,
// left with at most kHaloFlatLeft times its expected mse. Chosen on the
// occlusion validation seeds 9-24 (bench_occlusion_seeds; with the
// project-out stage leaving these cells out, fitter.cc): the highlight's
// visible landmarks flagged 7.8 -> 4.6 %, its window mean 0.182 -> 0.169
// px, hand 40 % lost 7 -> 8 frames, nothing else moved (the talking face's
// cross-validation 2.040 -> 2.050 px). Tried there: a texture share of 0.5
// let occluders through (hand 20 %: hidden landmarks flagged 96 -> 89 %);
// no share and no contrast condition, more so (37 %); flat cells left
// within the visible score lost 62 hand 40 % frames, within 1x 50
// highlight frames (within 2x and 3x: 8 hand frames, no highlight frame);
// the planes taken out at a raised cut too (far from the fit) took the IMM
// frontal faces from 0.039 to 0.128 (imm_test).
constexpr double kHaloUnexplained = 0.5;
constexpr double kHaloTextureLeft = 0.25;
constexpr double kHaloFlatLeft = 3.0;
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
  weights_no_halo_.setOnes(m);
  visible_.setOnes(m);
  any_halo_ = false;
  flags_pending_ = visible_pending_ = false;  // nothing of an earlier model's cells
  visible_fraction_ = 1;
  inlier_fraction_ = 1;
  near_count_.assign(static_cast<size_t>(model.num_points), 0.f);
  near_inliers_.assign(static_cast<size_t>(model.num_points), 0.f);
  cells_ready_ = false;  // PrepareCells(), on the first robust evaluation
}

void LevelEvaluator::PrepareCells() {
  const ModelData& model = *model_;
  // The regions of the robust error: square cells of the reference frame.
  const WarpTable& w = lm_->warp;
  const int side = std::max(2, static_cast<int>(std::lround(std::sqrt(w.num_pixels() / kCellsPerLevel))));
  const int cols = (w.width + side - 1) / side, rows = (w.height + side - 1) / side;
  cell_cols_ = cols;
  cell_.resize(static_cast<size_t>(w.num_pixels()));
  cell_count_.assign(static_cast<size_t>(cols) * static_cast<size_t>(rows), 0);
  for (int p = 0; p < w.num_pixels(); ++p) {
    const size_t c = static_cast<size_t>(w.pixel_y[static_cast<size_t>(p)] / side) * static_cast<size_t>(cols) +
                     static_cast<size_t>(w.pixel_x[static_cast<size_t>(p)] / side);
    cell_[static_cast<size_t>(p)] = static_cast<int32_t>(c);
    ++cell_count_[c];
  }
  runs_.clear();
  for (int p = 0; p < w.num_pixels(); ++p) {
    const int32_t c = cell_[static_cast<size_t>(p)], e = (p + 1) * model.channels;
    if (runs_.empty() || runs_.back().cell != c) runs_.push_back(CellRun{p * model.channels, e, c});
    else runs_.back().end = e;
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
  abs_.resize(static_cast<Eigen::Index>(cell_count_.size()));
  // PointVisibility's samples "near" each landmark, and their total weight.
  {
    const int ch = model.channels;
    near_entries_.clear();
    near_count_.assign(static_cast<size_t>(model.num_points), 0.f);
    near_inliers_.assign(static_cast<size_t>(model.num_points), 0.f);
    for (size_t t = 0; t + 1 < w.triangle_begin.size(); ++t) {
      const std::array<int, 3>& tri = model.triangles[t];
      for (int32_t p = w.triangle_begin[t]; p < w.triangle_begin[t + 1]; ++p)
        for (int v = 0; v < 3; ++v) {
          const float b = w.barycentric[3 * static_cast<size_t>(p) + static_cast<size_t>(v)];
          if (b <= 0.5f) continue;
          const int32_t k = tri[static_cast<size_t>(v)];
          near_count_[static_cast<size_t>(k)] += b - 0.5f;
          near_entries_.push_back(NearEntry{p * ch, k, b - 0.5f});
        }
    }
    close_entries_.clear();
    close_expected_.assign(static_cast<size_t>(model.num_points), 0.0);
    close_sum_.assign(static_cast<size_t>(model.num_points), 0.0);
    for (const NearEntry& e : near_entries_) {
      const float b = e.weight + 0.5f;
      if (b <= kCloseWeight) continue;
      const float wgt = b - kCloseWeight;
      const auto expected = static_cast<float>(wgt * cell_expect_[static_cast<size_t>(cell_[static_cast<size_t>(e.entry / ch)])]);
      close_entries_.push_back(NearEntry{e.entry, e.landmark, wgt});
      close_expected_[static_cast<size_t>(e.landmark)] += expected;
    }
  }
  // Each sample's nearest level-0 sample (through the model frame), for
  // visibility priors given at level 0.
  const LevelModel& l0 = model.levels[0];
  const WarpTable& w0 = l0.warp;
  std::vector<int32_t> index0(static_cast<size_t>(w0.width) * static_cast<size_t>(w0.height), -1);
  for (int p = 0; p < w0.num_pixels(); ++p)
    index0[static_cast<size_t>(w0.pixel_y[static_cast<size_t>(p)]) * static_cast<size_t>(w0.width) +
           static_cast<size_t>(w0.pixel_x[static_cast<size_t>(p)])] = p;
  to_level0_.assign(static_cast<size_t>(w.num_pixels()), -1);
  const double k = l0.ref_scale / lm_->ref_scale;
  for (int p = 0; p < w.num_pixels(); ++p) {
    const double x = (w.pixel_x[static_cast<size_t>(p)] - lm_->ref_offset.x()) * k + l0.ref_offset.x();
    const double y = (w.pixel_y[static_cast<size_t>(p)] - lm_->ref_offset.y()) * k + l0.ref_offset.y();
    const long xi = std::lround(x), yi = std::lround(y);
    if (xi >= 0 && yi >= 0 && xi < w0.width && yi < w0.height)
      to_level0_[static_cast<size_t>(p)] = index0[static_cast<size_t>(yi) * static_cast<size_t>(w0.width) + static_cast<size_t>(xi)];
  }
  // Each cell's plane geometry (HaloCells).
  {
    const size_t nc = cell_count_.size();
    std::vector<double> sx(nc, 0.0), sy(nc, 0.0), sxx(nc, 0.0), sxy(nc, 0.0), syy(nc, 0.0);
    for (int p = 0; p < w.num_pixels(); ++p) {
      const size_t c = static_cast<size_t>(cell_[static_cast<size_t>(p)]);
      const double x = w.pixel_x[static_cast<size_t>(p)], y = w.pixel_y[static_cast<size_t>(p)];
      sx[c] += x;
      sy[c] += y;
      sxx[c] += x * x;
      sxy[c] += x * y;
      syy[c] += y * y;
    }
    plane_.assign(nc, PlaneGeometry{});
    for (size_t c = 0; c < nc; ++c) {
      const double n = cell_count_[c];
      if (n < 6) continue;
      PlaneGeometry& g = plane_[c];
      g.cx = sx[c] / n;
      g.cy = sy[c] / n;
      const double a = sxx[c] - n * g.cx * g.cx, b = sxy[c] - n * g.cx * g.cy, d = syy[c] - n * g.cy * g.cy;
      const double det = a * d - b * b;
      if (!(det > 1e-9 * (a * d))) continue;
      g.ixx = d / det;
      g.ixy = -b / det;
      g.iyy = a / det;
      g.ok = true;
    }
    plane_sums_.assign(nc, PlaneSums{});
    halo_candidate_.assign(nc, 0);
    halo_.assign(nc, 0);
  }
  cell_prior_.assign(cell_count_.size(), 0);
  prior_second_.assign(cell_count_.size(), 0);
  moments_.assign(cell_count_.size(), Moments{});
  cell_state_.assign(cell_count_.size(), 0);
  flood_.assign(cell_count_.size(), 0);
  cell_candidate_.assign(cell_count_.size(), 0);
  // Each cell's contrast: the variance of the mean texture over it.
  {
    const int ch = model.channels;
    std::vector<double> s1(cell_count_.size(), 0.0), s2(cell_count_.size(), 0.0);
    for (Eigen::Index i = 0; i < lm_->texture_mean.size(); ++i) {
      const size_t c = static_cast<size_t>(cell_[static_cast<size_t>(i / ch)]);
      s1[c] += lm_->texture_mean(i);
      s2[c] += static_cast<double>(lm_->texture_mean(i)) * lm_->texture_mean(i);
    }
    cell_contrast_.assign(cell_count_.size(), 0.0);
    for (size_t c = 0; c < cell_count_.size(); ++c) {
      const double n = static_cast<double>(cell_count_[c]) * ch;
      if (n > 0) cell_contrast_[c] = s2[c] / n - (s1[c] / n) * (s1[c] / n);
    }
  }
  cells_ready_ = true;
}

void LevelEvaluator::SetVisibilityPrior(const std::vector<uint8_t>* level0_visible) {
  if (!cells_ready_) PrepareCells();
  std::fill(cell_prior_.begin(), cell_prior_.end(), uint8_t{0});
  std::fill(prior_second_.begin(), prior_second_.end(), uint8_t{0});
  prior_swapped_ = false;
  if (!level0_visible || static_cast<int>(level0_visible->size()) != model_->levels[0].warp.num_pixels()) return;
  // A cell is hidden a priori when most of its samples were, and under the
  // second light when most were seen under it.
  std::fill(cell_sum_.begin(), cell_sum_.end(), 0.0);
  for (Moments& k : moments_) k.n = 0;  // scratch: the second light's count
  for (size_t p = 0; p < to_level0_.size(); ++p) {
    const int32_t q = to_level0_[p];
    if (q < 0) continue;
    const uint8_t v = (*level0_visible)[static_cast<size_t>(q)];
    const size_t c = static_cast<size_t>(cell_[p]);
    if (v == 0) cell_sum_[c] += 1;
    else if (v == 2) moments_[c].n += 1;
  }
  double first = 0, second = 0;  // samples of the cells under each light
  for (size_t c = 0; c < cell_prior_.size(); ++c) {
    cell_prior_[c] = cell_count_[c] > 0 && 2 * cell_sum_[c] > cell_count_[c];
    prior_second_[c] = cell_count_[c] > 0 && 2 * moments_[c].n > cell_count_[c];
    if (prior_second_[c]) second += cell_count_[c];
    else if (!cell_prior_[c]) first += cell_count_[c];
  }
  prior_swapped_ = second > kSwapLights * first;
}

void LevelEvaluator::CopyVisibilityPrior(const LevelEvaluator& from) {
  if (!cells_ready_) PrepareCells();
  cell_prior_ = from.cell_prior_;
  prior_second_ = from.prior_second_;
  prior_swapped_ = from.prior_swapped_;
}

void LevelEvaluator::SampleVisibility(std::vector<uint8_t>& visible) const {
  const int ch = model_->channels;
  const Eigen::Index n = visible_.size() / ch;
  visible.resize(static_cast<size_t>(n));
  if (!cells_ready_) {  // no RobustError() yet: every sample is seen
    std::fill(visible.begin(), visible.end(), uint8_t{1});
    return;
  }
  // A cell's samples share its flag and light; a run holds whole pixels.
  for (const CellRun& r : runs_) {
    const size_t c = static_cast<size_t>(r.cell);
    const uint8_t v = (cell_out_[c] & 2) ? 0 : cell_state_[c] == 2 ? 2 : 1;
    std::fill(visible.begin() + r.begin / ch, visible.begin() + r.end / ch, v);
  }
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

void LevelEvaluator::EvaluateTextures(const cv::Mat& level_image, const Similarity& t,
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
}

double LevelEvaluator::Evaluate(const cv::Mat& level_image, const Similarity& t,
                                const Eigen::VectorXd& c) {
  FinishSampleFlags();  // from the residual they were made for
  EvaluateTextures(level_image, t, c);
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

double LevelEvaluator::AdoptSample(const LevelEvaluator& from) {
  shape_level_ = from.shape_level_;
  g_image_ = from.g_image_;
  inside_ = from.inside_;
  return inside_;
}

void LevelEvaluator::Sample(const cv::Mat& level_image) {
  inside_ = SampleTexture(lm_->warp, model_->triangles, shape_level_.data(), level_image,
                          g_image_.data());
  NormaliseTexture(g_image_.data(), static_cast<int>(g_image_.size()));
}

double LevelEvaluator::Error(ErrorNorm norm, double scale) {
  FinishSampleFlags();  // a robust fit's flags stay those of its residual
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

void LevelEvaluator::CellMoments() {
  const float* g = g_image_.data();
  const float* mo = g_model_.data();
  for (Moments& k : moments_) k = Moments{};
  for (const CellRun& r : runs_) {
    // In registers over the run: five independent sums, not five
    // read-modify-writes of the cell per entry.
    double sg = 0, sgg = 0, sm = 0, smm = 0, sgm = 0;
    for (int32_t i = r.begin; i < r.end; ++i) {
      const double x = g[i], y = mo[i];
      sg += x;
      sgg += x * x;
      sm += y;
      smm += y * y;
      sgm += x * y;
    }
    Moments& k = moments_[static_cast<size_t>(r.cell)];
    k.g += sg;
    k.gg += sgg;
    k.m += sm;
    k.mm += smm;
    k.gm += sgm;
  }
  const int ch = model_->channels;
  for (size_t c = 0; c < moments_.size(); ++c) moments_[c].n = static_cast<double>(cell_count_[c]) * ch;
}

double LevelEvaluator::CellMse(size_t c, const Light& l) const {
  const Moments& k = moments_[c];
  if (!(k.n > 0)) return 0;
  // sum (a g + b - m)^2, expanded.
  const double sse = l.a * l.a * k.gg + 2 * l.a * l.b * k.g + l.b * l.b * k.n - 2 * l.a * k.gm - 2 * l.b * k.m + k.mm;
  return std::max(0.0, sse) / k.n;
}

bool LevelEvaluator::FitLight(uint8_t state, Light* l) const {
  Moments s;
  for (size_t c = 0; c < moments_.size(); ++c) {
    if (cell_state_[c] != state) continue;
    const Moments& k = moments_[c];
    s.n += k.n;
    s.g += k.g;
    s.gg += k.gg;
    s.m += k.m;
    s.gm += k.gm;
  }
  if (!(s.n > 0)) return false;
  const double det = s.n * s.gg - s.g * s.g;
  if (!(std::abs(det) > 1e-12 * s.n * s.n)) return false;
  const double a = (s.n * s.gm - s.g * s.m) / det, b = (s.m - a * s.g) / s.n;
  if (!(a > kMinGain && a < kMaxGain) || !std::isfinite(b)) return false;
  *l = Light{a, b};
  return true;
}

void LevelEvaluator::TrimmedLight(uint8_t state, int passes, Light* l) {
  // The half of the member cells that fit best, `passes` times.
  for (int pass = 0; pass < passes; ++pass) {
    Eigen::Index n = 0;
    for (size_t c = 0; c < moments_.size(); ++c)
      if (cell_candidate_[c]) abs_(n++) = static_cast<float>(cell_sum_[c] = CellMse(c, *l));
    if (n == 0) return;
    const float median = MedianOfScratch(n);
    for (size_t c = 0; c < moments_.size(); ++c)
      cell_state_[c] = cell_candidate_[c] && cell_sum_[c] <= median ? state : uint8_t{0};
    if (!FitLight(state, l)) return;
  }
}

void LevelEvaluator::ApplyLights() {
  for (size_t c = 0; c < moments_.size(); ++c) cell_sum_[c] = CellMse(c, lights_[cell_state_[c] == 2 ? 1 : 0]);
  const float a1 = static_cast<float>(lights_[0].a), b1 = static_cast<float>(lights_[0].b);
  const float a2 = static_cast<float>(lights_[1].a), b2 = static_cast<float>(lights_[1].b);
  // The first light over every sample, vectorised; then the second
  // light's runs (a shadow's cells: few) again under it.
  dg_ = (a1 * g_image_.array() + b1).matrix() - g_model_;
  if (std::find(cell_state_.begin(), cell_state_.end(), uint8_t{2}) == cell_state_.end()) return;
  for (const CellRun& r : runs_) {
    if (cell_state_[static_cast<size_t>(r.cell)] != 2) continue;
    for (int32_t i = r.begin; i < r.end; ++i) dg_(i) = a2 * g_image_(i) + b2 - g_model_(i);
  }
}

bool LevelEvaluator::PlausibleSecondLight(const Light& first, const Light& second) {
  const double ratio = second.a / first.a;
  return ratio > kMinRelight && ratio < 1 / kMinRelight;
}

void LevelEvaluator::AssignLights(double cut, bool all) {
  // Seeds: textured cells the second light fits (SecondFits). Then flat
  // cells join them, neighbour by neighbour, where the second light fits
  // them better: a flat cell alone cannot tell a shadow from a flat
  // occluder, but one beside a shadowed texture can.
  const size_t nc = moments_.size();
  const Light& first = lights_[0];
  const Light& second = lights_[1];
  size_t top = 0;
  for (size_t c = 0; c < nc; ++c) {
    cell_state_[c] = 0;
    if (cell_count_[c] == 0) continue;
    const double e1 = CellMse(c, first), e2 = CellMse(c, second);
    if (SecondFits(c, e1, e2) && (all || e2 <= cut * cell_expect_[c])) {
      cell_state_[c] = 2;
      flood_[top++] = static_cast<int32_t>(c);
    } else {
      cell_state_[c] = all || e1 <= cut * cell_expect_[c] ? 1 : 0;
    }
  }
  Flood(top, [&](size_t n) {
    if (cell_state_[n] == 2 || cell_count_[n] == 0 || cell_contrast_[n] >= kMinRelightContrast) return false;
    const double e1 = CellMse(n, first), e2 = CellMse(n, second);
    if (!(e2 < e1) || (!all && e2 > cut * cell_expect_[n])) return false;
    cell_state_[n] = 2;
    return true;
  });
}

bool LevelEvaluator::SecondFits(size_t c, double mse_first, double mse_second) const {
  // The second light must explain the cell's texture, not only its mean:
  // on a flat occluder (a black band) any textured cell is "fitted" by a
  // light of its own up to its texture's variance.
  const Moments& k = moments_[c];
  if (!(k.n > 0) || cell_contrast_[c] < kMinRelightContrast || !(mse_second < mse_first)) return false;
  const double variance = k.mm / k.n - (k.m / k.n) * (k.m / k.n);
  return mse_second <= kMaxRelightUnexplained * variance;
}

double LevelEvaluator::MedianScore() {
  Eigen::Index n = 0;
  for (size_t c = 0; c < cell_sum_.size(); ++c)
    if (cell_count_[c] > 0 && FirstLightPrior(c))
      abs_(n++) = static_cast<float>(cell_sum_[c] / cell_expect_[c]);
  return n == 0 ? 0 : MedianOfScratch(n);
}

float LevelEvaluator::MedianOfScratch(Eigen::Index n) {
  float* mid = abs_.data() + n / 2;
  std::nth_element(abs_.data(), mid, abs_.data() + n);
  return *mid;
}

Eigen::Index LevelEvaluator::ClassifyCells(double cut, double visible_cut, double* cost) {
  const Eigen::Index m = dg_.size();
  const int ch = model_->channels;
  double sum = 0;
  Eigen::Index inliers = 0, visible = 0;
  for (size_t c = 0; c < cell_sum_.size(); ++c) {
    if (cell_count_[c] == 0) continue;
    const double n = static_cast<double>(cell_count_[c]) * ch, mse = cell_sum_[c];
    const double e = cell_expect_[c], score = mse / e;
    cell_out_[c] = static_cast<uint8_t>((score > cut ? 1 : 0) | (score > visible_cut ? 2 : 0));
    // Truncated, with a small slope beyond the cut so that a fit every
    // cell of which is off still sees which way is better.
    sum += n * (score <= cut ? mse : e * (cut + kOutlierSlope * (score - cut)));
    if (!(cell_out_[c] & 1)) inliers += static_cast<Eigen::Index>(n);
    if (!(cell_out_[c] & 2)) visible += static_cast<Eigen::Index>(n);
  }
  if (cost) *cost = sum / static_cast<double>(m);
  visible_fraction_ = static_cast<double>(visible) / static_cast<double>(m);
  return inliers;
}

double LevelEvaluator::RobustError(double* cut) {
  const Eigen::Index m = dg_.size();
  if (m == 0) return 0;
  flags_pending_ = visible_pending_ = false;  // the last call's, superseded
  if (!cells_ready_) PrepareCells();
  const size_t nc = moments_.size();
  CellMoments();  // every fit below works on the cells' moments
  // 1. A robust photometric normalisation: the sample's mean and sd are
  //    skewed by whatever covers the object, and so is every residual.
  //    Trimmed on cells: (a, b) is fitted on the half of the cells that fit
  //    best, and again (kAlignPasses), from the sample's own normalisation.
  //    One sample cannot tell an occluder from a dark part of the object (a
  //    black band beside a dark rim matches it sample by sample); a cell's
  //    mean square residual can. Cells hidden a priori take no part.
  //    With a prior, the light is fitted on the cells seen under the
  //    first light before: a shadow over half of the object does not swap
  //    which light is first (unless the second's cells outnumber them by
  //    kSwapLights; FirstLightPrior).
  Light& first = lights_[0];
  Light& second = lights_[1];
  first = Light{1, 0};
  for (size_t c = 0; c < nc; ++c) cell_candidate_[c] = cell_count_[c] > 0 && FirstLightPrior(c);
  TrimmedLight(1, kAlignPasses, &first);
  for (size_t c = 0; c < nc; ++c) cell_sum_[c] = CellMse(c, first);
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
  if (!(*cut > 0)) *cut = std::max(kVisibleScore, kCutOfMedian * MedianScore());
  // 3. The alignment redone on the inlying cells.
  ClassifyCells(*cut, kVisibleScore, nullptr);
  for (size_t c = 0; c < nc; ++c) cell_state_[c] = (cell_out_[c] & 1) ? 0 : 1;
  if (FitLight(1, &first))
    for (size_t c = 0; c < nc; ++c) cell_sum_[c] = CellMse(c, first);
  // 4. Lighting that is not one gain and bias (a shadow edge across the
  //    object): a second light, fitted (trimmed) on the textured cells the
  //    first leaves hidden, its gain within kMinRelight of the first's.
  //    The textured cells it explains take it (SecondFits), and the flat
  //    cells beside them that it fits better (AssignLights); both lights
  //    are refitted on their inlying cells, twice. A flat cell alone keeps
  //    the first light: under a light of its own anything flat fits it.
  bool two = false;
  second = first;
  ClassifyCells(*cut, kVisibleScore, nullptr);
  Eigen::Index candidates = 0;
  for (size_t c = 0; c < nc; ++c) {
    cell_candidate_[c] = cell_count_[c] > 0 && (cell_out_[c] & 2) && cell_contrast_[c] >= kMinRelightContrast;
    candidates += cell_candidate_[c];
  }
  if (candidates >= 2) {
    for (size_t c = 0; c < nc; ++c) cell_state_[c] = cell_candidate_[c] ? 2 : 0;
    two = FitLight(2, &second);
    if (two) TrimmedLight(2, 2, &second);
    two = two && PlausibleSecondLight(first, second);
  }
  for (int round = 0; two && round < 2; ++round) {
    AssignLights(*cut, false);
    Light l1 = first, l2 = second;
    if (FitLight(1, &l1)) first = l1;
    if (FitLight(2, &l2)) second = l2;
    two = PlausibleSecondLight(first, second);
  }
  // Final assignment, the outlying cells too (for their scores).
  if (two) AssignLights(*cut, true);
  else std::fill(cell_state_.begin(), cell_state_.end(), uint8_t{1});
  ApplyLights();  // dg and cell_sum_ under each cell's light
  HaloCells(*cut, kVisibleScore);
  double cost = 0;
  const Eigen::Index inliers = ClassifyCells(*cut, kVisibleScore, &cost);
  inlier_fraction_ = static_cast<double>(inliers) / static_cast<double>(m);
  flags_pending_ = true;  // weights, weighted residual: FinishSampleFlags; visibility: FinishVisible
  return cost;
}

void LevelEvaluator::HaloCells(double cut, double visible_cut) {
  const size_t nc = moments_.size();
  any_halo_ = false;
  std::fill(halo_.begin(), halo_.end(), uint8_t{0});
  // Only on a fit whose cells mostly fit (the cut not raised by a high
  // median): far off, a plane explains too much of any residual.
  if (cut > visible_cut) return;
  bool any = false;
  for (size_t c = 0; c < nc; ++c) {
    halo_candidate_[c] = plane_[c].ok && cell_sum_[c] > visible_cut * cell_expect_[c];
    any = any || halo_candidate_[c];
    plane_sums_[c] = PlaneSums{};
  }
  if (!any) return;  // the steady state of a clean track: no pass
  const WarpTable& w = lm_->warp;
  const int ch = model_->channels;
  // A run holds whole pixels (PrepareCells): walked by pixel, then channel.
  for (const CellRun& r : runs_) {
    const size_t c = static_cast<size_t>(r.cell);
    if (!halo_candidate_[c]) continue;
    PlaneSums& s = plane_sums_[c];
    const PlaneGeometry& g = plane_[c];
    for (int32_t i = r.begin, p = r.begin / ch; i < r.end; ++p) {
      const double x = w.pixel_x[static_cast<size_t>(p)] - g.cx, y = w.pixel_y[static_cast<size_t>(p)] - g.cy;
      for (int k = 0; k < ch; ++k, ++i) {
        const double v = dg_(i);
        s.r += v;
        s.rx += v * x;
        s.ry += v * y;
      }
    }
  }
  // Least squares: the plane's height and slopes, and the mse it leaves.
  for (size_t c = 0; c < nc; ++c) {
    if (!halo_candidate_[c]) continue;
    PlaneSums& s = plane_sums_[c];
    const PlaneGeometry& g = plane_[c];
    const double n = static_cast<double>(cell_count_[c]) * ch;
    s.height = s.r / n;
    // The sums are over texture entries, ch per pixel; the moments per pixel.
    s.gx = (g.ixx * s.rx + g.ixy * s.ry) / ch;
    s.gy = (g.ixy * s.rx + g.iyy * s.ry) / ch;
    s.left = std::max(0.0, cell_sum_[c] - (s.height * s.r + s.gx * s.rx + s.gy * s.ry) / n);
  }
  // Light adds: the plane brightens, leaves the cell visible and explains
  // most of its residual; on a textured cell it also leaves little of the
  // model's texture variance (an occluder over texture leaves that texture
  // in the residual, planes or not).
  auto explained = [&](size_t c) {
    const PlaneSums& s = plane_sums_[c];
    return s.height > 0 && s.left <= visible_cut * cell_expect_[c] && s.left <= kHaloUnexplained * cell_sum_[c];
  };
  size_t top = 0;
  for (size_t c = 0; c < nc; ++c) {
    if (!halo_candidate_[c] || cell_contrast_[c] < kMinRelightContrast || !explained(c)) continue;
    const Moments& k = moments_[c];
    const double variance = k.mm / k.n - (k.m / k.n) * (k.m / k.n);
    if (plane_sums_[c].left > kHaloTextureLeft * variance) continue;
    halo_[c] = 1;
    flood_[top++] = static_cast<int32_t>(c);
  }
  // Flat cells join through their neighbours, as for the second light: a
  // flat cell alone cannot tell a highlight from a bright flat occluder.
  Flood(top, [&](size_t n) {
    if (halo_[n] || !halo_candidate_[n] || cell_contrast_[n] >= kMinRelightContrast || !explained(n) ||
        plane_sums_[n].left > kHaloFlatLeft * cell_expect_[n])
      return false;
    halo_[n] = 1;
    return true;
  });
  for (const CellRun& r : runs_) {
    const size_t c = static_cast<size_t>(r.cell);
    if (!halo_[c]) continue;
    const PlaneSums& s = plane_sums_[c];
    const PlaneGeometry& g = plane_[c];
    for (int32_t i = r.begin, p = r.begin / ch; i < r.end; ++p) {
      const auto plane = static_cast<float>(s.height + s.gx * (w.pixel_x[static_cast<size_t>(p)] - g.cx) +
                                            s.gy * (w.pixel_y[static_cast<size_t>(p)] - g.cy));
      for (int k = 0; k < ch; ++k, ++i) dg_(i) -= plane;
    }
  }
  for (size_t c = 0; c < nc; ++c)
    if (halo_[c]) {
      cell_sum_[c] = plane_sums_[c].left;
      any_halo_ = true;
    }
}

const Eigen::VectorXf& LevelEvaluator::weights_without_halo() const {
  FinishSampleFlags();
  if (!any_halo_) return weights_;
  weights_no_halo_ = weights_;  // sized by Reset(): no allocation
  for (const CellRun& r : runs_)
    if (halo_[static_cast<size_t>(r.cell)]) std::fill(weights_no_halo_.data() + r.begin, weights_no_halo_.data() + r.end, 0.f);
  return weights_no_halo_;
}

void LevelEvaluator::FinishSampleFlags() const {
  if (!flags_pending_) return;
  float* w = weights_.data();
  for (const CellRun& r : runs_) std::fill(w + r.begin, w + r.end, (cell_out_[static_cast<size_t>(r.cell)] & 1) ? 0.f : 1.f);
  weighted_ = dg_.cwiseProduct(weights_);
  flags_pending_ = false;
  visible_pending_ = true;
}

void LevelEvaluator::FinishVisible() const {
  FinishSampleFlags();
  if (!visible_pending_) return;
  float* v = visible_.data();
  for (const CellRun& r : runs_)
    std::fill(v + r.begin, v + r.end, (cell_out_[static_cast<size_t>(r.cell)] & 2) ? 0.f : 1.f);
  visible_pending_ = false;
}

double LevelEvaluator::RobustInlierError(double min_fraction) const {
  FinishVisible();
  if (!(visible_fraction_ >= min_fraction) || visible_fraction_ <= 0) return std::numeric_limits<double>::infinity();
  double sum = 0, n = 0;
  for (Eigen::Index i = 0; i < dg_.size(); ++i)
    if (visible_(i) != 0.f) {
      sum += static_cast<double>(dg_(i)) * dg_(i);
      n += 1;
    }
  return n > 0 ? sum / n : std::numeric_limits<double>::infinity();
}

void LevelEvaluator::PointVisibility(bool robust, std::vector<uint8_t>& visible, std::vector<uint8_t>& supported) const {
  const size_t n = static_cast<size_t>(model_->num_points);
  visible.resize(n);
  supported.resize(n);
  std::fill(supported.begin(), supported.end(), uint8_t{1});
  if (!robust) {
    std::fill(visible.begin(), visible.end(), uint8_t{1});
    return;
  }
  // Samples "near" a landmark: those of its triangles whose barycentric
  // weight b for it is above 0.5, each counted with weight b - 0.5, so the
  // samples closest to it count most. (Counted alike, a landmark just
  // inside an occluder's edge was judged by samples on both sides: in
  // occlusion_test, black 20 % flagged 165 of 184 hidden landmarks and hand
  // 20 % 123 of 146, against 184 and 135 by this first test alone, and 184
  // and 142 with the closest samples' test below.)
  if (!cells_ready_) {  // no RobustError() yet: every landmark is seen
    std::fill(visible.begin(), visible.end(), uint8_t{1});
    return;
  }
  FinishVisible();
  // The entries (PrepareCells) in the order of the warp table, so each
  // landmark's sum is the same float as when made per call.
  std::fill(near_inliers_.begin(), near_inliers_.end(), 0.f);
  const std::vector<float>& count = near_count_;
  std::vector<float>& inl = near_inliers_;
  for (const NearEntry& e : near_entries_)
    if (visible_(e.entry) != 0.f) inl[static_cast<size_t>(e.landmark)] += e.weight;
  for (size_t k = 0; k < n; ++k) visible[k] = count[k] == 0 ? uint8_t{1} : uint8_t(2 * inl[k] >= count[k]);
  std::copy(visible.begin(), visible.end(), supported.begin());
  // The closest samples' own score (dg is under each cell's light).
  const int ch = model_->channels;
  std::fill(close_sum_.begin(), close_sum_.end(), 0.0);
  for (const NearEntry& e : close_entries_) {
    double r2 = 0;
    for (int q = 0; q < ch; ++q) r2 += static_cast<double>(dg_(e.entry + q)) * dg_(e.entry + q);
    close_sum_[static_cast<size_t>(e.landmark)] += e.weight * r2 / ch;
  }
  for (size_t k = 0; k < n; ++k)
    if (close_expected_[k] > 0 && close_sum_[k] > kCloseScore * close_expected_[k]) visible[k] = 0;
}

void ClampParams(const LevelModel& level, double limit_sigma, Eigen::VectorXd& c) {
  for (Eigen::Index i = 0; i < c.size() && i < level.combined_eigenvalues.size(); ++i) {
    const double lim = limit_sigma * std::sqrt(std::max(0.0, level.combined_eigenvalues(i)));
    if (!std::isfinite(c(i))) c(i) = 0;
    c(i) = std::clamp(c(i), -lim, lim);
  }
}

}  // namespace aam::internal
