#define EIGEN_RUNTIME_NO_MALLOC
// Release builds define NDEBUG, which compiles eigen_assert (and with it the
// EIGEN_RUNTIME_NO_MALLOC check) away; keep it live in this file.
#undef NDEBUG
// Tests of the AAM search (libaam/include/aam/fitter.h) on the synthetic
// cassette sequence, whose landmarks are exact.
#include "aam/fitter.h"

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <new>
#include <numbers>
#include <random>

#include <malloc.h>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "aam/error.h"
#include "aam/initialiser.h"
#include "level_evaluator.h"
#include "model_data.h"
#include "synthetic.h"
#include "test_util.h"

#include "alloc_counter.h"

using aam::test::g_allocations;
using aam::test::g_counting;

namespace aam {
namespace {

// The convergence experiment of the issue: start within +-10 % translation
// (of the object size), +-10 % scale and +-10 degrees, c = 0; a trial
// converges when the mean landmark error is at most 1 px, and at least
// 95 % of the trials must.
constexpr double kConvergedTolPx = 1.0;
constexpr double kRequiredConvergedFraction = 0.95;
constexpr double kMaxTranslationFraction = 0.10;
constexpr double kMaxScaleChange = 0.10;
constexpr double kMaxRotationDeg = 10.0;
// Internal consistency of a result: pure double arithmetic on pixels.
constexpr double kConsistencyTolPx = 1e-9;

using test::MeanError;

// A similarity about the point `centre` (image pixels): rotate and scale
// about it, then translate by (dx, dy).
Similarity AboutCentre(const Eigen::Vector2d& centre, double scale, double radians, double dx, double dy) {
  const Similarity rs = Similarity::FromScaleRotation(scale, radians);
  const Eigen::Vector2d t = centre - rs * centre + Eigen::Vector2d(dx, dy);
  return {rs.a, rs.b, t.x(), t.y()};
}

struct Trial {
  int frame;
  double error_px;
  bool passed;
};

TEST(Fitter, ConvergesFromPerturbedStartsOnTheSequence) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::CassetteOptions so;
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> unit(-1, 1);
  FitWorkspace ws;
  FitResult result;
  ImagePyramid pyramid;
  std::vector<Trial> trials;
  constexpr int kTrials = 200;
  double start_error_sum = 0;
  for (int k = 0; k < kTrials; ++k) {
    const int frame = (k * 3 + k / 100) % so.frames;  // spread over the whole sequence
    const synth::SyntheticImage img = synth::RenderCassetteFrame(so, frame);
    ASSERT_EQ(img.points.cols(), synth::kCassettePoints);
    pyramid.Build(img.image, model.num_levels(), model.channels());
    const FitState truth = StartFromShape(model, img.points);
    const Box box = BoundingBox(img.points);
    const Eigen::Vector2d centre = img.points.rowwise().mean();
    const Similarity perturb =
        AboutCentre(centre, 1 + kMaxScaleChange * unit(rng), kMaxRotationDeg * std::numbers::pi / 180 * unit(rng),
                    kMaxTranslationFraction * box.width * unit(rng), kMaxTranslationFraction * box.height * unit(rng));
    FitState start{perturb * truth.image_from_model, Eigen::VectorXd::Zero(model.num_params(0))};
    start_error_sum += MeanError(start.image_from_model * model.ShapeInstance(0, start.params), img.points);
    fitter.Fit(pyramid, start, ws, &result);
    trials.push_back({frame, MeanError(result.shape_in_image, img.points), result.passed_quality});
  }
  int converged = 0, passed = 0;
  double sum = 0, sum_converged = 0, worst = 0;
  for (const Trial& t : trials) {
    converged += t.error_px <= kConvergedTolPx;
    passed += t.passed;
    sum += t.error_px;
    if (t.error_px <= kConvergedTolPx) sum_converged += t.error_px;
    worst = std::max(worst, t.error_px);
  }
  const double fraction = static_cast<double>(converged) / kTrials;
  std::cout << "converged (mean error <= " << kConvergedTolPx << " px): " << converged << "/" << kTrials << " = "
            << fraction << "; mean error " << sum / kTrials << " px (converged trials "
            << sum_converged / std::max(converged, 1) << " px), worst " << worst << " px; start error mean "
            << start_error_sum / kTrials << " px; passed quality " << passed << "/" << kTrials << "\n";
  for (const Trial& t : trials)
    if (t.error_px > kConvergedTolPx) std::cout << "  not converged: frame " << t.frame << ", " << t.error_px << " px\n";
  EXPECT_GE(fraction, kRequiredConvergedFraction);
}

TEST(Fitter, ResultFieldsAreConsistent) {
  const Model& model = test::CassetteModel();
  FitOptions o;
  const Fitter fitter(model, o);
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 40);
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  const FitState truth = StartFromShape(model, img.points);
  const Similarity off = AboutCentre(img.points.rowwise().mean(), 1.05, 0.05, 2, -1.5);
  FitWorkspace ws;
  FitResult r;
  fitter.Fit(pyramid, {off * truth.image_from_model, {}}, ws, &r);

