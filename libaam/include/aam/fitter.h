// The AAM search of section 2.4: fitting a model to one image.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "aam/model.h"
#include "aam/shape.h"

namespace aam {

// Multi-resolution copy of a frame, rebuilt in place for every frame so its
// buffers are reused (no allocation once the frame size is steady).
class ImagePyramid {
 public:
  // `image` is CV_8UC1 or CV_8UC3 with any row stride; it is converted to
  // the model's channel count. Throws aam::Error for an empty image or an
  // unsupported type.
  void Build(const cv::Mat& image, int levels, int channels);
  // The same over a window of the image only: `window` (level-0 pixels) is
  // grown to corners on multiples of 2^(levels - 1) and clipped to the
  // image, so each level is the whole-image pyramid's level cut at
  // origin() / 2^level (the same values, but for the few pixels next to
  // the cut that the filter reads across it). A fit (Fitter) takes the
  // origin into account; Initialiser needs a whole-image pyramid. Cheaper
  // by the area left out: the tracker builds the window around its tracks.
  // Throws as Build(), and for a window that misses the image.
  void BuildWindow(const cv::Mat& image, int levels, int channels, const cv::Rect& window);
  int levels() const { return static_cast<int>(levels_.size()); }
  const cv::Mat& level(int i) const { return levels_[i]; }  // CV_32FC(ch)
  // Level 0's size: the window's under BuildWindow().
  int width() const { return levels_.empty() ? 0 : levels_[0].cols; }
  int height() const { return levels_.empty() ? 0 : levels_[0].rows; }
  // Where level 0 starts in the image (0, 0 after Build()), and the
  // image's size.
  cv::Point origin() const { return origin_; }
  cv::Size image_size() const { return image_size_; }
  bool whole() const { return origin_ == cv::Point(0, 0) && image_size_ == cv::Size(width(), height()); }

