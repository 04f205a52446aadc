// One evaluation of the AAM at one pyramid level: the model instance of
// Eq. (7)-(8), the image texture under its shape, and the residual of Eq. (9).
// Shared by the fitter and by the model builder's perturbation experiments.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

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
  // Evaluate() without residual() (left stale) and without E: for
  // RobustError(), which makes its own residual from the two textures.
  void EvaluateTextures(const cv::Mat& level_image, const Similarity& image_from_model,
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
  // SampleShape's result taken from another evaluator of the same level
  // that sampled the same shape (its shape_in_level(), image_texture() and
  // inside fraction); returns that fraction. No sampling.
  double AdoptSample(const LevelEvaluator& from);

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

  // ErrorNorm::kRobust (see fitter.h): re-aligns the image texture to the
  // model robustly, under one light or two (a shadow edge; dg is
  // replaced), classifies square cells of the
  // reference frame by their score, mean square residual over what the
  // cell leaves on a good fit (weights() = 1 / 0 per sample for the
  // update; visible samples, stricter, for presence and visibility), and
  // returns the truncated cost: over cells, n_c mse_c up to the cut (and a
  // tenth of the excess beyond it), over m. `*cut` (a score): when <= 0 it
  // is set from this residual and written back, else used as is.
  double RobustError(double* cut);
  const Eigen::VectorXf& weights() const {
    FinishSampleFlags();
    return weights_;
  }
  // weights() with the cells that took a plane (HaloCells) left out too:
  // for a stage that fits the raw residual, where the plane is still in.
  const Eigen::VectorXf& weights_without_halo() const;
  // kRobust's prior from an earlier fit (a track's last frame): per sample
  // of the level-0 reference frame, 0 hidden, 1 seen, 2 seen under the
  // second light (SampleVisibility; another size or null: no prior). The
  // cells most of whose samples were hidden, or under the second light,
  // take no part in the first, trimmed fit of the first light nor in the
  // level's cut (the later refits take every inlying cell). Held until
  // the next call.
  void SetVisibilityPrior(const std::vector<uint8_t>* level0_visible);
  // The prior another evaluator of the same level holds (no allocation
  // once both have evaluated under kRobust).
  void CopyVisibilityPrior(const LevelEvaluator& from);
  // Per sample (pixel) of this level after the last RobustError(): 0
  // hidden, 1 visible, 2 visible under the second light.
  void SampleVisibility(std::vector<uint8_t>& visible) const;
  // Inliers (the samples the update and the cost use) over all samples,
  // and visible samples over all (a subset of the inliers: the cells that
  // fit as well as a good fit's do), after RobustError().
  double inlier_fraction() const { return inlier_fraction_; }
  double visible_fraction() const { return visible_fraction_; }
  // E / m over the visible samples of the last RobustError() (infinity
  // when fewer than `min_fraction` of the samples are visible).
  double RobustInlierError(double min_fraction) const;
  // Per landmark (num_points entries): 1 when the samples near it (its
  // triangles' samples with barycentric weight b > 0.5 for it, each
  // counted with weight b - 0.5) are at least half visible in the last
  // RobustError(), and the samples closest to it (b > 0.75, weighted
  // b - 0.75) leave a mean square residual at most kCloseScore times what
  // their cells leave on a good fit; all 1 when `robust` is false.
  // `supported`: the first test alone (so visible <= supported).
  void PointVisibility(bool robust, std::vector<uint8_t>& visible, std::vector<uint8_t>& supported) const;

  const Eigen::VectorXd& shape_in_level() const { return shape_level_; }
  const Eigen::VectorXf& image_texture() const { return g_image_; }
  const Eigen::VectorXf& model_texture() const { return g_model_; }
  const Eigen::VectorXf& residual() const { return dg_; }
  const Eigen::VectorXf& weighted_residual() const {
    FinishSampleFlags();
    return weighted_;
  }
  double inside_fraction() const { return inside_; }
  int level() const { return level_; }

 private:
  // shape_level_ from a model-frame shape; the image texture under it.
  void ToLevel(const Similarity& image_from_model, const Eigen::VectorXd& shape_in_model);
  void Sample(const cv::Mat& level_image);
  // RobustError's parts, on cells. A light maps the image texture to the
  // model's, g' = a g + b; a cell's moments are the sums a light's fit and
  // its mean square residual need, so both cost O(cells), not O(m).
  struct Light {
    double a = 1, b = 0;
  };
  struct Moments {
    double n = 0, g = 0, gg = 0, m = 0, mm = 0, gm = 0;
  };
  void CellMoments();                               // moments_ from the textures
  double CellMse(size_t cell, const Light& l) const;  // the cell's mse under l
  // l by least squares over the cells in `state` (cell_state_); false, l
  // untouched, when degenerate or its gain is implausible.
  bool FitLight(uint8_t state, Light* l) const;
  // l refitted `passes` times on the better half (by mse under l) of the
  // candidate cells (cell_candidate_), which are put in `state`.
  void TrimmedLight(uint8_t state, int passes, Light* l);
  // dg and cell_sum_ (mse) under each cell's light: lights_[1] for the
  // cells in state 2, lights_[0] for the rest.
  void ApplyLights();
  // cell_state_ from the two lights: 2 for the textured cells the second
  // fits (SecondFits) and the flat cells it fits better, reached from them
  // through neighbours; 1 for the rest; 0 for those beyond the cut unless
  // `all`.
  void AssignLights(double cut, bool all);
  // Additive light that is neither light (a highlight's halo): when the
  // level's cut is not raised past visible_cut, each cell still hidden
  // whose residual a brightening plane over the cell mostly explains has
  // that plane taken out of dg and cell_sum_ (halo_).
  void HaloCells(double cut, double visible_cut);
  // Its gain within [kMinRelight, 1 / kMinRelight] of the first's.
  static bool PlausibleSecondLight(const Light& first, const Light& second);
  // Whether cell c takes the second light, given its mse under each.
  bool SecondFits(size_t c, double mse_first, double mse_second) const;
  // The median score (mse over expected) of the cells the prior leaves to
  // the first light.
  double MedianScore();
  // The median of abs_'s first n entries (reordered).
  float MedianOfScratch(Eigen::Index n);
  // Outlying cells (score above `cut`), hidden ones (above `visible_cut`)
  // and the truncated cost from cell_sum_ (cell_out_; the per-sample
  // weights follow from it in FinishSampleFlags, the visibility in
  // FinishVisible); returns
  // the inlier count.
  Eigen::Index ClassifyCells(double cut, double visible_cut, double* cost);
  // The cells, their expected residuals and contrasts, and the map to
  // level-0 samples: made by the first robust evaluation after Reset() (so
  // fits under the other norms never pay for them).
  void PrepareCells();
  bool cells_ready_ = false;
  Light lights_[2];

  const ModelData* model_ = nullptr;
  const LevelModel* lm_ = nullptr;
  int level_ = 0;
  double level_scale_ = 1;
  Eigen::VectorXd shape_model_, shape_level_;
  Eigen::VectorXf g_image_, g_model_, dg_;
  // Per sample, from RobustError's cells: made when first read after it
  // (FinishSampleFlags), so a rejected trial's evaluation never makes them.
  mutable Eigen::VectorXf weighted_;
  mutable bool flags_pending_ = false;
  void FinishSampleFlags() const;
  // visible_ is made later still, from the same cells, by the few readers
  // that need it (presence, landmark visibility): cell_out_ is rewritten
  // only by RobustError(), which supersedes both, and by PrepareCells()
  // (after Reset(), which clears both).
  mutable bool visible_pending_ = false;
  void FinishVisible() const;
  Eigen::VectorXf cf_;
  double inside_ = 0;
  mutable Eigen::VectorXf weights_, visible_;
  Eigen::VectorXf abs_;
  double visible_fraction_ = 1;
  std::vector<int32_t> cell_, cell_count_;  // per sample pixel its cell; per cell its pixels
  // The texture vector cut into runs of consecutive entries of one cell
  // (the warp table walks triangles row by row, so a run is up to a cell's
  // side): the per-sample passes over cells accumulate and write a run at
  // a time rather than indexing a cell per entry.
  struct CellRun {
    int32_t begin, end, cell;  // texture entries [begin, end)
  };
  std::vector<CellRun> runs_;
  // Per cell: its mse (scratch before ApplyLights()), expected mse on a
  // good fit, contrast (the mean texture's variance over it), moments;
  // flags (1 out, 2 hidden), priors (hidden; under the second light),
  // light state (0 none, 1 first, 2 second) and candidacy (TrimmedLight).
  std::vector<double> cell_sum_, cell_expect_, cell_contrast_;
  std::vector<Moments> moments_;
  std::vector<uint8_t> cell_out_, cell_prior_, prior_second_, cell_state_, cell_candidate_;
  // The prior's second light covers over kSwapLights times the samples of
  // its first: the first light is then fitted on the second's cells.
  bool prior_swapped_ = false;
  // Whether cell c takes part in the first light's first fit and in the
  // level's cut under the prior: seen under the first light before (or
  // under the second, when swapped), and not hidden.
  bool FirstLightPrior(size_t c) const {
    return prior_swapped_ ? prior_second_[c] != 0 : !cell_prior_[c] && !prior_second_[c];
  }
  // Per cell: its samples' centroid in the reference frame and the inverse
  // of their centred second moments (HaloCells' plane); scratch sums.
  struct PlaneGeometry {
    double cx = 0, cy = 0, ixx = 0, ixy = 0, iyy = 0;
    bool ok = false;
  };
  std::vector<PlaneGeometry> plane_;
  struct PlaneSums {
    double r = 0, rx = 0, ry = 0;                // the residual's moments
    double height = 0, gx = 0, gy = 0, left = 0;  // the plane; the mse it leaves
  };
  std::vector<PlaneSums> plane_sums_;
  // Per cell: hidden under its light, so HaloCells tries it; seen with the
  // plane taken out.
  std::vector<uint8_t> halo_candidate_, halo_;
  bool any_halo_ = false;  // some cell took a plane in the last RobustError()
  mutable Eigen::VectorXf weights_no_halo_;
  std::vector<int32_t> flood_;  // AssignLights' and HaloCells' stack
  // Pops the `top` cells on flood_ and their grid neighbours in turn; each
  // neighbour n that join(n) takes (it marks n) is pushed.
  template <class Join>
  void Flood(size_t top, Join&& join) {
    const int cols = cell_cols_, rows = static_cast<int>(cell_count_.size()) / std::max(1, cell_cols_);
    while (top > 0) {
      const int c = flood_[--top], x = c % cols, y = c / cols;
      const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& q : nb) {
        if (q[0] < 0 || q[1] < 0 || q[0] >= cols || q[1] >= rows) continue;
        const size_t n = static_cast<size_t>(q[1] * cols + q[0]);
        if (join(n)) flood_[top++] = static_cast<int32_t>(n);
      }
    }
  }
  int cell_cols_ = 1;           // cells per row of the grid
  std::vector<int32_t> to_level0_;  // per sample: the nearest level-0 sample, or -1
  double inlier_fraction_ = 1;
  // PointVisibility: per sample near a landmark (weight b > 0.5 for it),
  // its texture entry, the landmark and b - 0.5 (PrepareCells); per
  // landmark their total and (scratch) the visible part.
  struct NearEntry {
    int32_t entry, landmark;
    float weight;
  };
  std::vector<NearEntry> near_entries_;
  std::vector<float> near_count_;
  mutable std::vector<float> near_inliers_;
  // The samples closest to each landmark (weight b > kCloseWeight), for
  // PointVisibility's residual test: entries as above, with weight
  // b - kCloseWeight; per landmark the weighted sum of their cells'
  // expected mean square residuals and (scratch) of their squared
  // residuals.
  std::vector<NearEntry> close_entries_;
  std::vector<double> close_expected_;
  mutable std::vector<double> close_sum_;
};

// Pose increment dp[0..3] = (a - 1, b, tx, ty) as a similarity, scaled by k.
inline Similarity PoseIncrement(const double* dp, double k) {
  return Similarity{1 + k * dp[0], k * dp[1], k * dp[2], k * dp[3]};
}

// Clamps c_i to +- limit * sigma_i of the level's combined modes.
void ClampParams(const LevelModel& level, double limit_sigma, Eigen::VectorXd& c);

}  // namespace aam::internal