  // The landmarks are the pose applied to the model instance of the params.
  ASSERT_EQ(r.state.params.size(), model.num_params(0));
  const Shape instance = r.state.image_from_model * model.ShapeInstance(0, r.state.params);
  EXPECT_LT((instance - r.shape_in_image).cwiseAbs().maxCoeff(), kConsistencyTolPx);
  // One iteration count per level, each within the limit, some work done.
  ASSERT_EQ(static_cast<int>(r.iterations_per_level.size()), model.num_levels());
  for (int it : r.iterations_per_level) {
    EXPECT_GE(it, 0);
    EXPECT_LE(it, o.max_iterations);
  }
  EXPECT_GT(r.total_iterations(), 0);
  EXPECT_EQ(r.total_iterations(), r.iterations_per_level[0] + r.iterations_per_level[1]);
  if (r.termination == Termination::kMaxIterations) {
    EXPECT_EQ(r.iterations_per_level[0], o.max_iterations);
  }
  EXPECT_NE(r.termination, Termination::kOutsideImage);
  EXPECT_STRNE(TerminationName(r.termination), "?");
  // The reported error is E/m of the final state, re-evaluated here.
  internal::LevelEvaluator ev(internal::DataOf(model), 0);
  const double e = ev.Evaluate(pyramid.level(0), r.state.image_from_model, r.state.params);
  EXPECT_NEAR(r.error, e, 1e-6 * e);
  EXPECT_EQ(r.error_threshold, model.Summary().levels[0].fit_error_threshold * o.quality_factor);
  EXPECT_EQ(r.passed_quality, r.error <= r.error_threshold);
  EXPECT_TRUE(r.passed_quality);
  std::cout << "fit from a small offset: error " << r.error << " (threshold " << r.error_threshold << "), "
            << r.iterations_per_level[1] << " + " << r.iterations_per_level[0] << " iterations, "
            << TerminationName(r.termination) << ", landmark error " << MeanError(r.shape_in_image, img.points)
            << " px\n";

  // quality_factor scales the threshold the error is tested against.
  FitOptions strict = o;
  strict.quality_factor = 0.5 * r.error / r.error_threshold;
  FitResult rs;
  fitter.Fit(pyramid, {off * truth.image_from_model, {}}, strict, ws, &rs);
  EXPECT_FALSE(rs.passed_quality);
  EXPECT_EQ(rs.error, r.error);

  // The one-off convenience overload gives the same fit.
  const FitResult once = fitter.Fit(img.image, {off * truth.image_from_model, {}});
  EXPECT_EQ(once.error, r.error);
  EXPECT_EQ(once.shape_in_image, r.shape_in_image);

  // Zero iterations returns the start unchanged.
  FitOptions none = o;
  none.max_iterations = 0;
  FitResult r0;
  const FitState start{off * truth.image_from_model, Eigen::VectorXd::Zero(model.num_params(0))};
  fitter.Fit(pyramid, start, none, ws, &r0);
  EXPECT_EQ(r0.total_iterations(), 0);
  EXPECT_EQ(r0.termination, Termination::kMaxIterations);
  EXPECT_LT((r0.shape_in_image - start.image_from_model * model.ShapeInstance(0, start.params)).cwiseAbs().maxCoeff(),
            kConsistencyTolPx);

  // A single-level fit only iterates at that level.
  FitOptions fine_only = o;
  fine_only.coarsest_level = 0;
  FitResult r1;
  fitter.Fit(pyramid, start, fine_only, ws, &r1);
  EXPECT_EQ(r1.iterations_per_level[1], 0);
  EXPECT_GT(r1.iterations_per_level[0], 0);
}

