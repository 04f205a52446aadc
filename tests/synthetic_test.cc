#include "synthetic.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "test_util.h"

namespace aam::synth {
namespace {

namespace fs = std::filesystem;

// Files store 17 significant digits: a round trip is exact to far below this.
constexpr double kFileTolPx = 1e-6;
// A landmark line must lie this close to the intensity edge seen in the image.
constexpr double kEdgeTolPx = 0.5;
// ... and on average over many samples this close (per image axis).
constexpr double kEdgeBiasTolPx = 0.08;
// The sequence keeps the object this far from the image border.
constexpr double kBorderMarginPx = 4;

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

cv::Point2d Point(const Shape& s, int i) { return {s(0, i), s(1, i)}; }

std::vector<cv::Point2f> Outline(const Shape& s) {
  std::vector<cv::Point2f> quad;
  for (int i = 0; i < 4; ++i)
    quad.emplace_back(static_cast<float>(s(0, i)), static_cast<float>(s(1, i)));
  return quad;
}

double Sample(const cv::Mat& img, int x, int y) { return img.at<uint8_t>(y, x); }

// Position along a 1-D profile where the intensity crosses half-way from the
// level `outside` of the edge to the extreme level just inside it. `profile`
// holds samples at integer offsets from `first`, `inward` is +1 or -1 (the
// direction of increasing offset that enters the object), `predicted` the
// landmark line's position. Returns the crossing nearest to `predicted`.
double EdgeCrossing(const std::vector<double>& profile, int first, double predicted,
                    int inward) {
  auto at = [&](double pos) {
    int k = static_cast<int>(std::lround(pos)) - first;
    return profile[std::clamp(k, 0, static_cast<int>(profile.size()) - 1)];
  };
  double outside = at(predicted - 2.0 * inward);
  double a = at(predicted + 0.5 * inward), b = at(predicted + 1.5 * inward);
  double inside = std::abs(a - outside) > std::abs(b - outside) ? a : b;
  double level = 0.5 * (outside + inside);
  double best = 1e9;
  for (size_t k = 0; k + 1 < profile.size(); ++k) {
    double v0 = profile[k] - level, v1 = profile[k + 1] - level;
    if (v0 == 0 || (v0 < 0) != (v1 < 0)) {
      double pos = first + static_cast<double>(k) + (v0 == 0 ? 0 : v0 / (v0 - v1));
      if (std::abs(pos - predicted) < std::abs(best - predicted)) best = pos;
    }
  }
  return best;
}

// Signed offsets (image edge minus landmark line, along the image axis the
// profile crosses) between the intensity edge and the line through landmarks
// a and b, sampled at interior fractions of the segment. `outward` is the
// side of the line (+1/-1 along that axis) where the object is not.
struct EdgeOffsets {
  bool along_y = false;  // true: vertical profiles, offsets are in y
  std::vector<double> offsets;
  double worst() const {
    double w = 0;
    for (double o : offsets) w = std::max(w, std::abs(o));
    return w;
  }
};

EdgeOffsets MeasureEdge(const cv::Mat& img, const Shape& s, int a, int b, int outward) {
  cv::Point2d pa = Point(s, a), pb = Point(s, b);
  EdgeOffsets result;
  result.along_y = std::abs(pb.x - pa.x) > std::abs(pb.y - pa.y);
  for (double t : {0.35, 0.45, 0.55, 0.65, 0.75}) {
    cv::Point2d p = pa + t * (pb - pa);
    std::vector<double> profile;
    double predicted;
    int first;
    if (result.along_y) {  // a vertical profile at a pixel column
      int x = static_cast<int>(std::lround(p.x));
      predicted = pa.y + (x - pa.x) / (pb.x - pa.x) * (pb.y - pa.y);
      first = static_cast<int>(std::lround(predicted)) - 5;
      for (int y = first; y <= first + 10; ++y) profile.push_back(Sample(img, x, y));
    } else {  // a horizontal profile at a pixel row
      int y = static_cast<int>(std::lround(p.y));
      predicted = pa.x + (y - pa.y) / (pb.y - pa.y) * (pb.x - pa.x);
      first = static_cast<int>(std::lround(predicted)) - 5;
      for (int x = first; x <= first + 10; ++x) profile.push_back(Sample(img, x, y));
    }
    result.offsets.push_back(EdgeCrossing(profile, first, predicted, -outward) - predicted);
  }
  return result;
}

double EdgeLength(const Shape& s, int a, int b) { return cv::norm(Point(s, a) - Point(s, b)); }

TEST(CassetteTopology, OutlineIsOneClosedPathOfTheFourCorners) {
  std::vector<LandmarkInfo> t = CassetteTopology();
  ASSERT_EQ(static_cast<int>(t.size()), kCassettePoints);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(t[i].path, 0);
    EXPECT_EQ(t[i].flags & kPointInner, 0);
    EXPECT_EQ(t[i].connects_to, (i + 1) % 4);
    EXPECT_EQ(t[(i + 1) % 4].connects_from, i);
  }
  for (int i = 4; i < kCassettePoints; ++i) {
    EXPECT_NE(t[i].path, 0) << i;
    EXPECT_NE(t[i].flags & kPointInner, 0) << i;
    EXPECT_GE(t[i].connects_from, 4);
    EXPECT_LT(t[i].connects_to, kCassettePoints);
  }
}

TEST(RenderCassetteTrainingSet, ViewsAreQcifGreyWithTwelvePointsInside) {
  CassetteOptions options;
  std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  ASSERT_EQ(static_cast<int>(views.size()), options.train_views);
  for (const SyntheticImage& v : views) {
    EXPECT_EQ(v.image.type(), CV_8UC1);
    EXPECT_EQ(v.image.cols, kQcifWidth);
    EXPECT_EQ(v.image.rows, kQcifHeight);
    ASSERT_EQ(v.points.cols(), kCassettePoints);
    Box box = BoundingBox(v.points);
    EXPECT_GE(box.width, 60);  // the paper-like size range
    EXPECT_LE(box.width, 75);
    EXPECT_GT(box.x, kBorderMarginPx);
    EXPECT_LT(box.x + box.width, kQcifWidth - 1 - kBorderMarginPx);
  }
}

TEST(RenderCassetteTrainingSet, YawIncreasesAcrossViews) {
  CassetteOptions options;
  options.train_views = 7;
  std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  double previous = 0;
  for (int i = 0; i < options.train_views; ++i) {
    // Left edge over right edge: the edge turned away looks shorter.
    double ratio = EdgeLength(views[i].points, 0, 3) / EdgeLength(views[i].points, 1, 2);
    if (i > 0) {
      EXPECT_GT(ratio, previous + 0.01) << "view " << i;
    }
    previous = ratio;
  }
  // The middle view is head on; views at -yaw and +yaw are mirror images.
  const Shape& middle = views[3].points;
  EXPECT_NEAR(EdgeLength(middle, 0, 3), EdgeLength(middle, 1, 2), 1e-9);
  constexpr double kCentreX = (kQcifWidth - 1) / 2.0;
  const int mirror[] = {1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10};
  for (int i = 0; i < kCassettePoints; ++i) {
    EXPECT_NEAR(views[0].points(0, i) - kCentreX, kCentreX - views[6].points(0, mirror[i]), 1e-9);
    EXPECT_NEAR(views[0].points(1, i), views[6].points(1, mirror[i]), 1e-9);
  }
}

TEST(RenderCassetteTrainingSet, LandmarkLinesLieOnTheImageEdges) {
  CassetteOptions options;
  std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  double worst = 0, sum[2] = {0, 0};
  int count[2] = {0, 0};
  for (size_t v = 0; v < views.size(); ++v) {
    const cv::Mat& img = views[v].image;
    const Shape& s = views[v].points;
    // The outline (top, right, bottom, left) and an interior landmark pair,
    // the top edge of the label.
    const struct {
      const char* name;
      int a, b, outward;
    } edges[] = {{"top", 0, 1, -1}, {"right", 1, 2, +1}, {"bottom", 3, 2, +1},
                 {"left", 0, 3, -1}, {"label top", 10, 11, -1}};
    for (const auto& e : edges) {
      EdgeOffsets m = MeasureEdge(img, s, e.a, e.b, e.outward);
      EXPECT_LT(m.worst(), kEdgeTolPx) << e.name << " edge of view " << v;
      worst = std::max(worst, m.worst());
      for (double o : m.offsets) {
        sum[m.along_y] += o;
        ++count[m.along_y];
      }
    }
  }
  // A pixel-centre slip (e.g. qcif = cif / 2) would move every edge by a
  // quarter pixel the same way; the mean offset per axis shows it.
  EXPECT_LT(std::abs(sum[0] / count[0]), kEdgeBiasTolPx) << "x";
  EXPECT_LT(std::abs(sum[1] / count[1]), kEdgeBiasTolPx) << "y";
  RecordProperty("worst_edge_error_px", std::to_string(worst));
  RecordProperty("mean_edge_offset_x_px", std::to_string(sum[0] / count[0]));
  RecordProperty("mean_edge_offset_y_px", std::to_string(sum[1] / count[1]));
}

TEST(RenderCassetteFrame, IsDeterministicAndOrderIndependent) {
  CassetteOptions options;
  SyntheticImage a = RenderCassetteFrame(options, 37);
  RenderCassetteFrame(options, 3);
  SyntheticImage b = RenderCassetteFrame(options, 37);
  EXPECT_TRUE(SameImage(a.image, b.image));
  EXPECT_EQ(a.points, b.points);

  CassetteOptions other = options;
  other.seed = 2;
  SyntheticImage c = RenderCassetteFrame(other, 37);
  cv::Mat diff;
  cv::absdiff(a.image, c.image, diff);
  EXPECT_GT(cv::countNonZero(diff > 8), static_cast<int>(a.image.total() / 4));
  EXPECT_GT((a.points - c.points).norm(), 1.0);

  std::vector<SyntheticImage> t1 = RenderCassetteTrainingSet(options);
  std::vector<SyntheticImage> t2 = RenderCassetteTrainingSet(other);
  for (size_t i = 0; i < t1.size(); ++i) EXPECT_TRUE(SameImage(t1[i].image, t2[i].image));
}

TEST(RenderCassetteFrame, ConcurrentRendersMatchSerialOnes) {
  CassetteOptions options;
  options.seed = 11;
  constexpr int kThreads = 4, kPerThread = 3;
  std::vector<cv::Mat> parallel(kThreads * kPerThread);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] {
      for (int k = 0; k < kPerThread; ++k)
        parallel[t * kPerThread + k] = RenderCassetteFrame(options, 10 * (t * kPerThread + k)).image;
    });
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kThreads * kPerThread; ++i)
    EXPECT_TRUE(SameImage(parallel[i], RenderCassetteFrame(options, 10 * i).image)) << i;
}

