// Real faces, person-independent (issue "Fitting..."): IMM persons 01-24
// train, 25-30 test, 58 points. Skips when ../shared/data is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>

#include "aam/initialiser.h"
#include "aam/model_builder.h"
#include "test_util.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

// The face settings used throughout the README.
BuildOptions FaceOptions() {
  BuildOptions o;
  o.levels = 3;
  o.reference_scale = 0.5;
  o.shape_variance = 0.95;  // README: the IMM faces keep the paper's fraction
  o.combined_variance = 0.8;
  o.texture_variance = 0.6;
  return o;
}

double InterOcular(const Shape& s) {
  return (s.block(0, 13, 2, 8).rowwise().mean() - s.block(0, 21, 2, 8).rowwise().mean()).norm();
}

double NormalisedError(const Shape& fit, const Shape& truth) {
  return (fit - truth).colwise().norm().mean() / InterOcular(truth);
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / static_cast<double>(v.size());
}

double FractionBelow(const std::vector<double>& v, double t) {
  return v.empty() ? 0 : static_cast<double>(std::count_if(v.begin(), v.end(), [t](double x) { return x < t; })) /
                             static_cast<double>(v.size());
}

// The ground-truth box of `points` moved and scaled by up to +-10 % of its
// size (three draws of u, in this order).
Box PerturbedBox(const Shape& points, std::mt19937& rng, std::uniform_real_distribution<double>& u) {
  const Box gt = BoundingBox(points);
  const double dx = u(rng), dy = u(rng), ds = u(rng);
  const double w = gt.width * (1 + ds), h = gt.height * (1 + ds);
  return Box{gt.x + 0.5 * gt.width + dx * gt.width - 0.5 * w, gt.y + 0.5 * gt.height + dy * gt.height - 0.5 * h, w,
             h};
}

// The person-independent split: the images of persons 01-24 (training) and
// 25-30 (test), each sorted by name.
void ImmSplit(std::vector<std::string>* train_files, std::vector<std::string>* test_files) {
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    const int person = std::stoi(e.path().filename().string().substr(0, 2));
    if (person <= 24) train_files->push_back(e.path().string());
    else if (person <= 30) test_files->push_back(e.path().string());
  }
  std::sort(train_files->begin(), train_files->end());
  std::sort(test_files->begin(), test_files->end());
}

TEST(ImmFaces, PersonIndependentFitFromBoxAndAutomaticSearch) {
  AAM_REQUIRE_DATA("imm_face_db");
  std::vector<std::string> train, test;
  ImmSplit(&train, &test);
  ASSERT_EQ(train.size(), 144u);
  ASSERT_EQ(test.size(), 36u);
  const Model model = BuildModel(LoadTrainingSet(train), FaceOptions());
  const TrainingSet faces = LoadTrainingSet(test);

  InitOptions io;
  io.threads = 2;
  // The project-out stage with the settings chosen by cross-validation on
  // persons 01-24 (README), inverse compositional with the default polish;
  // without it the combined model reaches 44 % below 0.06.
  FitOptions fit;
  fit.refine_iterations = 20;
  fit.refine_shape_prior = 100;
  const Initialiser initialiser(model, io, fit);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<double> start_e, box_e, auto_e;
  ImagePyramid pyramid;
  for (const TrainingSample& s : faces.samples) {
    const Box box = PerturbedBox(s.points, rng, u);
    const FitState start = StartFromBox(model, box);
    start_e.push_back(NormalisedError(start.image_from_model * model.ShapeInstance(0, start.params), s.points));
    pyramid.Build(s.image, model.num_levels(), model.channels());
    SearchArea narrowed;
    narrowed.region = box;
    const std::vector<FitResult> from_box = initialiser.Detect(pyramid, narrowed);
    box_e.push_back(from_box.empty() ? 1e9 : NormalisedError(from_box[0].shape_in_image, s.points));
    const std::vector<FitResult> found = initialiser.Detect(pyramid);
    auto_e.push_back(found.empty() ? 1e9 : NormalisedError(found[0].shape_in_image, s.points));
  }
  std::cout << "start: mean " << Mean(start_e) << "; from box: mean " << Mean(box_e) << ", < 0.06 "
            << FractionBelow(box_e, 0.06) << "; auto: < 0.10 " << FractionBelow(auto_e, 0.10) << "\n";
  EXPECT_GT(Mean(start_e), 0.25);  // the starts really are far off
  constexpr double kMeanTarget = 0.07;
  EXPECT_LE(Mean(box_e), kMeanTarget);
  // Issue 13: the inverse-compositional stage with its polish (the default
  // FitOptions::refine_polish_iterations) matches finite differences'
  // 0.055 (measured 0.0542; 0.0580 without the polish).
  constexpr double kStageTarget = 0.055;
  EXPECT_LE(Mean(box_e), kStageTarget);
  constexpr double kBelowTarget = 0.50;  // of the faces below 0.06
  EXPECT_GE(FractionBelow(box_e, 0.06), kBelowTarget);
  constexpr double kAutoFound = 0.90;
  EXPECT_GE(FractionBelow(auto_e, 0.10), kAutoFound);
}

