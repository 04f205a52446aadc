// Real video (issue "Fitting..."): a person-specific model from FGNet
// talking-face frames 0, 10, ..., 90 tracks frames 100-199 from automatic
// initialisation. Skips when ../shared/data is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>

#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "test_util.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

std::string Frame(const fs::path& dir, const char* sub, int i, const char* ext) {
  char name[64];
  std::snprintf(name, sizeof name, "franck_%05d.%s", i, ext);
  return (dir / sub / name).string();
}

TrainingSet Frames(const fs::path& dir, const std::vector<int>& frames) {
  TrainingSet ts;
  for (int i : frames) {
    cv::Mat image = cv::imread(Frame(dir, "images", i, "jpg"), cv::IMREAD_COLOR);
    EXPECT_FALSE(image.empty()) << Frame(dir, "images", i, "jpg");
    ts.samples.push_back({Frame(dir, "images", i, "jpg"), image,
                          ReadPts(Frame(dir, "points", i, "pts"), image.cols, image.rows).points});
  }
  return ts;
}

struct TrackScore {
  int lost = 0;
  double mean = 0, worst = 0;
};

TrackScore Track100To199(const fs::path& dir, const Model& model) {
  Tracker tracker(model);
  TrackScore score;
  double sum = 0;
  for (int i = 100; i < 200; ++i) {
    const cv::Mat image = cv::imread(Frame(dir, "images", i, "jpg"), cv::IMREAD_COLOR);
    const Shape truth = ReadPts(Frame(dir, "points", i, "pts")).points;
    const std::vector<TrackedObject>& objs = tracker.Process(image);
    if (objs.empty() || objs[0].state == TrackState::kLost) {
      ++score.lost;
      continue;
    }
    const double e = (objs[0].fit.shape_in_image - truth).colwise().norm().mean();
    sum += e;
    score.worst = std::max(score.worst, e);
  }
  score.mean = sum / std::max(1, 100 - score.lost);
  return score;
}

TEST(TalkingFace, TracksFrames100To199) {
  AAM_REQUIRE_DATA("talking_face");
  const fs::path dir = fs::path(test::DataDir()) / "talking_face";
  const TrainingSet ts = Frames(dir, {0, 10, 20, 30, 40, 50, 60, 70, 80, 90});
  // A person-specific model keeps nearly all the variation of its 10 frames.
  BuildOptions bo;
  bo.shape_variance = 0.99;
  bo.combined_variance = 0.99;
  bo.texture_variance = 0.98;
  const Model model = BuildModel(ts, bo);
  const TrackScore s = Track100To199(dir, model);
  std::cout << "talking face: lost " << s.lost << ", mean " << s.mean << " px, worst frame " << s.worst << " px\n";
  constexpr double kMeanPx = 3.0, kWorstPx = 6.0;
  EXPECT_EQ(s.lost, 0);
  EXPECT_LE(s.mean, kMeanPx);
  EXPECT_LT(s.worst, kWorstPx);
}

// A model of four frames reproduces each of them almost exactly (E 1e-4),
// so a presence threshold learnt from their own fits rejected every frame
// it had not seen: it lost 83 of frames 100-199, though it fitted the
// others within 2.3 px. The threshold now allows the texture error of a
// held-out frame (cross-validated at build time).
TEST(TalkingFace, AModelOfFourFramesKeepsTheTrack) {
  AAM_REQUIRE_DATA("talking_face");
  const fs::path dir = fs::path(test::DataDir()) / "talking_face";
  const Model model = BuildModel(Frames(dir, {0, 25, 86, 99}), BuildOptions{});
  const TrackScore s = Track100To199(dir, model);
  std::cout << "talking face, 4 frames: lost " << s.lost << ", mean " << s.mean << " px, worst frame " << s.worst
            << " px\n";
  // Measured: 0 lost, mean 4.6 px, worst 6.9 px (the old threshold: 83 lost).
  constexpr int kMaxLost = 5;
  constexpr double kMeanPx = 6.0;
  EXPECT_LE(s.lost, kMaxLost);
  EXPECT_LE(s.mean, kMeanPx);
}

}  // namespace
}  // namespace aam
