#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/fitter.h"

namespace aam {

namespace {

// Reflect-101 border, as cv::pyrDown.
inline int Reflect(int i, int n) {
  if (n == 1) return 0;
  while (i < 0 || i >= n) i = i < 0 ? -i : 2 * n - 2 - i;
  return i;
}

// Gaussian 5-tap [1 4 6 4 1] / 16 in x and y, keeping even samples: output
// pixel i sits on input pixel 2i (the convention the fitter relies on); a
// 1-pixel dimension stays 1 pixel (its reflection is itself).
// Unlike cv::pyrDown (OpenCV 4.6 allocates row buffers on every call) this
// works in a view of `row_buffer`, which Build sizes once for the largest
// level, so a steady stream allocates nothing however many levels it has.
void PyrDown(const cv::Mat& src, cv::Mat& dst, cv::Mat& row_buffer) {
  const int ch = src.channels();
  const int w = src.cols, h = src.rows;
  const int ow = (w + 1) / 2, oh = (h + 1) / 2;
  dst.create(oh, ow, src.type());
  cv::Mat rows = row_buffer(cv::Rect(0, 0, ow * ch, h));
  for (int y = 0; y < h; ++y) {
    const float* in = src.ptr<float>(y);
    float* out = rows.ptr<float>(y);
    auto tap = [&](int x) {
      const int c = 2 * x;
      const int xm2 = Reflect(c - 2, w), xm1 = Reflect(c - 1, w), xp1 = Reflect(c + 1, w), xp2 = Reflect(c + 2, w);
      for (int k = 0; k < ch; ++k)
        out[x * ch + k] = (in[xm2 * ch + k] + in[xp2 * ch + k] + 4.f * (in[xm1 * ch + k] + in[xp1 * ch + k]) +
                           6.f * in[c * ch + k]) * (1.f / 16.f);
    };
    // Interior without border handling: outputs x with 2x - 2 >= 0 and 2x + 2 < w.
    const int x_lo = 1, x_hi = (w - 3) / 2;  // inclusive
    for (int x = 0; x < std::min(x_lo, ow); ++x) tap(x);
    if (ch == 1) {
      for (int x = x_lo; x <= x_hi; ++x) {
        const float* p = in + 2 * x;
        out[x] = (p[-2] + p[2] + 4.f * (p[-1] + p[1]) + 6.f * p[0]) * (1.f / 16.f);
      }
    } else {
      for (int x = x_lo; x <= x_hi; ++x) {
        const float* p = in + 2 * x * ch;
        for (int k = 0; k < ch; ++k)
          out[x * ch + k] = (p[k - 2 * ch] + p[k + 2 * ch] + 4.f * (p[k - ch] + p[k + ch]) + 6.f * p[k]) * (1.f / 16.f);
      }
    }
    for (int x = std::max(x_hi + 1, x_lo); x < ow; ++x) tap(x);
  }
  for (int y = 0; y < oh; ++y) {
    const int c = 2 * y;
    const float* r0 = rows.ptr<float>(Reflect(c - 2, h));
    const float* r1 = rows.ptr<float>(Reflect(c - 1, h));
    const float* r2 = rows.ptr<float>(c);
    const float* r3 = rows.ptr<float>(Reflect(c + 1, h));
    const float* r4 = rows.ptr<float>(Reflect(c + 2, h));
    float* out = dst.ptr<float>(y);
    for (int i = 0; i < ow * ch; ++i)
      out[i] = (r0[i] + r4[i] + 4.f * (r1[i] + r3[i]) + 6.f * r2[i]) * (1.f / 16.f);
  }
}

}  // namespace

void ImagePyramid::Build(const cv::Mat& image, int levels, int channels) {
  BuildWindow(image, levels, channels, cv::Rect(0, 0, image.cols, image.rows));
}

void ImagePyramid::BuildWindow(const cv::Mat& image, int levels, int channels, const cv::Rect& window) {
  if (image.empty() || image.cols < 1 || image.rows < 1) throw Error("ImagePyramid: empty image");
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3 && image.channels() != 4))
    throw Error("ImagePyramid: image must be 8-bit with 1, 3 or 4 channels");
  if (channels != 1 && channels != 3) throw Error("ImagePyramid: channels must be 1 or 3");
  if (levels < 1) throw Error("ImagePyramid: need at least one level");
  if (levels > 24) throw Error("ImagePyramid: at most 24 levels");
  // The window's corners on multiples of 2^(levels - 1), inside the image.
  const long align = 1L << (levels - 1);
  auto down = [&](long v) { return v >= 0 ? v / align * align : -((-v + align - 1) / align) * align; };
  const long x0 = std::max(0L, down(window.x)), y0 = std::max(0L, down(window.y));
  const long x1 = std::min<long>(image.cols, down(static_cast<long>(window.x) + window.width + align - 1));
  const long y1 = std::min<long>(image.rows, down(static_cast<long>(window.y) + window.height + align - 1));
  if (window.width <= 0 || window.height <= 0 || x1 <= x0 || y1 <= y0)
    throw Error("ImagePyramid: the window misses the image");
  origin_ = cv::Point(static_cast<int>(x0), static_cast<int>(y0));
  image_size_ = image.size();
  const cv::Mat part = image(cv::Rect(origin_.x, origin_.y, static_cast<int>(x1 - x0), static_cast<int>(y1 - y0)));
  // Each level is a view of a buffer the size of the whole image's level,
  // so a window that changes size from frame to frame allocates nothing.
  levels_.resize(levels);
  stores_.resize(levels);
  int ww = image.cols, wh = image.rows, pw = part.cols, ph = part.rows;
  for (int l = 0; l < levels; ++l) {
    stores_[l].create(wh, ww, CV_MAKETYPE(CV_32F, channels));
    levels_[l] = stores_[l](cv::Rect(0, 0, pw, ph));
    ww = (ww + 1) / 2, wh = (wh + 1) / 2, pw = (pw + 1) / 2, ph = (ph + 1) / 2;
  }
  const cv::Mat* src = &part;
  if (image.channels() != channels) {
    int code = channels == 1 ? (image.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY)
                             : (image.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGRA2BGR);
    converted_store_.create(image.rows, image.cols, CV_MAKETYPE(CV_8U, channels));
    converted_ = converted_store_(cv::Rect(0, 0, part.cols, part.rows));
    cv::cvtColor(part, converted_, code);
    src = &converted_;
  }
  src->convertTo(levels_[0], CV_MAKETYPE(CV_32F, channels));
  // The horizontal pass of level 1 is the largest; every later one fits in
  // it (sized for the whole image's).
  if (levels > 1) rows_.create(image.rows, (image.cols + 1) / 2 * channels, CV_32F);
  for (int l = 1; l < levels; ++l) PyrDown(levels_[l - 1], levels_[l], rows_);
}

}  // namespace aam