// A shape of coincident points has no size, so no pose can start from it.
// A window's pyramid (ImagePyramid::BuildWindow): the fit runs in the
// window's pixels and reports in the image's, as on the whole pyramid (to
// float rounding of the smaller coordinates, under L2 and kRobust);
// Initialiser refuses a window.
TEST(Fitter, FitsOnAWindowsPyramidAsOnTheWholeImage) {
  const Model& model = test::CassetteModel();
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 40);
  ImagePyramid whole, window;
  whole.Build(img.image, model.num_levels(), model.channels());
  const Box b = BoundingBox(img.points);
  window.BuildWindow(img.image, model.num_levels(), model.channels(),
                     cv::Rect(static_cast<int>(b.x) - 20, static_cast<int>(b.y) - 20, static_cast<int>(b.width) + 40,
                              static_cast<int>(b.height) + 40));
  ASSERT_FALSE(window.whole());
  ASSERT_GT(window.origin().x + window.origin().y, 0) << "the window must be cut from the image";
  const FitState truth = StartFromShape(model, img.points);
  const Similarity off = AboutCentre(img.points.rowwise().mean(), 1.05, 0.05, 2, -1.5);
  for (ErrorNorm norm : {ErrorNorm::kL2, ErrorNorm::kRobust}) {
    SCOPED_TRACE(norm == ErrorNorm::kL2 ? "L2" : "robust");
    FitOptions o;
    o.norm = norm;
    o.refine_iterations = 3;
    const Fitter fitter(model, o);
    FitWorkspace ws;
    FitResult a, w;
    fitter.Fit(whole, {off * truth.image_from_model, {}}, ws, &a);
    fitter.Fit(window, {off * truth.image_from_model, {}}, ws, &w);
    EXPECT_LT(MeanError(a.shape_in_image, img.points), 0.5);
    EXPECT_LT((w.shape_in_image - a.shape_in_image).cwiseAbs().maxCoeff(), 1e-3);
    EXPECT_NEAR(w.state.image_from_model.tx, a.state.image_from_model.tx, 1e-3);
    EXPECT_NEAR(w.state.image_from_model.ty, a.state.image_from_model.ty, 1e-3);
    EXPECT_NEAR(w.error, a.error, 1e-4 * a.error);
    EXPECT_EQ(w.passed_quality, a.passed_quality);
    const Shape instance = w.state.image_from_model * model.ShapeInstance(0, w.state.params);
    EXPECT_LT((instance - w.shape_in_image).cwiseAbs().maxCoeff(), 1e-6);
  }
  const Initialiser init(model);
  EXPECT_NE(test::ErrorOf([&] { init.Detect(window, SearchArea{}); }).find("whole image"), std::string::npos);
}

TEST(Fitter, StartFromShapeRefusesADegenerateShape) {
  const Model& model = test::CassetteModel();
  const Shape coincident = Shape::Constant(2, model.num_points(), 50.0);
  EXPECT_NE(test::ErrorOf([&] { StartFromShape(model, coincident); }).find("points coincide (zero size)"),
            std::string::npos);
  Shape huge = Shape::Zero(2, model.num_points());
  huge(0, 0) = 1e308;
  huge(0, 1) = -1e308;  // finite points, but the size overflows
  EXPECT_NE(test::ErrorOf([&] { StartFromShape(model, huge); }).find("not finite"), std::string::npos);
}

TEST(Fitter, StartingOutsideTheImageIsReported) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 10);
  FitState st = StartFromShape(model, img.points);
  st.image_from_model.tx += 1000;
  const FitResult r = fitter.Fit(img.image, st);
  EXPECT_EQ(r.termination, Termination::kOutsideImage);
  EXPECT_FALSE(r.passed_quality);
}

