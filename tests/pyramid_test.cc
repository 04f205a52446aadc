// Tests of aam::ImagePyramid (libaam/include/aam/fitter.h,
// libaam/src/pyramid.cc).
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/fitter.h"
#include "alloc_counter.h"
#include "test_util.h"

using aam::test::g_allocations;
using aam::test::g_counting;

namespace aam {
namespace {

// The 5-tap kernel sums to 1 and the intensities are small integers, so a
// constant or linear image is reproduced to float rounding.
constexpr double kExactTol = 1e-4;
// cv::pyrDown on float input, same kernel and border, other summation order.
constexpr double kOpenCvTol = 1e-3;
// The 8-bit grey conversion rounds to the nearest level (plus OpenCV's
// fixed-point weights, 2^-14 of the range).
constexpr double kGreyRoundingTol = 0.5 + 255.0 / (1 << 14);

// Level sizes halve rounding up: output pixel i sits on input pixel 2i.
int Halved(int n, int times) {
  for (int k = 0; k < times; ++k) n = (n + 1) / 2;
  return n;
}

// An 8-bit image with I(x, y) = a x + b y + c (exact integers).
cv::Mat Ramp(int w, int h, int a, int b, int c) {
  cv::Mat img(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img.at<uint8_t>(y, x) = static_cast<uint8_t>(a * x + b * y + c);
  return img;
}

// The level-0 pixels the 5x5 kernels of level-`level` pixel i depend on
// reach 2 (2^level - 1) either side of 2^level i.
bool SupportInside(int level, int i, int n) {
  const int centre = i << level, reach = 2 * ((1 << level) - 1);
  return centre - reach >= 0 && centre + reach <= n - 1;
}

cv::Mat RandomImage(int w, int h, int type, uint32_t seed) {
  cv::Mat img(h, w, type);
  cv::RNG rng(seed);
  rng.fill(img, cv::RNG::UNIFORM, 0, 256);
  return img;
}

double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

TEST(ImagePyramid, LevelSizesHalveRoundingUp) {
  struct Case { int w, h, levels; };
  for (const Case c : {Case{176, 144, 3}, Case{101, 37, 5}, Case{7, 5, 4}, Case{2, 3, 3}}) {
    SCOPED_TRACE(std::to_string(c.w) + "x" + std::to_string(c.h));
    ImagePyramid p;
    p.Build(cv::Mat(c.h, c.w, CV_8UC1, cv::Scalar(9)), c.levels, 1);
    ASSERT_EQ(p.levels(), c.levels);
    EXPECT_EQ(p.width(), c.w);
    EXPECT_EQ(p.height(), c.h);
    for (int l = 0; l < c.levels; ++l) {
      EXPECT_EQ(p.level(l).cols, Halved(c.w, l)) << "level " << l;
      EXPECT_EQ(p.level(l).rows, Halved(c.h, l)) << "level " << l;
      EXPECT_EQ(p.level(l).type(), CV_32FC1);
    }
  }
  ImagePyramid colour;
  colour.Build(cv::Mat(20, 30, CV_8UC3, cv::Scalar(1, 2, 3)), 2, 3);
  EXPECT_EQ(colour.level(1).type(), CV_32FC3);
  EXPECT_EQ(colour.level(1).size(), cv::Size(15, 10));
}

TEST(ImagePyramid, AConstantImageStaysConstantAtEveryLevel) {
  for (int channels : {1, 3}) {
    ImagePyramid p;
    p.Build(cv::Mat(37, 53, CV_8UC3, cv::Scalar(17, 130, 251)), 5, channels);
    const cv::Scalar expected = channels == 3 ? cv::Scalar(17, 130, 251)
                                              : cv::Scalar(0.114 * 17 + 0.587 * 130 + 0.299 * 251);
    for (int l = 0; l < p.levels(); ++l) {
      std::vector<cv::Mat> planes;
      cv::split(p.level(l), planes);
      for (int k = 0; k < channels; ++k) {
        double lo, hi;
        cv::minMaxLoc(planes[static_cast<size_t>(k)], &lo, &hi);
        EXPECT_LT(hi - lo, kExactTol) << "level " << l << " channel " << k;
        EXPECT_NEAR(lo, channels == 3 ? expected[k] : std::round(expected[0]), kExactTol)
            << "level " << l << " channel " << k;
      }
    }
  }
}

TEST(ImagePyramid, ALinearRampIsSampledOnEveryOtherPixel) {
  // Away from the border the symmetric kernel reproduces a linear image, so
  // level-l pixel (i, j) holds the ramp at level-0 pixel (2^l i, 2^l j).
  constexpr int kW = 61, kH = 44, kA = 2, kB = 3, kC = 5;
  ImagePyramid p;
  p.Build(Ramp(kW, kH, kA, kB, kC), 3, 1);
  int checked = 0;
  for (int l = 0; l < p.levels(); ++l) {
    const cv::Mat& lv = p.level(l);
    for (int j = 0; j < lv.rows; ++j)
      for (int i = 0; i < lv.cols; ++i) {
        if (!SupportInside(l, i, kW) || !SupportInside(l, j, kH)) continue;
        const double expected = kA * (i << l) + kB * (j << l) + kC;
        EXPECT_NEAR(lv.at<float>(j, i), expected, kExactTol) << "level " << l << " pixel " << i << "," << j;
        ++checked;
      }
  }
  // Every level-0 pixel; level 1 interior 1..29 x 1..20, level 2 2..13 x 2..9.
  EXPECT_EQ(checked, kW * kH + 29 * 20 + 12 * 8);
}

TEST(ImagePyramid, MatchesOpenCvPyrDownIncludingBordersAndOddSizes) {
  // cv::pyrDown is the reference: same kernel, reflect-101 border, output
  // size (n + 1) / 2.
  for (int channels : {1, 3}) {
    for (const cv::Size size : {cv::Size(64, 48), cv::Size(45, 31), cv::Size(6, 9)}) {
      SCOPED_TRACE(std::to_string(channels) + " channels, " + std::to_string(size.width) + "x" +
                   std::to_string(size.height));
      ImagePyramid p;
      p.Build(RandomImage(size.width, size.height, CV_MAKETYPE(CV_8U, channels), 5), 3, channels);
      cv::Mat expected = p.level(0);
      for (int l = 1; l < p.levels(); ++l) {
        cv::Mat down;
        cv::pyrDown(expected, down);
        ASSERT_EQ(p.level(l).size(), down.size()) << "level " << l;
        EXPECT_LT(MaxAbsDiff(p.level(l), down), kOpenCvTol) << "level " << l;
        expected = down;
      }
    }
  }
}

TEST(ImagePyramid, AOnePixelWideStripHalvesLikeAnyOtherImage) {
  // A strip has only one dimension to halve; the other stays 1 pixel. The
  // sample convention (pixel i on input pixel 2i) holds along the strip.
  constexpr int kLength = 21;
  for (const bool vertical : {false, true}) {
    SCOPED_TRACE(vertical ? "1 x 21" : "21 x 1");
    const cv::Mat strip = vertical ? Ramp(1, kLength, 0, 4, 10) : Ramp(kLength, 1, 4, 0, 10);
    ImagePyramid p;
    p.Build(strip, 4, 1);
    for (int l = 0; l < p.levels(); ++l) {
      const cv::Mat& lv = p.level(l);
      const int along = vertical ? lv.rows : lv.cols, across = vertical ? lv.cols : lv.rows;
      EXPECT_EQ(across, 1) << "level " << l;
      EXPECT_EQ(along, Halved(kLength, l)) << "level " << l;
      for (int i = 0; i < along; ++i) {
        if (!SupportInside(l, i, kLength)) continue;
        const float v = vertical ? lv.at<float>(i, 0) : lv.at<float>(0, i);
        EXPECT_NEAR(v, 4 * (i << l) + 10, kExactTol) << "level " << l << " pixel " << i;
      }
    }
  }
}

TEST(ImagePyramid, BgrToGreyUsesTheRec601WeightsInBgrOrder) {
  const cv::Mat bgr = RandomImage(40, 30, CV_8UC3, 9);
  ImagePyramid p;
  p.Build(bgr, 1, 1);
  ASSERT_EQ(p.level(0).type(), CV_32FC1);
  double worst = 0;
  for (int y = 0; y < bgr.rows; ++y)
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b c = bgr.at<cv::Vec3b>(y, x);
      const double grey = 0.114 * c[0] + 0.587 * c[1] + 0.299 * c[2];
      worst = std::max(worst, std::abs(p.level(0).at<float>(y, x) - grey));
    }
  EXPECT_LE(worst, kGreyRoundingTol);
  // Pure primaries: swapping B and R would be 47 grey levels off.
  const double weight[3] = {0.114, 0.587, 0.299};
  for (int k = 0; k < 3; ++k) {
    cv::Scalar colour(0, 0, 0);
    colour[k] = 255;
    p.Build(cv::Mat(4, 4, CV_8UC3, colour), 1, 1);
    EXPECT_NEAR(p.level(0).at<float>(2, 2), 255 * weight[k], kGreyRoundingTol) << "channel " << k;
  }
  // BGRA: the alpha channel is ignored, for grey and colour models alike.
  std::vector<cv::Mat> planes;
  cv::split(bgr, planes);
  planes.push_back(RandomImage(bgr.cols, bgr.rows, CV_8UC1, 10));
  cv::Mat bgra;
  cv::merge(planes, bgra);
  ImagePyramid from_bgra, from_bgr;
  for (int channels : {1, 3}) {
    from_bgra.Build(bgra, 2, channels);
    from_bgr.Build(bgr, 2, channels);
    for (int l = 0; l < 2; ++l) EXPECT_EQ(MaxAbsDiff(from_bgra.level(l), from_bgr.level(l)), 0) << channels;
  }
}

TEST(ImagePyramid, GreyInputForAColourModelRepeatsTheGreyInEachChannel) {
  const cv::Mat grey = RandomImage(33, 21, CV_8UC1, 3);
  ImagePyramid p;
  p.Build(grey, 2, 3);
  ASSERT_EQ(p.level(0).type(), CV_32FC3);
  cv::Mat grey_f;
  grey.convertTo(grey_f, CV_32F);
  std::vector<cv::Mat> planes;
  cv::split(p.level(0), planes);
  for (const cv::Mat& plane : planes) EXPECT_EQ(MaxAbsDiff(plane, grey_f), 0);
}

TEST(ImagePyramid, HonoursTheRowStrideOfAView) {
  // A view into a larger frame (stride > width * channels) gives the same
  // pyramid as a contiguous copy of it.
  for (int channels : {1, 3}) {
    const cv::Mat big = RandomImage(80, 60, CV_MAKETYPE(CV_8U, channels), 21);
    const cv::Mat view = big(cv::Rect(7, 5, 51, 37));
    ASSERT_FALSE(view.isContinuous());
    ImagePyramid from_view, from_copy;
    from_view.Build(view, 3, channels);
    from_copy.Build(view.clone(), 3, channels);
    for (int l = 0; l < 3; ++l) EXPECT_EQ(MaxAbsDiff(from_view.level(l), from_copy.level(l)), 0) << "level " << l;
  }
}

TEST(ImagePyramid, ReusesItsBuffersWhenTheFrameSizeIsSteady) {
  // Every level keeps its memory from one frame to the next, allocates
  // nothing (whatever the depth: each level's row buffer differs in size),
  // and holds the new frame, not the old one.
  for (int input_channels : {1, 3}) {
    for (int levels : {1, 2, 3, 4}) {
      SCOPED_TRACE(std::to_string(input_channels) + "-channel input, " + std::to_string(levels) + " levels");
      const cv::Mat a = RandomImage(176, 144, CV_MAKETYPE(CV_8U, input_channels), 1);
      const cv::Mat b = RandomImage(176, 144, CV_MAKETYPE(CV_8U, input_channels), 2);
      ImagePyramid p, reference;
      p.Build(a, levels, 1);
      std::vector<const uint8_t*> data;
      for (int l = 0; l < levels; ++l) data.push_back(p.level(l).data);
      const bool counting = aam::test::AllocationCountingWorks();
      g_allocations = 0;
      g_counting = counting;
      p.Build(b, levels, 1);
      g_counting = false;
      if (counting) {
        EXPECT_EQ(g_allocations.load(), 0);
      }
      reference.Build(b, levels, 1);
      for (int l = 0; l < levels; ++l) {
        EXPECT_EQ(p.level(l).data, data[static_cast<size_t>(l)]) << "level " << l;
        EXPECT_EQ(MaxAbsDiff(p.level(l), reference.level(l)), 0) << "level " << l;
      }
    }
  }
}

// BuildWindow: corners on multiples of 2^(levels - 1) inside the image;
// each level is the whole pyramid's cut at origin / 2^level, exactly,
// except within the filter's reach of a cut edge (3 pixels of the level);
// windows of changing size allocate nothing once the whole-image buffers
// exist.
TEST(ImagePyramid, AWindowIsTheWholePyramidCutAtItsOrigin) {
  for (int input_channels : {1, 3}) {
    SCOPED_TRACE(std::to_string(input_channels) + "-channel input");
    const cv::Mat image = RandomImage(177, 143, CV_MAKETYPE(CV_8U, input_channels), 3);
    const int levels = 3;
    ImagePyramid whole, win;
    whole.Build(image, levels, 1);
    EXPECT_TRUE(whole.whole());
    const cv::Rect windows[] = {{37, 21, 61, 50}, {0, 0, 40, 143}, {150, 100, 100, 100}, {-20, -9, 60, 30}};
    for (const cv::Rect& w : windows) {
      SCOPED_TRACE("window " + std::to_string(w.x) + "," + std::to_string(w.y) + " " + std::to_string(w.width) +
                   "x" + std::to_string(w.height));
      win.BuildWindow(image, levels, 1, w);
      const cv::Point o = win.origin();
      EXPECT_EQ(o.x % 4, 0);
      EXPECT_EQ(o.y % 4, 0);
      EXPECT_LE(o.x, std::max(0, w.x));
      EXPECT_LE(o.y, std::max(0, w.y));
      EXPECT_GE(o.x + win.width(), std::min(image.cols, w.x + w.width));
      EXPECT_GE(o.y + win.height(), std::min(image.rows, w.y + w.height));
      EXPECT_LE(o.x + win.width(), image.cols);
      EXPECT_LE(o.y + win.height(), image.rows);
      EXPECT_EQ(win.image_size(), image.size());
      EXPECT_FALSE(win.whole());
      for (int l = 0; l < levels; ++l) {
        const cv::Mat& a = win.level(l);
        const cv::Mat& b = whole.level(l);
        const int ox = o.x >> l, oy = o.y >> l;
        // Away from the window's cut edges (not the image's own border).
        const int reach = l == 0 ? 0 : 3;
        const int x0 = o.x == 0 ? 0 : reach, y0 = o.y == 0 ? 0 : reach;
        const int x1 = o.x + win.width() >= image.cols ? a.cols : a.cols - reach;
        const int y1 = o.y + win.height() >= image.rows ? a.rows : a.rows - reach;
        ASSERT_GT(x1, x0);
        ASSERT_GT(y1, y0);
        double diff = 0;
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x)
            diff = std::max(diff, static_cast<double>(std::abs(a.at<float>(y, x) - b.at<float>(y + oy, x + ox))));
        EXPECT_EQ(diff, 0) << "level " << l;
      }
    }
    // Windows of other sizes on the same frame size: no allocation.
    const bool counting = aam::test::AllocationCountingWorks();
    g_allocations = 0;
    g_counting = counting;
    for (const cv::Rect& w : windows) win.BuildWindow(image, levels, 1, w);
    win.Build(image, levels, 1);
    g_counting = false;
    if (counting) {
      EXPECT_EQ(g_allocations.load(), 0);
    }
    EXPECT_TRUE(win.whole());
    for (int l = 0; l < levels; ++l) EXPECT_EQ(MaxAbsDiff(win.level(l), whole.level(l)), 0) << "level " << l;
    EXPECT_NE(test::ErrorOf([&] { win.BuildWindow(image, levels, 1, cv::Rect(500, 0, 10, 10)); }).find("window"),
              std::string::npos);
    EXPECT_NE(test::ErrorOf([&] { win.BuildWindow(image, levels, 1, cv::Rect(10, 10, 0, 10)); }).find("window"),
              std::string::npos);
  }
}

TEST(ImagePyramid, RejectsEmptyAndUnsupportedImages) {
  ImagePyramid p;
  EXPECT_NE(test::ErrorOf([&] { p.Build(cv::Mat(), 3, 1); }).find("empty"), std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { p.Build(cv::Mat(10, 10, CV_16UC1, cv::Scalar(0)), 1, 1); }).find("8-bit"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { p.Build(cv::Mat(10, 10, CV_32FC1, cv::Scalar(0)), 1, 1); }).find("8-bit"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { p.Build(cv::Mat(10, 10, CV_8UC2, cv::Scalar(0)), 1, 1); }).find("channels"),
            std::string::npos);
  const cv::Mat ok(10, 10, CV_8UC1, cv::Scalar(0));
  EXPECT_NE(test::ErrorOf([&] { p.Build(ok, 1, 2); }).find("channels"), std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { p.Build(ok, 1, 4); }).find("channels"), std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { p.Build(ok, 0, 1); }).find("level"), std::string::npos);
}

}  // namespace
}  // namespace aam
