#include "piecewise_affine_warp.h"

#include <algorithm>
#include <cmath>

#include "aam/error.h"

namespace aam::internal {

WarpTable BuildWarpTable(const Eigen::Matrix2Xd& vertices,
                         const std::vector<std::array<int, 3>>& triangles, int width,
                         int height) {
  WarpTable w;
  w.width = width;
  w.height = height;
  w.vertices = vertices;
  w.triangle_begin.assign(triangles.size() + 1, 0);
  for (size_t t = 0; t < triangles.size(); ++t) {
    w.triangle_begin[t] = static_cast<int32_t>(w.pixel_x.size());
    Eigen::Vector2d a = vertices.col(triangles[t][0]);
    Eigen::Vector2d b = vertices.col(triangles[t][1]);
    Eigen::Vector2d c = vertices.col(triangles[t][2]);
    const double det = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    if (std::abs(det) < 1e-12) continue;
    int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    int x1 = std::min(width - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    int y1 = std::min(height - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        Eigen::Vector2d p(x, y);
        Eigen::Vector2d d = p - a;
        double beta = (d.x() * (c - a).y() - d.y() * (c - a).x()) / det;
        double gamma = ((b - a).x() * d.y() - (b - a).y() * d.x()) / det;
        double alpha = 1 - beta - gamma;
        // A pixel on a shared edge belongs to the first triangle that claims
        // it: half-open test on the barycentric coordinates.
        constexpr double kEps = 1e-9;
        if (alpha < -kEps || beta < -kEps || gamma < -kEps) continue;
        bool taken = false;
        for (size_t u = 0; u < t && !taken; ++u) {
          // Cheap rejection: earlier triangles rarely share pixels except on
          // edges; test exactly only those whose box contains the pixel.
          const auto& tu = triangles[u];
          Eigen::Vector2d ua = vertices.col(tu[0]), ub = vertices.col(tu[1]), uc = vertices.col(tu[2]);
          if (x < std::min({ua.x(), ub.x(), uc.x()}) - 1e-9 || x > std::max({ua.x(), ub.x(), uc.x()}) + 1e-9 ||
              y < std::min({ua.y(), ub.y(), uc.y()}) - 1e-9 || y > std::max({ua.y(), ub.y(), uc.y()}) + 1e-9)
            continue;
          double udet = (ub - ua).x() * (uc - ua).y() - (ub - ua).y() * (uc - ua).x();
          if (std::abs(udet) < 1e-12) continue;
          Eigen::Vector2d ud = p - ua;
          double ubeta = (ud.x() * (uc - ua).y() - ud.y() * (uc - ua).x()) / udet;
          double ugamma = ((ub - ua).x() * ud.y() - (ub - ua).y() * ud.x()) / udet;
          taken = ubeta >= -kEps && ugamma >= -kEps && 1 - ubeta - ugamma >= -kEps;
        }
        if (taken) continue;
        w.pixel_x.push_back(x);
        w.pixel_y.push_back(y);
        w.barycentric.push_back(static_cast<float>(alpha));
        w.barycentric.push_back(static_cast<float>(beta));
        w.barycentric.push_back(static_cast<float>(gamma));
      }
    }
  }
  w.triangle_begin.back() = static_cast<int32_t>(w.pixel_x.size());
  if (w.pixel_x.empty()) throw Error("warp: the reference frame covers no pixel");
  FinishWarpTable(w);
  return w;
}

void FinishWarpTable(WarpTable& w) {
  const size_t n = w.barycentric.size() / 3;
  w.beta.resize(n);
  w.gamma.resize(n);
  for (size_t i = 0; i < n; ++i) {
    w.beta[i] = w.barycentric[3 * i + 1];
    w.gamma[i] = w.barycentric[3 * i + 2];
  }
}

namespace {

// Beyond this image side the fast path's one-pixel slack no longer covers
// the barycentric tolerance times the triangle's extent plus float rounding
// (3 x 1e-6 x 2^18 + 2^18 x 2^-22 < 0.9 px); such images take the clamped path.
constexpr int kFastPathMaxSide = 1 << 18;
static_assert(3 * kBarycentricTolerance * kFastPathMaxSide + kFastPathMaxSide * 0x1p-22 < 0.9);

// The fast path's loop over one triangle's samples, out of line: inlined
// into SampleImpl, with its many live values, the compiler kept the output
// pointer on the stack, a store and a reload on every sample's critical
// path. Grey images in blocks: positions, fractions and the 2x2 reads
// first, then the blend, which the compiler vectorises (the same
// operations in the same order, so the same floats). Their effect on a
// frame is in README "Speed" (bench/compare_builds.sh).
template <int kChannels>
__attribute__((noinline)) void SampleInteriorTriangle(const float* bary, int n, float ax, float ay, float ux,
                                                      float vx, float uy, float vy, const float* data, size_t step,
                                                      float* out) {
  for (int i = 0; i < n; ++i) {
    const float* bc = bary + 3 * i;
    const float x = ax + bc[1] * ux + bc[2] * vx;
    const float y = ay + bc[1] * uy + bc[2] * vy;
    const int ix = static_cast<int>(x), iy = static_cast<int>(y);
    const float fx = x - static_cast<float>(ix), fy = y - static_cast<float>(iy);
    const float* p = data + static_cast<size_t>(iy) * step + static_cast<size_t>(ix) * kChannels;
    float* o = out + static_cast<size_t>(i) * kChannels;
    for (int k = 0; k < kChannels; ++k) {
      const float top = p[k] + fx * (p[k + kChannels] - p[k]);
      const float bottom = p[k + step] + fx * (p[k + step + kChannels] - p[k + step]);
      o[k] = top + fy * (bottom - top);
    }
  }
}

// Grey, in blocks: (a) positions, integer corners and fractions, from the
// weights' own arrays (vectorised), (b) the 2x2 reads, (c) the blend
// (vectorised). The same operations in the same order as the generic loop.
__attribute__((noinline)) void SampleInteriorGreyTriangle(const float* beta, const float* gamma, int n, float ax,
                                                          float ay, float ux, float vx, float uy, float vy,
                                                          const float* data, size_t step, float* out) {
  constexpr int kBlock = 64;
  alignas(32) float fx[kBlock], fy[kBlock], p00[kBlock], p01[kBlock], p10[kBlock], p11[kBlock];
  alignas(32) int32_t ix[kBlock], iy[kBlock];
  for (int start = 0; start < n; start += kBlock) {
    const int count = std::min(kBlock, n - start);
    const float* b = beta + start;
    const float* c = gamma + start;
    for (int j = 0; j < count; ++j) {
      const float x = ax + b[j] * ux + c[j] * vx;
      const float y = ay + b[j] * uy + c[j] * vy;
      ix[j] = static_cast<int32_t>(x);
      iy[j] = static_cast<int32_t>(y);
      fx[j] = x - static_cast<float>(ix[j]);
      fy[j] = y - static_cast<float>(iy[j]);
    }
    for (int j = 0; j < count; ++j) {
      const float* p = data + static_cast<size_t>(iy[j]) * step + static_cast<size_t>(ix[j]);
      p00[j] = p[0];
      p01[j] = p[1];
      p10[j] = p[step];
      p11[j] = p[step + 1];
    }
    float* o = out + start;
    for (int j = 0; j < count; ++j) {
      const float top = p00[j] + fx[j] * (p01[j] - p00[j]);
      const float bottom = p10[j] + fx[j] * (p11[j] - p10[j]);
      o[j] = top + fy[j] * (bottom - top);
    }
  }
}

template <int kChannels>
double SampleImpl(const WarpTable& warp, const std::vector<std::array<int, 3>>& triangles,
                  const double* shape_xy, const cv::Mat& image, float* out) {
  const int w = image.cols, h = image.rows;
  const float max_x = static_cast<float>(w - 1), max_y = static_cast<float>(h - 1);
  const size_t step = image.step1();  // floats per row
  const float* data = image.ptr<float>(0);
  const bool fast_path_allowed = w <= kFastPathMaxSide && h <= kFastPathMaxSide;
  int inside = 0;
  const float* bary = warp.barycentric.data();
  for (size_t t = 0; t < triangles.size(); ++t) {
    const float ax = static_cast<float>(shape_xy[2 * triangles[t][0]]);
    const float ay = static_cast<float>(shape_xy[2 * triangles[t][0] + 1]);
    const float bx = static_cast<float>(shape_xy[2 * triangles[t][1]]);
    const float by = static_cast<float>(shape_xy[2 * triangles[t][1] + 1]);
    const float cx = static_cast<float>(shape_xy[2 * triangles[t][2]]);
    const float cy = static_cast<float>(shape_xy[2 * triangles[t][2] + 1]);
    const int begin = warp.triangle_begin[t], end = warp.triangle_begin[t + 1];
    // Fast path: a triangle whose corners lie where bilinear interpolation
    // needs no clamping holds only such points (it is convex), so its
    // samples skip the per-point tests. x = a + beta (b - a) + gamma (c - a).
    // (Each corner tested on its own: a NaN fails every comparison.)
    // The corners stop a pixel short of the last row and column the 2x2
    // read can start on: that pixel is the slack for weights up to
    // kBarycentricTolerance outside [0, 1] (at most 3 tol x the triangle's
    // extent, < 0.8 px below kFastPathMaxSide) and for float rounding.
    const float lim_x = static_cast<float>(w - 2), lim_y = static_cast<float>(h - 2);
    auto interior = [&](float x, float y) { return x >= 0.f && y >= 0.f && x < lim_x && y < lim_y; };
    if (fast_path_allowed && interior(ax, ay) && interior(bx, by) && interior(cx, cy)) {
      const float ux = bx - ax, vx = cx - ax, uy = by - ay, vy = cy - ay;
      if (kChannels == 1 && warp.beta.size() == static_cast<size_t>(warp.num_pixels()))
        SampleInteriorGreyTriangle(warp.beta.data() + begin, warp.gamma.data() + begin, end - begin, ax, ay, ux,
                                   vx, uy, vy, data, step, out + begin);
      else
        SampleInteriorTriangle<kChannels>(bary + 3 * begin, end - begin, ax, ay, ux, vx, uy, vy, data, step,
                                          out + static_cast<size_t>(begin) * kChannels);
      inside += end - begin;
      continue;
    }
    for (int i = begin; i < end; ++i) {
      const float* bc = bary + 3 * i;
      float x = bc[0] * ax + bc[1] * bx + bc[2] * cx;
      float y = bc[0] * ay + bc[1] * by + bc[2] * cy;
      bool in = x >= 0 && y >= 0 && x <= max_x && y <= max_y;
      inside += in;
      if (!in) {
        // NaN-safe clamp: a NaN coordinate goes to the origin.
        x = (x >= 0) ? std::min(x, max_x) : 0.f;
        y = (y >= 0) ? std::min(y, max_y) : 0.f;
      }
      int ix = std::min(static_cast<int>(x), w - 2 < 0 ? 0 : w - 2);
      int iy = std::min(static_cast<int>(y), h - 2 < 0 ? 0 : h - 2);
      float fx = x - ix, fy = y - iy;
      const int dx = w > 1 ? kChannels : 0;
      const size_t dy = h > 1 ? step : 0;
      const float* p = data + iy * step + ix * kChannels;
      float* o = out + static_cast<size_t>(i) * kChannels;
      for (int k = 0; k < kChannels; ++k) {
        float top = p[k] + fx * (p[k + dx] - p[k]);
        float bottom = p[k + dy] + fx * (p[k + dy + dx] - p[k + dy]);
        o[k] = top + fy * (bottom - top);
      }
    }
  }
  return warp.num_pixels() ? static_cast<double>(inside) / warp.num_pixels() : 0.0;
}

}  // namespace

double SampleTexture(const WarpTable& warp, const std::vector<std::array<int, 3>>& triangles,
                     const double* shape_xy, const cv::Mat& image, float* out) {
  if (image.empty()) return 0.0;
  if (image.type() == CV_32FC1) return SampleImpl<1>(warp, triangles, shape_xy, image, out);
  if (image.type() == CV_32FC3) return SampleImpl<3>(warp, triangles, shape_xy, image, out);
  throw Error("warp: image must be CV_32FC1 or CV_32FC3");
}

}  // namespace aam::internal