// Also under the robust norms, whose own error saturates on large residuals
// (with a small scale a Huber or Lorentzian fit on pure background scored
// under the threshold and was tracked 20-30 px off the object): their
// presence test reads the inlier residuals instead.
TEST(Fitter, FitOnABackgroundFrameFailsTheQualityTest) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::CassetteOptions so;
  const double size = model.Summary().mean_size;
  ImagePyramid pyramid;
  FitWorkspace ws;
  FitResult r;
  struct Norm {
    const char* name;
    ErrorNorm norm;
    double scale;
  };
  for (const Norm& n : {Norm{"L2", ErrorNorm::kL2, 2.5}, Norm{"Huber 2.5", ErrorNorm::kHuber, 2.5},
                        Norm{"Huber 0.5", ErrorNorm::kHuber, 0.5}, Norm{"Lorentzian 2.5", ErrorNorm::kLorentzian, 2.5},
                        Norm{"Lorentzian 0.5", ErrorNorm::kLorentzian, 0.5}}) {
    FitOptions o;
    o.norm = n.norm;
    o.robust_scale = n.scale;
    int passed = 0, fits = 0;
    for (int frame : {0, 60, 120, 180, 240, 299}) {
      pyramid.Build(synth::RenderBackground(so, frame), model.num_levels(), model.channels());
      // Starts where the object would be: a grid over the image at the
      // training scale.
      for (double cx : {50.0, 88.0, 126.0}) {
        for (double cy : {45.0, 72.0, 99.0}) {
          const FitState start{Similarity{size, 0, cx, cy}, {}};
          fitter.Fit(pyramid, start, o, ws, &r);
          ++fits;
          passed += r.passed_quality;
        }
      }
    }
    std::cout << n.name << ": background fits passing the quality test: " << passed << "/" << fits << "\n";
    EXPECT_EQ(passed, 0) << n.name;
    // And the same norm accepts the object itself, fitted from its truth.
    const synth::SyntheticImage img = synth::RenderCassetteFrame(so, 42);
    pyramid.Build(img.image, model.num_levels(), model.channels());
    fitter.Fit(pyramid, StartFromShape(model, img.points), o, ws, &r);
    EXPECT_TRUE(r.passed_quality) << n.name << ": E " << r.error << ", threshold " << r.error_threshold;
  }
}

// The second Fit with the same workspace and result allocates nothing.
// Two independent checks: Eigen's own (EIGEN_RUNTIME_NO_MALLOC; it only
// sees Eigen allocations compiled with the macro, i.e. in this file, as
// libaam is built without it) and the global allocation counter above
// (every malloc / operator new in the process, libaam and OpenCV included).
TEST(Fitter, SecondFitOnTheSameWorkspaceAllocatesNothing) {
  if (!aam::test::AllocationCountingWorks())
    GTEST_SKIP() << "allocation counting is unavailable under the sanitizers";
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 77);
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  const FitState truth = StartFromShape(model, img.points);
  const FitState start{AboutCentre(img.points.rowwise().mean(), 0.95, -0.08, 3, 2) * truth.image_from_model,
                       Eigen::VectorXd::Zero(model.num_params(0))};
  FitWorkspace ws;
  FitResult r;
  fitter.Fit(pyramid, start, ws, &r);  // warm-up: sizes the buffers
  const FitResult first = r;
  // The last two passes are L2 with the project-out stage: inverse
  // compositional, then finite differences.
  const ErrorNorm norms[] = {ErrorNorm::kL2, ErrorNorm::kHuber, ErrorNorm::kLorentzian, ErrorNorm::kL2, ErrorNorm::kL2};
  for (int pass = 0; pass < 5; ++pass) {
    const ErrorNorm norm = norms[pass];
    FitOptions o = fitter.options();
    o.norm = norm;
    if (pass >= 3) {
      o.refine_iterations = 3;
      o.refine_shape_prior = 10;
      if (pass == 4) o.refine_method = FitOptions::RefineMethod::kFiniteDifference;
    }
    fitter.Fit(pyramid, start, o, ws, &r);  // warm-up for this norm (no new buffers expected)
    g_allocations = 0;
    Eigen::internal::set_is_malloc_allowed(false);
    g_counting = true;
    fitter.Fit(pyramid, start, o, ws, &r);
    g_counting = false;
    Eigen::internal::set_is_malloc_allowed(true);
    EXPECT_EQ(g_allocations.load(), 0) << "heap allocations in a steady-state Fit, norm " << static_cast<int>(norm);
    std::cout << "norm " << static_cast<int>(norm) << ": " << g_allocations.load() << " heap allocations in Fit ("
              << r.total_iterations() << " iterations)\n";
    EXPECT_GT(r.total_iterations(), 0);
    if (pass >= 3) {
      EXPECT_GT(r.project_out.iterations, 0) << "the project-out stage did not run";
    }
  }
  // The robust norm, on the clean frame and on a frame with a third of the
  // object hidden (the weighted update over the outlying cells runs).
  {
    synth::CassetteOptions so;
    so.frames = 200;
    so.occluder = synth::Occluder::kClutter;
    const synth::SyntheticImage occluded = synth::RenderCassetteFrame(so, 100);
    ImagePyramid occluded_pyramid;
    occluded_pyramid.Build(occluded.image, model.num_levels(), model.channels());
    const FitState occluded_start = StartFromShape(model, occluded.points);
    FitOptions o = fitter.options();
    o.norm = ErrorNorm::kRobust;
    for (const ImagePyramid* p : {&pyramid, &occluded_pyramid}) {
      const FitState& st = p == &pyramid ? start : occluded_start;
      fitter.Fit(*p, st, o, ws, &r);
      g_allocations = 0;
      Eigen::internal::set_is_malloc_allowed(false);
      g_counting = true;
      fitter.Fit(*p, st, o, ws, &r);
      g_counting = false;
      Eigen::internal::set_is_malloc_allowed(true);
      EXPECT_EQ(g_allocations.load(), 0) << "heap allocations in a steady-state robust Fit";
      if (p == &occluded_pyramid) {
        EXPECT_LT(r.visible_fraction, 0.9) << "the occluded frame has no outliers";
      }
    }
  }
  // The counter does count: a fresh workspace must allocate.
  g_allocations = 0;
  g_counting = true;
  {
    FitWorkspace fresh;
    FitResult fr;
    fitter.Fit(pyramid, start, fresh, &fr);
  }
  g_counting = false;
  EXPECT_GT(g_allocations.load(), 0);
  // And reusing the buffers does not change the answer.
  fitter.Fit(pyramid, start, ws, &r);
  EXPECT_EQ(r.error, first.error);
  EXPECT_EQ(r.shape_in_image, first.shape_in_image);
}

