// Tests of libaam/include/aam/image_io.h: header sizes of every format the
// loaders list, the size limit applied before decoding, and inputs that are
// not regular files.
#include "aam/image_io.h"

#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "aam/error.h"
#include "test_util.h"

using aam::test::ErrorOf;

namespace aam {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string Join(const std::string& dir, const std::string& name) { return (fs::path(dir) / name).string(); }

// The first `n` bytes of `from` (a header without its pixels) in `to`.
void Truncate(const std::string& from, const std::string& to, size_t n) {
  std::ifstream in(from, std::ios::binary);
  std::string head(n, '\0');
  in.read(head.data(), static_cast<std::streamsize>(n));
  head.resize(static_cast<size_t>(in.gcount()));
  std::ofstream(to, std::ios::binary) << head;
}

TEST(ImageIo, PeekImageSizeReadsEveryListedFormatsHeader) {
  const std::string dir = test::TempDir();
  // An odd size and width != height, so a swapped or off-by-one field shows.
  const cv::Mat grey(23, 37, CV_8UC1, cv::Scalar(90)), bgr(23, 37, CV_8UC3, cv::Scalar(1, 2, 3));
  for (const char* name : {"a.png", "a.jpg", "a.jpeg", "a.bmp", "a.pgm", "c.ppm", "c.png", "c.jpg", "c.bmp"}) {
    const std::string file = Join(dir, name);
    ASSERT_TRUE(cv::imwrite(file, name[0] == 'a' ? grey : bgr)) << name;
    const std::optional<ImageSize> size = PeekImageSize(file);
    ASSERT_TRUE(size.has_value()) << name;
    EXPECT_EQ(size->width, 37) << name;
    EXPECT_EQ(size->height, 23) << name;
  }
  // A PNM header with a comment between the fields, as GIMP writes.
  const std::string pgm = Join(dir, "comment.pgm");
  std::ofstream(pgm, std::ios::binary) << "P5\n# made by hand\n37 23\n255\n" << std::string(37 * 23, 'x');
  ASSERT_TRUE(PeekImageSize(pgm).has_value());
  EXPECT_EQ(PeekImageSize(pgm)->width, 37);
  EXPECT_EQ(PeekImageSize(pgm)->height, 23);
  // Not an image, or too short to tell: no size.
  const std::string text = Join(dir, "text.png");
  std::ofstream(text) << "hello";
  EXPECT_FALSE(PeekImageSize(text).has_value());
  Truncate(Join(dir, "a.png"), Join(dir, "short.png"), 20);
  EXPECT_FALSE(PeekImageSize(Join(dir, "short.png")).has_value());
}

TEST(ImageIo, ImagesAboveTheLimitAreRefusedBeforeDecoding) {
  const std::string dir = test::TempDir();
  // A bottom-up and a top-down (negative height) BMP header of 9000x6000:
  // 54 MP, above the limit; no pixel data follows, so only a check of the
  // header can say why it is refused.
  for (const int sign : {1, -1}) {
    const std::string file = Join(dir, sign > 0 ? "big.bmp" : "big_top_down.bmp");
    std::string h(54, '\0');
    h[0] = 'B';
    h[1] = 'M';
    auto le32 = [&](size_t at, int32_t v) {
      for (int k = 0; k < 4; ++k) h[at + k] = static_cast<char>((static_cast<uint32_t>(v) >> (8 * k)) & 0xff);
    };
    le32(14, 40);
    le32(18, 9000);
    le32(22, sign * 6000);
    h[26] = 1;
    h[28] = 24;
    std::ofstream(file, std::ios::binary) << h;
    EXPECT_THAT(ErrorOf([&] { ReadImage(file); }), HasSubstr(file + ": 9000x6000 pixels is above the limit"));
  }
  // The stated limit admits 4K and 8K UHD video frames.
  static_assert(7680LL * 4320 <= kMaxImagePixels && 7680 <= kMaxImageSide);
}

TEST(ImageIo, ReadImageReadsColourAndGrey) {
  const std::string file = Join(test::TempDir(), "grey.png");
  ASSERT_TRUE(cv::imwrite(file, cv::Mat(5, 7, CV_8UC1, cv::Scalar(42))));
  const cv::Mat bgr = ReadImage(file), grey = ReadImage(file, cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(bgr.type(), CV_8UC3);
  EXPECT_EQ(grey.type(), CV_8UC1);
  EXPECT_EQ(grey.at<uint8_t>(4, 6), 42);
  EXPECT_EQ(bgr.cols, 7);
}

TEST(ImageIo, MissingDirectoryFifoOrUndecodableInputIsNamed) {
  const std::string dir = test::TempDir();
  const std::string sub = Join(dir, "sub.png"), fifo = Join(dir, "fifo.png"), bad = Join(dir, "bad.png");
  fs::create_directory(sub);
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  std::ofstream(bad) << "not a png";
  EXPECT_THAT(ErrorOf([&] { ReadImage(Join(dir, "absent.png")); }), HasSubstr("absent.png: no such file"));
  EXPECT_THAT(ErrorOf([&] { ReadImage(sub); }), HasSubstr(sub + ": is a directory"));
  EXPECT_THAT(ErrorOf([&] { ReadImage(fifo); }), HasSubstr(fifo + ": is not a regular file (a FIFO)"));
  EXPECT_THAT(ErrorOf([&] { ReadImage(bad); }), HasSubstr(bad + ": cannot read image"));
}

}  // namespace
}  // namespace aam
