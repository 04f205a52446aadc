// Tests of the multi-scale initialisation, Algorithm 1 of the paper
// (libaam/include/aam/initialiser.h), on the synthetic cassette sequence.
#include "aam/initialiser.h"

#include <algorithm>
#include <cmath>
#include <iostream>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "model_data.h"
#include "synthetic.h"
#include "test_util.h"

namespace aam {
namespace {

// Every 10th frame of the 300-frame sequence must be found (>= 99 % of 30
// is all of them) with this mean landmark error.
constexpr double kRequiredFoundFraction = 0.99;
constexpr double kFoundTolPx = 0.5;
// Each of two objects in one frame within this mean landmark error.
constexpr double kTwoObjectsTolPx = 1.0;

using test::MeanError;

// Independent of aam::Iou, which the library uses for the same decision.
double ReferenceIou(const Box& a, const Box& b) {
  const double x0 = std::max(a.x, b.x), y0 = std::max(a.y, b.y);
  const double x1 = std::min(a.x + a.width, b.x + b.width), y1 = std::min(a.y + a.height, b.y + b.height);
  const double inter = std::max(0.0, x1 - x0) * std::max(0.0, y1 - y0);
  return inter / (a.width * a.height + b.width * b.height - inter);
}

InitOptions TwoThreads() {
  InitOptions o;
  o.threads = 2;
  return o;
}

TEST(Initialiser, FindsTheObjectInEveryTenthFrame) {
  const Model& model = test::CassetteModel();
  const Initialiser init(model, TwoThreads());
  const synth::CassetteOptions so;
  ImagePyramid pyramid;
  int found = 0, frames = 0;
  double sum = 0, worst = 0;
  for (int f = 0; f < so.frames; f += 10) {
    const synth::SyntheticImage img = synth::RenderCassetteFrame(so, f);
    pyramid.Build(img.image, model.num_levels(), model.channels());
    const std::vector<FitResult> r = init.Detect(pyramid);
    ++frames;
    ASSERT_LE(r.size(), 1u);
    if (r.empty()) {
      std::cout << "  frame " << f << ": not found\n";
      continue;
    }
    EXPECT_TRUE(r[0].passed_quality) << "frame " << f;
    const double e = MeanError(r[0].shape_in_image, img.points);
    if (e > kFoundTolPx) std::cout << "  frame " << f << ": found with error " << e << " px\n";
    found += e <= kFoundTolPx;
    sum += e;
    worst = std::max(worst, e);
  }
  const double fraction = static_cast<double>(found) / frames;
  std::cout << "found within " << kFoundTolPx << " px: " << found << "/" << frames << "; mean error "
            << sum / std::max(1, frames) << " px, worst " << worst << " px; "
            << init.NumConfigurations(synth::kQcifWidth, synth::kQcifHeight, TwoThreads())
            << " configurations per frame\n";
  EXPECT_GE(fraction, kRequiredFoundFraction);
  EXPECT_LE(sum / frames, kFoundTolPx);
}

TEST(Initialiser, FindsNothingInBackgroundFrames) {
  const Model& model = test::CassetteModel();
  const Initialiser init(model, TwoThreads());
  const synth::CassetteOptions so;
  ImagePyramid pyramid;
  int found = 0;
  for (int f : {0, 75, 150, 225, 299}) {
    pyramid.Build(synth::RenderBackground(so, f), model.num_levels(), model.channels());
    const std::vector<FitResult> r = init.Detect(pyramid);
    found += static_cast<int>(r.size());
    for (const FitResult& fit : r)
      std::cout << "  background frame " << f << ": false detection, E " << fit.error << " (threshold "
                << fit.error_threshold << ")\n";
  }
  EXPECT_EQ(found, 0);
}

TEST(Initialiser, APriorRegionFindsTheObjectWithFewerConfigurations) {
  const Model& model = test::CassetteModel();
  const Initialiser init(model, TwoThreads());
  const synth::CassetteOptions so;
  ImagePyramid pyramid;
  int searched_region = 0;
  for (int f : {5, 95, 185, 275}) {
    const synth::SyntheticImage img = synth::RenderCassetteFrame(so, f);
    pyramid.Build(img.image, model.num_levels(), model.channels());
    // A box around the truth, a little larger and off-centre, like a
    // detector's.
    const Box t = BoundingBox(img.points);
    SearchArea area;
    area.region = Box{t.x - 0.15 * t.width, t.y - 0.05 * t.height, 1.2 * t.width, 1.2 * t.height};
    const std::vector<FitResult> r = init.Detect(pyramid, area);
    ASSERT_EQ(r.size(), 1u) << "frame " << f;
    const double e = MeanError(r[0].shape_in_image, img.points);
    EXPECT_LE(e, kFoundTolPx) << "frame " << f;
    const int whole = init.NumConfigurations(pyramid.width(), pyramid.height(), TwoThreads());
    searched_region = init.NumConfigurations(pyramid.width(), pyramid.height(), TwoThreads(), area);
    std::cout << "frame " << f << " with a prior region: error " << e << " px, " << searched_region
              << " configurations (whole image " << whole << ")\n";
    EXPECT_LT(searched_region, whole);
  }
  EXPECT_GT(searched_region, 0);
}

TEST(Initialiser, FindsTwoObjectsSideBySide) {
  const Model& model = test::CassetteModel();
  const synth::CassetteOptions so;
  // Two frames of the sequence side by side: 352 x 144, the right object's
  // landmarks offset by the left frame's width.
  const synth::SyntheticImage left = synth::RenderCassetteFrame(so, 30);
  const synth::SyntheticImage right = synth::RenderCassetteFrame(so, 210);
  cv::Mat both;
  cv::hconcat(left.image, right.image, both);
  ASSERT_EQ(both.cols, 2 * synth::kQcifWidth);
  Shape right_points = right.points;
  right_points.row(0).array() += synth::kQcifWidth;
  InitOptions o = TwoThreads();
  o.max_objects = 2;
  const Initialiser init(model, o);
  ImagePyramid pyramid;
  pyramid.Build(both, model.num_levels(), model.channels());
  const std::vector<FitResult> r = init.Detect(pyramid);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_LE(r[0].error, r[1].error) << "best first";
  EXPECT_LT(ReferenceIou(BoundingBox(r[0].shape_in_image), BoundingBox(r[1].shape_in_image)), o.max_overlap);
  // Match each fit to the nearer truth.
  double e[2][2];
  for (int i = 0; i < 2; ++i) {
    e[i][0] = MeanError(r[static_cast<size_t>(i)].shape_in_image, left.points);
    e[i][1] = MeanError(r[static_cast<size_t>(i)].shape_in_image, right_points);
  }
  const bool straight = e[0][0] + e[1][1] <= e[0][1] + e[1][0];
  const double e_left = straight ? e[0][0] : e[1][0], e_right = straight ? e[1][1] : e[0][1];
  std::cout << "two objects: left error " << e_left << " px, right error " << e_right << " px\n";
  EXPECT_LE(e_left, kTwoObjectsTolPx);
  EXPECT_LE(e_right, kTwoObjectsTolPx);
  // max_objects = 1 returns just one of them.
  const std::vector<FitResult> one = init.Detect(pyramid, TwoThreads());
  ASSERT_EQ(one.size(), 1u);
  EXPECT_LE(std::min(MeanError(one[0].shape_in_image, left.points), MeanError(one[0].shape_in_image, right_points)),
            kTwoObjectsTolPx);
}

TEST(Initialiser, IsDeterministicAcrossThreadCounts) {
  const Model& model = test::CassetteModel();
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 120);
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  InitOptions one = TwoThreads();
  one.threads = 1;
  const std::vector<FitResult> a = Initialiser(model, one).Detect(pyramid);
  const std::vector<FitResult> b = Initialiser(model, TwoThreads()).Detect(pyramid);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(a[0].shape_in_image, b[0].shape_in_image);
}

// A large frame: a synthetic frame (object and its background) pasted at
// `at` into a 1280 x 720 canvas of the upscaled background.
synth::SyntheticImage LargeFrame(int index, cv::Point at) {
  const synth::CassetteOptions so;
  synth::SyntheticImage img = synth::RenderCassetteFrame(so, index);
  cv::Mat canvas;
  cv::resize(synth::RenderBackground(so, index + 1), canvas, cv::Size(1280, 720));
  img.image.copyTo(canvas(cv::Rect(at, img.image.size())));
  img.image = canvas;
  img.points.row(0).array() += at.x;
  img.points.row(1).array() += at.y;
  return img;
}

// max_configurations splits Psi into consecutive parts that together are
// the whole search: the object is found in the part(s) covering it, each
// part examines at most the bound, and the parts cover every configuration.
TEST(Initialiser, SplitsALargeSearchIntoBoundedParts) {
  const Model& model = test::CassetteModel();
  const Initialiser init(model, TwoThreads());
  const synth::SyntheticImage img = LargeFrame(40, {900, 500});
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  InitOptions o = TwoThreads();
  const int all = init.NumConfigurations(img.image.cols, img.image.rows, o);
  o.max_configurations = all / 6;
  const int parts = init.NumParts(img.image.cols, img.image.rows, o);
  ASSERT_EQ(parts, (all + o.max_configurations - 1) / o.max_configurations);
  EXPECT_EQ(init.NumParts(img.image.cols, img.image.rows, TwoThreads()), 1);
  int found_in = 0;
  double best = 1e9;
  SearchArea area;
  for (area.part = 0; area.part < parts; ++area.part) {
    const std::vector<FitResult> r = init.Detect(pyramid, o, area);
    if (r.empty()) continue;
    ++found_in;
    best = std::min(best, MeanError(r[0].shape_in_image, img.points));
  }
  std::cout << all << " configurations at 1280x720 in " << parts << " parts; found in " << found_in
            << " part(s), best error " << best << " px\n";
  EXPECT_GE(found_in, 1);
  EXPECT_LT(found_in, parts);  // the other parts hold only background
  EXPECT_LE(best, kFoundTolPx);
  // Nothing is lost at the bound: the whole search finds it too.
  const std::vector<FitResult> whole = init.Detect(pyramid, TwoThreads());
  ASSERT_EQ(whole.size(), 1u);
  EXPECT_LE(MeanError(whole[0].shape_in_image, img.points), kFoundTolPx);
}

// A model whose translation convergence range is 0 (a crafted file can say
// so) would search a 1-pixel grid: over a 2000x2000 frame that is millions
// of configurations, which is refused with a message instead of taking
// gigabytes; the real model's search of the same frame is far below it.
TEST(Initialiser, AnAbsurdlyLargeSearchIsRefusedBeforeItIsAllocated) {
  const Model& model = test::CassetteModel();
  internal::ModelData tiny = internal::DataOf(model);
  for (internal::LevelModel& l : tiny.levels) l.convergence_translation = 0;
  const Model crafted = internal::Freeze(std::move(tiny));
  const cv::Mat frame(2000, 2000, CV_8UC1, cv::Scalar(128));
  ImagePyramid pyramid;
  pyramid.Build(frame, model.num_levels(), model.channels());
  const Initialiser init(crafted, TwoThreads());
  EXPECT_NE(test::ErrorOf([&] { init.Detect(pyramid); }).find("configurations, above the limit"), std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { (void)init.NumConfigurations(2000, 2000, TwoThreads()); }).find("above the limit"),
            std::string::npos);
  const int real = Initialiser(model, TwoThreads()).NumConfigurations(2000, 2000, TwoThreads());
  std::cout << "the real model over 2000x2000: " << real << " configurations\n";
  EXPECT_GT(real, 0);
  EXPECT_LT(real, 400000);
}

