#include "aam/annotation_io.h"

#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "aam/error.h"
#include "test_util.h"

using aam::test::ErrorOf;

namespace aam {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// x_rel = x / w is rounded once on writing and x = x_rel * w once on
// reading: two roundings of a value below 1e4 px stay far below this.
constexpr double kAsfTolPx = 1e-9;

void WriteLines(const std::string& path, const std::vector<std::string>& lines) {
  std::ofstream out(path, std::ios::binary);
  for (const std::string& l : lines) out << l << "\n";
}

std::string Join(const std::string& dir, const std::string& name) { return (fs::path(dir) / name).string(); }


Shape RandomShape(std::mt19937& rng, int n, double width, double height) {
  std::uniform_real_distribution<double> ux(0, width), uy(0, height);
  Shape s(2, n);
  for (int i = 0; i < n; ++i) s.col(i) << ux(rng), uy(rng);
  return s;
}

TEST(AnnotationIo, AsfRoundTripOfRandomShapesIsExactUpToDivisionRounding) {
  std::mt19937 rng(7);
  const std::string dir = test::TempDir();
  for (int trial = 0; trial < 50; ++trial) {
    const int n = std::uniform_int_distribution<int>(1, 120)(rng);
    const int width = std::uniform_int_distribution<int>(1, 4000)(rng);
    const int height = std::uniform_int_distribution<int>(1, 4000)(rng);
    Annotation a;
    a.points = RandomShape(rng, n, width, height);
    a.points(0, 0) = width;  // the corners of the allowed range
    a.points(1, 0) = 0;
    std::uniform_int_distribution<int> index(0, n - 1), flags(0, 15), path(0, 9);
    for (int i = 0; i < n; ++i) a.topology.push_back({path(rng), flags(rng), index(rng), index(rng)});
    a.image_file = "image " + std::to_string(trial) + ".png";
    const std::string file = Join(dir, "shape.asf");
    WriteAsf(file, a, width, height);
    Annotation b = ReadAsf(file, width, height);
    ASSERT_EQ(b.points.cols(), n);
    EXPECT_LE((b.points - a.points).cwiseAbs().maxCoeff(), kAsfTolPx) << "trial " << trial;
    ASSERT_EQ(b.topology.size(), a.topology.size());
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(b.topology[i].path, a.topology[i].path);
      EXPECT_EQ(b.topology[i].flags, a.topology[i].flags);
      EXPECT_EQ(b.topology[i].connects_from, a.topology[i].connects_from);
      EXPECT_EQ(b.topology[i].connects_to, a.topology[i].connects_to);
    }
    EXPECT_EQ(b.image_file, a.image_file);
  }
}

TEST(AnnotationIo, AsfRelativeCoordinatesAreWrittenWithFullPrecision) {
  // With a power-of-two size the division and the multiplication are exact,
  // so anything short of 17 significant digits would show up here.
  std::mt19937 rng(3);
  const std::string file = Join(test::TempDir(), "exact.asf");
  Annotation a;
  a.points = RandomShape(rng, 30, 1024, 512);
  WriteAsf(file, a, 1024, 512);
  Annotation b = ReadAsf(file, 1024, 512);
  EXPECT_TRUE(b.points == a.points);
}

TEST(AnnotationIo, AsfEmptyTopologyIsWrittenAsOneClosedPath) {
  const std::string file = Join(test::TempDir(), "closed.asf");
  Annotation a;
  a.points = Shape(2, 4);
  a.points << 1, 9, 9, 1, 1, 1, 9, 9;
  WriteAsf(file, a, 10, 10);
  Annotation b = ReadAsf(file, 10, 10);
  ASSERT_EQ(b.topology.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(b.topology[i].path, 0);
    EXPECT_EQ(b.topology[i].flags, 0);
    EXPECT_EQ(b.topology[i].connects_from, (i + 3) % 4);
    EXPECT_EQ(b.topology[i].connects_to, (i + 1) % 4);
  }
  EXPECT_EQ(b.image_file, "");
}

