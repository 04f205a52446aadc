// Tests of the piecewise-affine warp table (libaam/src/piecewise_affine_warp.h);
// the triangulation it runs on is tested in triangulation_test.cc.
#include "piecewise_affine_warp.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <utility>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "test_util.h"
#include "triangulation.h"

namespace aam::internal {
namespace {

using Triangles = std::vector<std::array<int, 3>>;

// Bilinear interpolation of a linear image is exact; float arithmetic on
// intensities of a few hundred leaves errors far below this.
constexpr double kSampleTol = 1e-3;
// Barycentric weights are stored as float.
constexpr double kBaryTol = 1e-5;

// Pixels (x, y) of a w x h frame whose centre lies in the closed polygon.
std::set<std::pair<int, int>> PixelsInside(const std::vector<cv::Point2f>& poly, int w, int h) {
  std::set<std::pair<int, int>> out;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (cv::pointPolygonTest(poly, cv::Point2f(static_cast<float>(x), static_cast<float>(y)), false) >= 0)
        out.insert({x, y});
  return out;
}

// Checks that every table sample appears once and that its barycentric
// coordinates reproduce its pixel position from its triangle's vertices.
std::set<std::pair<int, int>> CheckTable(const WarpTable& w, const Triangles& tris) {
  std::set<std::pair<int, int>> seen;
  EXPECT_EQ(w.triangle_begin.size(), tris.size() + 1);
  EXPECT_EQ(w.triangle_begin.front(), 0);
  EXPECT_EQ(w.triangle_begin.back(), w.num_pixels());
  EXPECT_EQ(w.barycentric.size(), 3u * static_cast<size_t>(w.num_pixels()));
  for (size_t t = 0; t < tris.size(); ++t) {
    EXPECT_LE(w.triangle_begin[t], w.triangle_begin[t + 1]);
    for (int i = w.triangle_begin[t]; i < w.triangle_begin[t + 1]; ++i) {
      const int x = w.pixel_x[static_cast<size_t>(i)], y = w.pixel_y[static_cast<size_t>(i)];
      EXPECT_TRUE(seen.insert({x, y}).second) << "pixel " << x << "," << y << " sampled twice";
      const float* bc = &w.barycentric[3 * static_cast<size_t>(i)];
      Eigen::Vector2d p = Eigen::Vector2d::Zero();
      for (int k = 0; k < 3; ++k) {
        EXPECT_GE(bc[k], -kBaryTol);
        p += static_cast<double>(bc[k]) * w.vertices.col(tris[t][static_cast<size_t>(k)]);
      }
      EXPECT_NEAR(bc[0] + bc[1] + bc[2], 1.0, kBaryTol);
      EXPECT_NEAR(p.x(), x, 1e-3);
      EXPECT_NEAR(p.y(), y, 1e-3);
    }
  }
  return seen;
}

TEST(BuildWarpTable, CoversEachPixelOfTheSquareExactlyOnce) {
  const Shape points = (Shape(2, 5) << 2, 22, 22, 2, 12, 2, 2, 22, 22, 12).finished();
  const Triangles tris = DelaunayTriangulation(points);
  const WarpTable w = BuildWarpTable(points, tris, 25, 25);
  EXPECT_EQ(w.width, 25);
  EXPECT_EQ(w.height, 25);
  const std::set<std::pair<int, int>> seen = CheckTable(w, tris);
  // The closed square [2, 22]^2 holds 21 x 21 pixel centres, edges included.
  EXPECT_EQ(w.num_pixels(), 21 * 21);
  for (int y = 2; y <= 22; ++y)
    for (int x = 2; x <= 22; ++x) EXPECT_TRUE(seen.count({x, y})) << "pixel " << x << "," << y << " missed";
}

TEST(BuildWarpTable, CoversEachPixelOfAnIrregularHullExactlyOnce) {
  // Non-integer vertices: no pixel centre lies on the hull boundary.
  const Shape points = (Shape(2, 7) << 1.3, 30.7, 41.2, 25.1, 6.6, 18.4, 29.9,   // x
                        2.2, 1.7, 25.3, 38.9, 30.1, 14.6, 20.2)                 // y
                           .finished();
  const Triangles tris = DelaunayTriangulation(points);
  const WarpTable w = BuildWarpTable(points, tris, 44, 41);
  const std::set<std::pair<int, int>> seen = CheckTable(w, tris);
  std::vector<cv::Point2f> pts, hull;
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    pts.emplace_back(static_cast<float>(points(0, i)), static_cast<float>(points(1, i)));
  cv::convexHull(pts, hull);
  EXPECT_EQ(seen, PixelsInside(hull, 44, 41));
  // Clipped by a frame smaller than the shape: only pixels inside the frame.
  const WarpTable clipped = BuildWarpTable(points, tris, 20, 20);
  for (int i = 0; i < clipped.num_pixels(); ++i) {
    EXPECT_LT(clipped.pixel_x[static_cast<size_t>(i)], 20);
    EXPECT_LT(clipped.pixel_y[static_cast<size_t>(i)], 20);
  }
  EXPECT_EQ(CheckTable(clipped, tris), PixelsInside(hull, 20, 20));
  // A frame that misses every triangle is an error.
  const Shape far = (points.array() + 100.0).matrix();
  EXPECT_THROW(BuildWarpTable(far, tris, 20, 20), Error);
}

// A float image with I_k(x, y) = a_k x + b_k y + c_k per channel.
cv::Mat LinearImage(int w, int h, int channels) {
  cv::Mat img(h, w, CV_32FC(channels));
  for (int y = 0; y < h; ++y) {
    float* row = img.ptr<float>(y);
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < channels; ++k)
        row[x * channels + k] = static_cast<float>((0.7 - 0.2 * k) * x + (0.4 + 0.3 * k) * y + 10 + 50 * k);
  }
  return img;
}

double LinearValue(double x, double y, int k) { return (0.7 - 0.2 * k) * x + (0.4 + 0.3 * k) * y + 10 + 50 * k; }

struct WarpFixture {
  Shape ref;
  Triangles tris;
  WarpTable table;
  WarpFixture() {
    ref = (Shape(2, 7) << 1.3, 30.7, 41.2, 25.1, 6.6, 18.4, 29.9, 2.2, 1.7, 25.3, 38.9, 30.1, 14.6, 20.2)
              .finished();
    tris = DelaunayTriangulation(ref);
    table = BuildWarpTable(ref, tris, 44, 41);
  }
};

TEST(SampleTexture, IsExactOnALinearImageUnderAnAffineWarp) {
  const WarpFixture f;
  for (int channels : {1, 3}) {
    SCOPED_TRACE(channels == 1 ? "grey" : "colour");
    const cv::Mat img = LinearImage(160, 120, channels);
    // One affine map (not just a similarity) for the whole shape.
    Eigen::Matrix2d A;
    A << 1.6, 0.3, -0.25, 1.2;
    const Eigen::Vector2d t(40.5, 30.25);
    const Shape target = (A * f.ref).colwise() + t;
    std::vector<float> out(static_cast<size_t>(f.table.num_pixels() * channels));
    const double inside = SampleTexture(f.table, f.tris, target.data(), img, out.data());
    EXPECT_EQ(inside, 1.0);
    double worst = 0;
    for (int i = 0; i < f.table.num_pixels(); ++i) {
      const Eigen::Vector2d p(f.table.pixel_x[static_cast<size_t>(i)], f.table.pixel_y[static_cast<size_t>(i)]);
      const Eigen::Vector2d q = A * p + t;
      for (int k = 0; k < channels; ++k)
        worst = std::max(worst, std::abs(out[static_cast<size_t>(i * channels + k)] - LinearValue(q.x(), q.y(), k)));
    }
    EXPECT_LT(worst, kSampleTol);
  }
}

TEST(SampleTexture, IsExactPerTriangleUnderAPiecewiseAffineWarp) {
  const WarpFixture f;
  const cv::Mat img = LinearImage(160, 120, 1);
  // Move the vertices independently: each triangle gets its own affine map,
  // the image point of a sample is its barycentric mix of the moved vertices.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> jitter(-3, 3);
  Shape target = (1.5 * f.ref).colwise() + Eigen::Vector2d(50, 40);
  for (Eigen::Index i = 0; i < target.size(); ++i) target.data()[i] += jitter(rng);
  std::vector<float> out(static_cast<size_t>(f.table.num_pixels()));
  SampleTexture(f.table, f.tris, target.data(), img, out.data());
  double worst = 0;
  for (size_t t = 0; t < f.tris.size(); ++t) {
    // The affine map of triangle t, solved from its three vertex pairs in double.
    Eigen::Matrix3d src, dst;
    for (int k = 0; k < 3; ++k) {
      src.col(k) << f.ref.col(f.tris[t][static_cast<size_t>(k)]), 1;
      dst.col(k) << target.col(f.tris[t][static_cast<size_t>(k)]), 1;
    }
    const Eigen::Matrix3d target_from_ref = dst * src.inverse();
    for (int i = f.table.triangle_begin[t]; i < f.table.triangle_begin[t + 1]; ++i) {
      const Eigen::Vector3d q =
          target_from_ref * Eigen::Vector3d(f.table.pixel_x[static_cast<size_t>(i)], f.table.pixel_y[static_cast<size_t>(i)], 1);
      worst = std::max(worst, std::abs(out[static_cast<size_t>(i)] - LinearValue(q.x(), q.y(), 0)));
    }
  }
  EXPECT_LT(worst, kSampleTol);
}

TEST(SampleTexture, ClampsToTheBorderOutsideAndReportsTheInsideFraction) {
  const WarpFixture f;
  const cv::Mat img = LinearImage(30, 30, 1);  // smaller than the shape's image
  // Shifted by half a pixel so that no sample lands on the border x = 29.
  const Shape target = (f.ref.array() + 0.5).matrix();  // reaches x = 41.7 > 29
  std::vector<float> out(static_cast<size_t>(f.table.num_pixels()));
  const double inside = SampleTexture(f.table, f.tris, target.data(), img, out.data());
  int expected_inside = 0;
  double worst = 0;
  for (int i = 0; i < f.table.num_pixels(); ++i) {
    const double x = f.table.pixel_x[static_cast<size_t>(i)] + 0.5, y = f.table.pixel_y[static_cast<size_t>(i)] + 0.5;
    expected_inside += x <= 29 && y <= 29;
    // Nearest border value: the linear image at the clamped point.
    worst = std::max(worst, std::abs(out[static_cast<size_t>(i)] - LinearValue(std::min(x, 29.0), std::min(y, 29.0), 0)));
  }
  EXPECT_NEAR(inside, static_cast<double>(expected_inside) / f.table.num_pixels(), 1e-12);
  EXPECT_LT(inside, 1.0);
  EXPECT_LT(worst, kSampleTol);
  // A NaN shape does not read outside the image.
  Shape nan_shape = f.ref;
  nan_shape.setConstant(std::nan(""));
  EXPECT_EQ(SampleTexture(f.table, f.tris, nan_shape.data(), img, out.data()), 0.0);
  for (float v : out) EXPECT_EQ(v, static_cast<float>(LinearValue(0, 0, 0)));
  // 8-bit images are not sampled.
  cv::Mat grey8(30, 30, CV_8UC1, cv::Scalar(3));
  EXPECT_THROW(SampleTexture(f.table, f.tris, target.data(), grey8, out.data()), Error);
}

// Outer square 0..3 (path 0, closed), inner square 4..7 (path 1).

TEST(BuildWarpTable, OverAnAnnotatedSurfaceSamplesNoPixelInsideTheHole) {
  const Shape mean = aam::test::SquareWithInnerSquare();
  const Triangles all = DelaunayTriangulation(mean);
  const std::vector<int> hole_idx = {4, 5, 6, 7};
  const auto with_hole = aam::test::TwoClosedPaths(kPointInner | kPointHole);
  const Triangles surface = ModelSurfaceTriangles(mean, all, with_hole, ModelSurface::kAnnotated);
  const Shape ref = (4.0 * mean).array() + 2.0;
  const WarpTable w = BuildWarpTable(ref, surface, 45, 45);
  CheckTable(w, surface);
  std::vector<cv::Point2f> hole;
  for (int i : hole_idx) hole.emplace_back(static_cast<float>(ref(0, i)), static_cast<float>(ref(1, i)));
  int in_hole = 0;
  for (int i = 0; i < w.num_pixels(); ++i)
    in_hole += cv::pointPolygonTest(hole, cv::Point2f(static_cast<float>(w.pixel_x[static_cast<size_t>(i)]),
                                                      static_cast<float>(w.pixel_y[static_cast<size_t>(i)])),
                                    false) > 0;
  EXPECT_EQ(in_hole, 0);
  EXPECT_LT(w.num_pixels(), BuildWarpTable(ref, all, 45, 45).num_pixels());
}

}  // namespace
}  // namespace aam::internal