TEST(RenderCassetteFrame, ObjectStaysInsideAndMoves) {
  CassetteOptions options;
  double min_x = 1e9, max_x = -1e9, min_y = 1e9, max_y = -1e9, min_roll = 1e9, max_roll = -1e9;
  double min_width = 1e9, max_width = 0;
  for (int f = 0; f < options.frames; ++f) {
    Shape p = RenderCassetteFrame(options, f).points;
    ASSERT_EQ(p.cols(), kCassettePoints) << "frame " << f;
    EXPECT_GE(p.row(0).minCoeff(), kBorderMarginPx) << "frame " << f;
    EXPECT_GE(p.row(1).minCoeff(), kBorderMarginPx) << "frame " << f;
    EXPECT_LE(p.row(0).maxCoeff(), kQcifWidth - 1 - kBorderMarginPx) << "frame " << f;
    EXPECT_LE(p.row(1).maxCoeff(), kQcifHeight - 1 - kBorderMarginPx) << "frame " << f;
    Eigen::Vector2d centre = p.leftCols(4).rowwise().mean();
    min_x = std::min(min_x, centre.x()), max_x = std::max(max_x, centre.x());
    min_y = std::min(min_y, centre.y()), max_y = std::max(max_y, centre.y());
    // In-plane rotation read off the left edge (vertical in the object and,
    // since yaw is about the vertical axis, vertical in the image at roll 0).
    double roll = std::atan2(-(p(0, 3) - p(0, 0)), p(1, 3) - p(1, 0)) * 180 / std::numbers::pi;
    min_roll = std::min(min_roll, roll), max_roll = std::max(max_roll, roll);
    double width = EdgeLength(p, 0, 1);
    min_width = std::min(min_width, width), max_width = std::max(max_width, width);
  }
  EXPECT_GT(max_x - min_x, 40);
  EXPECT_GT(max_y - min_y, 25);
  EXPECT_LT(max_roll, 15.0 + 1e-9);
  EXPECT_GT(min_roll, -15.0 - 1e-9);
  EXPECT_GT(max_roll - min_roll, 15);
  EXPECT_GT(max_width / min_width, 1.2);
}

