#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/model_builder.h"
#include "test_util.h"

using aam::test::ErrorOf;

namespace aam {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int kWidth = 40, kHeight = 30;
constexpr double kAsfTolPx = 1e-9;  // see annotation_io_test

std::string Join(const std::string& dir, const std::string& name) { return (fs::path(dir) / name).string(); }


cv::Mat RandomImage(int type, uint32_t seed) {
  cv::Mat m(kHeight, kWidth, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_16U ? 65535 : 255);
  return m;
}

Shape SomeShape(double shift, int n = 4) {
  Shape s(2, n);
  for (int i = 0; i < n; ++i) s.col(i) << 5 + 3 * i + shift, 4 + 2 * i + shift;
  return s;
}

void WriteAsfBeside(const std::string& image, const Shape& s, const std::vector<LandmarkInfo>& topology = {}) {
  Annotation a;
  a.points = s;
  a.topology = topology;
  a.image_file = fs::path(image).filename().string();
  WriteAsf(fs::path(image).replace_extension(".asf").string(), a, kWidth, kHeight);
}

void WritePtsBeside(const std::string& image, const Shape& s) {
  WritePts(fs::path(image).replace_extension(".pts").string(), s);
}

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(TrainingSet, LoadsADirectorySortedByNameWithItsAnnotations) {
  const std::string dir = test::TempDir();
  const cv::Mat grey = RandomImage(CV_8UC1, 1), colour = RandomImage(CV_8UC3, 2);
  ASSERT_TRUE(cv::imwrite(Join(dir, "b.png"), colour));
  ASSERT_TRUE(cv::imwrite(Join(dir, "a.png"), grey));
  ASSERT_TRUE(cv::imwrite(Join(dir, "c.bmp"), grey));
  std::vector<LandmarkInfo> topology = {{0, 0, 3, 1}, {0, 0, 0, 2}, {1, kPointOpenPath, 1, 3}, {1, 0, 2, 0}};
  // a has both: the .asf must win, its points differ from the .pts ones.
  WritePtsBeside(Join(dir, "a.png"), SomeShape(0));
  WriteAsfBeside(Join(dir, "a.png"), SomeShape(1), topology);
  WriteAsfBeside(Join(dir, "b.png"), SomeShape(2));
  WritePtsBeside(Join(dir, "c.bmp"), SomeShape(3));
  std::ofstream(Join(dir, "notes.txt")) << "not an image";

  TrainingSet set = LoadTrainingSet({dir});
  ASSERT_EQ(set.samples.size(), 3u);
  EXPECT_EQ(fs::path(set.samples[0].name).filename(), "a.png");
  EXPECT_EQ(fs::path(set.samples[1].name).filename(), "b.png");
  EXPECT_EQ(fs::path(set.samples[2].name).filename(), "c.bmp");
  EXPECT_TRUE(SameImage(set.samples[0].image, grey));
  EXPECT_TRUE(SameImage(set.samples[1].image, colour));
  EXPECT_TRUE(SameImage(set.samples[2].image, grey));
  for (int i = 0; i < 3; ++i)
    EXPECT_LE((set.samples[i].points - SomeShape(i + 1)).cwiseAbs().maxCoeff(), kAsfTolPx) << i;
  ASSERT_EQ(set.topology.size(), 4u);
  EXPECT_EQ(set.topology[2].flags, kPointOpenPath);
  EXPECT_EQ(set.topology[0].connects_from, 3);
}

TEST(TrainingSet, TopologyIsEmptyForPtsAndInputsMayMixFilesAndDirectories) {
  const std::string dir = test::TempDir();
  fs::create_directories(Join(dir, "sub"));
  const cv::Mat grey = RandomImage(CV_8UC1, 3);
  ASSERT_TRUE(cv::imwrite(Join(dir, "one.pgm"), grey));
  ASSERT_TRUE(cv::imwrite(Join(dir, "sub/two.png"), grey));
  WritePtsBeside(Join(dir, "one.pgm"), SomeShape(0));
  WritePtsBeside(Join(dir, "sub/two.png"), SomeShape(1));
  TrainingSet set = LoadTrainingSet({Join(dir, "one.pgm"), Join(dir, "sub")});
  ASSERT_EQ(set.samples.size(), 2u);
  EXPECT_TRUE(set.samples[0].points == SomeShape(0));
  EXPECT_TRUE(set.samples[1].points == SomeShape(1));
  EXPECT_TRUE(set.topology.empty());
}

TEST(TrainingSet, FourChannelImagesBecomeBgrAndSixteenBitIsRefused) {
  const std::string dir = test::TempDir();
  const cv::Mat bgra = RandomImage(CV_8UC4, 4);
  ASSERT_TRUE(cv::imwrite(Join(dir, "alpha.png"), bgra));
  WritePtsBeside(Join(dir, "alpha.png"), SomeShape(0));
  TrainingSet set = LoadTrainingSet({Join(dir, "alpha.png")});
  ASSERT_EQ(set.samples.size(), 1u);
  ASSERT_EQ(set.samples[0].image.type(), CV_8UC3);
  for (int k = 0; k < 3; ++k) {
    cv::Mat want, got;
    cv::extractChannel(bgra, want, k);
    cv::extractChannel(set.samples[0].image, got, k);
    EXPECT_TRUE(SameImage(want, got)) << "channel " << k;
  }

  const std::string deep = Join(dir, "deep.png");
  ASSERT_TRUE(cv::imwrite(deep, RandomImage(CV_16UC1, 5)));
  WritePtsBeside(deep, SomeShape(0));
  std::string message = ErrorOf([&] { LoadTrainingSet({deep}); });
  EXPECT_THAT(message, HasSubstr(deep));
  EXPECT_THAT(message, HasSubstr("16-bit"));
}

TEST(TrainingSet, ReadsRealImmImages) {
  AAM_REQUIRE_DATA("imm_face_db");
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  if (!fs::exists(dir / "01-1m.jpg")) GTEST_SKIP() << dir << "/01-1m.jpg is absent";
  TrainingSet set = LoadTrainingSet({(dir / "01-1m.jpg").string(), (dir / "02-1m.jpg").string()});
  ASSERT_EQ(set.samples.size(), 2u);
  for (const TrainingSample& s : set.samples) {
    EXPECT_EQ(s.image.type(), CV_8UC3);
    EXPECT_EQ(s.image.cols, 640);
    EXPECT_EQ(s.image.rows, 480);
    EXPECT_EQ(s.points.cols(), 58);
  }
  EXPECT_DOUBLE_EQ(set.samples[0].points(0, 0), 0.35763609 * 640);
  EXPECT_EQ(set.topology.size(), 58u);
}

TEST(TrainingSet, BadInputsAreRejectedNamingTheFile) {
  const std::string dir = test::TempDir();
  const cv::Mat grey = RandomImage(CV_8UC1, 6);

  EXPECT_THAT(ErrorOf([] { LoadTrainingSet({}); }), HasSubstr("no inputs"));

  const std::string absent = Join(dir, "absent.png");
  EXPECT_THAT(ErrorOf([&] { LoadTrainingSet({absent}); }), HasSubstr(absent + ": no such file"));

  const std::string empty_dir = Join(dir, "empty");
  fs::create_directories(empty_dir);
  std::ofstream(Join(empty_dir, "readme.txt")) << "text";
  EXPECT_THAT(ErrorOf([&] { LoadTrainingSet({empty_dir}); }), HasSubstr(empty_dir + ": directory holds no images"));

  const std::string lonely = Join(dir, "lonely.png");
  ASSERT_TRUE(cv::imwrite(lonely, grey));
  std::string message = ErrorOf([&] { LoadTrainingSet({lonely}); });
  EXPECT_THAT(message, HasSubstr(lonely + ": no annotation"));
  EXPECT_THAT(message, HasSubstr("lonely.asf or"));

  const std::string garbage = Join(dir, "garbage.png");
  std::ofstream(garbage) << "this is not a PNG";
  WritePtsBeside(garbage, SomeShape(0));
  EXPECT_THAT(ErrorOf([&] { LoadTrainingSet({garbage}); }), HasSubstr(garbage + ": cannot read image"));

  const std::string malformed = Join(dir, "malformed.png");
  ASSERT_TRUE(cv::imwrite(malformed, grey));
  std::ofstream(Join(dir, "malformed.pts")) << "version: 1\nn_points: 2\n{\n1 2\n3 x\n}\n";
  EXPECT_THAT(ErrorOf([&] { LoadTrainingSet({malformed}); }), HasSubstr(Join(dir, "malformed.pts") + ":5: "));

  const std::string outside = Join(dir, "outside.png");
  ASSERT_TRUE(cv::imwrite(outside, grey));
  Shape far = SomeShape(0);
  far(0, 3) = kWidth + 1;
  WritePtsBeside(outside, far);
  message = ErrorOf([&] { LoadTrainingSet({outside}); });
  EXPECT_THAT(message, HasSubstr(Join(dir, "outside.pts")));
  EXPECT_THAT(message, HasSubstr("outside the 40x30 image"));

  // Above the image size limit (64 MP): refused before it is decoded.
  const std::string big = Join(dir, "big.png");
  ASSERT_TRUE(cv::imwrite(big, cv::Mat(8000, 8000, CV_8UC1, cv::Scalar(0))));
  WritePtsBeside(big, SomeShape(0));
  EXPECT_THAT(ErrorOf([&] { LoadTrainingSet({big}); }), HasSubstr(big + ": 8000x8000 pixels is above the limit"));

  const std::string fewer = Join(dir, "fewer.png");
  const std::string first = Join(dir, "first.png");
  ASSERT_TRUE(cv::imwrite(fewer, grey));
  ASSERT_TRUE(cv::imwrite(first, grey));
  WritePtsBeside(first, SomeShape(0, 4));
  WritePtsBeside(fewer, SomeShape(0, 3));
  message = ErrorOf([&] { LoadTrainingSet({first, fewer}); });
  EXPECT_THAT(message, HasSubstr(Join(dir, "fewer.pts") + ": 3 points, but " + Join(dir, "first.pts") + " has 4"));
}

}  // namespace
}  // namespace aam