 private:
  cv::Mat converted_, converted_store_, rows_;
  std::vector<cv::Mat> levels_, stores_;  // levels_[l]: a view of stores_[l]
  cv::Point origin_;
  cv::Size image_size_;
};

// Where a search starts and what it returns: pose and combined parameters.
struct FitState {
  Similarity image_from_model;  // model frame -> level-0 image pixels
  Eigen::VectorXd params;       // combined parameters c (may be empty = 0)
  // ErrorNorm::kRobust only: which parts of the object a fit saw, per
  // pixel of the model's level-0 reference frame (one entry per pixel
  // whatever the channel count): 0 hidden, 1 seen, 2 seen under a second
  // light (a shadow). A fit to level 0 fills it in its result; as a start
  // it is the prior (a track's last frame: the occluder rarely jumps): the
  // cells hidden or under the second light before take no part in the
  // first fit of the gain and bias, nor in the level's cut. Empty (or
  // another size): no prior.
  std::vector<uint8_t> visible;
};

// Mean shape placed in a box (its bounding box matches the box).
FitState StartFromBox(const Model& model, const Box& box);
// The pose and parameters that best reproduce a shape given in pixels.
// Throws aam::Error for a point count other than the model's, non-finite
// points, or a shape without a size (coincident points, or a size that
// overflows).
FitState StartFromShape(const Model& model, const Shape& shape_in_image);

enum class ErrorNorm {
  kL2,          // E = ||dg||^2, Eq. (9)
  kHuber,       // per-sample M-estimator (robust_scale sets its scale)
  kLorentzian,  // as Sclaroff & Isidoro
  // Occlusion-robust fitting in the spirit of Gross, Matthews & Baker
  // ("Active appearance models with occlusion", IVC 2006), with spatially
  // coherent outliers. The reference frame is cut into ~48 square cells per
  // level; each cell's mean square residual is scored against what that
  // cell leaves on a good fit (noise plus the misregistration its texture
  // gradient shows). The photometric normalisation is re-estimated on
  // cells (gain and bias fitted on the better half of them, then on the
  // inliers), and a second light (a shadow edge: gain and bias of its own)
  // is taken by the textured cells it explains and the flat cells beside
  // them; the update is weighted least squares on the inlying cells (those
  // within 6, or 4x the median score at the level's start); the
  // project-out stage fits its texture on the inliers alone (a weighted
  // projection); the presence test needs min_visible_fraction of the
  // samples in visible cells (score <= 6) and their error within the
  // threshold, and a fit with less than 0.06 over that fraction must
  // also have its whole cost E within 0.65 of the threshold (a fit sliding
  // off a partly hidden object loses visible cells while the ones still
  // seen fit); FitResult reports the visible fraction and each landmark's
  // visibility, and FitState::visible carries which cells were hidden or
  // under the second light to the next frame. The tracker's default.
  kRobust,
};

enum class Termination {
  kConverged,       // relative decrease of E below the tolerance
  kMaxIterations,   // iteration limit reached at the last level
  kNoImprovement,   // no damped step lowered E
  kOutsideImage,    // the shape left the image
};

const char* TerminationName(Termination t);

struct FitOptions {
  int max_iterations = 20;           // per level
  int coarsest_level = -1;           // -1 = the model's coarsest
  int finest_level = 0;
  double min_relative_decrease = 1e-4;
  // Eq. (10)'s damping in the coarse-to-fine search (not the project-out
  // stage's line search, which keeps its own three): a rejected step is
  // retried at 1/2, 1/4, ... of itself, at most this many times, before the
  // level stops (kNoImprovement). Each retry costs a texture sampling.
  // 3: steps 1, 1/2, 1/4, 1/8. The tracker keeps 3: fewer make a tracked
  // frame cheaper but let it report wrong fits under 40 % occlusion
  // (README "Speed"); single fits were not measured with fewer.
  int step_halvings = 3;
  ErrorNorm norm = ErrorNorm::kL2;
  double robust_scale = 2.5;         // in units of the residual sd
  // (Under a robust norm the presence test uses E over the samples within
  // 3.5 threshold sd's, at least half of them; see passed_quality.)
  double quality_factor = 1.0;       // multiplies the model's E threshold
  // ErrorNorm::kRobust: the presence test also needs at least this
  // fraction of the texture samples visible (in [0, 1]); within 0.06 of it,
  // E within 0.65 of the threshold as well (so at 0.94 or more, every fit).
  double min_visible_fraction = 0.5;
  double param_limit_sigma = 3.0;    // clamp |c_i| <= limit * sigma_i
  // Optional last stage when the fit reaches level 0: pose and shape
  // parameters alone, by Gauss-Newton on the texture residual with the
  // texture model's subspace projected out (Matthews & Baker's
  // "project-out"), which does not tie the shape to the texture of the
  // training faces. Costs about one texture sampling per iteration with
  // the default refine_method (below). 0 = off (the default for single
  // fits; TrackerOptions turns it on for tracking).
  int refine_iterations = 0;
  int refine_texture_modes = -1;     // texture modes projected out; -1 = all
  // Weight k of a Gaussian prior on the shape parameters b: the stage
  // minimises E + k s^2 sum_i b_i^2 / lambda_i, s^2 the start's per-sample
  // residual variance (k = 1: the MAP estimate for independent pixel noise).
  double refine_shape_prior = 0;
  // How the stage solves: kInverseCompositional (Matthews & Baker's
  // project-out inverse compositional: steepest-descent images computed
  // once per model on the reference frame, one texture sampling per
  // iteration) or kFiniteDifference (the residual differentiated on the
  // image at every iteration: 2 (4 + shape modes) samplings; a reference).
  enum class RefineMethod { kInverseCompositional, kFiniteDifference };
  RefineMethod refine_method = RefineMethod::kInverseCompositional;
  // kInverseCompositional only: after its iterations, at most this many
  // steps along E's own gradient (the image's texture gradient times the
  // warp Jacobian, forward compositional) with the same fixed Hessian: a
  // sampling of the start, then per step two m x (4 + shape modes)
  // products and the line search's samplings (one when the step is
  // taken whole). The
  // inverse-compositional steps stop where the residual is orthogonal to
  // the mean face's steepest-descent images, not at E's minimum; these
  // reach it. 4 was chosen by cross-validation (IMM training persons and
  // the talking face's frames 0-99; README "Fitting and tracking").
  int refine_polish_iterations = 4;
  void Validate() const;
};

// The optional project-out stage (FitOptions.refine_iterations).
struct ProjectOutResult {
  bool ran = false;      // the stage ran: enabled, level 0 reached, fit in the image
  int iterations = 0;    // accepted steps (0: no step lowered its error)
  // Its own E / m, with the texture subspace projected out: not comparable
  // with FitResult::error.
  double error = 0;
};

struct FitResult {
  // The final state. After the project-out stage the landmarks are its
  // shape and `state` the combined-model state nearest to them (the combined
  // model may hold fewer shape modes); without it they agree exactly.
  FitState state;
  Shape shape_in_image;              // landmarks, level-0 pixels