TEST(AnnotationIo, PtsRoundTripOfRandomShapesIsBitwiseExact) {
  std::mt19937 rng(11);
  const std::string file = Join(test::TempDir(), "shape.pts");
  std::uniform_real_distribution<double> exponent(-300, 300), mantissa(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = std::uniform_int_distribution<int>(1, 100)(rng);
    Shape s(2, n);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 2; ++k) s(k, i) = mantissa(rng) * std::pow(10.0, trial < 25 ? 3.0 : exponent(rng));
    WritePts(file, s);
    Annotation b = ReadPts(file);
    ASSERT_EQ(b.points.cols(), n);
    EXPECT_TRUE(b.points == s) << "trial " << trial;
    EXPECT_TRUE(b.topology.empty());
    EXPECT_EQ(b.image_file, "");
  }
}

TEST(AnnotationIo, ReadAnnotationDispatchesOnExtension) {
  const std::string dir = test::TempDir();
  Shape s(2, 3);
  s << 1, 2, 3, 4, 5, 6;
  WritePts(Join(dir, "a.PTS"), s);
  Annotation a;
  a.points = s;
  WriteAsf(Join(dir, "a.asf"), a, 8, 8);
  EXPECT_TRUE(ReadAnnotation(Join(dir, "a.PTS"), 8, 8).points == s);
  EXPECT_EQ(ReadAnnotation(Join(dir, "a.asf"), 8, 8).topology.size(), 3u);
  EXPECT_THAT(ErrorOf([&] { ReadAnnotation(Join(dir, "a.txt"), 8, 8); }), HasSubstr("a.txt"));
}

TEST(AnnotationIo, ReadsRealImmAsf) {
  AAM_REQUIRE_DATA("imm_face_db");
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  if (!fs::exists(dir / "01-1m.asf")) GTEST_SKIP() << dir << "/01-1m.asf is absent";
  Annotation a = ReadAsf((dir / "01-1m.asf").string(), 640, 480);
  ASSERT_EQ(a.points.cols(), 58);
  EXPECT_EQ(a.image_file, "01-1m.jpg");
  // Values from the file's first and last rows.
  EXPECT_DOUBLE_EQ(a.points(0, 0), 0.35763609 * 640);
  EXPECT_DOUBLE_EQ(a.points(1, 0), 0.64077979 * 480);
  EXPECT_DOUBLE_EQ(a.points(0, 57), 0.50682962 * 640);
  EXPECT_DOUBLE_EQ(a.points(1, 57), 0.51179093 * 480);
  EXPECT_EQ(a.topology[0].flags, kPointOpenPath);
  EXPECT_EQ(a.topology[0].connects_from, 0);
  EXPECT_EQ(a.topology[0].connects_to, 1);
  EXPECT_EQ(a.topology[13].path, 1);  // right eye, a closed path 13..20
  EXPECT_EQ(a.topology[13].flags, 0);
  EXPECT_EQ(a.topology[13].connects_from, 20);
  EXPECT_EQ(a.topology[20].connects_to, 13);
  std::set<int> paths;
  for (const LandmarkInfo& t : a.topology) paths.insert(t.path);
  EXPECT_EQ(paths.size(), 7u);

  // Every file of the database reads, with 58 points inside the image.
  int files = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.path().extension() != ".asf") continue;
    Annotation b = ReadAsf(e.path().string(), 640, 480);
    EXPECT_EQ(b.points.cols(), 58) << e.path();
    EXPECT_GE(b.points.minCoeff(), 0) << e.path();
    EXPECT_EQ(fs::path(b.image_file).stem(), e.path().stem());
    ++files;
  }
  EXPECT_GE(files, 100);
}

TEST(AnnotationIo, ReadsRealTalkingFacePts) {
  AAM_REQUIRE_DATA("talking_face");
  const fs::path file = fs::path(test::DataDir()) / "talking_face" / "points" / "franck_00000.pts";
  if (!fs::exists(file)) GTEST_SKIP() << file << " is absent";
  Annotation a = ReadPts(file.string(), 720, 576);
  ASSERT_EQ(a.points.cols(), 68);
  EXPECT_DOUBLE_EQ(a.points(0, 0), 259.975);
  EXPECT_DOUBLE_EQ(a.points(1, 0), 262.41);
}