TEST(RenderCassetteFrame, ObjectCoversExactlyTheLandmarkOutline) {
  // The frame and RenderBackground share clutter, lighting and noise, so
  // they agree pixel for pixel away from the object and differ on it.
  CassetteOptions options;
  options.seed = 5;
  constexpr double kBandPx = 1.5;
  for (int f : {0, 77, 150, 233, 299}) {
    SyntheticImage frame = RenderCassetteFrame(options, f);
    cv::Mat background = RenderBackground(options, f);
    std::vector<cv::Point2f> quad = Outline(frame.points);
    int outside = 0, outside_equal = 0, inside = 0, inside_differ = 0;
    for (int y = 0; y < kQcifHeight; ++y) {
      for (int x = 0; x < kQcifWidth; ++x) {
        double d = cv::pointPolygonTest(quad, cv::Point2f(x, y), true);
        int diff = std::abs(frame.image.at<uint8_t>(y, x) - background.at<uint8_t>(y, x));
        if (d < -kBandPx) {
          ++outside;
          outside_equal += diff == 0;
        } else if (d > kBandPx) {
          ++inside;
          inside_differ += diff > 2;
        }
      }
    }
    EXPECT_EQ(outside_equal, outside) << "frame " << f;
    EXPECT_GT(inside_differ, 0.85 * inside) << "frame " << f;
  }
}