TEST(InitOptions, InvalidOptionsAreRejected) {
  const Model& model = test::CassetteModel();
  struct Case {
    const char* what;
    void (*set)(InitOptions&);
  };
  const Case cases[] = {
      {"final_iterations", [](InitOptions& o) { o.final_iterations = o.transient_iterations; }},
      {"final_iterations", [](InitOptions& o) { o.transient_iterations = 5, o.final_iterations = 4; }},
      {"transient_iterations", [](InitOptions& o) { o.transient_iterations = 0; }},
      {"candidates", [](InitOptions& o) { o.candidates = 0; }},
      {"min_scale", [](InitOptions& o) { o.min_scale = 0; }},
      {"min_scale", [](InitOptions& o) { o.min_scale = 1.5, o.max_scale = 1.2; }},
      {"max_rotation", [](InitOptions& o) { o.max_rotation = -0.1; }},
      {"max_rotation", [](InitOptions& o) { o.max_rotation = 4; }},
      {"param_modes", [](InitOptions& o) { o.param_modes = -1; }},
      {"max_objects", [](InitOptions& o) { o.max_objects = 0; }},
      {"max_overlap", [](InitOptions& o) { o.max_overlap = 1.5; }},
      {"threads", [](InitOptions& o) { o.threads = -1; }},
      {"max_configurations", [](InitOptions& o) { o.max_configurations = -1; }},
  };
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 0);
  ImagePyramid pyramid;
  pyramid.Build(img.image, model.num_levels(), model.channels());
  const Initialiser init(model);
  for (const Case& c : cases) {
    InitOptions o;
    c.set(o);
    try {
      o.Validate();
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(c.what), std::string::npos) << e.what();
    }
    EXPECT_THROW((void)Initialiser(model, o), Error) << c.what;
    EXPECT_THROW(init.Detect(pyramid, o), Error) << c.what;
  }
  EXPECT_NO_THROW(InitOptions{}.Validate());
  // The per-call search area.
  struct AreaCase {
    const char* what;
    void (*set)(SearchArea&);
  };
  const AreaCase area_cases[] = {
      {"part", [](SearchArea& a) { a.part = -1; }},
      {"max_objects", [](SearchArea& a) { a.max_objects = -1; }},
      {"max_objects", [](SearchArea& a) { a.max_objects = 65; }},
      {"region", [](SearchArea& a) { a.region = Box{0, 0, 0, 10}; }},
      {"region", [](SearchArea& a) { a.region = Box{std::nan(""), 0, 10, 10}; }},
      {"region", [](SearchArea& a) { a.region = Box{0, 0, 10, INFINITY}; }},
  };
  for (const AreaCase& c : area_cases) {
    SearchArea a;
    c.set(a);
    EXPECT_NE(test::ErrorOf([&] { a.Validate(); }).find(c.what), std::string::npos) << c.what;
    EXPECT_NE(test::ErrorOf([&] { init.Detect(pyramid, a); }).find(c.what), std::string::npos) << c.what;
  }
  EXPECT_NO_THROW(SearchArea{}.Validate());
  // A pyramid with fewer levels than the model cannot be searched.
  ImagePyramid shallow;
  shallow.Build(img.image, 1, 1);
  EXPECT_THROW(init.Detect(shallow), Error);
}

}  // namespace
}  // namespace aam
