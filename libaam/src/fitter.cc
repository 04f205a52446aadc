#include "aam/fitter.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Dense>

#include "aam/error.h"
#include "level_evaluator.h"
#include "model_data.h"
#include "procrustes.h"
#include "project_out.h"

namespace aam {

namespace {
// The presence test under robust norms (see Fitter::Fit's end).
constexpr double kInlierCutoff = 3.5;  // residual cutoff, in threshold sd's
constexpr double kMinInliers = 0.5;    // fraction of samples (Huber, Lorentzian)
// ErrorNorm::kRobust solves on the inliers when at least this many are.
constexpr double kMinUpdateInliers = 0.3;
// ErrorNorm::kRobust's presence on the margin: a fit whose visible fraction
// is within kMarginVisible of FitOptions::min_visible_fraction must also
// have its whole cost E (the outlying cells' truncated share included)
// within kMarginCost of the threshold. A track sliding off a partly hidden
// object loses visible cells as it goes and gains cost, while the error
// over the cells still seen stays within the threshold (the slow slides
// under textured clutter at 40 % hidden: 2.1-2.8 px off at visible
// fractions 0.50-0.55 and E 0.72-1.06 x the threshold, on the seeds
// 105-296 of bench_occlusion_seeds, where the values were read; tuned at
// FitOptions::quality_factor 1, the tracker's). Checked
// on the fresh seeds 297-488: 40 % wrong frames 7 -> 2, lost frames at
// 40 % 3317 -> 6867 (allowed there), lighting unchanged within 1 sequence;
// the 20 % kinds never reach the margin (README "Occlusion and lighting").
constexpr double kMarginVisible = 0.06;
constexpr double kMarginCost = 0.65;
}  // namespace

using internal::ClampParams;
using internal::LevelEvaluator;
using internal::LevelModel;
using internal::ModelData;
using internal::PoseIncrement;

const char* TerminationName(Termination t) {
  switch (t) {
    case Termination::kConverged: return "converged";
    case Termination::kMaxIterations: return "max-iterations";
    case Termination::kNoImprovement: return "no-improvement";
    case Termination::kOutsideImage: return "outside-image";
  }
  return "?";
}

int FitResult::total_iterations() const {
  int n = 0;
  for (int i : iterations_per_level) n += i;
  return n;
}

void FitOptions::Validate() const {
  if (max_iterations < 0 || max_iterations > 10000)
    throw Error("FitOptions.max_iterations must be in [0, 10000], got " + std::to_string(max_iterations));
  if (coarsest_level < -1) throw Error("FitOptions.coarsest_level must be >= -1");
  if (finest_level < 0) throw Error("FitOptions.finest_level must be >= 0");
  if (coarsest_level >= 0 && coarsest_level < finest_level)
    throw Error("FitOptions.coarsest_level must be >= finest_level");
  if (step_halvings < 0 || step_halvings > 30)
    throw Error("FitOptions.step_halvings must be in [0, 30], got " + std::to_string(step_halvings));
  if (!(min_relative_decrease >= 0 && min_relative_decrease < 1))
    throw Error("FitOptions.min_relative_decrease must be in [0, 1)");
  if (!(robust_scale > 0 && std::isfinite(robust_scale))) throw Error("FitOptions.robust_scale must be > 0");
  if (!(quality_factor > 0 && std::isfinite(quality_factor))) throw Error("FitOptions.quality_factor must be > 0");
  if (!(min_visible_fraction >= 0 && min_visible_fraction <= 1))
    throw Error("FitOptions.min_visible_fraction must be in [0, 1]");
  if (!(param_limit_sigma > 0 && std::isfinite(param_limit_sigma)))
    throw Error("FitOptions.param_limit_sigma must be > 0");
  if (refine_iterations < 0 || refine_iterations > 1000)
    throw Error("FitOptions.refine_iterations must be in [0, 1000]");
  if (refine_texture_modes < -1) throw Error("FitOptions.refine_texture_modes must be >= -1");
  if (!(refine_shape_prior >= 0 && std::isfinite(refine_shape_prior)))
    throw Error("FitOptions.refine_shape_prior must be >= 0");
  if (refine_polish_iterations < 0 || refine_polish_iterations > 1000)
    throw Error("FitOptions.refine_polish_iterations must be in [0, 1000]");
}

namespace internal {

struct FitScratch {
  uint64_t model_identity = 0;  // the model the buffers below are sized for
  // Per level: the evaluator on the accepted state, and the one a trial
  // step is evaluated on (swapped when the step is accepted, so a rejected
  // step never has to re-sample the accepted state).
  std::vector<LevelEvaluator> evaluators, trial_evaluators;
  // Per level: current and trial parameters, the predicted update, and the
  // map that carries c to the next finer level (least squares on shape).
  std::vector<Eigen::VectorXd> cur, trial;
  std::vector<Eigen::VectorXf> dp;
  std::vector<Eigen::MatrixXd> to_finer;  // [l]: p_{l-1} x p_l
  // FitState.params are level-0 parameters; these carry them to and from
  // level l through the shape they produce (least squares on Eq. (7)).
  std::vector<Eigen::MatrixXd> from_level0, to_level0;
  // The predictors of Eq. (10) row-major: (4 + p) dot products with the
  // residual, contiguous and vectorised, instead of a column-major
  // matrix-vector product over thousands of 6-element columns.
  std::vector<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> predictors;
  // ErrorNorm::kRobust: the Jacobian the predictor inverts, J^T = (R R^T)^-1 R
  // (exact for the fixed Jacobian, R = (J^T J)^-1 J^T; for the regression
  // predictor the J whose least-squares solution R is), row-major (4 + p) x m,
  // and J^T J. The weighted step is (J^T W J)^-1 J^T W dg, J^T W J = J^T J
  // minus the outliers' outer products.
  struct RobustLevel {
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jacobian_t;
    Eigen::MatrixXd jtj;
    // The solve's buffers, sized (4 + p).
    Eigen::MatrixXf outer;
    Eigen::MatrixXd hessian;
    Eigen::VectorXf rhs_f;
    Eigen::VectorXd rhs, step;
    Eigen::LDLT<Eigen::MatrixXd> ldlt;
  };
  std::vector<RobustLevel> robust;  // per level, made by PrepareRobust
  Eigen::MatrixXf gathered;  // (4 + p) x m: the outliers' (or inliers') Jacobian columns
  // The project-out stage at level 0 works on the shape parameters b_s:
  // b_s = Phi_s^T S c, and back by least squares on the shape.
  // Its steepest-descent images and tables cost more than a fit without the
  // stage: they are made when a stage first runs on this workspace.
  ProjectOutRefiner refiner;
  bool refiner_ready = false;
  Eigen::VectorXd shape_params;
  Eigen::MatrixXd shape_params_from_params, params_from_shape_params;