TEST(RenderCassetteFrame, LeavesFrameOverTheStatedInterval) {
  for (int frames : {300, 41}) {
    CassetteOptions options;
    options.frames = frames;
    options.leaves_frame = true;
    int first_absent = -1, last_absent = -1;
    for (int f = 0; f < frames; ++f) {
      SyntheticImage frame = RenderCassetteFrame(options, f);
      bool expect_absent = f >= 0.4 * frames && f < 0.55 * frames;
      if (expect_absent) {
        EXPECT_EQ(frame.points.cols(), 0) << "frame " << f << " of " << frames;
        EXPECT_TRUE(SameImage(frame.image, RenderBackground(options, f))) << "frame " << f;
        if (first_absent < 0) first_absent = f;
        last_absent = f;
      } else {
        EXPECT_EQ(frame.points.cols(), kCassettePoints) << "frame " << f << " of " << frames;
      }
    }
    ASSERT_GE(first_absent, 1);
    // It slides out to the right and back in from the left: the frames next
    // to the gap show the object cut by the border.
    Shape before = RenderCassetteFrame(options, first_absent - 1).points;
    Shape after = RenderCassetteFrame(options, last_absent + 1).points;
    EXPECT_GT(before.row(0).maxCoeff(), kQcifWidth - 0.5);
    EXPECT_LT(before.row(0).minCoeff(), kQcifWidth - 0.5);
    EXPECT_LT(after.row(0).minCoeff(), -0.5);
    EXPECT_GT(after.row(0).maxCoeff(), -0.5);
  }
}