  // The coarse-to-fine search (Eq. (9)-(10)), before any project-out stage.
  double error = 0;                  // E / m at the finest level fitted
  double error_threshold = 0;        // the quality threshold it was tested against
  // error <= threshold (under a robust norm: E over the inlier samples;
  // under kRobust also the margin of min_visible_fraction, FitOptions) and
  // >= 90 % of the samples inside the image.
  bool passed_quality = false;
  Termination termination = Termination::kMaxIterations;
  std::vector<int> iterations_per_level;  // index = level
  int total_iterations() const;

  ProjectOutResult project_out;

  // What the fit saw of the object (at the finest level fitted). Under
  // ErrorNorm::kRobust the samples of its visible cells; under the other
  // norms the fraction of samples inside the image.
  double visible_fraction = 1;           // fraction of the texture samples
  // Per landmark (num_points entries): 1 when (a) most samples near it
  // (those of its triangles with barycentric weight > 0.5 for it, the
  // closest counting most) lie in visible cells, and (b) the samples
  // closest to it (weight > 0.75) leave a mean square residual at most 8
  // times what their cells leave on a good fit; all 1 except under
  // ErrorNorm::kRobust.
  std::vector<uint8_t> point_visible;
  // Per landmark (num_points entries): test (a) alone, so point_visible[k]
  // <= point_supported[k]; all 1 except under ErrorNorm::kRobust. The
  // tracker's drift check judges the landmarks with 0 here, whose
  // neighbourhood the fit did not see.
  std::vector<uint8_t> point_supported;
};

namespace internal {
struct FitScratch;
}

// Per-thread scratch memory of a Fitter; reuse it across calls. It adapts
// to whichever model it is used with (keyed by the model's identity). A
// moved-from workspace may only be destroyed or assigned to.
class FitWorkspace {
 public:
  FitWorkspace();
  ~FitWorkspace();
  FitWorkspace(FitWorkspace&&) noexcept;
  FitWorkspace& operator=(FitWorkspace&&) noexcept;

 private:
  friend class Fitter;
  std::unique_ptr<internal::FitScratch> scratch_;
};

// Thread safety: Fit() is const; concurrent calls need one FitWorkspace each.
class Fitter {
 public:
  explicit Fitter(const Model& model, const FitOptions& options = {});
  const Model& model() const { return model_; }
  const FitOptions& options() const { return options_; }

  // Fits from `start`, coarse to fine. Allocation-free after the first call
  // with the same workspace and result (they keep their buffers).
  void Fit(const ImagePyramid& pyramid, const FitState& start,
           FitWorkspace& workspace, FitResult* result) const;
  // Same, with options overriding the fitter's.
  void Fit(const ImagePyramid& pyramid, const FitState& start,
           const FitOptions& options, FitWorkspace& workspace,
           FitResult* result) const;
  // Convenience for one-off fits (allocates).
  FitResult Fit(const cv::Mat& image, const FitState& start) const;

 private:
  Model model_;
  FitOptions options_;
};

}  // namespace aam