TEST(AnnotationIo, FuzzSeedsAreValidFiles) {
  // A seed that the reader refuses would only teach the fuzzer error paths.
  const char* source = std::getenv("AAM_SOURCE_DIR");
  if (!source || !*source) GTEST_SKIP() << "AAM_SOURCE_DIR is not set (run through meson test)";
  const fs::path corpus = fs::path(source) / "tests" / "fuzz" / "corpus";
  int files = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(corpus / "asf")) {
    EXPECT_GE(ReadAsf(e.path().string(), 640, 480).points.cols(), 3) << e.path();  // fuzz_asf's size
    ++files;
  }
  for (const fs::directory_entry& e : fs::directory_iterator(corpus / "pts")) {
    EXPECT_GE(ReadPts(e.path().string(), 720, 576).points.cols(), 3) << e.path();  // fuzz_pts's size
    ++files;
  }
  EXPECT_GE(files, 4);
}

// ---- malformed files -------------------------------------------------

struct BadFile {
  const char* name;
  std::vector<std::string> lines;
  int line;            // the line the message must name
  const char* reason;  // a part of the message
};

// A valid .asf; each case below breaks one thing.
std::vector<std::string> GoodAsf() {
  return {"# comment",                // 1
          "",                         // 2
          "3",                        // 3
          "0 0 0.1 0.2 0 2 1",        // 4
          "0\t0\t0.3\t0.4\t1\t0\t2",  // 5
          "0 0 0.5 0.6 2 1 0",        // 6
          "",                         // 7
          "# host image",             // 8
          "img.jpg"};                 // 9
}

std::vector<std::string> Replace(std::vector<std::string> lines, int line, const std::string& text) {
  lines.at(line - 1) = text;
  return lines;
}

std::vector<std::string> Erase(std::vector<std::string> lines, int line) {
  lines.erase(lines.begin() + (line - 1));
  return lines;
}

TEST(AnnotationIo, GoodAsfFixtureReads) {
  const std::string file = Join(test::TempDir(), "good.asf");
  WriteLines(file, GoodAsf());
  Annotation a = ReadAsf(file, 100, 50);
  ASSERT_EQ(a.points.cols(), 3);
  EXPECT_DOUBLE_EQ(a.points(0, 1), 0.3 * 100);
  EXPECT_DOUBLE_EQ(a.points(1, 2), 0.6 * 50);
  EXPECT_EQ(a.image_file, "img.jpg");
}

TEST(AnnotationIo, AsfRowsWithTheThreeUserFieldsRead) {
  // The later AAM-API layout, as in part of the IMM database.
  const std::string file = Join(test::TempDir(), "user_fields.asf");
  std::vector<std::string> lines = GoodAsf();
  lines[3] += "\t0.00\t0.00\t0.00";
  lines[4] += " 1.5 2 -3";
  WriteLines(file, lines);
  Annotation a = ReadAsf(file, 100, 50);
  ASSERT_EQ(a.points.cols(), 3);
  EXPECT_DOUBLE_EQ(a.points(0, 0), 0.1 * 100);
  EXPECT_EQ(a.topology[1].connects_to, 2);
  // An extra 10-field row is still one row too many.
  lines = GoodAsf();
  lines[2] = "2";
  lines[3] = "0 0 0.1 0.2 0 1 1 0 0 0";
  lines[4] = "0 0 0.3 0.4 1 0 0 0 0 0";
  lines[5] = "0 0 0.5 0.6 2 1 0 0 0 0";
  WriteLines(file, lines);
  try {
    ReadAsf(file, 100, 50);
    ADD_FAILURE() << "did not throw";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr(file + ":6: more point rows than the declared 2"));
  }
}

