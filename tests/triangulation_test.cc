// Tests of the Delaunay triangulation and the model surface
// (libaam/src/triangulation.h).
#include "triangulation.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "test_util.h"

namespace aam::internal {
namespace {

using Triangles = std::vector<std::array<int, 3>>;

std::vector<int> HullIndices(const Shape& points) {
  std::vector<cv::Point2f> pts;
  for (Eigen::Index i = 0; i < points.cols(); ++i)
    pts.emplace_back(static_cast<float>(points(0, i)), static_cast<float>(points(1, i)));
  std::vector<int> hull;
  cv::convexHull(pts, hull);
  return hull;
}

double SignedArea(const Shape& p, const std::array<int, 3>& t) {
  const Eigen::Vector2d a = p.col(t[0]), b = p.col(t[1]), c = p.col(t[2]);
  return 0.5 * ((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
}

// True when q lies strictly inside the circumcircle of triangle t.
bool InCircumcircle(const Shape& p, const std::array<int, 3>& t, const Eigen::Vector2d& q) {
  Eigen::Matrix3d m;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector2d d = p.col(t[k]) - q;
    m.row(k) << d.x(), d.y(), d.squaredNorm();
  }
  // Positive for q inside when the triangle is counter-clockwise in a y-up
  // frame; our triangles have positive area in y-down coordinates, which is
  // the same orientation in this determinant's algebra.
  const double scale = std::pow(m.cwiseAbs().maxCoeff(), 2);
  return m.determinant() > 1e-9 * scale;
}

void ExpectDelaunayCriterion(const Shape& points, const Triangles& tris) {
  for (const auto& t : tris) {
    EXPECT_GT(SignedArea(points, t), 0) << "triangle " << t[0] << " " << t[1] << " " << t[2];
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      if (i == t[0] || i == t[1] || i == t[2]) continue;
      EXPECT_FALSE(InCircumcircle(points, t, points.col(i)))
          << "point " << i << " inside the circumcircle of " << t[0] << " " << t[1] << " " << t[2];
    }
  }
  EXPECT_TRUE(std::is_sorted(tris.begin(), tris.end()));
}

// The triangles tile the convex hull: their areas sum to the hull's
// (shoelace over the hull indices).
void ExpectTilesHull(const Shape& points, const Triangles& tris) {
  double area = 0;
  for (const auto& t : tris) area += SignedArea(points, t);
  const std::vector<int> hull = HullIndices(points);
  double hull_area = 0;
  for (size_t k = 0; k < hull.size(); ++k) {
    const Eigen::Vector2d a = points.col(hull[k]), b = points.col(hull[(k + 1) % hull.size()]);
    hull_area += 0.5 * (a.x() * b.y() - a.y() * b.x());
  }
  EXPECT_NEAR(area, std::abs(hull_area), 1e-9 * std::abs(hull_area));
}

TEST(DelaunayTriangulation, SquarePlusCentreGivesFourTriangles) {
  const Shape points = (Shape(2, 5) << 2, 22, 22, 2, 12,   // x
                        2, 2, 22, 22, 12)                  // y
                           .finished();
  const Triangles tris = DelaunayTriangulation(points);
  ASSERT_EQ(tris.size(), 4u);
  for (const auto& t : tris) {
    // Every triangle uses the centre and one side of the square.
    EXPECT_TRUE(t[0] == 4 || t[1] == 4 || t[2] == 4);
    EXPECT_NEAR(SignedArea(points, t), 100.0, 1e-9);
  }
  ExpectDelaunayCriterion(points, tris);
  ExpectTilesHull(points, tris);
}

Shape RandomPoints(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> coord(-3, 3);
  Shape points(2, n);
  for (int i = 0; i < n; ++i) points.col(i) = Eigen::Vector2d(coord(rng), coord(rng));
  return points;
}

TEST(DelaunayTriangulation, RandomPointSetsSatisfyTheEmptyCircumcircleProperty) {
  std::mt19937 rng(17);
  for (int trial = 0; trial < 10; ++trial) {
    const Shape points = RandomPoints(rng, 4 + trial * 3);
    const Triangles tris = DelaunayTriangulation(points);
    SCOPED_TRACE("trial " + std::to_string(trial));
    ExpectDelaunayCriterion(points, tris);
  }
}

// Regression test: the first DelaunayTriangulation (cv::Subdiv2D with its
// virtual outer vertices only ~3600 units from points scaled into
// [100, 1100]) dropped thin triangles along the hull: with seed 17, trials
// 5, 6, 8 and 9 (n = 19, 22, 28, 31) lost hull edges (trial 5: triangle
// 13-8-7 missing, 25 triangles instead of 26). Fixed by the Bowyer-Watson
// rewrite in triangulation.cc.
TEST(DelaunayTriangulation, RandomPointSetsTileTheConvexHull) {
  std::mt19937 rng(17);
  for (int trial = 0; trial < 10; ++trial) {
    const int n = 4 + trial * 3;
    const Shape points = RandomPoints(rng, n);
    const Triangles tris = DelaunayTriangulation(points);
    SCOPED_TRACE("trial " + std::to_string(trial));
    // Euler: 2n - 2 - h triangles for h hull points.
    const std::vector<int> hull = HullIndices(points);
    EXPECT_EQ(static_cast<int>(tris.size()), 2 * n - 2 - static_cast<int>(hull.size()));
    ExpectTilesHull(points, tris);
  }
}

TEST(DelaunayTriangulation, RejectsCoincidentAndCollinearPoints) {
  const Shape coincident = (Shape(2, 4) << 0, 10, 10, 10, 0, 0, 10, 10).finished();
  EXPECT_THROW(DelaunayTriangulation(coincident), Error);
  const Shape collinear = (Shape(2, 4) << 0, 1, 2, 3, 0, 2, 4, 6).finished();
  EXPECT_THROW(DelaunayTriangulation(collinear), Error);
  EXPECT_THROW(DelaunayTriangulation(Shape::Zero(2, 2)), Error);
  EXPECT_THROW(DelaunayTriangulation(Shape::Constant(2, 5, 1.0)), Error);
}

// Sorted copy of a triangle list with each triangle's indices sorted: the
// triangulation as a set, whatever the orientation.
Triangles AsSet(Triangles tris) {
  for (auto& t : tris) std::sort(t.begin(), t.end());
  std::sort(tris.begin(), tris.end());
  return tris;
}

TEST(DelaunayTriangulation, LargeAndClusteredPointSetsAreDelaunayAndTileTheHull) {
  // Hundreds of points, and a set where half the points crowd into a
  // cluster 1e-3 of the extent across (conditioning of the in-circle test).
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> tiny(-5e-4, 5e-4);
  for (const int n : {60, 150}) {
    for (const bool clustered : {false, true}) {
      SCOPED_TRACE(std::to_string(n) + (clustered ? " clustered" : " uniform") + " points");
      Shape points = RandomPoints(rng, n);
      if (clustered)
        for (int i = 0; i < n / 2; ++i) points.col(i) = Eigen::Vector2d(1 + 6 * tiny(rng), -2 + 6 * tiny(rng));
      const Triangles tris = DelaunayTriangulation(points);
      ExpectDelaunayCriterion(points, tris);
      EXPECT_EQ(static_cast<int>(tris.size()), 2 * n - 2 - static_cast<int>(HullIndices(points).size()));
      ExpectTilesHull(points, tris);
    }
  }
}

TEST(DelaunayTriangulation, IsInvariantUnderASimilarityOfThePoints) {
  // Empty circumcircles survive rotation, uniform scaling and translation,
  // and the Delaunay triangulation of points in general position is unique:
  // the same index triples, from tiny to huge coordinates far from 0.
  std::mt19937 rng(23);
  const Shape points = RandomPoints(rng, 40);
  const Triangles reference = AsSet(DelaunayTriangulation(points));
  struct Pose { double scale, angle, tx, ty; };
  for (const Pose p : {Pose{1e-3, 0.3, 0, 0}, Pose{1e3, -2.0, 5e5, -3e5}, Pose{7.5, 1.1, -40, 1e4}}) {
    SCOPED_TRACE("scale " + std::to_string(p.scale));
    Eigen::Matrix2d r;
    r << std::cos(p.angle), -std::sin(p.angle), std::sin(p.angle), std::cos(p.angle);
    const Shape moved = ((p.scale * r) * points).colwise() + Eigen::Vector2d(p.tx, p.ty);
    const Triangles tris = DelaunayTriangulation(moved);
    EXPECT_EQ(AsSet(tris), reference);
    for (const auto& t : tris) EXPECT_GT(SignedArea(moved, t), 0);
  }
}

TEST(DelaunayTriangulation, AGridWithCollinearHullPointsIsSplitIntoUnitHalfSquares) {
  // A 5 x 4 grid: every cell is cut by one diagonal (the four corners are
  // cocircular, either diagonal is Delaunay), so 2 * 4 * 3 triangles of area
  // 1/2 = 2n - 2 - h with all 14 boundary points on the hull.
  constexpr int kCols = 5, kRows = 4;
  Shape grid(2, kCols * kRows);
  for (int j = 0; j < kRows; ++j)
    for (int i = 0; i < kCols; ++i) grid.col(j * kCols + i) = Eigen::Vector2d(10 + 3 * i, 20 + 3 * j);
  const Triangles tris = DelaunayTriangulation(grid);
  ASSERT_EQ(tris.size(), static_cast<size_t>(2 * (kCols - 1) * (kRows - 1)));
  for (const auto& t : tris) EXPECT_NEAR(SignedArea(grid, t), 4.5, 1e-9);
  ExpectTilesHull(grid, tris);
}

TEST(DelaunayTriangulation, KeepsTheThinTrianglesAlongANearlyFlatHullChain) {
  // The hull's lower chain is 11 points on the flat parabola y = x^2 / 400
  // (turning by 1/200 rad per point); above it three interior points and two
  // top corners. Three chain points span a circle of radius about 200, 20
  // times the extent: thin hull triangles, the case the first implementation
  // lost.
  constexpr int kChain = 11;
  Shape points(2, kChain + 5);
  for (int i = 0; i < kChain; ++i) {
    const double x = i - 5.0;
    points.col(i) = Eigen::Vector2d(x, x * x / 400);
  }
  points.col(kChain) = Eigen::Vector2d(-3, 6);
  points.col(kChain + 1) = Eigen::Vector2d(3, 6);
  points.col(kChain + 2) = Eigen::Vector2d(0, 3);
  points.col(kChain + 3) = Eigen::Vector2d(-1.5, 2.5);
  points.col(kChain + 4) = Eigen::Vector2d(1.5, 2.5);
  const Triangles tris = DelaunayTriangulation(points);
  const int n = kChain + 5, h = kChain + 2;
  EXPECT_EQ(static_cast<int>(tris.size()), 2 * n - 2 - h);
  ExpectDelaunayCriterion(points, tris);
  // The hull area by the shoelace over the known hull order: the chain
  // left to right, then the top corners.
  std::vector<int> hull;
  for (int i = 0; i < kChain; ++i) hull.push_back(i);
  hull.push_back(kChain + 1);
  hull.push_back(kChain);
  double hull_area = 0, area = 0;
  for (size_t k = 0; k < hull.size(); ++k) {
    const Eigen::Vector2d a = points.col(hull[k]), b = points.col(hull[(k + 1) % hull.size()]);
    hull_area += 0.5 * (a.x() * b.y() - a.y() * b.x());
  }
  for (const auto& t : tris) area += SignedArea(points, t);
  EXPECT_NEAR(area, std::abs(hull_area), 1e-9 * std::abs(hull_area));
  // Every chain edge is the side of exactly one triangle.
  for (int i = 0; i + 1 < kChain; ++i) {
    int uses = 0;
    for (const auto& t : tris)
      uses += std::count(t.begin(), t.end(), i) && std::count(t.begin(), t.end(), i + 1);
    EXPECT_EQ(uses, 1) << "chain edge " << i << "-" << i + 1;
  }
}

// Outer square 0..3 (path 0, closed), inner square 4..7 (path 1).

bool CentroidInside(const Shape& p, const std::array<int, 3>& t, const std::vector<int>& poly_idx) {
  std::vector<cv::Point2f> poly;
  for (int i : poly_idx) poly.emplace_back(static_cast<float>(p(0, i)), static_cast<float>(p(1, i)));
  const Eigen::Vector2d c = (p.col(t[0]) + p.col(t[1]) + p.col(t[2])) / 3.0;
  return cv::pointPolygonTest(poly, cv::Point2f(static_cast<float>(c.x()), static_cast<float>(c.y())), false) > 0;
}

TEST(ModelSurfaceTriangles, ConvexHullKeepsEveryTriangle) {
  const Shape mean = aam::test::SquareWithInnerSquare();
  const Triangles all = DelaunayTriangulation(mean);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, aam::test::TwoClosedPaths(kPointInner | kPointHole), ModelSurface::kConvexHull),
            all);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, {}, ModelSurface::kConvexHull), all);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, {}, ModelSurface::kAuto), all);
}

