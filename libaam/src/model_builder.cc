#include "aam/model_builder.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <Eigen/Dense>

#include "aam/error.h"
#include "aam/fitter.h"
#include "level_evaluator.h"
#include "model_data.h"
#include "parallel.h"
#include "pca.h"
#include "piecewise_affine_warp.h"
#include "procrustes.h"
#include "texture.h"
#include "triangulation.h"
#include "update_predictor.h"

namespace aam {

using internal::LevelModel;
using internal::ModelData;

void BuildOptions::Validate() const {
  auto fraction = [](const char* name, double v) {
    if (!(v > 0 && v <= 1))
      throw Error(std::string("BuildOptions.") + name + " must be in (0, 1], got " + std::to_string(v));
  };
  if (levels < 0 || levels > 6)
    throw Error("BuildOptions.levels must be 0 (automatic) or in [1, 6], got " + std::to_string(levels));
  if (shape_variance != 0 && !(shape_variance > 0 && shape_variance <= 1))
    throw Error("BuildOptions.shape_variance must be 0 (automatic) or in (0, 1], got " +
                std::to_string(shape_variance));
  if (!(shape_mode_px > 0 && shape_mode_px <= 100))
    throw Error("BuildOptions.shape_mode_px must be in (0, 100], got " + std::to_string(shape_mode_px));
  fraction("texture_variance", texture_variance);
  fraction("combined_variance", combined_variance);
  auto cap = [](const char* name, int v) {
    if (v < 0 || v > 10000)
      throw Error(std::string("BuildOptions.") + name + " must be 0 (no cap) or in [1, 10000], got " +
                  std::to_string(v));
  };
  cap("max_shape_modes", max_shape_modes);
  cap("max_texture_modes", max_texture_modes);
  cap("max_combined_modes", max_combined_modes);
  if (!(reference_scale == 0 || (reference_scale >= 0.05 && reference_scale <= 8)))
    throw Error("BuildOptions.reference_scale must be 0 (automatic) or in [0.05, 8], got " +
                std::to_string(reference_scale));
  if (texture_pixel_budget < 400 || texture_pixel_budget > 4000000)
    throw Error("BuildOptions.texture_pixel_budget must be in [400, 4000000], got " +
                std::to_string(texture_pixel_budget));
  if (threads < 0 || threads > 256) throw Error("BuildOptions.threads must be in [0, 256]");
  if (const std::string problem = ModelNameProblem(name); !problem.empty())
    throw Error("BuildOptions.name '" + name + "' " + problem);
}

namespace {

constexpr double kPi = 3.14159265358979323846;

// The fewest texture pixels a level may sample. Each pixel is one equation
// for the 4 pose and p model parameters the level estimates (p is rarely
// above 20), after normalisation has used two: five equations per unknown
// needs about 5 x 20 = 100. Below that a level neither fits nor detects
// (the cassette at level 3 of 4 has a few pixels and never finds it).
constexpr int kMinTexturePixels = 100;
// Shape variance (model units, RMS radius 1) below which the training
// shapes are one shape: 1e-12 is a landmark spread of 1e-6 of the object's
// size, a thousandth of a pixel on a 1000-pixel object, i.e. rounding.
constexpr double kMinShapeVariance = 1e-12;

void CheckTrainingSet(const TrainingSet& t) {
  if (t.samples.size() < 2)
    throw Error("model building needs at least two annotated images, got " + std::to_string(t.samples.size()));
  const Eigen::Index n = t.samples[0].points.cols();
  for (const TrainingSample& s : t.samples) {
    const std::string name = s.name.empty() ? std::string("<unnamed sample>") : s.name;
    if (s.image.empty()) throw Error(name + ": image is empty");
    if (s.image.depth() != CV_8U || (s.image.channels() != 1 && s.image.channels() != 3))
      throw Error(name + ": image must be 8-bit grey or BGR");
    if (s.points.cols() != n)
      throw Error(name + ": has " + std::to_string(s.points.cols()) + " landmarks, the first sample has " +
                  std::to_string(n));
    if (!s.points.allFinite()) throw Error(name + ": landmarks are not finite");
    for (Eigen::Index i = 0; i < n; ++i) {
      if (s.points(0, i) < 0 || s.points(1, i) < 0 || s.points(0, i) > s.image.cols - 1 ||
          s.points(1, i) > s.image.rows - 1)
        throw Error(name + ": landmark " + std::to_string(i) + " lies outside the image");
    }
    const double radius = internal::RmsRadius(s.points);
    if (radius < 2.0) throw Error(name + ": landmarks are (nearly) coincident");
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < i; ++j)
        if ((s.points.col(i) - s.points.col(j)).norm() < 1e-6 * radius)
          throw Error(name + ": landmarks " + std::to_string(j) + " and " + std::to_string(i) + " coincide");
    // All landmarks on one line: the smaller principal spread is ~0.
    const Eigen::Matrix2Xd c = s.points.colwise() - s.points.rowwise().mean();
    const Eigen::Matrix2d cov = c * c.transpose() / static_cast<double>(n);
    const Eigen::Vector2d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues();
    if (ev(0) < 1e-6 * ev(1)) throw Error(name + ": landmarks are collinear");
  }
  if (n < 3) throw Error("model building needs at least three landmarks");
}


// Per level: map the mean shape into a reference frame with a 1-pixel margin.
void SetupReferenceFrame(const ModelData& d, LevelModel& lm, double ref_scale) {
  Shape mean = Eigen::Map<const Shape>(d.shape.mean.data(), 2, d.num_points);
  Box b = BoundingBox(mean);
  lm.ref_scale = ref_scale;
  lm.ref_offset = Eigen::Vector2d(1.0 - ref_scale * b.x, 1.0 - ref_scale * b.y);
  Shape verts = (ref_scale * mean).colwise() + lm.ref_offset;
  const int w = static_cast<int>(std::ceil(ref_scale * b.width)) + 3;
  const int h = static_cast<int>(std::ceil(ref_scale * b.height)) + 3;
  lm.warp = internal::BuildWarpTable(verts, d.triangles, w, h);
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t k = static_cast<size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  return v[k];
}

// The texture error E / m that an image outside the training set leaves
// under the texture model, estimated by cross-validation: each fold of
// samples (at most 10 folds) is reconstructed by the PCA of the others,
// kept to the same variance fraction. Training fits are of the very images
// the model was built from, and with a few of them the model reproduces
// each almost exactly, so their own errors say little about a new frame.
std::vector<double> HeldOutTextureErrors(const Eigen::MatrixXf& textures, double variance_fraction,
                                         int max_modes) {
  const int N = static_cast<int>(textures.cols());
  std::vector<double> errors;
  if (N < 2) return errors;
  const int folds = std::min(N, 10);
  const double m = static_cast<double>(textures.rows());
  for (int f = 0; f < folds; ++f) {
    std::vector<int> in, out;
    for (int i = 0; i < N; ++i) (i % folds == f ? out : in).push_back(i);
    Eigen::MatrixXd train(textures.rows(), static_cast<Eigen::Index>(in.size()));
    for (size_t k = 0; k < in.size(); ++k) train.col(static_cast<Eigen::Index>(k)) = textures.col(in[k]).cast<double>();
    // One sample left in: a model of its texture alone, no modes.
    internal::Pca pca;
    if (in.size() >= 2) pca = internal::ComputePca(train, variance_fraction, max_modes);
    else pca.mean = train.col(0);
    for (int i : out) {
      Eigen::VectorXd r = textures.col(i).cast<double>() - pca.mean;
      if (pca.modes.cols() > 0) r -= pca.modes * (pca.modes.transpose() * r);
      errors.push_back(r.squaredNorm() / m);
    }
  }
  return errors;
}

// The options with reference_scale and levels chosen where they are 0: the
// scale from the texture-pixel budget (pixels scale with its square), the
// levels from what the coarsest level keeps, both from the mean shape.
BuildOptions ChooseScaleAndLevels(const ModelData& d, const BuildOptions& options) {
  constexpr int kMinCoarsestPixels = 400, kMaxAutoLevels = 4;
  constexpr double kMinCoarsestRadiusPx = 10;
  BuildOptions o = options;
  auto pixels_at = [&](double reference_scale) {
    LevelModel probe;
    SetupReferenceFrame(d, probe, d.mean_size * reference_scale);
    return probe.warp.num_pixels();
  };
  if (o.reference_scale == 0) {
    const int full = pixels_at(1.0);
    o.reference_scale = full <= o.texture_pixel_budget
                            ? 1.0
                            : std::max(0.05, std::sqrt(static_cast<double>(o.texture_pixel_budget) / full));
    // The frame's margin and rounding: step down until the budget holds.
    while (o.reference_scale > 0.05 && pixels_at(o.reference_scale) > o.texture_pixel_budget)
      o.reference_scale = std::max(0.05, o.reference_scale * 0.98);
  }
  if (o.levels == 0) {
    const int level0 = pixels_at(o.reference_scale);
    o.levels = 1;
    while (o.levels < kMaxAutoLevels && level0 / std::pow(4.0, o.levels) >= kMinCoarsestPixels &&
           d.mean_size * std::ldexp(1.0, -o.levels) >= kMinCoarsestRadiusPx)
      ++o.levels;
  }
  return o;
}

// Measures, for one level, how far the fitter converges from (translation,
// scale, rotation), and learns the E threshold between converged fits and
// fits that ended off the object.
// `draft` is the model as built so far (a frozen copy); the results go to
// `lm`, the same level of the data that is frozen at the end.
void Calibrate(const Model& draft, int level, const std::vector<ImagePyramid>& pyramids,
               const std::vector<Similarity>& poses, const std::vector<Eigen::VectorXd>& params_level0,
               uint32_t seed, int threads, const std::vector<double>& held_out, LevelModel& lm) {
  FitOptions fo;
  fo.coarsest_level = level;
  fo.finest_level = level;
  fo.max_iterations = 15;
  Fitter fitter(draft, fo);
  // A start converges from level L when the fit from there on down to level
  // 0 settles where the fit from the truth does: a coarse level only has to
  // hand the finer ones a start inside their basins (Algorithm 1 spaces its
  // grid by the coarsest level's ranges and then fits coarse to fine).
  // Judging the level's own fit against the same 0.06 instead asked more of
  // its few pixels than the finer levels need: the IMM faces' default model
  // measured 5 % of the radius at level 2, and the search tried 169 092
  // starts per image. The E threshold is still the level's own (below).
  FitOptions fine = fo;
  fine.finest_level = 0;
  const Fitter to_fine(draft, fine);
  const int ns = std::min<int>(static_cast<int>(pyramids.size()), 40);
  const double kTol = 0.06;  // RMS point error, model units (RMS radius = 1)
  enum Kind { kTrans, kScale, kRot, kFar };
  struct Trial { Kind kind; double amount; double angle; int sample; };
  const std::vector<double> trans = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8};
  const std::vector<double> scales = {0.05, 0.1, 0.15, 0.2, 0.25, 0.3};
  const std::vector<double> rots = {5, 10, 15, 20, 25, 30};
  std::vector<Trial> trials;
  std::mt19937 rng(seed * 31u + static_cast<uint32_t>(level));
  std::uniform_real_distribution<double> ang(0, 2 * kPi);
  for (int s = 0; s < ns; ++s) {
    for (double t : trans) for (int r = 0; r < 3; ++r) trials.push_back({kTrans, t, ang(rng), s});
    for (double t : scales) for (double sg : {-1.0, 1.0}) trials.push_back({kScale, sg * t, 0, s});
    for (double t : rots) for (double sg : {-1.0, 1.0}) trials.push_back({kRot, sg * t * kPi / 180, 0, s});
    for (int r = 0; r < 4; ++r) trials.push_back({kFar, 1.6 + 0.4 * r, ang(rng), s});
  }
  // Where the fitter settles when started at each sample's true parameters:
  // convergence is judged against that (the basin of the optimum), not
  // against the annotation, which a compact model cannot reproduce exactly.
  std::vector<Shape> settled(static_cast<size_t>(ns)), settled_fine(static_cast<size_t>(ns));
  std::vector<FitWorkspace> wss(static_cast<size_t>(internal::ResolveThreads(threads)));
  internal::ParallelFor(ns, static_cast<int>(wss.size()), [&](int s, int w) {
    const FitState truth{poses[static_cast<size_t>(s)], params_level0[static_cast<size_t>(s)]};
    FitResult r;
    fitter.Fit(pyramids[static_cast<size_t>(s)], truth, wss[static_cast<size_t>(w)], &r);
    settled[static_cast<size_t>(s)] = r.shape_in_image;
    if (level > 0) to_fine.Fit(pyramids[static_cast<size_t>(s)], truth, wss[static_cast<size_t>(w)], &r);
    settled_fine[static_cast<size_t>(s)] = r.shape_in_image;
  });
  // errors: the level's own fit (for the E threshold); converged_errors: the
  // fit on down to level 0 (for the ranges); the same at level 0.
  std::vector<double> errors(trials.size()), final_e(trials.size()), converged_errors(trials.size());
  internal::ParallelFor(static_cast<int>(trials.size()), static_cast<int>(wss.size()), [&](int i, int w) {
    const Trial& tr = trials[static_cast<size_t>(i)];
    const Similarity& truth = poses[static_cast<size_t>(tr.sample)];
    Similarity dpose;
    if (tr.kind == kTrans || tr.kind == kFar)
      dpose = Similarity{1, 0, tr.amount * std::cos(tr.angle), tr.amount * std::sin(tr.angle)};
    else if (tr.kind == kScale)
      dpose = Similarity{1 + tr.amount, 0, 0, 0};
    else
      dpose = Similarity::FromScaleRotation(1, tr.amount);
    FitState start{truth * dpose, params_level0[static_cast<size_t>(tr.sample)]};
    FitResult r;
    fitter.Fit(pyramids[static_cast<size_t>(tr.sample)], start, wss[static_cast<size_t>(w)], &r);
    const Shape& target = settled[static_cast<size_t>(tr.sample)];
    double rms = std::sqrt((r.shape_in_image - target).colwise().squaredNorm().mean());
    errors[static_cast<size_t>(i)] = rms / truth.scale();
    final_e[static_cast<size_t>(i)] = r.error;
    if (level > 0) {
      // Only the range amounts need the fit on down (not the far trials).
      if (tr.kind == kFar) {
        converged_errors[static_cast<size_t>(i)] = errors[static_cast<size_t>(i)];
        return;
      }
      to_fine.Fit(pyramids[static_cast<size_t>(tr.sample)], start, wss[static_cast<size_t>(w)], &r);
      const Shape& fine_target = settled_fine[static_cast<size_t>(tr.sample)];
      rms = std::sqrt((r.shape_in_image - fine_target).colwise().squaredNorm().mean());
    }
    converged_errors[static_cast<size_t>(i)] = rms / truth.scale();
  });
  auto range = [&](Kind k, const std::vector<double>& amounts, double unit) {
    double best = 0;
    for (double a : amounts) {
      int ok = 0, total = 0;
      for (size_t i = 0; i < trials.size(); ++i) {
        if (trials[i].kind != k || std::abs(std::abs(trials[i].amount) - a * unit) > 1e-9) continue;
        ++total;
        ok += converged_errors[i] < kTol;
      }
      if (total == 0 || ok < 0.9 * total) break;
      best = a * unit;
    }
    return best;
  };
  lm.convergence_translation = std::max(0.05, range(kTrans, trans, 1.0));
  lm.convergence_scale = std::max(0.02, range(kScale, scales, 1.0));
  lm.convergence_rotation = std::max(2 * kPi / 180, range(kRot, rots, kPi / 180));
  std::vector<double> good, bad;
  for (size_t i = 0; i < trials.size(); ++i) {
    if (errors[i] < kTol) good.push_back(final_e[i]);
    else if (errors[i] > 0.5) bad.push_back(final_e[i]);
  }
  // A converged fit on a new image leaves at least the texture error of an
  // image the model has not seen (the held-out estimate), which with a few
  // training images is far above their own fits' (4 frames of a face: 1e-4
  // against 0.08).
  const double e_good = std::max({Percentile(good, 0.95), Percentile(held_out, 0.95), 1e-4});
  const double e_bad = bad.empty() ? 1.0 : Percentile(bad, 0.05);
  // Training fits are noise-free and of the very images the model was built
  // from; new images fit worse. The threshold therefore leans towards the
  // failed population: e_good^0.3 e_bad^0.7 (log-space), never below 3 e_good.
  double thr = std::pow(e_good, 0.3) * std::pow(std::max(e_bad, e_good), 0.7);
  thr = std::max(thr, 3.0 * e_good);
  lm.error_threshold = std::min(thr, 1.5);
}

}  // namespace