TEST(AnnotationIo, MalformedAsfIsRejectedNamingFileAndLine) {
  std::vector<std::string> good = GoodAsf();
  std::vector<std::string> no_image = good;
  no_image.resize(7);
  const std::vector<BadFile> cases = {
      {"empty", {}, 1, "no point count"},
      {"only_comments", {"# a", "#"}, 2, "no point count"},
      {"count_not_a_number", Replace(good, 3, "three"), 3, "expected an integer"},
      {"count_trailing_garbage", Replace(good, 3, "3x"), 3, "expected an integer"},
      {"count_two_fields", Replace(good, 3, "3 4"), 3, "alone on its line"},
      {"count_zero", Replace(good, 3, "0"), 3, "outside [1,"},
      {"count_negative", Replace(good, 3, "-2"), 3, "outside [1,"},
      {"count_huge", Replace(good, 3, "99999999999999999999999"), 3, "out of range"},
      {"fewer_rows_than_declared", Replace(good, 3, "4"), 9, "fewer rows than declared"},
      {"fewer_rows_at_end_of_file", Replace(no_image, 3, "4"), 7, "fewer rows than declared"},
      {"more_rows_than_declared",
       Replace(Replace(Replace(good, 3, "2"), 4, "0 0 0.1 0.2 0 1 1"), 5, "0 0 0.3 0.4 1 0 0"), 6,
       "more point rows"},
      {"x_not_a_number", Replace(good, 4, "0 0 abc 0.2 0 2 1"), 4, "expected a number"},
      {"y_trailing_garbage", Replace(good, 5, "0 0 0.3 0.4x 1 0 2"), 5, "expected a number"},
      {"row_extra_field", Replace(good, 4, "0 0 0.1 0.2 0 2 1 7"), 4, "expected 7"},
      {"row_nine_fields", Replace(good, 4, "0 0 0.1 0.2 0 2 1 0.0 0.0"), 4, "expected 7"},
      {"user_field_not_a_number", Replace(good, 4, "0 0 0.1 0.2 0 2 1 0.0 x 0.0"), 4, "user field"},
      {"row_missing_field", Replace(good, 6, "0 0 0.5 0.6 2 1"), 6, "expected 7"},
      {"point_number_out_of_order", Replace(good, 5, "0 0 0.3 0.4 2 0 2"), 5, "out of order"},
      {"point_number_repeated", Replace(good, 6, "0 0 0.5 0.6 1 1 0"), 6, "out of order"},
      {"connects_to_out_of_range", Replace(good, 6, "0 0 0.5 0.6 2 1 3"), 6, "connectivity"},
      {"connects_from_negative", Replace(good, 4, "0 0 0.1 0.2 0 -1 1"), 4, "connectivity"},
      {"type_unknown_bits", Replace(good, 4, "0 16 0.1 0.2 0 2 1"), 4, "point type"},
      {"path_negative", Replace(good, 4, "-1 0 0.1 0.2 0 2 1"), 4, "path#"},
      {"x_nan", Replace(good, 4, "0 0 nan 0.2 0 2 1"), 4, "not a finite number"},
      {"y_inf", Replace(good, 5, "0 0 0.3 inf 1 0 2"), 5, "not a finite number"},
      {"x_overflow", Replace(good, 5, "0 0 1e999 0.4 1 0 2"), 5, "out of range"},
      {"x_above_one", Replace(good, 4, "0 0 1.5 0.2 0 2 1"), 4, "outside [0, 1]"},
      {"y_negative", Replace(good, 6, "0 0 0.5 -0.01 2 1 0"), 6, "outside [0, 1]"},
      {"garbage_after_image", [&] { auto l = good; l.push_back("extra"); return l; }(), 10,
       "after the host image"},
  };
  const std::string dir = test::TempDir();
  for (const BadFile& c : cases) {
    const std::string file = Join(dir, std::string(c.name) + ".asf");
    WriteLines(file, c.lines);
    const std::string message = ErrorOf([&] { ReadAsf(file, 640, 480); });
    EXPECT_THAT(message, HasSubstr(file + ":" + std::to_string(c.line) + ": ")) << c.name;
    EXPECT_THAT(message, HasSubstr(c.reason)) << c.name;
  }
}

std::vector<std::string> GoodPts() {
  return {"version: 1",   // 1
          "n_points: 3",  // 2
          "{",            // 3
          "1 2",          // 4
          "3.5 4",        // 5
          "5 6",          // 6
          "}"};           // 7
}

TEST(AnnotationIo, GoodPtsFixtureReads) {
  const std::string file = Join(test::TempDir(), "good.pts");
  WriteLines(file, GoodPts());
  Annotation a = ReadPts(file, 10, 10);
  ASSERT_EQ(a.points.cols(), 3);
  EXPECT_EQ(a.points(0, 1), 3.5);
  EXPECT_EQ(a.points(1, 2), 6.0);
}

