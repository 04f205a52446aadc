// Tests of BuildModel (libaam/include/aam/model_builder.h) on the synthetic
// cassette training set, whose landmarks are exact.
#include "aam/model_builder.h"

#include <cmath>
#include <numeric>
#include <string>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/fitter.h"
#include "level_evaluator.h"
#include "model_data.h"
#include "synthetic.h"
#include "test_util.h"
#include "triangulation.h"

namespace aam {
namespace {

// Training shapes rebuilt from their own parameters, default 95 % variance
// (measured: mean 0.013 px, max 0.038 px).
constexpr double kShapeReconstructionTolPx = 0.5;
// ... and with every shape and combined mode kept: exact up to rounding
// (measured ~1e-14 px).
constexpr double kExactShapeTolPx = 1e-6;
// E/m of a training image at its own parameters, default model (measured
// <= 0.009; the normalised texture has unit variance per sample).
constexpr double kTextureResidualTol = 0.05;
// ... with every mode of all three PCAs kept (measured ~1e-15; float
// textures).
constexpr double kExactTextureResidualTol = 1e-6;
// Level 1 halves the reference frame: about a quarter of the samples.
constexpr double kLevelAreaRatio = 0.25, kLevelAreaRatioTol = 0.15;
// One predicted update dp = R dg removes at least 40 % of a known
// displacement (measured: the Jacobian leaves up to 0.47 of a 1.5 px
// translation, overshooting, and 0.40 of a 3.7 px one, undershooting).
constexpr double kMaxRemainingAfterOneUpdate = 0.6;
// The regression predictor is accurate at the displacements it was trained
// on (measured: leaves at most 0.14, of the first mode).
constexpr double kRegressionRemainingAtTrainedSize = 0.2;

TrainingSet CassetteSet() { return synth::CassetteTrainingSet({}); }

Shape MeanShape(const Model& m) { return m.ShapeInstance(0, Eigen::VectorXd()); }

double Sum(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

// The kept modes reach the requested fraction, one mode fewer would not,
// and the fractions never exceed the whole.
void ExpectVarianceFractions(const std::vector<double>& f, double requested, const std::string& what) {
  ASSERT_FALSE(f.empty()) << what;
  const double total = Sum(f);
  EXPECT_GE(total, requested * (1 - 1e-9)) << what;
  EXPECT_LT(total - f.back(), requested) << what << ": the last mode was not needed";
  EXPECT_LE(total, 1 + 1e-9) << what;
  for (size_t i = 1; i < f.size(); ++i) EXPECT_LE(f[i], f[i - 1]) << what << " mode " << i;
}

TEST(BuildModel, SummaryOfTheCassetteModelIsSane) {
  const Model& model = test::CassetteModel();
  const ModelSummary s = model.Summary();
  EXPECT_EQ(s.num_points, synth::kCassettePoints);
  EXPECT_EQ(s.num_samples, 5);
  EXPECT_EQ(s.channels, 1);
  ASSERT_EQ(s.levels.size(), 2u);
  EXPECT_EQ(model.num_levels(), 2);
  EXPECT_EQ(s.predictor, Predictor::kJacobian);  // the BuildOptions default

  // The surface is the Delaunay triangulation of the mean (the annotated
  // outline of the cassette is its convex hull, so nothing is cut away).
  const auto delaunay = internal::DelaunayTriangulation(MeanShape(model));
  EXPECT_EQ(s.num_triangles, static_cast<int>(delaunay.size()));
  EXPECT_EQ(model.triangles(), delaunay);
  // ... and it tiles the hull of the mean (no slivers lost along the
  // outline; see piecewise_affine_warp_test).
  const Shape mean = MeanShape(model);
  double area = 0;
  for (const auto& t : delaunay) {
    const Eigen::Vector2d a = mean.col(t[0]), b = mean.col(t[1]), c = mean.col(t[2]);
    area += 0.5 * ((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
  }
  std::vector<cv::Point2f> pts, hull;
  for (Eigen::Index i = 0; i < mean.cols(); ++i)
    pts.emplace_back(static_cast<float>(mean(0, i)), static_cast<float>(mean(1, i)));
  cv::convexHull(pts, hull);
  EXPECT_NEAR(area, cv::contourArea(hull), 1e-5 * area);

  EXPECT_GT(s.levels[0].texture_pixels, 1000);
  const double ratio = static_cast<double>(s.levels[1].texture_pixels) / s.levels[0].texture_pixels;
  EXPECT_NEAR(ratio, kLevelAreaRatio, kLevelAreaRatioTol * kLevelAreaRatio);
  std::cout << "texture pixels: level 0 " << s.levels[0].texture_pixels << ", level 1 "
            << s.levels[1].texture_pixels << " (ratio " << ratio << ")\n";

  const BuildOptions defaults;
  ASSERT_FALSE(s.shape_variance.empty());  // the automatic choice: ShapeModesAreChosenFromTheirSizeInPixels
  ASSERT_EQ(s.shape_mode_px.size(), s.shape_variance.size());
  for (double px : s.shape_mode_px) EXPECT_GE(px, defaults.shape_mode_px);
  for (size_t l = 0; l < s.levels.size(); ++l) {
    const std::string lv = " level " + std::to_string(l);
    ExpectVarianceFractions(s.levels[l].texture_variance, defaults.texture_variance, "texture" + lv);
    ExpectVarianceFractions(s.levels[l].combined_variance, defaults.combined_variance, "combined" + lv);
    EXPECT_GT(s.levels[l].fit_error_threshold, 0) << lv;
    EXPECT_LE(s.levels[l].fit_error_threshold, 1.5) << lv;
    EXPECT_GT(s.levels[l].convergence_translation, 0) << lv;
    EXPECT_GT(s.levels[l].convergence_scale, 0) << lv;
    EXPECT_GT(s.levels[l].convergence_rotation, 0) << lv;
    EXPECT_EQ(model.num_params(static_cast<int>(l)), static_cast<int>(s.levels[l].combined_variance.size()));
  }
  // Five samples span at most four modes.
  EXPECT_LE(s.shape_variance.size(), 4u);
  // The training objects' size: their mean RMS radius.
  const TrainingSet ts = CassetteSet();
  double size = 0;
  for (const auto& sample : ts.samples) {
    const Eigen::Vector2d c = sample.points.rowwise().mean();
    size += std::sqrt((sample.points.colwise() - c).squaredNorm() / sample.points.cols());
  }
  EXPECT_NEAR(s.mean_size, size / 5, 1e-9);
  // The mean shape is in the model frame: centred, RMS radius 1.
  EXPECT_LT(mean.rowwise().mean().cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(std::sqrt(mean.squaredNorm() / mean.cols()), 1.0, 1e-9);
}

struct Reconstruction {
  double mean_px = 0, max_px = 0, max_texture_e = 0;
};

// Projects every training sample on the model (StartFromShape) and measures
// how well the instance reproduces its landmarks and its texture.
Reconstruction Reconstruct(const Model& model, const TrainingSet& ts) {
  Reconstruction r;
  internal::LevelEvaluator ev(internal::DataOf(model), 0);
  for (const TrainingSample& s : ts.samples) {
    const FitState st = StartFromShape(model, s.points);
    const Shape rebuilt = st.image_from_model * model.ShapeInstance(0, st.params);
    const Eigen::VectorXd d = (rebuilt - s.points).colwise().norm();
    r.mean_px += d.mean() / static_cast<double>(ts.samples.size());
    r.max_px = std::max(r.max_px, d.maxCoeff());
    ImagePyramid pyramid;
    pyramid.Build(s.image, model.num_levels(), model.channels());
    r.max_texture_e = std::max(r.max_texture_e, ev.Evaluate(pyramid.level(0), st.image_from_model, st.params));
  }
  return r;
}

TEST(BuildModel, TrainingSamplesAreReconstructedFromTheirOwnParameters) {
  const TrainingSet ts = CassetteSet();
  const Model& model = test::CassetteModel();
  const Reconstruction r = Reconstruct(model, ts);
  std::cout << "default model: shape error mean " << r.mean_px << " px, max " << r.max_px
            << " px; texture E/m max " << r.max_texture_e << "\n";
  EXPECT_LE(r.mean_px, kShapeReconstructionTolPx);
  EXPECT_LE(r.max_texture_e, kTextureResidualTol);
  // A training image at its own parameters passes the model's presence test.
  EXPECT_LT(r.max_texture_e, model.Summary().levels[0].fit_error_threshold);
}

// Five shapes that differ from the first cassette view by two known
// deformations outside the similarities: a stretch (x, -y) whose amplitude
// has a standard deviation of 2 px per landmark over the set, and a shear
// (y, x) of 0.15 px. The automatic choice keeps what exceeds shape_mode_px.
TEST(BuildModel, ShapeModesAreChosenFromTheirSizeInPixels) {
  const TrainingSet cassette = CassetteSet();
  const Shape& base = cassette.samples[0].points;
  const Eigen::Vector2d c = base.rowwise().mean();
  const Shape centred = base.colwise() - c;
  const double radius = std::sqrt(centred.squaredNorm() / static_cast<double>(base.cols()));
  Shape stretch(2, base.cols()), shear(2, base.cols());  // RMS 1 px per landmark
  stretch << centred.row(0), -centred.row(1);
  shear << centred.row(1), centred.row(0);
  stretch /= radius;
  shear /= radius;
  // Uncorrelated amplitudes of mean 0 and (1/N) variance 2 * k^2.
  const double a[5] = {-2, -1, 0, 1, 2}, b[5] = {1, -2, 0, 2, -1};
  const double ka = 2.0 / std::sqrt(2.0), kb = 0.15 / std::sqrt(2.0);
  TrainingSet ts;
  for (int i = 0; i < 5; ++i)
    ts.samples.push_back({"deformed " + std::to_string(i), cassette.samples[static_cast<size_t>(i)].image,
                          base + ka * a[i] * stretch + kb * b[i] * shear});

  BuildOptions o;  // automatic, modes of at least 0.3 px
  ASSERT_EQ(o.shape_variance, 0);
  const ModelSummary one = BuildModel(ts, o).Summary();
  ASSERT_EQ(one.shape_variance.size(), 1u);
  EXPECT_NEAR(one.shape_variance[0], 4.0 / (4.0 + 0.15 * 0.15), 2e-3);
  ASSERT_EQ(one.shape_mode_px.size(), 1u);
  std::cout << "stretch mode: " << one.shape_mode_px[0] << " px (made 2 px)\n";
  EXPECT_NEAR(one.shape_mode_px[0], 2.0, 0.1);
  o.shape_mode_px = 0.1;
  EXPECT_EQ(BuildModel(ts, o).Summary().shape_variance.size(), 2u);
  o.shape_mode_px = 2.5;  // nothing that large: the largest mode still
  EXPECT_EQ(BuildModel(ts, o).Summary().shape_variance.size(), 1u);
  o.shape_variance = 0.999;  // a fraction: shape_mode_px is not used
  EXPECT_EQ(BuildModel(ts, o).Summary().shape_variance.size(), 2u);
}

TEST(BuildModel, AllModesReconstructTrainingSamplesExactly) {
  const TrainingSet ts = CassetteSet();
  BuildOptions o;
  o.shape_variance = 1.0;
  o.combined_variance = 1.0;
  o.max_combined_modes = 0;  // no cap
  const Model shape_exact = BuildModel(ts, o);
  const Reconstruction a = Reconstruct(shape_exact, ts);
  std::cout << "shape/combined 100 %: shape error max " << a.max_px << " px; texture E/m max "
            << a.max_texture_e << "\n";
  EXPECT_LE(a.max_px, kExactShapeTolPx);
  EXPECT_LE(a.max_texture_e, kTextureResidualTol);

  o.texture_variance = 1.0;
  const Model all_exact = BuildModel(ts, o);
  const Reconstruction b = Reconstruct(all_exact, ts);
  std::cout << "all 100 %: shape error max " << b.max_px << " px; texture E/m max " << b.max_texture_e << "\n";
  EXPECT_LE(b.max_px, kExactShapeTolPx);
  EXPECT_LE(b.max_texture_e, kExactTextureResidualTol);
  // Keeping more texture variance leaves less texture residual.
  EXPECT_LT(b.max_texture_e, a.max_texture_e);
}

// The mode caps bound each PCA after its fraction, at every level; the
// combined cap is on by default (6) and 0 lifts it.
TEST(BuildModel, ModeCapsBoundEveryLevel) {
  const TrainingSet ts = CassetteSet();
  BuildOptions o;
  o.shape_variance = 1.0;
  o.texture_variance = 1.0;
  o.combined_variance = 1.0;
  EXPECT_EQ(o.max_combined_modes, 6);
  o.max_combined_modes = 0;
  const ModelSummary all = BuildModel(ts, o).Summary();
  o.max_shape_modes = 1;
  o.max_texture_modes = 2;
  o.max_combined_modes = 2;
  const Model capped = BuildModel(ts, o);
  const ModelSummary few = capped.Summary();
  ASSERT_GT(all.shape_variance.size(), 1u);
  EXPECT_EQ(few.shape_variance.size(), 1u);
  ASSERT_EQ(few.levels.size(), all.levels.size());
  for (size_t l = 0; l < few.levels.size(); ++l) {
    ASSERT_GT(all.levels[l].texture_variance.size(), 2u) << "level " << l;
    ASSERT_GT(all.levels[l].combined_variance.size(), 2u) << "level " << l;
    EXPECT_EQ(few.levels[l].texture_variance.size(), 2u) << "level " << l;
    EXPECT_EQ(few.levels[l].combined_variance.size(), 2u) << "level " << l;
    EXPECT_EQ(capped.num_params(static_cast<int>(l)), 2) << "level " << l;
  }
}

// The presence threshold of a model of a few images allows a held-out
// image's texture error (talking_face_test shows what that fixed); this
// checks it stays tight enough. Three cassette views: the object in new
// frames of the test sequence, fitted from the truth, passes the presence
// test; the same fit on the object-free background never does. (The old
// threshold passed this too: on the cassette its own fits already left
// E 0.03.)
TEST(BuildModel, AModelOfThreeImagesKnowsTheObjectInNewFramesFromTheBackground) {
  synth::CassetteOptions co;
  co.train_views = 3;
  TrainingSet ts;
  for (const synth::SyntheticImage& v : synth::RenderCassetteTrainingSet(co))
    ts.samples.push_back({"view", v.image, v.points});
  ts.topology = synth::CassetteTopology();
  const Model model = BuildModel(ts, BuildOptions{});
  const Fitter fitter(model);
  FitWorkspace ws;
  int present = 0, background_passed = 0, frames = 0;
  for (int f = 0; f < co.frames; f += 15, ++frames) {
    const synth::SyntheticImage frame = synth::RenderCassetteFrame(co, f);
    ImagePyramid pyramid;
    pyramid.Build(frame.image, model.num_levels(), model.channels());
    FitResult r;
    const FitState truth = StartFromShape(model, frame.points);
    fitter.Fit(pyramid, truth, ws, &r);
    present += r.passed_quality && test::MeanError(r.shape_in_image, frame.points) < 1.0;
    pyramid.Build(synth::RenderBackground(co, f), model.num_levels(), model.channels());
    fitter.Fit(pyramid, truth, ws, &r);
    background_passed += r.passed_quality;
  }
  std::cout << "3 views: object present in " << present << " of " << frames << " frames, background passed in "
            << background_passed << "\n";
  EXPECT_GE(present, frames * 9 / 10);
  EXPECT_EQ(background_passed, 0);
}

// Left to the builder, the reference scale keeps the level-0 frame within
// the texture budget (a small object keeps its own resolution), and the
// levels keep 400 pixels and a 10-px radius at the coarsest; given, both
// are used as they are.
TEST(BuildModel, ChoosesTheReferenceScaleAndLevelsFromTheObjectsSize) {
  const TrainingSet small = CassetteSet();  // RMS radius 31 px, 3315 pixels at scale 1
  BuildOptions o;
  o.texture_pixel_budget = 2000;
  const Model within = BuildModel(small, o);
  const ModelSummary::Level l0 = within.Summary().levels[0];
  std::cout << "budget 2000: " << l0.texture_pixels << " pixels, " << within.num_levels() << " levels\n";
  EXPECT_LE(l0.texture_pixels, 2000);
  EXPECT_GE(l0.texture_pixels, 1800) << "the largest scale within the budget";
  EXPECT_EQ(within.num_levels(), 2) << "2000 / 4 >= 400 > 2000 / 16";

  o.texture_pixel_budget = 8000;  // the default: the cassette keeps every pixel
  const Model full = BuildModel(small, o);
  BuildOptions given;
  given.reference_scale = 1;
  given.levels = 2;
  const Model at_one = BuildModel(small, given);
  EXPECT_EQ(full.Summary().levels[0].texture_pixels, at_one.Summary().levels[0].texture_pixels);
  EXPECT_EQ(full.num_levels(), 2) << "3315 / 16 < 400";

  // The same views at three times the size: 9 x the pixels at scale 1.
  TrainingSet large = small;
  for (TrainingSample& t : large.samples) {
    cv::resize(t.image, t.image, cv::Size(), 3, 3, cv::INTER_CUBIC);
    t.points = 3 * t.points.array() + 1.0;  // pixel centres: x' = 3 x + 1
  }
  const Model big = BuildModel(large, BuildOptions{});
  const ModelSummary::Level b0 = big.Summary().levels[0];
  std::cout << "3x: " << b0.texture_pixels << " pixels, " << big.num_levels() << " levels\n";
  EXPECT_LE(b0.texture_pixels, 8000);
  EXPECT_GE(b0.texture_pixels, 7200);
  EXPECT_EQ(big.num_levels(), 3) << "8000 / 16 >= 400 > 8000 / 64";
  given.levels = 4;
  given.reference_scale = 0.6;
  const Model overridden = BuildModel(large, given);
  EXPECT_EQ(overridden.num_levels(), 4);
  EXPECT_GT(overridden.Summary().levels[0].texture_pixels, 8000) << "0.36 of 9 x 3315 pixels";
}

// Expects BuildModel to throw aam::Error whose message contains `needle`.
void ExpectBuildError(const TrainingSet& ts, const BuildOptions& o, const std::string& needle) {
  try {
    BuildModel(ts, o);
    ADD_FAILURE() << "no error; expected one mentioning '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
        << "message '" << e.what() << "' does not mention '" << needle << "'";
  }
}

TEST(BuildOptions, InvalidOptionsAreRejectedNamingTheField) {
  const TrainingSet ts = CassetteSet();
  struct Case {
    const char* field;
    void (*set)(BuildOptions&);
  };
  const Case cases[] = {
      {"levels", [](BuildOptions& o) { o.levels = -1; }},
      {"texture_pixel_budget", [](BuildOptions& o) { o.texture_pixel_budget = 100; }},
      {"levels", [](BuildOptions& o) { o.levels = 7; }},
      {"shape_variance", [](BuildOptions& o) { o.shape_variance = 1.5; }},
      {"shape_variance", [](BuildOptions& o) { o.shape_variance = -0.1; }},
      {"shape_mode_px", [](BuildOptions& o) { o.shape_mode_px = 0; }},
      {"shape_mode_px", [](BuildOptions& o) { o.shape_mode_px = std::nan(""); }},
      {"texture_variance", [](BuildOptions& o) { o.texture_variance = -0.1; }},
      {"texture_variance", [](BuildOptions& o) { o.texture_variance = std::nan(""); }},
      {"combined_variance", [](BuildOptions& o) { o.combined_variance = 1.01; }},
      {"reference_scale", [](BuildOptions& o) { o.reference_scale = 0.01; }},
      {"reference_scale", [](BuildOptions& o) { o.reference_scale = 100; }},
      {"threads", [](BuildOptions& o) { o.threads = -1; }},
      {"max_shape_modes", [](BuildOptions& o) { o.max_shape_modes = -1; }},
      {"max_texture_modes", [](BuildOptions& o) { o.max_texture_modes = -1; }},
      {"max_combined_modes", [](BuildOptions& o) { o.max_combined_modes = -1; }},
  };
  for (const Case& c : cases) {
    BuildOptions o;
    c.set(o);
    EXPECT_THROW(o.Validate(), Error) << c.field;
    ExpectBuildError(ts, o, std::string("BuildOptions.") + c.field);
  }
  EXPECT_NO_THROW(BuildOptions{}.Validate());
}

TEST(BuildModel, RejectsInvalidTrainingSetsWithClearMessages) {
  const TrainingSet good = CassetteSet();
  const BuildOptions o;
  {
    TrainingSet ts = good;
    ts.samples.resize(1);
    ExpectBuildError(ts, o, "at least two");
    ts.samples.clear();
    ExpectBuildError(ts, o, "at least two");
  }
  {
    TrainingSet ts = good;
    ts.samples[3].points = ts.samples[3].points.leftCols(11).eval();
    ExpectBuildError(ts, o, "cassette_3");
    ExpectBuildError(ts, o, "11 landmarks");
  }
  {
    TrainingSet ts = good;
    ts.samples[2].points(0, 7) = -1.0;
    ExpectBuildError(ts, o, "cassette_2");
    ExpectBuildError(ts, o, "landmark 7 lies outside the image");
    ts = good;
    ts.samples[1].points(1, 0) = ts.samples[1].image.rows;  // one past the last row
    ExpectBuildError(ts, o, "landmark 0 lies outside the image");
  }
  {
    TrainingSet ts = good;
    ts.samples[4].image = cv::Mat();
    ExpectBuildError(ts, o, "cassette_4: image is empty");
  }
  {
    TrainingSet ts = good;
    ts.samples[0].points(0, 2) = std::nan("");
    ExpectBuildError(ts, o, "cassette_0");
  }
  {
    // Every landmark of a sample in one place.
    TrainingSet ts = good;
    ts.samples[1].points.setConstant(60.0);
    ExpectBuildError(ts, o, "cassette_1");
    ExpectBuildError(ts, o, "coincident");
  }
  {
    // Two landmarks coincide in every sample: the mean cannot be triangulated.
    TrainingSet ts = good;
    for (auto& s : ts.samples) s.points.col(5) = s.points.col(4);
    ExpectBuildError(ts, o, "landmarks 4 and 5 coincide");
  }
  {
    // All landmarks collinear (distinct points on one line) in every sample.
    TrainingSet ts = good;
    for (auto& s : ts.samples)
      for (int i = 0; i < synth::kCassettePoints; ++i) s.points.col(i) = Eigen::Vector2d(30 + 8 * i, 40 + 3 * i);
    ExpectBuildError(ts, o, "collinear");
  }
  {
    TrainingSet ts = good;
    ts.samples[0].image.convertTo(ts.samples[0].image, CV_16U);
    ExpectBuildError(ts, o, "cassette_0");
  }
}

// Regression test: CheckTrainingSet (model_builder.cc) used to reject only
// a sample whose landmarks were *all* nearly coincident, so one sample with
// two coincident landmarks or with all landmarks on a line built a model
// silently, sampling its texture through degenerate triangles.
TEST(BuildModel, RejectsASingleDegenerateSample) {
  const TrainingSet good = CassetteSet();
  {
    TrainingSet ts = good;
    ts.samples[2].points.col(5) = ts.samples[2].points.col(4);
    ExpectBuildError(ts, BuildOptions{}, "cassette_2");
    ExpectBuildError(ts, BuildOptions{}, "landmarks 4 and 5 coincide");
  }
  {
    TrainingSet ts = good;
    for (int i = 0; i < synth::kCassettePoints; ++i) ts.samples[1].points.col(i) = Eigen::Vector2d(30 + 8 * i, 40 + 3 * i);
    ExpectBuildError(ts, BuildOptions{}, "cassette_1");
    ExpectBuildError(ts, BuildOptions{}, "collinear");
  }
}

// Four levels of the QCIF cassette: level 3's reference frame is 12x10 px
// with 48 texture pixels (aam-info on the 4-level build), a level that never
// finds the object. Refused, naming the level, its pixels and the minimum;
// the 3-level model of the same set (192 pixels at level 2) still builds.
TEST(BuildModel, RefusesALevelWithTooFewTexturePixels) {
  const TrainingSet ts = CassetteSet();
  BuildOptions o;
  o.levels = 4;
  ExpectBuildError(ts, o, "level 3 of 4 samples 48 texture pixels (reference frame 12x10), fewer than the 100");
  o.levels = 3;
  const Model three = BuildModel(ts, o);
  EXPECT_EQ(three.num_levels(), 3);
  EXPECT_GE(three.Summary().levels[2].texture_pixels, 100);
}

// Five copies of one view, and copies moved and scaled (the same shape
// after Procrustes alignment): no shape variation, refused.
TEST(BuildModel, RefusesTrainingShapesWithoutVariation) {
  const TrainingSet good = CassetteSet();
  TrainingSet same = good;
  for (TrainingSample& s : same.samples) {
    s.image = good.samples[0].image;
    s.points = good.samples[0].points;
  }
  ExpectBuildError(same, BuildOptions{}, "the 5 training shapes have no shape variation after Procrustes alignment");
  TrainingSet similar = same;
  for (size_t i = 1; i < similar.samples.size(); ++i) {
    const Eigen::Vector2d centre = good.samples[0].points.rowwise().mean();
    const double scale = 1 - 0.05 * static_cast<double>(i);
    similar.samples[i].points = (scale * (good.samples[0].points.colwise() - centre)).colwise() +
                                (centre + Eigen::Vector2d(2.0 * static_cast<double>(i), -1.0));
  }
  ExpectBuildError(similar, BuildOptions{}, "no shape variation");
}

// The update dp = R dg that the predictor gives for a training sample whose
// true pose is displaced by the pose increment `inc` (a - 1, b, tx, ty) and
// whose parameters are displaced by dc.
Eigen::VectorXf PredictedUpdate(const Model& model, const TrainingSample& s, const double inc[4],
                                const Eigen::VectorXd& dc) {
  const FitState truth = StartFromShape(model, s.points);
  ImagePyramid pyramid;
  pyramid.Build(s.image, model.num_levels(), model.channels());
  internal::LevelEvaluator ev(internal::DataOf(model), 0);
  const Similarity pose = truth.image_from_model * internal::PoseIncrement(inc, 1.0);
  ev.Evaluate(pyramid.level(0), pose, Eigen::VectorXd(truth.params + dc));
  return internal::DataOf(model).levels[0].predictor * ev.residual();
}

TEST(BuildModel, BothPredictorsBuildAndPredictKnownDisplacements) {
  const TrainingSet ts = CassetteSet();
  for (Predictor predictor : {Predictor::kRegression, Predictor::kJacobian}) {
    SCOPED_TRACE(PredictorName(predictor));
    BuildOptions o;
    o.predictor = predictor;
    const Model model = BuildModel(ts, o);
    EXPECT_EQ(model.Summary().predictor, predictor);
    const int p = model.num_params(0);
    for (int l = 0; l < model.num_levels(); ++l) {
      const internal::LevelModel& lm = internal::DataOf(model).levels[static_cast<size_t>(l)];
      EXPECT_EQ(lm.predictor.rows(), 4 + model.num_params(l));
      EXPECT_EQ(lm.predictor.cols(), lm.texture_mean.size());
      EXPECT_TRUE(lm.predictor.allFinite());
    }
    // Displacements of each pose parameter and of the first mode on the
    // middle (frontal) view, at the perturbation sizes the predictors are
    // trained with (translation 0.12, scale 0.05, rotation 5 degrees, 0.25
    // sd) and at about half of them.
    const double sigma0 = model.ParamSigma(0, 0);
    const double zero[4] = {0, 0, 0, 0};
    const Eigen::VectorXf at_truth = PredictedUpdate(model, ts.samples[2], zero, Eigen::VectorXd::Zero(p));
    struct Probe { int index; double amount; };
    for (double size : {1.0, 0.45}) {
      const Probe probes[] = {{0, 0.05 * size},
                              {1, std::sin(5 * 3.14159265358979 / 180) * size},
                              {2, 0.12 * size},
                              {3, -0.12 * size},
                              {4, 0.25 * sigma0 * size}};
      for (const Probe& pr : probes) {
        double inc[4] = {0, 0, 0, 0};
        Eigen::VectorXd dc = Eigen::VectorXd::Zero(p);
        if (pr.index < 4) inc[pr.index] = pr.amount;
        else dc(0) = pr.amount;
        // Relative to the prediction at the true parameters: the training
        // image's own residual (E/m ~ 0.004) gives a small constant offset.
        const Eigen::VectorXf dp = PredictedUpdate(model, ts.samples[2], inc, dc) - at_truth;
        const double left = std::abs(pr.amount - dp(pr.index)) / std::abs(pr.amount);
        std::cout << PredictorName(predictor) << ": parameter " << pr.index << " displaced by " << pr.amount
                  << ", predicted " << dp(pr.index) << " (leaves " << left << " of it)\n";
        EXPECT_LT(left, kMaxRemainingAfterOneUpdate) << "parameter " << pr.index << " by " << pr.amount;
        if (predictor == Predictor::kRegression && size == 1.0) {
          EXPECT_LT(left, kRegressionRemainingAtTrainedSize) << "parameter " << pr.index;
        }
      }
    }
  }
}

TEST(BuildModel, IsDeterministic) {
  const TrainingSet ts = CassetteSet();
  for (Predictor predictor : {Predictor::kRegression, Predictor::kJacobian}) {
    SCOPED_TRACE(PredictorName(predictor));
    BuildOptions o;
    o.predictor = predictor;
    o.threads = 2;  // parallel sections must not change the numbers
    const Model a = BuildModel(ts, o);
    for (int rep = 0; rep < 3; ++rep) {
      const Model b = BuildModel(ts, o);
      for (int l = 0; l < a.num_levels(); ++l) {
        const internal::LevelModel& la = internal::DataOf(a).levels[static_cast<size_t>(l)];
        const internal::LevelModel& lb = internal::DataOf(b).levels[static_cast<size_t>(l)];
        ASSERT_EQ(la.predictor.rows(), lb.predictor.rows());
        ASSERT_EQ(la.predictor.cols(), lb.predictor.cols());
        EXPECT_EQ((la.predictor - lb.predictor).cwiseAbs().maxCoeff(), 0.0f) << "level " << l;
        EXPECT_EQ(la.error_threshold, lb.error_threshold) << "level " << l;
        EXPECT_EQ(la.convergence_translation, lb.convergence_translation) << "level " << l;
        EXPECT_EQ((la.texture_modes - lb.texture_modes).cwiseAbs().maxCoeff(), 0.0f) << "level " << l;
      }
    }
    // A single-threaded build gives the same predictor.
    o.threads = 1;
    const Model c = BuildModel(ts, o);
    EXPECT_EQ((internal::DataOf(a).levels[0].predictor - internal::DataOf(c).levels[0].predictor).cwiseAbs().maxCoeff(), 0.0f);
  }
}

TEST(BuildModel, ReportsProgressFromZeroToOne) {
  const TrainingSet ts = CassetteSet();
  std::vector<std::pair<std::string, double>> calls;
  BuildModel(ts, BuildOptions{}, [&](const std::string& stage, double f) { calls.emplace_back(stage, f); });
  ASSERT_GE(calls.size(), 3u);
  EXPECT_EQ(calls.front().second, 0.0);
  EXPECT_EQ(calls.back().first, "done");
  EXPECT_EQ(calls.back().second, 1.0);
  for (size_t i = 1; i < calls.size(); ++i) EXPECT_GE(calls[i].second, calls[i - 1].second) << calls[i].first;
}

}  // namespace
}  // namespace aam
