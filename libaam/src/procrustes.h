// Generalised Procrustes analysis (section 2.1 of the paper).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "aam/shape.h"

namespace aam::internal {

// RMS distance of the points from their centroid ("size" throughout libaam).
double RmsRadius(const Shape& shape);

// AlignSimilarity (shape.h) over the points with use[i] != 0 (all when
// `use` is null), without allocating; false (out untouched) when the
// sizes differ, no point is used or the used source points coincide.
bool AlignSimilarityOn(const Shape& from, const Shape& to, const uint8_t* use, Similarity* out);

struct ProcrustesResult {
  // Mean shape, centred, RMS radius 1, oriented like the first sample.
  Shape mean;
  // Aligned samples projected into the tangent space of the mean, as
  // 2n-vectors (columns), interleaved x0 y0 x1 y1 ...
  Eigen::MatrixXd aligned;
  // Per sample: the similarity that maps it into the model frame.
  std::vector<Similarity> model_from_sample;
  int iterations = 0;
};

// Aligns shapes for position, scale and rotation to their iteratively
// re-estimated mean, then projects them into the tangent space at the mean
// (x -> x * (|mean|^2 / x . mean)). Throws aam::Error for fewer than two
// shapes, unequal point counts or a shape whose points all coincide.
ProcrustesResult GeneralisedProcrustes(const std::vector<Shape>& shapes,
                                       int max_iterations = 50,
                                       double tolerance = 1e-12);

}  // namespace aam::internal