TEST(ModelSurfaceTriangles, AnnotatedOutlineExcludesTheTrianglesOfAHole) {
  const Shape mean = aam::test::SquareWithInnerSquare();
  const Triangles all = DelaunayTriangulation(mean);
  ASSERT_EQ(all.size(), 10u);  // 2n - 2 - h = 16 - 2 - 4
  const std::vector<int> hole_idx = {4, 5, 6, 7};
  Triangles expected;
  for (const auto& t : all)
    if (!CentroidInside(mean, t, hole_idx)) expected.push_back(t);
  ASSERT_EQ(expected.size(), 8u) << "the inner square is two triangles";
  const auto with_hole = aam::test::TwoClosedPaths(kPointInner | kPointHole);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, with_hole, ModelSurface::kAnnotated), expected);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, with_hole, ModelSurface::kAuto), expected);
  // The same inner path without the hole flag is part of the surface.
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, aam::test::TwoClosedPaths(kPointInner), ModelSurface::kAnnotated), all);
}

TEST(ModelSurfaceTriangles, AnnotatedOutlineExcludesAConcavity) {
  // A square with a notch: the outline 0-1-2-3-4 dents in at point 3.
  const Shape mean = (Shape(2, 5) << 0, 10, 10, 5, 0,   // x
                      0, 0, 10, 4, 10)                  // y
                         .finished();
  const Triangles all = DelaunayTriangulation(mean);
  ASSERT_EQ(all.size(), 4u);
  std::vector<LandmarkInfo> topo(5);
  for (int i = 0; i < 5; ++i) topo[static_cast<size_t>(i)] = {0, 0, (i + 4) % 5, (i + 1) % 5};
  const Triangles kept = ModelSurfaceTriangles(mean, all, topo, ModelSurface::kAnnotated);
  ASSERT_EQ(kept.size(), 3u);
  for (const auto& t : kept) {
    std::array<int, 3> s = t;
    std::sort(s.begin(), s.end());
    EXPECT_NE(s, (std::array<int, 3>{2, 3, 4})) << "the notch triangle was kept";
  }
  // The hull keeps the notch; kAuto takes the outline, which encloses every
  // landmark.
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, topo, ModelSurface::kConvexHull).size(), 4u);
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, topo, ModelSurface::kAuto), kept);
}

TEST(ModelSurfaceTriangles, AutoFallsBackToTheHullAndAnnotatedNeedsAPath) {
  const Shape mean = aam::test::SquareWithInnerSquare();
  const Triangles all = DelaunayTriangulation(mean);
  // Only the inner square is a closed path: it does not enclose the outer
  // corners, so kAuto uses the hull.
  std::vector<LandmarkInfo> topo = aam::test::TwoClosedPaths(kPointInner);
  for (int i = 0; i < 4; ++i) topo[static_cast<size_t>(i)] = {2 + i, kPointOpenPath, i, i};
  EXPECT_EQ(ModelSurfaceTriangles(mean, all, topo, ModelSurface::kAuto), all);
  // Open paths only: kAnnotated has no outline to use.
  std::vector<LandmarkInfo> open(8);
  for (int i = 0; i < 8; ++i) open[static_cast<size_t>(i)] = {i, kPointOpenPath, i, i};
  EXPECT_THROW(ModelSurfaceTriangles(mean, all, open, ModelSurface::kAnnotated), Error);
  EXPECT_THROW(ModelSurfaceTriangles(mean, all, {}, ModelSurface::kAnnotated), Error);
}

}  // namespace
}  // namespace aam::internal