// Frame 40 of the sequence and a start 2 px and 3 % off its truth.
struct OffsetStart {
  OffsetStart() : img(synth::RenderCassetteFrame({}, 40)) {
    pyramid.Build(img.image, model.num_levels(), model.channels());
    const FitState truth = StartFromShape(model, img.points);
    start = {AboutCentre(img.points.rowwise().mean(), 1.03, 0.02, 2, -1.5) * truth.image_from_model, truth.params};
  }
  const Model& model = test::CassetteModel();
  synth::SyntheticImage img;
  ImagePyramid pyramid;
  FitState start;
};

// The convergence basin of the project-out stage alone, inverse
// compositional against finite differences, on cassette test frames: starts
// displaced by 1-8 px in eight directions (plus 3 % scale, 2 degrees);
// converged = within 0.5 px of the truth. The inverse-compositional stage
// differentiates the model's (smoothed) mean texture once, not the image
// at every iteration, so it may lose a little of the basin, not most of it.
TEST(Fitter, InverseCompositionalBasinAgainstFiniteDifferences) {
  constexpr double kConvergedPx = 0.5;
  const Model& model = test::CassetteModel();
  synth::CassetteOptions so;
  int converged[2] = {0, 0}, trials = 0;
  FitWorkspace ws;
  for (int f = 0; f < 40; f += 8) {
    const synth::SyntheticImage img = synth::RenderCassetteFrame(so, f);
    ImagePyramid pyramid;
    pyramid.Build(img.image, model.num_levels(), model.channels());
    const FitState truth = StartFromShape(model, img.points);
    for (double r = 1; r <= 8; r += 1)
      for (int d = 0; d < 8; ++d, ++trials) {
        const double a = d * std::numbers::pi / 4;
        const FitState start{AboutCentre(img.points.rowwise().mean(), 1.03, 2 * std::numbers::pi / 180,
                                         r * std::cos(a), r * std::sin(a)) * truth.image_from_model,
                             truth.params};
        for (int method = 0; method < 2; ++method) {
          FitOptions o;
          o.max_iterations = 0;
          o.refine_iterations = 20;
          o.refine_method = method == 0 ? FitOptions::RefineMethod::kInverseCompositional
                                        : FitOptions::RefineMethod::kFiniteDifference;
          FitResult r_fit;
          Fitter(model, o).Fit(pyramid, start, ws, &r_fit);
          converged[method] += MeanError(r_fit.shape_in_image, img.points) < kConvergedPx;
        }
      }
  }
  std::cout << "project-out basin (1-8 px starts): inverse compositional " << converged[0] << "/" << trials
            << ", finite differences " << converged[1] << "/" << trials << "\n";
  // Measured: 200 and 215 of 320 (without the smoothed gradient the
  // inverse-compositional stage converged in 122).
  EXPECT_GE(converged[0], trials / 2);
  EXPECT_GE(converged[0], converged[1] * 85 / 100);
}