// Issue 13, "defaults that fit the data": a model built with no options at
// all (BuildOptions{}) finds the unseen faces by Algorithm 1 over the whole
// image, with the project-out stage aam-fit runs by default. Before the
// coarse-to-fine convergence judgement and the combined-mode cap the same build
// found 86 % (measured: 2.6 s per image over 169 092 starts); measured 100 %
// after, and 94 % on the training persons' 4-fold cross-validation that
// chose the cap (README "Fitting and tracking").
TEST(ImmFaces, DefaultBuiltModelFindsUnseenFacesAutomatically) {
  AAM_REQUIRE_DATA("imm_face_db");
  std::vector<std::string> train, test;
  ImmSplit(&train, &test);
  ASSERT_EQ(train.size(), 144u);
  ASSERT_EQ(test.size(), 36u);
  const Model model = BuildModel(LoadTrainingSet(train), BuildOptions{});
  const ModelSummary summary = model.Summary();
  EXPECT_EQ(model.num_params(0), 6);  // the default cap binds (51 modes at 95 %)
  const TrainingSet faces = LoadTrainingSet(test);
  InitOptions io;
  io.threads = 2;
  FitOptions fit;
  fit.refine_iterations = 20;  // aam-fit's defaults
  fit.refine_shape_prior = 100;
  const Initialiser initialiser(model, io, fit);
  // The coarsest level converges from far enough that the search over a
  // 640x480 image stays small (it tried 169 092 starts).
  const int starts = initialiser.NumConfigurations(640, 480, io);
  EXPECT_LE(starts, 5000);
  std::vector<double> auto_e;
  ImagePyramid pyramid;
  for (const TrainingSample& s : faces.samples) {
    pyramid.Build(s.image, model.num_levels(), model.channels());
    const std::vector<FitResult> found = initialiser.Detect(pyramid);
    auto_e.push_back(found.empty() ? 1e9 : NormalisedError(found[0].shape_in_image, s.points));
  }
  std::cout << "default-built model: " << model.num_params(0) << " combined modes at level 0, coarsest range "
            << summary.levels.back().convergence_translation << ", " << starts << " starts; auto: < 0.10 " << FractionBelow(auto_e, 0.10)
            << ", mean " << Mean(auto_e) << "\n";
  EXPECT_GE(FractionBelow(auto_e, 0.10), 0.95);
}

