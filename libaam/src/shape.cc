#include "aam/shape.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "aam/error.h"
#include "procrustes.h"

namespace aam {

Box BoundingBox(const Shape& shape) {
  if (shape.cols() == 0) return {};
  Eigen::Vector2d lo = shape.rowwise().minCoeff();
  Eigen::Vector2d hi = shape.rowwise().maxCoeff();
  return {lo.x(), lo.y(), hi.x() - lo.x(), hi.y() - lo.y()};
}

double Iou(const Box& a, const Box& b) {
  const double x0 = std::max(a.x, b.x), y0 = std::max(a.y, b.y);
  const double x1 = std::min(a.x + a.width, b.x + b.width), y1 = std::min(a.y + a.height, b.y + b.height);
  const double inter = std::max(0.0, x1 - x0) * std::max(0.0, y1 - y0);
  const double uni = a.width * a.height + b.width * b.height - inter;
  return uni > 0 ? inter / uni : 0.0;
}

Similarity Similarity::FromScaleRotation(double scale, double radians, double tx, double ty) {
  return {scale * std::cos(radians), scale * std::sin(radians), tx, ty};
}

double Similarity::scale() const { return std::hypot(a, b); }
double Similarity::rotation() const { return std::atan2(b, a); }

Shape Similarity::operator*(const Shape& s) const {
  Eigen::Matrix2d m;
  m << a, -b, b, a;
  Shape out = m * s;
  out.row(0).array() += tx;
  out.row(1).array() += ty;
  return out;
}

Similarity Inverse(const Similarity& t) {
  double d = t.a * t.a + t.b * t.b;
  if (!(d > 0)) throw Error("Inverse: similarity has zero scale");
  double ia = t.a / d, ib = -t.b / d;
  return {ia, ib, -(ia * t.tx - ib * t.ty), -(ib * t.tx + ia * t.ty)};
}

namespace internal {
bool AlignSimilarityOn(const Shape& from, const Shape& to, const uint8_t* use, Similarity* out) {
  if (from.cols() != to.cols()) return false;
  Eigen::Vector2d cf = Eigen::Vector2d::Zero(), ct = Eigen::Vector2d::Zero();
  if (!use) {
    if (from.cols() == 0) return false;
    cf = from.rowwise().mean();
    ct = to.rowwise().mean();
  } else {
    Eigen::Index n = 0;
    for (Eigen::Index i = 0; i < from.cols(); ++i)
      if (use[i]) {
        cf += from.col(i);
        ct += to.col(i);
        ++n;
      }
    if (n == 0) return false;
    cf /= static_cast<double>(n);
    ct /= static_cast<double>(n);
  }
  double sxx = 0, num_a = 0, num_b = 0;
  for (Eigen::Index i = 0; i < from.cols(); ++i) {
    if (use && !use[i]) continue;
    Eigen::Vector2d p = from.col(i) - cf, q = to.col(i) - ct;
    sxx += p.squaredNorm();
    num_a += p.dot(q);
    num_b += p.x() * q.y() - p.y() * q.x();
  }
  if (!(sxx > 0)) return false;
  Similarity t{num_a / sxx, num_b / sxx, 0, 0};
  Eigen::Vector2d off = ct - t * cf;
  t.tx = off.x();
  t.ty = off.y();
  *out = t;
  return true;
}
}  // namespace internal

Similarity AlignSimilarity(const Shape& from, const Shape& to) {
  if (from.cols() != to.cols() || from.cols() < 2)
    throw Error("AlignSimilarity: need two shapes of equal size >= 2 points");
  Similarity t;
  if (!internal::AlignSimilarityOn(from, to, nullptr, &t))
    throw Error("AlignSimilarity: source shape has all points coincident");
  return t;
}

}  // namespace aam
