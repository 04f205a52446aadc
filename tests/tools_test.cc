// The command-line tools as a user runs them: aam-synth -> aam-build ->
// aam-fit on the synthetic cassette, checked against the ground truth, and
// their answers to bad input (exit status, message, nothing written).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "aam/annotation_io.h"
#include "aam/shape.h"
#include "synthetic.h"
#include "test_util.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

constexpr int kFrames = 50;
constexpr int kFrame = 42;              // the frame aam-fit is run on
constexpr double kAutoTolPx = 0.5;      // as Algorithm 1's target
constexpr double kStartTolPx = 1.0;     // from a box or a shape near the truth

double MeanError(const Shape& a, const Shape& b) { return (a - b).colwise().norm().mean(); }

std::string Quote(const std::string& s) { return "'" + s + "'"; }

struct Ran {
  int status = -1;
  std::string out, err;
};

class Tools : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const char* dir = std::getenv("AAM_TOOLS_DIR");
    if (dir == nullptr) return;
    tools_ = dir;
    work_ = test::TempDir();
    const Ran synth = Run("aam-synth", "--out " + Quote(work_ + "/synth") + " --frames " + std::to_string(kFrames));
    ASSERT_EQ(synth.status, 0) << synth.err;
    const Ran build = Run("aam-build", "--out " + Quote(Model()) + " " + Quote(work_ + "/synth/train"));
    ASSERT_EQ(build.status, 0) << build.err;
  }
  void SetUp() override {
    if (tools_.empty()) GTEST_SKIP() << "AAM_TOOLS_DIR is not set (run via meson test)";
  }

  // Runs tools_/TOOL ARGS; stdout and stderr captured.
  static Ran Run(const std::string& tool, const std::string& args) {
    static int n = 0;
    const std::string out = work_ + "/out" + std::to_string(n) + ".txt";
    const std::string err = work_ + "/err" + std::to_string(n++) + ".txt";
    const int raw = std::system((Quote(tools_ + "/" + tool) + " " + args + " >" + Quote(out) + " 2>" + Quote(err)).c_str());
    Ran r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = Slurp(out);
    r.err = Slurp(err);
    return r;
  }
  static std::string Slurp(const std::string& path) {
    std::ifstream f(path);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  static std::string Model() { return work_ + "/cassette.aam"; }
  static std::string Frame(const char* ext) {
    char name[64];
    std::snprintf(name, sizeof(name), "/synth/sequence/frame_%05d.%s", kFrame, ext);
    return work_ + name;
  }
  static Shape Truth() { return ReadPts(Frame("pts")).points; }

  static std::string tools_, work_;
};

std::string Tools::tools_, Tools::work_;

TEST_F(Tools, FitAutoWritesLandmarksAndAnOverlay) {
  const std::string pts = work_ + "/auto.pts", png = work_ + "/auto.png";
  const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " --init auto --out " + Quote(pts) + " --overlay " +
                                   Quote(png) + " " + Quote(Frame("png")));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("passed"), std::string::npos) << r.out;
  const double e = MeanError(ReadPts(pts).points, Truth());
  std::cout << "aam-fit --init auto: mean landmark error " << e << " px\n";
  EXPECT_LE(e, kAutoTolPx);
  const cv::Mat overlay = cv::imread(png);
  ASSERT_FALSE(overlay.empty());
  EXPECT_EQ(overlay.cols, synth::kQcifWidth);
  EXPECT_EQ(overlay.rows, synth::kQcifHeight);
}

TEST_F(Tools, FitFromABoxOrAShape) {
  const Box t = BoundingBox(Truth());
  // A box a little off, like a detector's.
  char box[128];
  std::snprintf(box, sizeof(box), "box:%.1f,%.1f,%.1f,%.1f", t.x + 3, t.y - 2, t.width * 1.05, t.height * 0.97);
  for (const std::string& extra : {std::string(), std::string(" --box-search")}) {
    const std::string pts = work_ + "/box.pts";
    const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " --init " + box + extra + " --out " + Quote(pts) + " " +
                                     Quote(Frame("png")));
    ASSERT_EQ(r.status, 0) << extra << ": " << r.err;
    EXPECT_LE(MeanError(ReadPts(pts).points, Truth()), kStartTolPx) << extra;
  }
  // The truth shifted by 2 px as the start shape.
  Shape start = Truth();
  start.row(0).array() += 2.0;
  const std::string start_pts = work_ + "/start.pts", pts = work_ + "/shape.pts";
  WritePts(start_pts, start);
  const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " --init shape:" + Quote(start_pts) + " --out " +
                                   Quote(pts) + " " + Quote(Frame("png")));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_LE(MeanError(ReadPts(pts).points, Truth()), kStartTolPx);
}

TEST_F(Tools, NoObjectIsExitTwoAndWritesNothing) {
  const std::string image = work_ + "/background.png";
  ASSERT_TRUE(cv::imwrite(image, synth::RenderBackground(synth::CassetteOptions{}, 3)));
  const std::string pts = work_ + "/none.pts";
  const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " --init auto --out " + Quote(pts) + " " + Quote(image));
  EXPECT_EQ(r.status, 2) << r.out << r.err;
  EXPECT_NE(r.err.find("quality threshold"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(pts));
}

TEST_F(Tools, BadInputIsAClearError) {
  struct Case {
    const char* tool;
    std::string args;
    const char* says;  // expected in stderr
  };
  const std::string frame = Quote(Frame("png"));
  const std::string empty_dir = work_ + "/empty";
  fs::create_directories(empty_dir);
  const std::string garbage = work_ + "/garbage.aam";
  std::ofstream(garbage) << "not a model";
  const Case cases[] = {
      {"aam-fit", "--model " + Quote(work_ + "/missing.aam") + " " + frame, "missing.aam"},
      {"aam-fit", "--model " + Quote(garbage) + " " + frame, "garbage.aam"},
      {"aam-fit", "--model " + Quote(Model()) + " " + Quote(work_ + "/missing.png"), "missing.png"},
      {"aam-fit", "--model " + Quote(Model()) + " --init box:1,2,3 " + frame, "box"},
      {"aam-fit", "--model " + Quote(Model()) + " --init sideways " + frame, "--init"},
      {"aam-fit", "--model " + Quote(Model()) + " --box-search " + frame, "--box-search"},
      {"aam-fit", "--model " + Quote(Model()) + " --refine -1 " + frame, "--refine"},
      {"aam-fit", "--model " + Quote(Model()), "IMAGE"},
      {"aam-build", "--out " + Quote(work_ + "/empty.aam") + " " + Quote(empty_dir), "empty"},
  };
  for (const Case& c : cases) {
    const Ran r = Run(c.tool, c.args);
    EXPECT_EQ(r.status, 1) << c.tool << " " << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << c.tool << " " << c.args << ": " << r.err;
  }
  EXPECT_FALSE(fs::exists(work_ + "/empty.aam")) << "aam-build wrote a model from nothing";
}

}  // namespace
}  // namespace aam