TEST(AnnotationIo, MalformedPtsIsRejectedNamingFileAndLine) {
  std::vector<std::string> good = GoodPts();
  const std::vector<BadFile> cases = {
      {"empty", {}, 1, "version"},
      {"wrong_version", Replace(good, 1, "version: 2"), 1, "unsupported .pts version"},
      {"misspelt_header", Replace(good, 1, "verison: 1"), 1, "expected 'version"},
      {"count_not_a_number", Replace(good, 2, "n_points: many"), 2, "expected an integer"},
      {"count_trailing_garbage", Replace(good, 2, "n_points: 3 points"), 2, "expected one number"},
      {"count_zero", Replace(good, 2, "n_points: 0"), 2, "outside [1,"},
      {"count_huge", Replace(good, 2, "n_points: 1000000000000"), 2, "outside [1,"},
      {"missing_open_brace", Erase(good, 3), 3, "expected '{'"},
      {"missing_close_brace", Erase(good, 7), 6, "missing '}'"},
      {"fewer_points_than_declared", Replace(good, 2, "n_points: 4"), 7, "'}' after 3 points"},
      {"fewer_points_at_end_of_file", Erase(Replace(good, 2, "n_points: 4"), 7), 6, "file ends after 3"},
      {"more_points_than_declared", Replace(good, 2, "n_points: 2"), 6, "more points than n_points"},
      {"x_not_a_number", Replace(good, 4, "one 2"), 4, "expected a number"},
      {"trailing_field", Replace(good, 5, "3 4 5"), 5, "expected 'x y'"},
      {"single_field", Replace(good, 5, "3"), 5, "expected 'x y'"},
      {"x_nan", Replace(good, 4, "nan 2"), 4, "not a finite number"},
      {"y_inf", Replace(good, 6, "5 -inf"), 6, "not a finite number"},
      {"garbage_after_brace", [&] { auto l = good; l.push_back("more"); return l; }(), 8, "after '}'"},
  };
  const std::string dir = test::TempDir();
  for (const BadFile& c : cases) {
    const std::string file = Join(dir, std::string(c.name) + ".pts");
    WriteLines(file, c.lines);
    const std::string message = ErrorOf([&] { ReadPts(file); });
    EXPECT_THAT(message, HasSubstr(file + ":" + std::to_string(c.line) + ": ")) << c.name;
    EXPECT_THAT(message, HasSubstr(c.reason)) << c.name;
  }
}

TEST(AnnotationIo, PtsPointsOutsideTheImageAreRejectedWhenASizeIsGiven) {
  const std::string file = Join(test::TempDir(), "outside.pts");
  WriteLines(file, GoodPts());
  EXPECT_EQ(ReadPts(file, 5, 6).points.cols(), 3);  // (5, 6) is on the border
  std::string message = ErrorOf([&] { ReadPts(file, 4, 6); });
  EXPECT_THAT(message, HasSubstr(file + ":6: "));
  EXPECT_THAT(message, HasSubstr("outside the 4x6 image"));
  WriteLines(file, Replace(GoodPts(), 4, "-0.5 2"));
  EXPECT_THAT(ErrorOf([&] { ReadPts(file, 10, 10); }), HasSubstr(file + ":4: "));
  EXPECT_EQ(ReadPts(file).points(0, 0), -0.5);  // no size: no bounds
}

// The same lines as bytes: an optional UTF-8 byte-order mark, then each line
// followed by `eol`.
void WriteBytes(const std::string& path, const std::vector<std::string>& lines, bool bom, const char* eol) {
  std::ofstream out(path, std::ios::binary);
  if (bom) out << "\xEF\xBB\xBF";
  for (const std::string& l : lines) out << l << eol;
}