  void Prepare(const ModelData& m) {
    if (model_identity == m.identity && m.identity != 0) return;
    model_identity = 0;  // claimed only once every buffer fits (Prepare may throw)
    refiner_ready = false;  // made by the first project-out stage (RefineProjectOut)
    const size_t L = m.levels.size();
    evaluators.resize(L);
    trial_evaluators.resize(L);
    cur.resize(L);
    trial.resize(L);
    dp.resize(L);
    to_finer.resize(L);
    from_level0.resize(L);
    to_level0.resize(L);
    predictors.resize(L);
    robust.resize(L);
    robust_ready = false;
    auto shape_map = [](const Eigen::MatrixXd& to, const Eigen::MatrixXd& from) {
      if (to.cols() == 0 || from.cols() == 0) return Eigen::MatrixXd(Eigen::MatrixXd::Zero(to.cols(), from.cols()));
      return Eigen::MatrixXd(to.colPivHouseholderQr().solve(from));
    };
    for (size_t l = 0; l < L; ++l) {
      const LevelModel& lm = m.levels[l];
      evaluators[l].Reset(m, static_cast<int>(l));
      trial_evaluators[l].Reset(m, static_cast<int>(l));
      predictors[l] = lm.predictor;
      const Eigen::Index np = lm.combined_eigenvalues.size();
      cur[l].setZero(np);
      trial[l].setZero(np);
      dp[l].setZero(np + 4);
      if (l > 0) to_finer[l] = shape_map(m.levels[l - 1].shape_from_params, lm.shape_from_params);
      from_level0[l] = shape_map(lm.shape_from_params, m.levels[0].shape_from_params);
      to_level0[l] = shape_map(m.levels[0].shape_from_params, lm.shape_from_params);
    }
    const Eigen::MatrixXd& s0 = m.levels[0].shape_from_params;
    shape_params.setZero(m.shape.modes.cols());
    shape_params_from_params = m.shape.modes.transpose() * s0;
    params_from_shape_params = shape_map(s0, m.shape.modes);
    model_identity = m.identity;
  }

