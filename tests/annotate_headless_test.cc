// aam-annotate's headless subcommands (propose, suggest) as a user runs
// them: what they write, and a clear message and exit status 2 (bad input)
// or 1 (failure) for every bad input, with --out replaced atomically and
// never touched on failure. Runs $AAM_ANNOTATE_TOOL (set by meson).
#include <sys/wait.h>

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/annotation_io.h"
#include "test_util.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

struct Ran {
  int status = -1;
  std::string out, err;
};

std::string Quote(const std::string& s) { return "'" + s + "'"; }

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

class AnnotateHeadless : public ::testing::Test {
 protected:
  void SetUp() override {
    const char* tool = std::getenv("AAM_ANNOTATE_TOOL");
    if (tool == nullptr) GTEST_SKIP() << "AAM_ANNOTATE_TOOL is not set (run via meson test)";
    tool_ = tool;
    work_ = test::TempDir();
    dir_ = work_ + "/annotated";
    fs::create_directories(dir_);
    // Two frames of a textured scene 2 px apart; frame 0 annotated.
    cv::Mat noise(120, 160, CV_8UC1);
    cv::RNG rng(9);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(noise, base_, cv::Size(0, 0), 2.0);
    cv::normalize(base_, base_, 0, 255, cv::NORM_MINMAX);
    ASSERT_TRUE(cv::imwrite(dir_ + "/frame_00000.png", base_));
    const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, 2, 0, 1, 0);
    cv::Mat shifted;
    cv::warpAffine(base_, shifted, m, base_.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    ASSERT_TRUE(cv::imwrite(dir_ + "/frame_00001.png", shifted));
    shape_.resize(2, 6);
    for (int i = 0; i < 6; ++i) shape_.col(i) = Eigen::Vector2d(50 + 20 * (i % 3), 40 + 30 * (i / 3));
    WritePts(dir_ + "/frame_00000.pts", shape_);
  }

  Ran Run(const std::string& args) {
    const std::string out = work_ + "/stdout.txt", err = work_ + "/stderr.txt";
    const std::string command = "timeout 120 " + Quote(tool_) + " " + args + " >" + Quote(out) + " 2>" + Quote(err);
    const int raw = std::system(command.c_str());
    Ran r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = Slurp(out);
    r.err = Slurp(err);
    return r;
  }

  // Files in the output directory other than the ones named: no temporary
  // file may be left behind.
  int StrayFiles(const std::string& dir, const std::set<std::string>& expected) {
    int n = 0;
    for (const auto& e : fs::directory_iterator(dir))
      if (!expected.count(e.path().filename().string())) ++n;
    return n;
  }

  std::string tool_, work_, dir_;
  cv::Mat base_;
  Shape shape_;
};

TEST_F(AnnotateHeadless, ProposeWritesTheFlowProposal) {
  const std::string out = work_ + "/new.pts";
  const Ran r = Run("propose --annotated " + Quote(dir_) + " --out " + Quote(out) + " " + Quote(dir_ + "/frame_00001.png"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("6 points from flow"), std::string::npos) << r.out;
  const Shape p = ReadPts(out).points;
  Shape moved = shape_;
  moved.row(0).array() += 2;
  constexpr double kTolPx = 0.2;
  EXPECT_LT((p - moved).colwise().norm().maxCoeff(), kTolPx);
  EXPECT_EQ(StrayFiles(work_, {"new.pts", "annotated", "stdout.txt", "stderr.txt"}), 0);
  // .asf: relative coordinates of the image's size.
  const std::string asf = work_ + "/new.asf";
  ASSERT_EQ(Run("propose --annotated " + Quote(dir_) + " --out " + Quote(asf) + " " + Quote(dir_ + "/frame_00001.png")).status, 0);
  EXPECT_LT((ReadAsf(asf, base_.cols, base_.rows).points - moved).colwise().norm().maxCoeff(), kTolPx);
}

TEST_F(AnnotateHeadless, SuggestPrintsFramesNotAnnotated) {
  const Ran r = Run("suggest --annotated " + Quote(dir_) + " --count 5 " + Quote(dir_));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, dir_ + "/frame_00001.png\n");  // the only frame not annotated
  const Ran none = Run("suggest --annotated " + Quote(dir_) + " " + Quote(dir_ + "/frame_00000.png"));
  EXPECT_EQ(none.status, 1);
  EXPECT_NE(none.err.find("already annotated"), std::string::npos) << none.err;
}