TEST(RenderCassetteFrame, RejectsBadOptionsAndIndices) {
  CassetteOptions options;
  EXPECT_THROW(RenderCassetteFrame(options, -1), Error);
  EXPECT_THROW(RenderCassetteFrame(options, options.frames), Error);
  EXPECT_THROW(RenderBackground(options, options.frames), Error);
  CassetteOptions bad = options;
  bad.train_views = 0;
  EXPECT_THROW(RenderCassetteTrainingSet(bad), Error);
  bad = options;
  bad.noise_sd = -1;
  EXPECT_THROW(RenderCassetteFrame(bad, 0), Error);
  bad = options;
  bad.max_yaw_degrees = 90;
  EXPECT_THROW(RenderCassetteTrainingSet(bad), Error);
  bad = options;
  bad.frames = 0;
  EXPECT_THROW(RenderCassetteFrame(bad, 0), Error);
}

// The occluders hide the stated fraction of the object in every frame of
// the window and nothing outside it, and the per-landmark occlusion truth
// agrees with the image: a hidden landmark's pixel changed from the
// unoccluded render of the same frame, and for the bands every hidden
// landmark lies on the band's side of every visible one.
TEST(RenderCassetteFrame, OccludersHideTheStatedFractionWithLandmarkTruth) {
  for (Occluder kind : {Occluder::kBlack, Occluder::kClutter, Occluder::kHand})
    for (double fraction : {0.2, 0.3, 0.4}) {
      SCOPED_TRACE(std::string(OccluderName(kind)) + " " + std::to_string(fraction));
      CassetteOptions so;
      so.frames = 200;
      so.occluder = kind;
      so.occluded_fraction = fraction;
      CassetteOptions clean = so;
      clean.occluder = Occluder::kNone;
      const FrameRange window = DisturbanceWindow(so);
      ASSERT_EQ(window.begin, 70);
      ASSERT_EQ(window.end, 130);  // 60 frames
      int hidden = 0, hidden_changed = 0, total = 0;
      for (int i = 60; i < 140; i += 3) {
        const SyntheticImage f = RenderCassetteFrame(so, i);
        const SyntheticImage c = RenderCassetteFrame(clean, i);
        ASSERT_EQ(f.occluded.size(), static_cast<size_t>(kCassettePoints));
        if (!window.contains(i)) {
          EXPECT_TRUE(SameImage(f.image, c.image)) << "frame " << i;
          EXPECT_EQ(f.occluded_area, 0) << "frame " << i;
          EXPECT_EQ(std::count(f.occluded.begin(), f.occluded.end(), 1), 0) << "frame " << i;
          continue;
        }
        EXPECT_NEAR(f.occluded_area, fraction, 0.01) << "frame " << i;
        EXPECT_EQ(f.points, c.points);
        double hidden_x = -1e9, hidden_y = -1e9, shown_x = 1e9, shown_y = 1e9;
        for (int k = 0; k < kCassettePoints; ++k) {
          ++total;
          const int x = static_cast<int>(std::lround(f.points(0, k))), y = static_cast<int>(std::lround(f.points(1, k)));
          // Mean absolute change over the 3 x 3 pixels around it.
          const cv::Rect patch(x - 1, y - 1, 3, 3);
          const double diff = cv::norm(f.image(patch), c.image(patch), cv::NORM_L1) / 9;
          if (f.occluded[static_cast<size_t>(k)]) {
            ++hidden;
            hidden_changed += diff > 10;  // beyond the two renders' noise (sd 4 each)
            hidden_x = std::max(hidden_x, f.points(0, k));
            hidden_y = std::max(hidden_y, f.points(1, k));
          } else {
            shown_x = std::min(shown_x, f.points(0, k));
            shown_y = std::min(shown_y, f.points(1, k));
          }
        }
        if (kind == Occluder::kBlack) EXPECT_LT(hidden_x, shown_x) << "frame " << i;    // a band from the left
        if (kind == Occluder::kClutter) EXPECT_LT(hidden_y, shown_y) << "frame " << i;  // a band from the top
      }
      EXPECT_GT(hidden, 0);
      EXPECT_LT(hidden, total);
      EXPECT_GE(hidden_changed, 0.8 * hidden);
    }
}

