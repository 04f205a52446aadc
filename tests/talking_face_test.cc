// Real video (issue "Fitting..."): a person-specific model from FGNet
// talking-face frames 0, 10, ..., 90 tracks frames 100-199 from automatic
// initialisation. Skips when ../shared/data is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>
#include <utility>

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
  bo.max_combined_modes = 0;  // all that 99 % needs (7), not the default cap
  const Model model = BuildModel(ts, bo);
  const TrackScore s = Track100To199(dir, model);
  std::cout << "talking face: lost " << s.lost << ", mean " << s.mean << " px, worst frame " << s.worst << " px\n";
  constexpr double kMeanPx = 3.0, kWorstPx = 6.0;
  EXPECT_EQ(s.lost, 0);
  EXPECT_LE(s.mean, kMeanPx);
  EXPECT_LT(s.worst, kWorstPx);
}

// `aam-build DIR` without options: the automatic shape modes keep what
// moves the landmarks by 0.3 px or more (5 modes of these frames). The
// paper's 0.95 of the variance kept 3 and tracked at 3.50 px, worst frame
// 5.44 px; measured now 2.57 px, worst 4.39 px (4.28 px from the last
// fit, before the tracker's Kalman default).
TEST(TalkingFace, TheDefaultBuildTracksFrames100To199) {
  AAM_REQUIRE_DATA("talking_face");
  const fs::path dir = fs::path(test::DataDir()) / "talking_face";
  const Model model = BuildModel(Frames(dir, {0, 10, 20, 30, 40, 50, 60, 70, 80, 90}), BuildOptions{});
  const TrackScore s = Track100To199(dir, model);
  std::cout << "talking face, default build: lost " << s.lost << ", mean " << s.mean << " px, worst frame "
            << s.worst << " px\n";
  constexpr double kMeanPx = 2.8, kWorstPx = 5.0;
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

// Frames 100-199 with an occluder pasted over the mouth (points 48-66) or
// one eye (points 27-31) for frames 130-159: a patch of grey clutter over
// the region's bounding box grown by 12 px, following the annotation.
struct OccludedScore {
  int lost = 0, lost_in_window = 0;
  double visible_mean = 0;      // unoccluded points, frames 130-159
  double outside_mean = 0;      // every point, the other frames
  int hidden = 0, hidden_flagged = 0, shown = 0, shown_flagged = 0;  // landmark flags in the window
};

OccludedScore TrackOccluded(const fs::path& dir, const Model& model, int first_point, int last_point,
                            const TrackerOptions& options) {
  Tracker tracker(model, options);
  OccludedScore score;
  double visible_sum = 0, outside_sum = 0;
  int visible_n = 0, outside_n = 0;
  cv::RNG rng(7);
  cv::Mat clutter(576, 720, CV_8UC3);
  rng.fill(clutter, cv::RNG::UNIFORM, 40, 200);
  cv::GaussianBlur(clutter, clutter, cv::Size(0, 0), 3);
  for (int i = 100; i < 200; ++i) {
    cv::Mat image = cv::imread(Frame(dir, "images", i, "jpg"), cv::IMREAD_COLOR);
    const Shape truth = ReadPts(Frame(dir, "points", i, "pts")).points;
    const bool in = i >= 130 && i < 160;
    std::vector<bool> hidden(static_cast<size_t>(truth.cols()), false);
    if (in) {
      const Box b = BoundingBox(truth.middleCols(first_point, last_point - first_point + 1));
      const cv::Rect r = cv::Rect(static_cast<int>(b.x) - 12, static_cast<int>(b.y) - 12, static_cast<int>(b.width) + 24,
                                  static_cast<int>(b.height) + 24) &
                         cv::Rect(0, 0, image.cols, image.rows);
      clutter(r).copyTo(image(r));
      for (int k = 0; k < truth.cols(); ++k)
        hidden[static_cast<size_t>(k)] = r.contains(cv::Point(static_cast<int>(truth(0, k)), static_cast<int>(truth(1, k))));
    }
    const std::vector<TrackedObject>& objs = tracker.Process(image);
    if (objs.empty() || objs[0].state == TrackState::kLost) {
      ++score.lost;
      score.lost_in_window += in;
      continue;
    }
    const FitResult& fit = objs[0].fit;
    for (int k = 0; k < truth.cols(); ++k) {
      const double e = (fit.shape_in_image.col(k) - truth.col(k)).norm();
      const bool flagged = k < static_cast<int>(fit.point_visible.size()) && fit.point_visible[static_cast<size_t>(k)] == 0;
      if (!in) {
        outside_sum += e;
        ++outside_n;
      } else if (hidden[static_cast<size_t>(k)]) {
        ++score.hidden;
        score.hidden_flagged += flagged;
      } else {
        visible_sum += e;
        ++visible_n;
        ++score.shown;
        score.shown_flagged += flagged;
      }
    }
  }
  score.visible_mean = visible_sum / std::max(1, visible_n);
  score.outside_mean = outside_sum / std::max(1, outside_n);
  return score;
}

// Issue "Occlusion and lighting": the person-specific model keeps the
// track through 30 frames of an occluded mouth or eye, fits the points
// left visible within 4 px, and keeps its accuracy on the other frames.
TEST(TalkingFace, KeepsTheTrackWithTheMouthOrAnEyeHidden) {
  AAM_REQUIRE_DATA("talking_face");
  const fs::path dir = fs::path(test::DataDir()) / "talking_face";
  BuildOptions bo;
  bo.shape_variance = 0.99;
  bo.combined_variance = 0.99;
  bo.texture_variance = 0.98;
  bo.max_combined_modes = 0;  // all that 99 % needs (7), not the default cap
  const Model model = BuildModel(Frames(dir, {0, 10, 20, 30, 40, 50, 60, 70, 80, 90}), bo);
  const TrackScore clean = Track100To199(dir, model);
  TrackerOptions l2;
  l2.fit.norm = ErrorNorm::kL2;
  for (const auto& [name, first, last] : {std::tuple{"mouth", 48, 66}, std::tuple{"eye", 27, 31}}) {
    const OccludedScore robust = TrackOccluded(dir, model, first, last, TrackerOptions{});
    const OccludedScore plain = TrackOccluded(dir, model, first, last, l2);
    for (const auto& [norm, s] : {std::pair{"robust", robust}, std::pair{"L2", plain}})
      std::cout << name << " hidden, " << norm << ": lost " << s.lost << " (" << s.lost_in_window
                << " in frames 130-159), visible points " << s.visible_mean << " px, other frames " << s.outside_mean
                << " px (clean run " << clean.mean << " px); hidden points flagged " << s.hidden_flagged << "/"
                << s.hidden << ", visible ones " << s.shown_flagged << "/" << s.shown << "\n";
    EXPECT_EQ(robust.lost, 0) << name;
    EXPECT_LE(robust.visible_mean, 4.0) << name;
    EXPECT_LE(robust.outside_mean, clean.mean + 0.3) << name;
  }
}

}  // namespace
}  // namespace aam