  // ErrorNorm::kRobust's buffers, made by its first update (fits under the
  // other norms, such as Algorithm 1's many candidates, never pay for them).
  bool robust_ready = false;
  void PrepareRobust(const ModelData& m) {
    Eigen::Index max_q = 0, max_m = 0;
    for (size_t l = 0; l < m.levels.size(); ++l) {
      const Eigen::MatrixXd r = m.levels[l].predictor.cast<double>();
      const Eigen::MatrixXd rrt = r * r.transpose();
      const Eigen::MatrixXd jt = rrt.ldlt().solve(r);
      RobustLevel& rl = robust[l];
      rl.jacobian_t = jt.cast<float>();
      rl.jtj = jt * jt.transpose();
      const Eigen::Index q = jt.rows();
      rl.outer.setZero(q, q);
      rl.hessian.setZero(q, q);
      rl.rhs_f.setZero(q);
      rl.rhs.setZero(q);
      rl.step.setZero(q);
      rl.ldlt.compute(Eigen::MatrixXd::Identity(q, q));
      max_q = std::max(max_q, q);
      max_m = std::max(max_m, jt.cols());
    }
    gathered.setZero(max_q, max_m);
    robust_ready = true;
  }
};

}  // namespace internal

using internal::FitScratch;

FitWorkspace::FitWorkspace() : scratch_(std::make_unique<FitScratch>()) {}
FitWorkspace::~FitWorkspace() = default;
FitWorkspace::FitWorkspace(FitWorkspace&&) noexcept = default;
FitWorkspace& FitWorkspace::operator=(FitWorkspace&&) noexcept = default;

FitState StartFromBox(const Model& model, const Box& box) {
  if (!(box.width > 0 && box.height > 0) || !std::isfinite(box.x) || !std::isfinite(box.y))
    throw Error("StartFromBox: box must have positive, finite size");
  const Shape mean = model.ShapeInstance(0, Eigen::VectorXd());
  const Box mb = BoundingBox(mean);
  const double s = 0.5 * (box.width / mb.width + box.height / mb.height);
  FitState st;
  st.image_from_model = Similarity{s, 0, box.x + 0.5 * box.width - s * (mb.x + 0.5 * mb.width),
                                   box.y + 0.5 * box.height - s * (mb.y + 0.5 * mb.height)};
  st.params = Eigen::VectorXd::Zero(model.num_params(0));
  return st;
}

FitState StartFromShape(const Model& model, const Shape& shape_in_image) {
  if (shape_in_image.cols() != model.num_points())
    throw Error("StartFromShape: shape has " + std::to_string(shape_in_image.cols()) + " points, model has " +
                std::to_string(model.num_points()));
  if (!shape_in_image.allFinite()) throw Error("StartFromShape: shape is not finite");
  if (const double size = internal::RmsRadius(shape_in_image); !(size > 1e-12 && std::isfinite(size)))
    throw Error(size > 1e-12 ? "StartFromShape: the shape's size is not finite"
                             : "StartFromShape: the shape's points coincide (zero size)");
  const ModelData& d = internal::DataOf(model);
  const LevelModel& l0 = d.levels[0];
  FitState st;
  st.params = Eigen::VectorXd::Zero(model.num_params(0));
  // Alternate: pose from the current instance, parameters by least squares
  // on the shape part of Eq. (7).
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(l0.shape_from_params);
  for (int it = 0; it < 5; ++it) {
    Shape instance = model.ShapeInstance(0, st.params);
    st.image_from_model = AlignSimilarity(instance, shape_in_image);
    Shape in_model = Inverse(st.image_from_model) * shape_in_image;
    Eigen::VectorXd x = Eigen::Map<const Eigen::VectorXd>(in_model.data(), in_model.size()) - d.shape.mean;
    if (l0.shape_from_params.cols() > 0) st.params = qr.solve(x);
    internal::ClampParams(l0, 3.0, st.params);
  }
  return st;
}

Fitter::Fitter(const Model& model, const FitOptions& options) : model_(model), options_(options) {
  options_.Validate();
}

void Fitter::Fit(const ImagePyramid& pyramid, const FitState& start, FitWorkspace& workspace,
                 FitResult* result) const {
  Fit(pyramid, start, options_, workspace, result);
}

namespace {

// The levels one call fits, coarsest first.
struct LevelRange {
  int coarsest = 0, finest = 0;
};

LevelRange LevelsToFit(const ModelData& d, const ImagePyramid& pyramid, const FitOptions& o) {
  if (pyramid.levels() == 0) throw Error("Fitter: empty image pyramid");
  const int num_levels = static_cast<int>(d.levels.size());
  LevelRange r;
  r.coarsest = std::min(o.coarsest_level < 0 ? num_levels - 1 : o.coarsest_level,
                        std::min(num_levels, pyramid.levels()) - 1);
  r.finest = std::min(o.finest_level, r.coarsest);
  return r;
}

// Phase 1: the start's level-0 parameters carried to the coarsest level.
void StartAtCoarsest(const ModelData& d, const FitState& start, int coarsest, const FitOptions& o,
                     FitScratch& ws) {
  const Similarity& pose = start.image_from_model;
  if (!(pose.scale() > 0) || !std::isfinite(pose.scale()) || !std::isfinite(pose.tx) ||
      !std::isfinite(pose.ty))
    throw Error("Fitter: start pose must have positive, finite scale");
  Eigen::VectorXd& c0 = ws.cur[static_cast<size_t>(coarsest)];
  const Eigen::Index p0 = d.levels[0].combined_eigenvalues.size();
  if (start.params.size() != 0 && start.params.size() != p0)
    throw Error("Fitter: start has " + std::to_string(start.params.size()) +
                " parameters, the model has " + std::to_string(p0));
  if (start.params.size() == 0) c0.setZero();
  else if (coarsest == 0) c0 = start.params;
  else c0.noalias() = ws.from_level0[static_cast<size_t>(coarsest)] * start.params;
  ClampParams(d.levels[static_cast<size_t>(coarsest)], o.param_limit_sigma, c0);
}

struct LevelOutcome {
  double error = 0;    // E / m of the accepted state
  double inside = 1;   // fraction of samples inside the image
  Termination termination = Termination::kMaxIterations;
  int iterations = 0;
};

// E of the evaluator's last residual under the options' norm.
// `robust_cut`: kRobust's cell cut, set by the level's first evaluation
// (when <= 0) and then held.
// Evaluates the textures at (pose, c) for LevelError (under kRobust
// without the plain residual, which RobustError replaces).
void LevelEvaluate(LevelEvaluator& ev, const cv::Mat& img, const Similarity& pose, const Eigen::VectorXd& c,
                   const FitOptions& o) {
  if (o.norm == ErrorNorm::kRobust) ev.EvaluateTextures(img, pose, c);
  else ev.Evaluate(img, pose, c);
}

double LevelError(LevelEvaluator& ev, const FitOptions& o, double scale, double* robust_cut) {
  if (o.norm == ErrorNorm::kRobust) return ev.RobustError(robust_cut);
  return ev.Error(o.norm, scale);
}

// ErrorNorm::kRobust's update: weighted least squares on the inliers,
// dp = (J^T W J)^-1 J^T W dg. Without outliers it is R dg exactly.
void RobustUpdate(const ModelData& d, const LevelEvaluator& ev, size_t li, FitScratch& ws, Eigen::VectorXf& dp) {
  if (!ws.robust_ready) ws.PrepareRobust(d);
  const Eigen::VectorXf& w = ev.weights();
  const Eigen::Index m = w.size(), q = dp.size();
  FitScratch::RobustLevel& rl = ws.robust[li];
  const auto& jt = rl.jacobian_t;
  // All in, or too few in to solve on (a fit far off: every cell looks
  // outlying), the plain update.
  if (ev.inlier_fraction() >= 1.0 || ev.inlier_fraction() < kMinUpdateInliers || jt.cols() != m) {
    dp.noalias() = ws.predictors[li] * ev.residual();
    return;
  }
  // J^T W J from whichever set is smaller: J^T J minus the outliers, or
  // the inliers alone.
  const bool few_outliers = ev.inlier_fraction() >= 0.5;
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < m; ++i)
    if ((w(i) == 0.f) == few_outliers) ws.gathered.col(n++).head(q) = jt.col(i);
  auto g = ws.gathered.topLeftCorner(q, n);
  rl.outer.noalias() = g * g.transpose();
  Eigen::MatrixXd& h = rl.hessian;
  if (few_outliers) h = rl.jtj - rl.outer.cast<double>();
  else h = rl.outer.cast<double>();
  // A small ridge keeps parameters the inliers do not see at their value.
  h.diagonal().array() += 1e-6 * h.diagonal().maxCoeff() + 1e-12;
  rl.rhs_f.noalias() = jt * ev.weighted_residual();
  rl.rhs = rl.rhs_f.cast<double>();
  rl.ldlt.compute(h);
  rl.step = rl.ldlt.solve(rl.rhs);
  dp = rl.step.cast<float>();
}

// Phase 2, once per level: the search of section 2.4 from ws.cur[level] and
// `pose`, both updated in place. The evaluator is left on the accepted state.
LevelOutcome FitLevel(const ModelData& d, const LevelModel& lm, const cv::Mat& img, const FitOptions& o, size_t li,
                      FitScratch& ws, Similarity& pose) {
  LevelEvaluator& ev = ws.evaluators[li];
  LevelEvaluator& tv = ws.trial_evaluators[li];
  const Eigen::Index np = lm.combined_eigenvalues.size();
  Eigen::VectorXd& cur = ws.cur[li];
  Eigen::VectorXd& trial = ws.trial[li];
  Eigen::VectorXf& dp = ws.dp[li];
  const double scale = o.robust_scale * std::sqrt(std::max(lm.error_threshold, 1e-6));
  double robust_cut = 0;
  LevelEvaluate(ev, img, pose, cur, o);
  LevelOutcome out;
  out.error = LevelError(ev, o, scale, &robust_cut);
  out.inside = ev.inside_fraction();
  while (out.iterations < o.max_iterations) {
    if (out.inside < 0.5) { out.termination = Termination::kOutsideImage; break; }
    // Eq. (10): dp = R dg, then damped steps 1, 1/2, ..., 1/2^step_halvings.
    if (o.norm == ErrorNorm::kRobust) RobustUpdate(d, ev, li, ws, dp);
    else dp.noalias() = ws.predictors[li] * ev.weighted_residual();
    bool accepted = false;
    double rel = 0;
    double k = 1.0;
    for (int s = 0; s <= o.step_halvings && !accepted; ++s, k *= 0.5) {
      trial = cur - k * dp.tail(np).cast<double>();
      ClampParams(lm, o.param_limit_sigma, trial);
      const double inc[4] = {dp(0), dp(1), dp(2), dp(3)};
      const Similarity trial_pose = pose * Inverse(PoseIncrement(inc, k));
      LevelEvaluate(tv, img, trial_pose, trial, o);
      const double e = LevelError(tv, o, scale, &robust_cut);
      if (std::isfinite(e) && e < out.error) {
        rel = (out.error - e) / std::max(out.error, 1e-300);
        pose = trial_pose;
        cur.swap(trial);
        std::swap(ev, tv);
        out.error = e;
        out.inside = ev.inside_fraction();
        accepted = true;
      }
    }
    if (!accepted) {
      // ev is still on the accepted state (its shape, and under a robust
      // norm its residual, which the presence test reads).
      out.termination = Termination::kNoImprovement;
      break;
    }
    ++out.iterations;
    if (rel < o.min_relative_decrease) { out.termination = Termination::kConverged; break; }
  }
  return out;
}

// The landmarks of a shape vector in a level's pixels, in level-0 pixels.
void ShapeToImage(const Eigen::VectorXd& shape_in_level, int level, Shape& out) {
  const double up = std::ldexp(1.0, level);
  const Eigen::Index n = shape_in_level.size() / 2;
  out.resize(2, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    out(0, i) = shape_in_level(2 * i) * up;
    out(1, i) = shape_in_level(2 * i + 1) * up;
  }
}

// Phase 3 (optional): the project-out stage at level 0 on pose and b_s.
void RefineProjectOut(const ModelData& d, const cv::Mat& level0, const FitOptions& o, FitScratch& ws,
                      Similarity& pose, FitResult* result) {
  if (!ws.refiner_ready) {
    ws.refiner.Reset(d, 0);
    ws.refiner_ready = true;
  }
  const bool robust = o.norm == ErrorNorm::kRobust;
  internal::ProjectOutOptions po;
  po.max_iterations = o.refine_iterations;
  po.texture_modes = o.refine_texture_modes;
  po.shape_prior = o.refine_shape_prior;
  po.polish_iterations = o.refine_polish_iterations;
  po.shape_limit_sigma = o.param_limit_sigma;
  po.method = o.refine_method == FitOptions::RefineMethod::kFiniteDifference
                  ? internal::ProjectOutOptions::Method::kFiniteDifference
                  : internal::ProjectOutOptions::Method::kInverseCompositional;
  // Under the robust norm the stage leaves out the level-0 fit's outliers,
  // and the cells that took a plane (a highlight's halo): the stage fits
  // the raw residual, where the plane is still in. With them in, the
  // highlight's fits were 0.04 px worse on seeds 9-24 (bench_occlusion_seeds
  // window means 0.207 against 0.169 px) and lost 58 frames instead of 4
  // on seeds 73-104 (found by the review).
  if (robust) po.weights = &ws.evaluators[0].weights_without_halo();
  // The level-0 evaluator holds the accepted state's sampling: the stage's start.
  po.start_sampled = &ws.evaluators[0];
  ws.shape_params.noalias() = ws.shape_params_from_params * ws.cur[0];
  ProjectOutResult& r = result->project_out;
  r.ran = true;
  r.iterations = ws.refiner.Refine(level0, po, pose, ws.shape_params, &r.error);
  if (r.iterations > 0) {
    ShapeToImage(ws.refiner.shape_in_level(), 0, result->shape_in_image);
    ws.cur[0].noalias() = ws.params_from_shape_params * ws.shape_params;
  }
}

// Phase 4: presence. E against the learnt threshold. Under kRobust, E over
// the visible samples, at least min_visible_fraction of them (and on the
// margin of that fraction the whole E within kMarginCost); under Huber
// and Lorentzian, E over the inlier samples (|dg| within kInlierCutoff
// threshold sd's, at least kMinInliers of them), since the norm's own E
// saturates on outliers.
bool PassesQuality(const LevelModel& lf, LevelEvaluator& ev, const FitOptions& o, const LevelOutcome& last,
                   const FitResult& result) {
  if (result.termination == Termination::kOutsideImage || last.inside < 0.9) return false;
  double presence = last.error;
  if (o.norm == ErrorNorm::kRobust) {
    presence = ev.RobustInlierError(o.min_visible_fraction);
    if (ev.visible_fraction() < o.min_visible_fraction + kMarginVisible &&
        last.error > kMarginCost * result.error_threshold)
      return false;
  }
  else if (o.norm != ErrorNorm::kL2)
    presence = ev.InlierError(kInlierCutoff * std::sqrt(std::max(lf.error_threshold, 1e-12)), kMinInliers);
  return presence <= result.error_threshold;
}

}  // namespace

