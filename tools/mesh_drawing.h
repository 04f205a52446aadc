// Drawing a triangle mesh of landmarks: the one implementation behind the
// tools' overlays (aam-fit, aam-modes) and the GStreamer elements' (aamtrack
// draw=true, aamoverlay). Depends on OpenCV only, so both sides link it.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

namespace aam::drawing {

// OpenCV draws with integer coordinates; a 4-bit fractional shift keeps
// sub-pixel landmarks where they are (a 1/16 px grid). Pass kSubpixelShift
// as the `shift` of cv::line/circle/rectangle with points from Subpixel().
inline constexpr int kSubpixelShift = 4;
inline constexpr double kSubpixelOne = 1 << kSubpixelShift;
// The point (x, y) - origin in 1/16 pixel.
inline cv::Point Subpixel(double x, double y, cv::Point2d origin = {0, 0}) {
  return {static_cast<int>(std::lround((x - origin.x) * kSubpixelOne)),
          static_cast<int>(std::lround((y - origin.y) * kSubpixelOne))};
}

// An undirected mesh edge between landmarks `from` < `to`.
struct MeshEdge {
  int from = 0, to = 0;
  auto operator<=>(const MeshEdge&) const = default;
};

// Every edge of the triangles exactly once, lower index first, sorted.
// An inner edge is shared by two triangles that list it in opposite
// directions; a boundary edge belongs to one triangle, in whichever
// direction that lists it, so edges are made unique, not filtered by
// direction. Indices that do not fit an int are dropped.
std::vector<MeshEdge> MeshEdges(std::span<const std::array<int, 3>> triangles);
// Same for 3 * n_triangles flat indices (the GstAamFitMeta layout).
std::vector<MeshEdge> MeshEdges(const uint32_t* indices, size_t n_triangles);

// Draws `edges` between the landmarks xy = [x0, y0, x1, y1, ...] (n_points
// of them, image pixel = landmark - origin) anti-aliased with sub-pixel
// precision; edges naming a missing landmark are skipped. Allocates nothing.
void DrawMeshEdges(cv::Mat& image, std::span<const MeshEdge> edges,
                   const float* xy, size_t n_points, cv::Point2d origin,
                   const cv::Scalar& colour, int thickness);
void DrawMeshEdges(cv::Mat& image, std::span<const MeshEdge> edges,
                   const double* xy, size_t n_points, cv::Point2d origin,
                   const cv::Scalar& colour, int thickness);

}  // namespace aam::drawing