Model BuildModel(const TrainingSet& training, const BuildOptions& options, const BuildProgress& progress) {
  options.Validate();
  CheckTrainingSet(training);
  auto report = [&](const std::string& stage, double f) { if (progress) progress(stage, f); };
  const int threads = internal::ResolveThreads(options.threads);
  const int N = static_cast<int>(training.samples.size());
  ModelData d;
  d.num_points = static_cast<int>(training.samples[0].points.cols());
  d.channels = options.colour ? 3 : 1;
  d.num_samples = N;
  d.predictor = options.predictor;
  d.name = options.name;
  if (training.topology.size() == static_cast<size_t>(d.num_points)) d.topology = training.topology;

  // Section 2.1: Procrustes alignment, then the shape PCA of Eq. (2).
  report("shape model", 0.0);
  std::vector<Shape> shapes;
  double size_sum = 0;
  for (const TrainingSample& s : training.samples) {
    shapes.push_back(s.points);
    size_sum += internal::RmsRadius(s.points);
  }
  d.mean_size = size_sum / N;
  internal::ProcrustesResult gpa = internal::GeneralisedProcrustes(shapes);
  // The aligned shapes have RMS radius 1, so a mode of eigenvalue l moves the
  // n landmarks by sqrt(l / n) * mean_size pixels (RMS) at one standard
  // deviation.
  const double min_mode_px = options.shape_variance == 0 ? options.shape_mode_px : 0;
  const double min_eigenvalue = d.num_points * (min_mode_px / d.mean_size) * (min_mode_px / d.mean_size);
  internal::Pca shape_pca = internal::ComputePca(
      gpa.aligned, options.shape_variance == 0 ? 1.0 : options.shape_variance, options.max_shape_modes, min_eigenvalue);
  // A set that varies, but by less than shape_mode_px: its largest mode.
  if (shape_pca.modes.cols() == 0 && min_eigenvalue > 0) shape_pca = internal::ComputePca(gpa.aligned, 1.0, 1);
  // Identical shapes (after alignment) give no shape mode: a model that
  // cannot deform, whose predictor has nothing to learn from.
  if (shape_pca.modes.cols() == 0 || !(shape_pca.total_variance > kMinShapeVariance))
    throw Error("model building: the " + std::to_string(N) +
                " training shapes have no shape variation after Procrustes alignment (all the same shape "
                "up to position, scale and rotation); annotate images that show the object's variation");
  d.shape.mean = shape_pca.mean;
  d.shape.modes = shape_pca.modes;
  d.shape.eigenvalues = shape_pca.eigenvalues;
  d.shape.total_variance = shape_pca.total_variance;
  const Eigen::Index ts = d.shape.modes.cols();
  Eigen::MatrixXd bs = d.shape.modes.transpose() * (gpa.aligned.colwise() - d.shape.mean);  // ts x N

  // Section 2.2: the reference frame and its triangulation.
  Shape mean = Eigen::Map<const Shape>(d.shape.mean.data(), 2, d.num_points);
  d.triangles = internal::ModelSurfaceTriangles(mean, internal::DelaunayTriangulation(mean), d.topology,
                                                options.surface);

  // The reference scale and the level count, when left to the builder.
  const BuildOptions o = ChooseScaleAndLevels(d, options);

  std::vector<ImagePyramid> pyramids(static_cast<size_t>(N));
  internal::ParallelFor(N, threads, [&](int i, int) {
    pyramids[static_cast<size_t>(i)].Build(training.samples[static_cast<size_t>(i)].image, o.levels, d.channels);
  });

  // Every level's reference frame first, so that too many levels for the
  // object's size fail before any texture is sampled.
  d.levels.resize(static_cast<size_t>(o.levels));
  for (int level = 0; level < o.levels; ++level) {
    LevelModel& lm = d.levels[static_cast<size_t>(level)];
    SetupReferenceFrame(d, lm, d.mean_size * o.reference_scale * std::ldexp(1.0, -level));
    if (lm.warp.num_pixels() < kMinTexturePixels)
      throw Error("model building: level " + std::to_string(level) + " of " + std::to_string(o.levels) +
                  " samples " + std::to_string(lm.warp.num_pixels()) + " texture pixels (reference frame " +
                  std::to_string(lm.warp.width) + "x" + std::to_string(lm.warp.height) + "), fewer than the " +
                  std::to_string(kMinTexturePixels) + " a level needs; use fewer levels or a larger " +
                  "reference scale");
  }

  std::vector<std::vector<Eigen::VectorXd>> level_params(static_cast<size_t>(o.levels));
  std::vector<Similarity> poses(static_cast<size_t>(N));
  std::vector<std::vector<double>> held_out(static_cast<size_t>(o.levels));
  for (int level = 0; level < o.levels; ++level) {
    const double lf = static_cast<double>(level) / o.levels;
    LevelModel& lm = d.levels[static_cast<size_t>(level)];
    const int m = lm.warp.num_pixels() * d.channels;

    // Eq. (3)-(4): sample every image under its annotated shape, normalise, PCA.
    report("texture model", lf);
    Eigen::MatrixXf textures(m, N);
    const double down = std::ldexp(1.0, -level);
    internal::ParallelFor(N, threads, [&](int i, int) {
      Eigen::VectorXd xy(2 * d.num_points);
      const Shape& pts = training.samples[static_cast<size_t>(i)].points;
      for (int k = 0; k < d.num_points; ++k) {
        xy(2 * k) = pts(0, k) * down;
        xy(2 * k + 1) = pts(1, k) * down;
      }
      internal::SampleTexture(lm.warp, d.triangles, xy.data(), pyramids[static_cast<size_t>(i)].level(level),
                              textures.col(i).data());
    });
    internal::NormaliseTrainingTextures(textures);
    held_out[static_cast<size_t>(level)] = HeldOutTextureErrors(textures, o.texture_variance, o.max_texture_modes);
    internal::Pca tex_pca = internal::ComputePca(textures.cast<double>(), o.texture_variance, o.max_texture_modes);
    lm.texture_mean = tex_pca.mean.cast<float>();
    lm.texture_modes = tex_pca.modes.cast<float>();
    lm.texture_eigenvalues = tex_pca.eigenvalues;
    lm.texture_total_variance = tex_pca.total_variance;
    const Eigen::Index tg = tex_pca.modes.cols();
    Eigen::MatrixXd bg = tex_pca.modes.transpose() * (textures.cast<double>().colwise() - tex_pca.mean);

    // Eq. (5)-(6): Ws = r I with r^2 = sum(lambda_g) / sum(lambda_s).
    const double sum_s = d.shape.eigenvalues.sum(), sum_g = tex_pca.eigenvalues.sum();
    const double r = (sum_s > 0 && sum_g > 0) ? std::sqrt(sum_g / sum_s) : 1.0;
    if (level == 0) d.ws = r;
    const double ws = d.ws;  // one weighting for all levels keeps c comparable
    Eigen::MatrixXd b(ts + tg, N);
    b.topRows(ts) = ws * bs;
    b.bottomRows(tg) = bg;
    report("combined model", lf);
    internal::Pca comb = internal::ComputePca(b, o.combined_variance, o.max_combined_modes);
    lm.combined_modes = comb.modes;
    lm.combined_eigenvalues = comb.eigenvalues;
    lm.combined_total_variance = comb.total_variance;
    // Eq. (7)-(8): x = mean + Phi_s Ws^-1 Q_s c, g = mean + Phi_g Q_g c.
    lm.shape_from_params = d.shape.modes * (comb.modes.topRows(ts) / ws);
    lm.texture_from_params = (tex_pca.modes * comb.modes.bottomRows(tg)).cast<float>();
    const Eigen::Index np = comb.modes.cols();
    lm.predictor = Eigen::MatrixXf::Zero(4 + np, m);

    // The training samples' own parameters: c = Q^T b, pose by alignment.
    level_params[static_cast<size_t>(level)].resize(static_cast<size_t>(N));
    std::vector<internal::PredictorSample> ps(static_cast<size_t>(N));
    for (int i = 0; i < N; ++i) {
      Eigen::VectorXd c = comb.modes.transpose() * b.col(i);
      level_params[static_cast<size_t>(level)][static_cast<size_t>(i)] = c;
      Eigen::VectorXd x = d.shape.mean + lm.shape_from_params * c;
      Shape inst = Eigen::Map<const Shape>(x.data(), 2, d.num_points);
      Similarity pose = AlignSimilarity(inst, training.samples[static_cast<size_t>(i)].points);
      if (level == 0) poses[static_cast<size_t>(i)] = pose;
      ps[static_cast<size_t>(i)] = {&pyramids[static_cast<size_t>(i)], pose, c};
    }

    // Eq. (10): the update predictor of this level.
    report(o.predictor == Predictor::kRegression ? "regression" : "jacobian", lf + 0.3 / o.levels);
    const internal::Perturbations pt = internal::DefaultPerturbations(level);
    lm.predictor = o.predictor == Predictor::kRegression
                       ? internal::BuildRegressionPredictor(d, level, ps, pt, o.seed, threads)
                       : internal::BuildJacobianPredictor(d, level, ps, pt, threads);
    if (!lm.predictor.allFinite()) throw Error("model building: the update predictor is not finite");
  }

  // Convergence ranges and presence thresholds, from fits on the training
  // set, on a frozen draft: each level's calibration fits that level alone
  // and reads none of the values calibration writes, so one draft serves
  // every level, and the model itself is frozen once, complete.
  const Model draft = internal::Freeze(d);
  for (int level = 0; level < o.levels; ++level) {
    report("calibration", 0.8 + 0.2 * level / o.levels);
    Calibrate(draft, level, pyramids, poses, level_params[0], o.seed, threads, held_out[static_cast<size_t>(level)], d.levels[static_cast<size_t>(level)]);
  }
  report("done", 1.0);
  return internal::Freeze(std::move(d));
}

int EffectiveThreads(int requested) { return internal::ResolveThreads(requested); }

}  // namespace aam
