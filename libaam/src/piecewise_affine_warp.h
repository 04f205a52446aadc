// The piecewise-affine warp of section 2.2, as a precomputed table walk.
#pragma once

#include <array>
#include <vector>

#include <opencv2/core.hpp>

#include "model_data.h"

namespace aam::internal {

// Builds the warp table of a reference frame: every pixel centre of the
// width x height frame that lies inside a triangle of `vertices` gets that
// triangle and its barycentric coordinates. Throws aam::Error when no pixel
// is covered.
WarpTable BuildWarpTable(const Eigen::Matrix2Xd& vertices,
                         const std::vector<std::array<int, 3>>& triangles, int width,
                         int height);

// Fills the table's derived arrays (WarpTable::beta, gamma) from its
// barycentric weights: BuildWarpTable does, and a table read from a file
// must be finished so.
void FinishWarpTable(WarpTable& table);

// Samples `image` (CV_32FC1 or CV_32FC3) under the shape `shape_xy`
// (interleaved x0 y0 x1 y1 ... in that image's pixels): out[i*ch + k] is
// channel k at the image point that reference sample i maps to, by bilinear
// interpolation. Points outside the image take the nearest border value.
// Returns the fraction of samples that fell inside the image.
double SampleTexture(const WarpTable& warp, const std::vector<std::array<int, 3>>& triangles,
                     const double* shape_xy, const cv::Mat& image, float* out);

}  // namespace aam::internal