// The lighting effects change the object's appearance in the window only,
// and hide nothing: the shadow darkens part of the object, the highlight
// saturates part of it.
TEST(RenderCassetteFrame, LightingEffectsStayInTheirWindow) {
  for (Lighting kind : {Lighting::kShadowEdge, Lighting::kHighlight}) {
    SCOPED_TRACE(LightingName(kind));
    CassetteOptions so;
    so.frames = 200;
    so.lighting = kind;
    CassetteOptions clean = so;
    clean.lighting = Lighting::kNone;
    for (int i : {50, 80, 100, 125, 150}) {
      const SyntheticImage f = RenderCassetteFrame(so, i), c = RenderCassetteFrame(clean, i);
      EXPECT_EQ(std::count(f.occluded.begin(), f.occluded.end(), 1), 0);
      const Box b = BoundingBox(f.points);
      const cv::Rect box(static_cast<int>(b.x), static_cast<int>(b.y), static_cast<int>(b.width), static_cast<int>(b.height));
      cv::Mat d;
      cv::subtract(f.image(box), c.image(box), d, cv::noArray(), CV_32F);
      double lo = 0, hi = 0;
      cv::minMaxLoc(d, &lo, &hi);
      if (!DisturbanceWindow(so).contains(i)) {
        EXPECT_TRUE(SameImage(f.image, c.image)) << "frame " << i;
      } else if (kind == Lighting::kShadowEdge) {
        EXPECT_LT(lo, -30) << "frame " << i;
        EXPECT_LT(hi, 1) << "frame " << i;  // only darker
      } else {
        EXPECT_GT(hi, 60) << "frame " << i;
        EXPECT_EQ(cv::countNonZero(f.image(box) == 255) > 0, true) << "frame " << i;
      }
    }
  }
}

TEST(RenderCassetteFrame, RejectsBadDisturbanceOptions) {
  CassetteOptions so;
  so.occluder = Occluder::kBlack;
  so.occluded_fraction = 0.7;
  EXPECT_NE(test::ErrorOf([&] { RenderCassetteFrame(so, 0); }).find("occluded_fraction"), std::string::npos);
  so.occluded_fraction = 0.3;
  so.leaves_frame = true;
  EXPECT_NE(test::ErrorOf([&] { RenderCassetteFrame(so, 0); }).find("leaves_frame"), std::string::npos);
}