TEST_F(AnnotateHeadless, BadInputIsAClearErrorAndOutIsKept) {
  const std::string out = work_ + "/keep.pts";
  WriteText(out, "precious\n");
  const std::string image = Quote(dir_ + "/frame_00001.png");
  auto propose = [&](const std::string& args) { return Run("propose " + args); };
  struct Case {
    std::string name, args;
    int status;
    std::string message;  // a part of stderr
  };
  const std::string unreadable = work_ + "/garbage.png";
  WriteText(unreadable, "this is not a png");
  const std::string empty_dir = work_ + "/empty";
  fs::create_directories(empty_dir);
  const std::string mismatch_dir = work_ + "/mismatch";
  fs::create_directories(mismatch_dir);
  fs::copy_file(dir_ + "/frame_00000.png", mismatch_dir + "/a_00000.png");
  fs::copy_file(dir_ + "/frame_00001.png", mismatch_dir + "/a_00001.png");
  WritePts(mismatch_dir + "/a_00000.pts", shape_);
  WritePts(mismatch_dir + "/a_00001.pts", shape_.leftCols(5));
  const std::string bad_pts_dir = work_ + "/badpts";
  fs::create_directories(bad_pts_dir);
  fs::copy_file(dir_ + "/frame_00000.png", bad_pts_dir + "/b_00000.png");
  WriteText(bad_pts_dir + "/b_00000.pts", "version: 1\nn_points: 3\n{\n1 2\nx y\n}\n");
  const Case cases[] = {
      {"missing DIR", "--annotated " + Quote(work_ + "/nope") + " --out " + Quote(out) + " " + image, 2,
       "nope: no such directory"},
      {"DIR is a file", "--annotated " + Quote(out) + " --out " + Quote(out) + " " + image, 2, "is not a directory"},
      {"no annotations", "--annotated " + Quote(empty_dir) + " --out " + Quote(out) + " " + image, 2,
       "no annotated images"},
      {"unreadable image", "--annotated " + Quote(dir_) + " --out " + Quote(out) + " " + Quote(unreadable), 2,
       "garbage.png"},
      {"missing image", "--annotated " + Quote(dir_) + " --out " + Quote(out) + " " + Quote(work_ + "/none.png"), 2,
       "none.png"},
      {"mismatched point counts", "--annotated " + Quote(mismatch_dir) + " --out " + Quote(out) + " " + image, 2,
       "a_00001.pts: has 5 points"},
      {"malformed annotation", "--annotated " + Quote(bad_pts_dir) + " --out " + Quote(out) + " " + image, 2,
       "b_00000.pts"},
      {"seed with other points", "--annotated " + Quote(dir_) + " --model face --out " + Quote(out) + " " + image, 2,
       "has 58 points, the annotations in --annotated have 6"},
      {"missing seed", "--annotated " + Quote(dir_) + " --model " + Quote(work_ + "/no.aam") + " --out " + Quote(out) +
       " " + image, 2, "no.aam"},
      {"no --out", "--annotated " + Quote(dir_) + " " + image, 2, "--out FILE is required"},
      {"no --annotated", "--out " + Quote(out) + " " + image, 2, "--annotated DIR is required"},
      {"bad --out extension", "--annotated " + Quote(dir_) + " --out " + Quote(work_ + "/x.txt") + " " + image, 2,
       "expected a .pts or .asf"},
      {"--out in a missing directory", "--annotated " + Quote(dir_) + " --out " + Quote(work_ + "/no/x.pts") + " " +
       image, 2, "no/x.pts"},
      {"two images", "--annotated " + Quote(dir_) + " --out " + Quote(out) + " " + image + " " + image, 2,
       "one NEW_IMAGE at a time"},
      {"unknown option", "--annotated " + Quote(dir_) + " --frobnicate --out " + Quote(out) + " " + image, 2,
       "unknown option --frobnicate"},
  };
  for (const Case& c : cases) {
    const Ran r = propose(c.args);
    EXPECT_EQ(r.status, c.status) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.name << ": stderr was: " << r.err;
    EXPECT_NE(r.err.find("aam-annotate propose: error:"), std::string::npos) << c.name;
    EXPECT_EQ(Slurp(out), "precious\n") << c.name << ": --out was touched";
  }
  EXPECT_EQ(StrayFiles(work_, {"keep.pts", "annotated", "garbage.png", "empty", "mismatch", "badpts", "stdout.txt",
                               "stderr.txt"}),
            0);
  // The same for suggest.
  const Case suggest_cases[] = {
      {"missing DIR", "--annotated " + Quote(work_ + "/nope") + " " + image, 2, "no such directory"},
      {"no annotations", "--annotated " + Quote(empty_dir) + " " + image, 2, "no annotated images"},
      {"unreadable frame", "--annotated " + Quote(dir_) + " " + Quote(unreadable), 2, "garbage.png"},
      {"missing frame", "--annotated " + Quote(dir_) + " " + Quote(work_ + "/none.png"), 2, "none.png"},
      {"mismatched point counts", "--annotated " + Quote(mismatch_dir) + " " + image, 2, "has 5 points"},
      {"no frames", "--annotated " + Quote(dir_), 2, "no FRAME given"},
      {"bad --count", "--annotated " + Quote(dir_) + " --count 0 " + image, 2, "--count"},
      {"bad --count text", "--annotated " + Quote(dir_) + " --count two " + image, 2, "--count"},
  };
  for (const Case& c : suggest_cases) {
    const Ran r = Run("suggest " + c.args);
    EXPECT_EQ(r.status, c.status) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.name << ": stderr was: " << r.err;
    EXPECT_TRUE(r.out.empty()) << c.name;
  }
  // A successful proposal replaces --out as a whole.
  const Ran ok = propose("--annotated " + Quote(dir_) + " --out " + Quote(out) + " " + image);
  ASSERT_EQ(ok.status, 0) << ok.err;
  EXPECT_EQ(ReadPts(out).points.cols(), 6);
}

TEST_F(AnnotateHeadless, HelpDocumentsBothSubcommands) {
  const Ran p = Run("propose --help");
  EXPECT_EQ(p.status, 0);
  EXPECT_NE(p.out.find("aam-annotate propose --annotated DIR [--model SEED.aam] --out NEW.pts NEW_IMAGE"),
            std::string::npos);
  const Ran s = Run("suggest --help");
  EXPECT_EQ(s.status, 0);
  EXPECT_NE(s.out.find("aam-annotate suggest --annotated DIR"), std::string::npos);
  EXPECT_NE(s.out.find("--count K"), std::string::npos);
}

}  // namespace
}  // namespace aam