// The project-out stage alone (no combined iterations): from a start 2 px
// and 3 % off, Gauss-Newton on the projected-out residual brings the
// landmarks back to the truth of a synthetic frame.
TEST(Fitter, ProjectOutStageConvergesFromASmallOffset) {
  constexpr double kRefinedTolPx = 0.5;
  const OffsetStart t;
  const Model& model = t.model;
  const synth::SyntheticImage& img = t.img;
  const ImagePyramid& pyramid = t.pyramid;
  const FitState& start = t.start;
  FitOptions o;
  o.max_iterations = 0;
  FitWorkspace ws;
  FitResult plain, refined;
  Fitter(model, o).Fit(pyramid, start, ws, &plain);
  o.refine_iterations = 10;
  Fitter(model, o).Fit(pyramid, start, ws, &refined);
  const double before = MeanError(plain.shape_in_image, img.points);
  const double after = MeanError(refined.shape_in_image, img.points);
  std::cout << "project-out stage: " << before << " px -> " << after << " px in " << refined.project_out.iterations
            << " iterations\n";
  EXPECT_EQ(plain.project_out.iterations, 0);
  EXPECT_GT(refined.project_out.iterations, 0);
  EXPECT_LE(refined.project_out.iterations, o.refine_iterations);
  EXPECT_GT(before, 1.0);
  EXPECT_LT(after, kRefinedTolPx);
  // The state is the combined-model state nearest the refined shape.
  const Shape instance = refined.state.image_from_model * model.ShapeInstance(0, refined.state.params);
  EXPECT_LT(MeanError(instance, refined.shape_in_image), kRefinedTolPx);
}

// The project-out stage's own outcome is reported apart from the search's:
// `ran` and its error only when it ran, the search's error unchanged by it.
TEST(Fitter, ProjectOutResultIsNestedAndTheSearchErrorIsItsOwn) {
  const OffsetStart t;
  const Model& model = t.model;
  const ImagePyramid& pyramid = t.pyramid;
  const FitState& start = t.start;
  FitOptions o;
  FitWorkspace ws;
  FitResult plain, refined;
  Fitter(model, o).Fit(pyramid, start, ws, &plain);
  EXPECT_FALSE(plain.project_out.ran);
  EXPECT_EQ(plain.project_out.iterations, 0);
  o.refine_iterations = 10;
  Fitter(model, o).Fit(pyramid, start, ws, &refined);
  EXPECT_TRUE(refined.project_out.ran);
  EXPECT_GT(refined.project_out.error, 0.0);
  // The search before the stage is the same search: same E, same verdict.
  EXPECT_EQ(refined.error, plain.error);
  EXPECT_EQ(refined.passed_quality, plain.passed_quality);
  // A workspace reused after a refined fit reports a plain one as plain.
  o.refine_iterations = 0;
  FitResult again;
  Fitter(model, o).Fit(pyramid, start, ws, &again);
  EXPECT_FALSE(again.project_out.ran);
  EXPECT_EQ(again.shape_in_image, plain.shape_in_image);
}

// A workspace is keyed by the model's identity, not its address: a new
// model frozen where a freed one lived (malloc hands the same block back)
// gets its own buffers and predictors, so the fit equals a fresh one.
TEST(FitWorkspace, ANewModelAtAFreedAddressIsNotMistakenForTheOld) {
  const Model& cassette = test::CassetteModel();
  internal::ModelData changed = internal::DataOf(cassette);
  for (internal::LevelModel& l : changed.levels) l.predictor *= 0.5f;  // other steps, other fits
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 40);
  ImagePyramid pyramid;
  pyramid.Build(img.image, cassette.num_levels(), cassette.channels());
  const FitState truth = StartFromShape(cassette, img.points);
  const FitState start{AboutCentre(img.points.rowwise().mean(), 1.05, 0.05, 3, -2) * truth.image_from_model,
                       truth.params};
  FitWorkspace ws;
  FitResult first_fit;
  const void* first_address = nullptr;
  {
    const Model first = internal::Freeze(internal::DataOf(cassette));
    first_address = &internal::DataOf(first);
    Fitter(first).Fit(pyramid, start, ws, &first_fit);
  }
  const Model second = internal::Freeze(std::move(changed));
  const bool same_address = &internal::DataOf(second) == first_address;
  FitResult reused, fresh;
  Fitter(second).Fit(pyramid, start, ws, &reused);
  FitWorkspace new_ws;
  Fitter(second).Fit(pyramid, start, new_ws, &fresh);
  std::cout << "second model " << (same_address ? "at the freed model's address" : "at a new address") << "\n";
  EXPECT_EQ(reused.shape_in_image, fresh.shape_in_image);
  EXPECT_EQ(reused.error, fresh.error);
  EXPECT_NE(fresh.shape_in_image, first_fit.shape_in_image) << "the two models must fit differently";
}