TEST(WriteCassetteDataset, WritesFilesThatReadBackExactly) {
  CassetteOptions options;
  options.frames = 12;  // absent over frames 5 and 6
  options.leaves_frame = true;
  const fs::path dir = fs::path(test::TempDir()) / "cassette";
  WriteCassetteDataset(dir.string(), options);

  std::vector<SyntheticImage> views = RenderCassetteTrainingSet(options);
  for (int i = 0; i < options.train_views; ++i) {
    std::string stem = "cassette_0" + std::to_string(i);
    cv::Mat png = cv::imread((dir / "train" / (stem + ".png")).string(), cv::IMREAD_UNCHANGED);
    EXPECT_TRUE(SameImage(png, views[i].image)) << stem;
    Annotation a = ReadAsf((dir / "train" / (stem + ".asf")).string(), kQcifWidth, kQcifHeight);
    ASSERT_EQ(a.points.cols(), kCassettePoints);
    EXPECT_LT((a.points - views[i].points).cwiseAbs().maxCoeff(), kFileTolPx) << stem;
    EXPECT_EQ(a.image_file, stem + ".png");
    std::vector<LandmarkInfo> topology = CassetteTopology();
    ASSERT_EQ(a.topology.size(), topology.size());
    for (size_t k = 0; k < topology.size(); ++k) {
      EXPECT_EQ(a.topology[k].path, topology[k].path);
      EXPECT_EQ(a.topology[k].flags, topology[k].flags);
      EXPECT_EQ(a.topology[k].connects_from, topology[k].connects_from);
      EXPECT_EQ(a.topology[k].connects_to, topology[k].connects_to);
    }
  }
  EXPECT_FALSE(fs::exists(dir / "train" / "cassette_05.png"));

  std::ifstream csv(dir / "sequence" / "groundtruth.csv");
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  std::string header = "frame,present";
  for (int i = 0; i < kCassettePoints; ++i)
    header += ",x" + std::to_string(i) + ",y" + std::to_string(i);
  EXPECT_EQ(line, header);
  for (int f = 0; f < options.frames; ++f) {
    SyntheticImage frame = RenderCassetteFrame(options, f);
    char stem[32];
    std::snprintf(stem, sizeof(stem), "frame_%05d", f);
    const fs::path png_path = dir / "sequence" / (std::string(stem) + ".png");
    const fs::path pts_path = dir / "sequence" / (std::string(stem) + ".pts");
    EXPECT_TRUE(SameImage(cv::imread(png_path.string(), cv::IMREAD_UNCHANGED), frame.image))
        << stem;
    ASSERT_TRUE(std::getline(csv, line)) << stem;
    const bool present = frame.points.cols() == kCassettePoints;
    EXPECT_EQ(present, !(f == 5 || f == 6)) << stem;
    EXPECT_EQ(fs::exists(pts_path), present) << stem;
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), 1 + 2 * kCassettePoints) << stem;
    if (present) {
      Annotation a = ReadPts(pts_path.string());
      ASSERT_EQ(a.points.cols(), kCassettePoints);
      EXPECT_LT((a.points - frame.points).cwiseAbs().maxCoeff(), kFileTolPx) << stem;
      // The CSV row: frame, 1, then x0, y0, ... with 6 decimals.
      std::vector<double> values;
      std::string field;
      std::stringstream row(line);
      while (std::getline(row, field, ',')) values.push_back(std::stod(field));
      ASSERT_EQ(static_cast<int>(values.size()), 2 + 2 * kCassettePoints);
      EXPECT_EQ(values[0], f);
      EXPECT_EQ(values[1], 1);
      for (int i = 0; i < kCassettePoints; ++i) {
        EXPECT_NEAR(values[2 + 2 * i], frame.points(0, i), 1e-6);
        EXPECT_NEAR(values[3 + 2 * i], frame.points(1, i), 1e-6);
      }
    } else {
      EXPECT_EQ(line, std::to_string(f) + ",0" + std::string(2 * kCassettePoints, ','));
    }
  }
  EXPECT_FALSE(std::getline(csv, line));
}

// With an occluder the data set has occlusion.csv: one row per frame of
// the window, the hidden area and the per-landmark truth of the renders.
TEST(WriteCassetteDataset, WritesTheOcclusionTruth) {
  const fs::path dir = test::TempDir();
  CassetteOptions so;
  so.frames = 20;
  so.train_views = 2;
  so.occluder = Occluder::kHand;
  WriteCassetteDataset(dir.string(), so);
  std::ifstream csv(dir / "sequence" / "occlusion.csv");
  ASSERT_TRUE(csv.good());
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("frame,area,o0,o1,", 0), 0u) << line;
  const FrameRange window = DisturbanceWindow(so);
  int rows = 0;
  while (std::getline(csv, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> v;
    while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 2u + kCassettePoints) << line;
    const int frame = static_cast<int>(v[0]);
    EXPECT_EQ(frame, window.begin + rows);
    const SyntheticImage f = RenderCassetteFrame(so, frame);
    EXPECT_NEAR(v[1], f.occluded_area, 1e-4);
    for (int k = 0; k < kCassettePoints; ++k) EXPECT_EQ(v[2 + static_cast<size_t>(k)], f.occluded[static_cast<size_t>(k)]);
    ++rows;
  }
  EXPECT_EQ(rows, window.end - window.begin);
  // Without one there is none.
  const fs::path plain = test::TempDir() + "/plain";
  so.occluder = Occluder::kNone;
  WriteCassetteDataset(plain.string(), so);
  EXPECT_FALSE(fs::exists(plain / "sequence" / "occlusion.csv"));
}

TEST(WriteCassetteDataset, ThrowsNamingTheFaultyPath) {
  const fs::path blocker = fs::path(test::TempDir()) / "not_a_directory";
  std::ofstream(blocker) << "x";
  CassetteOptions options;
  options.frames = 2;
  try {
    WriteCassetteDataset(blocker.string(), options);
    FAIL() << "expected aam::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(blocker.string()), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace aam::synth