// Issue "Occlusion and lighting": the spot-light images (the 5th of each
// person) fit within 1.15x the error of the same persons' frontal neutral
// ones (the 1st), person-independent, under the robust norm (the tracker's
// default); L2 is printed beside it. Measured with the polish: robust
// 0.0441 against 0.0387 (1.14x), L2 0.0446 against 0.0386 (1.16x).
TEST(ImmFaces, SpotLightImagesFitAsWellAsFrontalOnes) {
  AAM_REQUIRE_DATA("imm_face_db");
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  std::vector<std::string> train, frontal, spot;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    const std::string name = e.path().filename().string();
    const int person = std::stoi(name.substr(0, 2));
    if (person <= 24) train.push_back(e.path().string());
    else if (person <= 30 && name[3] == '1') frontal.push_back(e.path().string());
    else if (person <= 30 && name[3] == '5') spot.push_back(e.path().string());
  }
  std::sort(train.begin(), train.end());
  std::sort(frontal.begin(), frontal.end());
  std::sort(spot.begin(), spot.end());
  ASSERT_EQ(frontal.size(), 6u);
  ASSERT_EQ(spot.size(), 6u);
  const Model model = BuildModel(LoadTrainingSet(train), FaceOptions());
  InitOptions io;
  io.threads = 2;
  for (ErrorNorm norm : {ErrorNorm::kRobust, ErrorNorm::kL2}) {
    FitOptions fit;
    fit.refine_iterations = 20;
    fit.refine_shape_prior = 100;
    fit.norm = norm;
    const Initialiser initialiser(model, io, fit);
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(-0.1, 0.1);
    ImagePyramid pyramid;
    auto mean_error = [&](const std::vector<std::string>& files) {
      std::vector<double> e;
      for (const TrainingSample& s : LoadTrainingSet(files).samples) {
        SearchArea narrowed;
        narrowed.region = PerturbedBox(s.points, rng, u);
        pyramid.Build(s.image, model.num_levels(), model.channels());
        const std::vector<FitResult> found = initialiser.Detect(pyramid, narrowed);
        e.push_back(found.empty() ? 1e9 : NormalisedError(found[0].shape_in_image, s.points));
      }
      return Mean(e);
    };
    const double f = mean_error(frontal), sl = mean_error(spot);
    std::cout << (norm == ErrorNorm::kRobust ? "robust" : "L2") << ": frontal " << f << ", spot-light " << sl << " ("
              << sl / f << "x)\n";
    // Issue 14's bound, for the occlusion- and light-robust norm. Under L2
    // the polish (FitOptions::refine_polish_iterations) brought both down,
    // the frontal faces more: 0.0423 -> 0.0386 and 0.0461 -> 0.0446, 1.16x.
    if (norm == ErrorNorm::kRobust) EXPECT_LE(sl, 1.15 * f);
  }
}

// models/face.aam, found by its short name, on the persons it was built
// without (25-30): Algorithm 1 narrowed to each +-10 % box.
TEST(ImmFaces, ShippedFaceModelFitsUnseenFaces) {
  AAM_REQUIRE_DATA("imm_face_db");
  const std::string path = ResolveModelPath("face");
  EXPECT_EQ(fs::path(path).filename(), "face.aam");
  const Model model = Model::Load(path);
  EXPECT_EQ(model.name(), "face");
  EXPECT_EQ(model.num_points(), 58);
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  std::vector<std::string> test;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    const int person = std::stoi(e.path().filename().string().substr(0, 2));
    if (person >= 25 && person <= 30) test.push_back(e.path().string());
  }
  std::sort(test.begin(), test.end());
  ASSERT_EQ(test.size(), 36u);
  const TrainingSet faces = LoadTrainingSet(test);
  InitOptions io;
  io.threads = 2;
  const Initialiser initialiser(model, io);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<double> errors;
  ImagePyramid pyramid;
  for (const TrainingSample& s : faces.samples) {
    SearchArea narrowed;
    narrowed.region = PerturbedBox(s.points, rng, u);
    pyramid.Build(s.image, model.num_levels(), model.channels());
    const std::vector<FitResult> fits = initialiser.Detect(pyramid, narrowed);
    errors.push_back(fits.empty() ? 1e9 : NormalisedError(fits[0].shape_in_image, s.points));
  }
  std::cout << "models/face.aam on persons 25-30: mean " << Mean(errors) << ", < 0.10 "
            << FractionBelow(errors, 0.10) << "\n";
  EXPECT_LE(Mean(errors), 0.07);  // models/README.md: 0.065
  EXPECT_GE(FractionBelow(errors, 0.10), 0.90);  // 94.4 %
}

}  // namespace
}  // namespace aam
