#include "mesh_drawing.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <utility>

namespace aam::drawing {
namespace {

// OpenCV draws with integer coordinates; a 4-bit fractional shift keeps
// sub-pixel landmarks where they are (a 1/16 px grid).

void SortUnique(std::vector<MeshEdge>& edges) {
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
}

template <typename Index>
void AddTriangle(const Index* t, std::vector<MeshEdge>& edges) {
  for (int k = 0; k < 3; ++k) {
    const Index p = t[k], q = t[(k + 1) % 3];
    if (!std::in_range<int>(p) || !std::in_range<int>(q)) continue;
    // Not std::minmax of the casts: it would return references to them.
    const int a = static_cast<int>(p), b = static_cast<int>(q);
    edges.push_back({std::min(a, b), std::max(a, b)});
  }
}

template <typename Coord>
cv::Point Fixed(const Coord* xy, int i, cv::Point2d origin) {
  return Subpixel(xy[2 * i], xy[2 * i + 1], origin);
}

template <typename Coord>
void Draw(cv::Mat& image, std::span<const MeshEdge> edges, const Coord* xy,
          size_t n_points, cv::Point2d origin, const cv::Scalar& colour,
          int thickness) {
  for (const MeshEdge& e : edges) {
    if (e.from < 0 || static_cast<size_t>(e.to) >= n_points) continue;
    cv::line(image, Fixed(xy, e.from, origin), Fixed(xy, e.to, origin), colour,
             thickness, cv::LINE_AA, kSubpixelShift);
  }
}

}  // namespace

std::vector<MeshEdge> MeshEdges(std::span<const std::array<int, 3>> triangles) {
  std::vector<MeshEdge> edges;
  edges.reserve(3 * triangles.size());
  for (const std::array<int, 3>& t : triangles) AddTriangle(t.data(), edges);
  SortUnique(edges);
  return edges;
}

std::vector<MeshEdge> MeshEdges(const uint32_t* indices, size_t n_triangles) {
  std::vector<MeshEdge> edges;
  edges.reserve(3 * n_triangles);
  for (size_t t = 0; t < n_triangles; ++t) AddTriangle(indices + 3 * t, edges);
  SortUnique(edges);
  return edges;
}

void DrawMeshEdges(cv::Mat& image, std::span<const MeshEdge> edges,
                   const float* xy, size_t n_points, cv::Point2d origin,
                   const cv::Scalar& colour, int thickness) {
  Draw(image, edges, xy, n_points, origin, colour, thickness);
}

void DrawMeshEdges(cv::Mat& image, std::span<const MeshEdge> edges,
                   const double* xy, size_t n_points, cv::Point2d origin,
                   const cv::Scalar& colour, int thickness) {
  Draw(image, edges, xy, n_points, origin, colour, thickness);
}

}  // namespace aam::drawing