TEST(FitOptions, InvalidOptionsAreRejected) {
  const Model& model = test::CassetteModel();
  struct Case {
    const char* field;
    void (*set)(FitOptions&);
  };
  const Case cases[] = {
      {"max_iterations", [](FitOptions& o) { o.max_iterations = -1; }},
      {"max_iterations", [](FitOptions& o) { o.max_iterations = 10001; }},
      {"coarsest_level", [](FitOptions& o) { o.coarsest_level = -2; }},
      {"finest_level", [](FitOptions& o) { o.finest_level = -1; }},
      {"coarsest_level", [](FitOptions& o) { o.coarsest_level = 0, o.finest_level = 1; }},
      {"min_relative_decrease", [](FitOptions& o) { o.min_relative_decrease = 1; }},
      {"min_relative_decrease", [](FitOptions& o) { o.min_relative_decrease = -0.1; }},
      {"robust_scale", [](FitOptions& o) { o.robust_scale = 0; }},
      {"robust_scale", [](FitOptions& o) { o.robust_scale = INFINITY; }},
      {"quality_factor", [](FitOptions& o) { o.quality_factor = -1; }},
      {"param_limit_sigma", [](FitOptions& o) { o.param_limit_sigma = 0; }},
      {"param_limit_sigma", [](FitOptions& o) { o.param_limit_sigma = std::nan(""); }},
      {"refine_iterations", [](FitOptions& o) { o.refine_iterations = -1; }},
      {"refine_texture_modes", [](FitOptions& o) { o.refine_texture_modes = -2; }},
      {"refine_shape_prior", [](FitOptions& o) { o.refine_shape_prior = -1; }},
      {"refine_polish_iterations", [](FitOptions& o) { o.refine_polish_iterations = -1; }},
      {"refine_polish_iterations", [](FitOptions& o) { o.refine_polish_iterations = 1001; }},
      {"refine_shape_prior", [](FitOptions& o) { o.refine_shape_prior = INFINITY; }},
      {"step_halvings", [](FitOptions& o) { o.step_halvings = -1; }},
      {"step_halvings", [](FitOptions& o) { o.step_halvings = 31; }},
  };
  for (const Case& c : cases) {
    FitOptions o;
    c.set(o);
    try {
      o.Validate();
      ADD_FAILURE() << c.field << ": accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("FitOptions.") + c.field), std::string::npos) << e.what();
    }
    EXPECT_THROW((void)Fitter(model, o), Error) << c.field;
  }
  EXPECT_NO_THROW(FitOptions{}.Validate());
}

// Regression test: the per-call options of Fitter::Fit(pyramid, start,
// options, workspace, result) used to go unvalidated (only the constructor
// called Validate()): param_limit_sigma = -1 made ClampParams call
// std::clamp with lo > hi, robust_scale = 0 silently fell back to L2.
TEST(FitOptions, InvalidPerCallOptionsAreRejected) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 5);
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  const FitState st = StartFromShape(model, img.points);
  FitWorkspace ws;
  FitResult r;
  FitOptions bad;
  bad.max_iterations = -3;
  EXPECT_THROW(fitter.Fit(pyramid, st, bad, ws, &r), Error) << "max_iterations = -3";
  bad = FitOptions{};
  bad.robust_scale = 0;
  EXPECT_THROW(fitter.Fit(pyramid, st, bad, ws, &r), Error) << "robust_scale = 0";
  bad = FitOptions{};
  bad.param_limit_sigma = -1;
  EXPECT_THROW(fitter.Fit(pyramid, st, bad, ws, &r), Error) << "param_limit_sigma = -1";
}