// Files written by Windows editors (CRLF, often a BOM) and by classic Mac
// tools (CR only) read as the same landmarks as the plain LF file.
TEST(AnnotationIo, ByteOrderMarkAndCrOrCrlfLineEndingsReadAsPlainLf) {
  const std::string dir = test::TempDir();
  const Annotation asf_lf = [&] {
    WriteLines(Join(dir, "lf.asf"), GoodAsf());
    return ReadAsf(Join(dir, "lf.asf"), 100, 50);
  }();
  const Annotation pts_lf = [&] {
    WriteLines(Join(dir, "lf.pts"), GoodPts());
    return ReadPts(Join(dir, "lf.pts"));
  }();
  struct Variant {
    const char* name;
    bool bom;
    const char* eol;
  };
  for (const Variant& v : {Variant{"bom_lf", true, "\n"}, Variant{"crlf", false, "\r\n"},
                           Variant{"bom_crlf", true, "\r\n"}, Variant{"cr", false, "\r"},
                           Variant{"bom_cr", true, "\r"}}) {
    const std::string asf = Join(dir, std::string(v.name) + ".asf"), pts = Join(dir, std::string(v.name) + ".pts");
    WriteBytes(asf, GoodAsf(), v.bom, v.eol);
    WriteBytes(pts, GoodPts(), v.bom, v.eol);
    try {
      const Annotation a = ReadAsf(asf, 100, 50);
      EXPECT_EQ(a.points, asf_lf.points) << v.name;
      EXPECT_EQ(a.image_file, "img.jpg") << v.name;
      ASSERT_EQ(a.topology.size(), asf_lf.topology.size()) << v.name;
      EXPECT_EQ(a.topology[2].connects_from, asf_lf.topology[2].connects_from) << v.name;
      EXPECT_EQ(ReadPts(pts).points, pts_lf.points) << v.name;
    } catch (const Error& e) {
      ADD_FAILURE() << v.name << ": " << e.what();
    }
  }
  // CR-only lines are counted as lines: a fault is reported on its own line.
  const std::string bad = Join(dir, "bad_cr.pts");
  WriteBytes(bad, Replace(GoodPts(), 5, "3 x"), true, "\r");
  EXPECT_THAT(ErrorOf([&] { ReadPts(bad); }), HasSubstr(bad + ":5: y: expected a number, got 'x'"));
}

// A UTF-16 file is not text these readers understand; say so.
TEST(AnnotationIo, Utf16IsRejectedNamingTheEncoding) {
  const std::string file = Join(test::TempDir(), "utf16.pts");
  std::ofstream(file, std::ios::binary) << std::string("\xFF\xFE" "v\0e\0r\0", 8);
  EXPECT_THAT(ErrorOf([&] { ReadPts(file); }), HasSubstr(file + ": UTF-16"));
}

TEST(AnnotationIo, MissingFileIsRejectedNamingIt) {
  const std::string file = Join(test::TempDir(), "absent.asf");
  EXPECT_THAT(ErrorOf([&] { ReadAsf(file, 10, 10); }), HasSubstr(file + ": cannot open"));
  EXPECT_THAT(ErrorOf([&] { ReadPts(file); }), HasSubstr(file + ": cannot open"));
}

// A directory or a FIFO is named for what it is; a FIFO is never opened
// (opening one blocks until a writer appears).
TEST(AnnotationIo, DirectoryOrFifoIsRejectedNamingWhatItIs) {
  const std::string dir = test::TempDir();
  const std::string sub = Join(dir, "dir.pts"), fifo = Join(dir, "fifo.pts");
  fs::create_directory(sub);
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_THAT(ErrorOf([&] { ReadPts(sub); }), HasSubstr(sub + ": is a directory"));
  EXPECT_THAT(ErrorOf([&] { ReadAsf(sub, 10, 10); }), HasSubstr(sub + ": is a directory"));
  EXPECT_THAT(ErrorOf([&] { ReadPts(fifo); }), HasSubstr(fifo + ": is not a regular file (a FIFO)"));
}

TEST(AnnotationIo, WritersRefuseWhatTheReadersWouldRefuse) {
  const std::string dir = test::TempDir();
  Annotation a;
  a.points = Shape(2, 2);
  a.points << 1, 11, 1, 1;  // x = 11 is outside a 10 px wide image
  EXPECT_THAT(ErrorOf([&] { WriteAsf(Join(dir, "a.asf"), a, 10, 10); }), HasSubstr("outside"));
  a.points(0, 1) = 2;
  a.topology.resize(3);
  EXPECT_THAT(ErrorOf([&] { WriteAsf(Join(dir, "a.asf"), a, 10, 10); }), HasSubstr("topology"));
  EXPECT_THAT(ErrorOf([&] { ReadAsf(Join(dir, "a.asf"), 0, 10); }), HasSubstr("positive image size"));
  Shape bad(2, 1);
  bad << std::nan(""), 1;
  EXPECT_THAT(ErrorOf([&] { WritePts(Join(dir, "a.pts"), bad); }), HasSubstr("finite"));
  EXPECT_THAT(ErrorOf([&] { WritePts(Join(Join(dir, "no_such_dir"), "a.pts"), a.points); }),
              HasSubstr("no_such_dir"));
}

}  // namespace
}  // namespace aam