void Fitter::Fit(const ImagePyramid& pyramid, const FitState& start, const FitOptions& o,
                 FitWorkspace& workspace, FitResult* result) const {
  o.Validate();
  const ModelData& d = internal::DataOf(model_);
  FitScratch& ws = *workspace.scratch_;
  ws.Prepare(d);
  const LevelRange levels = LevelsToFit(d, pyramid, o);
  const bool robust = o.norm == ErrorNorm::kRobust;
  if (robust)  // before anything is written: `result` may hold `start`
    for (int level = levels.coarsest; level >= levels.finest; --level) {
      const size_t li = static_cast<size_t>(level);
      ws.evaluators[li].SetVisibilityPrior(start.visible.empty() ? nullptr : &start.visible);
      ws.trial_evaluators[li].CopyVisibilityPrior(ws.evaluators[li]);
    }
  StartAtCoarsest(d, start, levels.coarsest, o, ws);

  // A window's pyramid (BuildWindow): fitted in its pixels, reported in the image's.
  const double ox = pyramid.origin().x, oy = pyramid.origin().y;
  Similarity pose = start.image_from_model;
  pose.tx -= ox;
  pose.ty -= oy;
  result->iterations_per_level.assign(d.levels.size(), 0);
  result->termination = Termination::kMaxIterations;
  result->project_out = ProjectOutResult{};
  LevelOutcome last;
  for (int level = levels.coarsest; level >= levels.finest; --level) {
    const size_t li = static_cast<size_t>(level);
    if (level < levels.coarsest) ws.cur[li].noalias() = ws.to_finer[li + 1] * ws.cur[li + 1];
    last = FitLevel(d, d.levels[li], pyramid.level(level), o, li, ws, pose);
    result->iterations_per_level[li] = last.iterations;
    result->termination = last.termination;
  }
  const size_t fi = static_cast<size_t>(levels.finest);
  const LevelModel& lf = d.levels[fi];
  result->error_threshold = lf.error_threshold * o.quality_factor;
  ShapeToImage(ws.evaluators[fi].shape_in_level(), levels.finest, result->shape_in_image);

  LevelEvaluator& fe = ws.evaluators[fi];
  result->visible_fraction = robust ? fe.visible_fraction() : last.inside;
  fe.PointVisibility(robust, result->point_visible, result->point_supported);

  // (Under the robust norm, not on a fit too far off to have inliers to
  // refine on: the weighted stage would follow its few.)
  if (levels.finest == 0 && o.refine_iterations > 0 && std::isfinite(last.error) &&
      result->termination != Termination::kOutsideImage &&
      !(robust && ws.evaluators[0].inlier_fraction() < kMinUpdateInliers))
    RefineProjectOut(d, pyramid.level(0), o, ws, pose, result);

  if (robust && levels.finest == 0) fe.SampleVisibility(result->state.visible);
  else result->state.visible.clear();
  pose.tx += ox;
  pose.ty += oy;
  result->shape_in_image.row(0).array() += ox;
  result->shape_in_image.row(1).array() += oy;
  result->state.image_from_model = pose;
  if (levels.finest == 0) result->state.params = ws.cur[0];
  else result->state.params.noalias() = ws.to_level0[fi] * ws.cur[fi];
  result->error = last.error;
  const bool finite = std::isfinite(last.error) && result->shape_in_image.allFinite();
  if (!finite) {
    result->error = std::numeric_limits<double>::max();
    result->shape_in_image.setZero();
  }
  result->passed_quality = finite && PassesQuality(lf, ws.evaluators[fi], o, last, *result);
}

FitResult Fitter::Fit(const cv::Mat& image, const FitState& start) const {
  ImagePyramid pyramid;
  pyramid.Build(image, model_.num_levels(), model_.channels());
  FitWorkspace ws;
  FitResult r;
  Fit(pyramid, start, ws, &r);
  return r;
}

}  // namespace aam