TEST(Fitter, RejectsBadStarts) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 5);
  FitState st = StartFromShape(model, img.points);
  FitState zero_scale = st;
  zero_scale.image_from_model = Similarity{0, 0, 50, 50};
  EXPECT_THROW(fitter.Fit(img.image, zero_scale), Error);
  FitState nan_pose = st;
  nan_pose.image_from_model.tx = std::nan("");
  EXPECT_THROW(fitter.Fit(img.image, nan_pose), Error);
  FitState wrong_params = st;
  wrong_params.params = Eigen::VectorXd::Zero(model.num_params(0) + 1);
  EXPECT_THROW(fitter.Fit(img.image, wrong_params), Error);
  EXPECT_THROW(fitter.Fit(cv::Mat(), st), Error);
}

TEST(StartFromBox, PlacesTheMeanShapesBoundingBoxAtTheBox) {
  const Model& model = test::CassetteModel();
  const Box mb = BoundingBox(model.ShapeInstance(0, Eigen::VectorXd()));
  for (double s : {10.0, 35.5, 80.0}) {
    // A box of the mean's aspect ratio is matched exactly.
    const Box box{12.5, -3.0, s * mb.width, s * mb.height};
    const FitState st = StartFromBox(model, box);
    const Box got = BoundingBox(st.image_from_model * model.ShapeInstance(0, st.params));
    EXPECT_NEAR(got.x, box.x, 1e-9);
    EXPECT_NEAR(got.y, box.y, 1e-9);
    EXPECT_NEAR(got.width, box.width, 1e-9);
    EXPECT_NEAR(got.height, box.height, 1e-9);
    EXPECT_EQ(st.image_from_model.b, 0);  // upright
    EXPECT_EQ(st.params.size(), model.num_params(0));
    EXPECT_EQ(st.params.squaredNorm(), 0);
  }
  // Any other aspect ratio: same centre, the mean of the two scales.
  const Box wide{40, 30, 100, 20};
  const FitState st = StartFromBox(model, wide);
  const Box got = BoundingBox(st.image_from_model * model.ShapeInstance(0, st.params));
  EXPECT_NEAR(got.x + 0.5 * got.width, 90, 1e-9);
  EXPECT_NEAR(got.y + 0.5 * got.height, 40, 1e-9);
  EXPECT_NEAR(st.image_from_model.scale(), 0.5 * (100 / mb.width + 20 / mb.height), 1e-9);
  EXPECT_THROW(StartFromBox(model, Box{0, 0, 0, 10}), Error);
  EXPECT_THROW(StartFromBox(model, Box{0, 0, 10, -1}), Error);
  EXPECT_THROW(StartFromBox(model, Box{std::nan(""), 0, 10, 10}), Error);
}

TEST(StartFromShape, RecoversAKnownPoseAndParameters) {
  const Model& model = test::CassetteModel();
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> unit(-1, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const Similarity pose = Similarity::FromScaleRotation(20 + 20 * (1 + unit(rng)), 0.5 * unit(rng),
                                                          88 + 30 * unit(rng), 72 + 30 * unit(rng));
    Eigen::VectorXd c(model.num_params(0));
    for (int i = 0; i < c.size(); ++i) c(i) = 2 * unit(rng) * model.ParamSigma(0, i);
    const Shape shape = pose * model.ShapeInstance(0, c);
    const FitState st = StartFromShape(model, shape);
    EXPECT_LT((st.image_from_model * model.ShapeInstance(0, st.params) - shape).cwiseAbs().maxCoeff(), 1e-6)
        << "trial " << trial;
    EXPECT_NEAR(st.image_from_model.scale(), pose.scale(), 1e-6 * pose.scale()) << "trial " << trial;
    EXPECT_NEAR(st.image_from_model.rotation(), pose.rotation(), 1e-6) << "trial " << trial;
    EXPECT_LT((st.params - c).cwiseAbs().maxCoeff(), 1e-6 * model.ParamSigma(0, 0)) << "trial " << trial;
  }
  EXPECT_THROW(StartFromShape(model, Shape::Zero(2, 11)), Error);
  Shape nan_shape = model.ShapeInstance(0, Eigen::VectorXd());
  nan_shape(0, 0) = std::nan("");
  EXPECT_THROW(StartFromShape(model, nan_shape), Error);
}

}  // namespace
}  // namespace aam
