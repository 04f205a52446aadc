// The command-line tools as a user runs them: aam-synth -> aam-build ->
// aam-fit on the synthetic cassette, checked against the ground truth, and
// their answers to bad input (exit status, message, nothing written).
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "aam/annotation_io.h"
#include "aam/model.h"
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
constexpr int kToolTimeoutS = 120;      // far above any run here; catches a tool that blocks

// One line of aam-track's output: frame n with one object at `points` (or no
// object when `points` is empty).
std::string FitsLine(long frame, const Shape& points) {
  std::string line = "{\"frame\": " + std::to_string(frame) + ", \"pts_ns\": null, \"objects\": [";
  if (points.cols() > 0) {
    line += "{\"id\": 1, \"state\": \"tracking\", \"error\": 0.01, \"points\": [";
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      char xy[64];
      std::snprintf(xy, sizeof(xy), "%s[%.3f, %.3f]", i > 0 ? ", " : "", points(0, i), points(1, i));
      line += xy;
    }
    line += "]}";
  }
  return line + "]}\n";
}

using test::MeanError;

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

  // Runs tools_/TOOL ARGS under timeout(1) (a tool that blocks, e.g. on a
  // FIFO, is killed and gets status 124); stdout and stderr captured.
  static Ran Run(const std::string& tool, const std::string& args) {
    static int n = 0;
    const std::string out = work_ + "/out" + std::to_string(n) + ".txt";
    const std::string err = work_ + "/err" + std::to_string(n++) + ".txt";
    const std::string command = "timeout " + std::to_string(kToolTimeoutS) + " " + Quote(tools_ + "/" + tool) + " " +
                                args + " >" + Quote(out) + " 2>" + Quote(err);
    const int raw = std::system(command.c_str());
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
  static Shape TruthOf(int frame) {
    char name[64];
    std::snprintf(name, sizeof(name), "/synth/sequence/frame_%05d.pts", frame);
    return ReadPts(work_ + name).points;
  }
  static std::string Sequence() { return work_ + "/synth/sequence"; }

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

// aam-fit's default project-out stage (--refine 20 --refine-prior 100)
// against --refine 0, the combined model alone, over every 5th frame of the
// sequence: the mean landmark error is lower with it (measured: 0.042
// against 0.061 px; on a given frame it may also take no step or do a
// little worse).
TEST_F(Tools, FitsDefaultProjectOutStageLowersTheError) {
  double sum[2] = {0, 0};
  int n = 0;
  for (int frame = 0; frame < kFrames; frame += 5, ++n) {
    char name[64];
    std::snprintf(name, sizeof(name), "/synth/sequence/frame_%05d.png", frame);
    for (int off = 0; off < 2; ++off) {
      const std::string pts = work_ + "/stage" + std::to_string(off) + ".pts";
      const Ran r = Run("aam-fit", "--model " + Quote(Model()) + (off ? " --refine 0" : "") + " --out " +
                                       Quote(pts) + " " + Quote(work_ + name));
      ASSERT_EQ(r.status, 0) << r.err;
      sum[off] += MeanError(ReadPts(pts).points, TruthOf(frame));
    }
  }
  std::cout << "aam-fit on " << n << " frames: mean landmark error " << sum[0] / n << " px by default, "
            << sum[1] / n << " px with --refine 0\n";
  EXPECT_LT(sum[0], 0.9 * sum[1]);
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

// An integer outside an option's range, even beyond 32 or 64 bits, is named
// as out of range (it used to read "is not an integer"); a non-number is
// still "not an integer".
TEST_F(Tools, OutOfRangeIntegersAreNamedAsSuch) {
  for (const char* value : {"1001", "2147483648", "99999999999999999999999"}) {
    const Ran r = Run("aam-modes", Quote(Model()) + " --out " + Quote(work_ + "/modes") + " --modes " + value);
    EXPECT_EQ(r.status, 1) << value;
    EXPECT_NE(r.err.find("--modes: " + std::string(value) + " is out of range [1, 1000]"), std::string::npos)
        << r.err;
  }
  const Ran r = Run("aam-modes", Quote(Model()) + " --out " + Quote(work_ + "/modes") + " --modes 3x");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("'3x' is not an integer"), std::string::npos) << r.err;
}

// aam-build says how many shape modes it chose, and by what rule, when
// the options leave it to it: the count of the model it wrote. With a
// fraction, or a threshold larger than every mode, it says so accordingly.
TEST_F(Tools, BuildReportsTheShapeModesItChose) {
  const std::string out = work_ + "/modes.aam";
  const Ran automatic = Run("aam-build", "--out " + Quote(out) + " " + Quote(work_ + "/synth/train"));
  ASSERT_EQ(automatic.status, 0) << automatic.err;
  const size_t modes = aam::Model::Load(out).Summary().shape_variance.size();
  const std::string expect = "chosen: " + std::to_string(modes) + (modes == 1 ? " shape mode" : " shape modes") +
                             ", those that move the landmarks by >= 0.3 px";
  EXPECT_NE(automatic.out.find(expect), std::string::npos) << automatic.out;
  const Ran large = Run("aam-build", "--shape-mode-px 50 --out " + Quote(out) + " " + Quote(work_ + "/synth/train"));
  ASSERT_EQ(large.status, 0) << large.err;
  EXPECT_NE(large.out.find("chosen: 1 shape mode, those that move the landmarks by >= 50 px"), std::string::npos)
      << large.out;
  const Ran fraction = Run("aam-build", "--shape-variance 0.95 --out " + Quote(out) + " " + Quote(work_ + "/synth/train"));
  ASSERT_EQ(fraction.status, 0) << fraction.err;
  EXPECT_EQ(fraction.out.find(", those that move the landmarks"), std::string::npos) << fraction.out;
  const Ran bad = Run("aam-build", "--shape-mode-px 0 --out " + Quote(out) + " " + Quote(work_ + "/synth/train"));
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("--shape-mode-px"), std::string::npos) << bad.err;
}

// The mode caps: --combined-modes 1 keeps one combined mode at every level
// and aam-build says the cap bound; without it the same build keeps more
// and says nothing; a negative cap is refused, naming the option.
TEST_F(Tools, BuildCapsTheModesAndSaysSo) {
  const std::string out = work_ + "/capped.aam";
  const std::string train = Quote(work_ + "/synth/train");
  const Ran open = Run("aam-build", "--combined-variance 1 --combined-modes 0 --out " + Quote(out) + " " + train);
  ASSERT_EQ(open.status, 0) << open.err;
  const aam::Model all = aam::Model::Load(out);
  ASSERT_GT(all.num_params(0), 1);
  EXPECT_EQ(open.out.find("chosen: at most"), std::string::npos) << open.out;
  const Ran capped = Run("aam-build", "--combined-variance 1 --combined-modes 1 --out " + Quote(out) + " " + train);
  ASSERT_EQ(capped.status, 0) << capped.err;
  const aam::Model one = aam::Model::Load(out);
  for (int l = 0; l < one.num_levels(); ++l) EXPECT_EQ(one.num_params(l), 1) << "level " << l;
  EXPECT_NE(capped.out.find("chosen: at most 1 combined mode, so"), std::string::npos) << capped.out;
  const Ran bad = Run("aam-build", "--combined-modes -1 --out " + Quote(out) + " " + train);
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.err.find("--combined-modes"), std::string::npos) << bad.err;
}

// aam-build --name stores the class; aam-info shows it; a name that cannot
// be a roi-type is refused before any image is read, and nothing written.
TEST_F(Tools, BuildNameIsTheModelsClass) {
  const Ran info = Run("aam-info", Quote(Model()));
  ASSERT_EQ(info.status, 0) << info.err;
  EXPECT_NE(info.out.find("class aam "), std::string::npos) << info.out;
  const std::string named = work_ + "/named.aam";
  const Ran build =
      Run("aam-build", "--name face-2 --out " + Quote(named) + " " + Quote(work_ + "/synth/train"));
  ASSERT_EQ(build.status, 0) << build.err;
  EXPECT_NE(build.out.find("class face-2 "), std::string::npos) << build.out;
  EXPECT_NE(Run("aam-info", Quote(named)).out.find("class face-2 "), std::string::npos);
  EXPECT_EQ(aam::Model::Load(named).name(), "face-2");
  for (const char* bad : {"'my face'", "2faces", "''"}) {
    const std::string out = work_ + "/badname.aam";
    const Ran r = Run("aam-build", std::string("--name ") + bad + " --out " + Quote(out) + " " +
                                       Quote(work_ + "/synth/train"));
    EXPECT_EQ(r.status, 1) << bad;
    EXPECT_NE(r.err.find("--name: "), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << bad;
  }
}

// Short model names: the shipped face model from the source tree's models/
// (the tools run from the build tree), a model of one's own through
// AAM_MODEL_PATH, and a clear error for a name found nowhere.
TEST_F(Tools, ModelsAreFoundByShortName) {
  const Ran info = Run("aam-info", "face");
  ASSERT_EQ(info.status, 0) << info.err;
  EXPECT_NE(info.out.find("models/face.aam\n"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("class face "), std::string::npos) << info.out;
  const std::string dir = work_ + "/modelpath";
  fs::create_directories(dir);
  fs::copy_file(Model(), dir + "/mycassette.aam", fs::copy_options::overwrite_existing);
  ::setenv("AAM_MODEL_PATH", dir.c_str(), 1);
  const std::string out = work_ + "/short.pts";
  const Ran fit = Run("aam-fit", "--model mycassette --out " + Quote(out) + " " + Quote(Frame("png")));
  const Ran missing = Run("aam-fit", "--model nosuchmodel " + Quote(Frame("png")));
  ::unsetenv("AAM_MODEL_PATH");
  ASSERT_EQ(fit.status, 0) << fit.err;
  EXPECT_LT((ReadPts(out).points - Truth()).colwise().norm().mean(), 1.0);
  EXPECT_EQ(missing.status, 1);
  EXPECT_NE(missing.err.find("model 'nosuchmodel'"), std::string::npos) << missing.err;
  EXPECT_NE(missing.err.find(dir), std::string::npos) << missing.err;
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

// aam-synth's disturbances: bad values are usage errors naming the option
// (nothing written); a good one writes the occlusion truth.
TEST_F(Tools, SynthDisturbanceOptions) {
  const std::string out = work_ + "/disturbed";
  const struct {
    std::string args;
    const char* says;
  } bad[] = {
      {"--occluder bogus", "--occluder"},
      {"--occluder black --occluded 0.9", "--occluded"},
      {"--occluder hand --leaves-frame", "--leaves-frame"},
      {"--lighting sun", "--lighting"},
  };
  for (const auto& c : bad) {
    const Ran r = Run("aam-synth", "--out " + Quote(out) + " --frames 20 --views 2 " + c.args);
    EXPECT_EQ(r.status, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  const Ran r = Run("aam-synth", "--out " + Quote(out) + " --frames 20 --views 2 --occluder clutter --occluded 0.25");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("clutter occluder over 25 % in frames 7-12"), std::string::npos) << r.out;
  std::ifstream csv(out + "/sequence/occlusion.csv");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 1 + 6);  // header + frames [ceil(0.35 * 20), ceil(0.65 * 20)) = 7..12
}

// aam-score against each form of ground truth: the synthetic CSV, a
// directory of per-frame .pts files and a printf pattern naming them.
TEST_F(Tools, ScoreMeasuresFitsAgainstCsvOrPtsTruth) {
  // Frames 0-9: the truth moved by (3, 4) px, an error of exactly 5 px;
  // frame 10 lost.
  const std::string fits = work_ + "/moved.jsonl";
  {
    std::ofstream out(fits);
    for (int f = 0; f < 10; ++f) {
      Shape moved = TruthOf(f);
      moved.row(0).array() += 3.0;
      moved.row(1).array() += 4.0;
      out << FitsLine(f, moved);
    }
    out << FitsLine(10, Shape());
  }
  const std::string expected =
      "frames 11, with a fit 10, lost while present 1, mean error 5.000 px, max 5.000 px";
  for (const std::string& truth :
       {Sequence() + "/groundtruth.csv", Sequence(), Sequence() + "/", Sequence() + "/frame_%05d.pts"}) {
    const Ran r = Run("aam-score", "--truth " + Quote(truth) + " --fits " + Quote(fits));
    EXPECT_EQ(r.status, 0) << truth << ": " << r.err;
    EXPECT_NE(r.out.find(expected), std::string::npos) << truth << ": " << r.out << r.err;
  }
  const Ran help = Run("aam-score", "--help");
  EXPECT_NE(help.out.find("frame_%05d.pts"), std::string::npos) << help.out;
}

// Wrong fits, empty inputs and bad numbers are errors naming file and
// line, never a perfect score.
TEST_F(Tools, ScoreRefusesMismatchedEmptyOrMalformedInput) {
  const std::string dir = work_ + "/score";
  fs::create_directories(dir);
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return Quote(dir + "/" + name);
  };
  const std::string csv = Quote(Sequence() + "/groundtruth.csv");
  const Shape many = Shape::Constant(2, 58, 20.0);
  const std::string wrong_count = write("fits58.jsonl", FitsLine(2, TruthOf(2)) + FitsLine(3, many));
  const std::string empty = write("empty.jsonl", "");
  const std::string far = write("far.jsonl", FitsLine(1000, TruthOf(1)) + FitsLine(1001, TruthOf(1)));
  const std::string bad_frame = write("badframe.jsonl", "{\"frame\": x12, \"objects\": []}\n");
  const std::string bad_point =
      write("badpoint.jsonl", FitsLine(1, TruthOf(1)) + "{\"frame\": 2, \"objects\": [{\"points\": [[1, 2e]]}]}\n");
  const std::string good = write("good.jsonl", FitsLine(1, TruthOf(1)));
  const std::string bad_csv = write("badframe.csv", "frame,present,x0,y0\n0,1,1,2\n4x,1,1,2\n");
  const std::string bad_coord = write("badcoord.csv", "frame,present,x0,y0\n1,1,1,2..5\n");
  const std::string no_truth_pts = Quote(dir);  // a directory without .pts files
  struct Case {
    std::string args;
    std::string says;  // expected in stderr
  };
  const Case cases[] = {
      {"--truth " + csv + " --fits " + wrong_count, "fits58.jsonl:2: 58 points, the truth has 12"},
      {"--truth " + Quote(Sequence()) + " --fits " + wrong_count, "fits58.jsonl:2: 58 points, the truth has 12"},
      {"--truth " + csv + " --fits " + empty, "empty.jsonl: no fits"},
      {"--truth " + csv + " --fits " + far, "far.jsonl: none of its 2 frames is in the truth"},
      {"--truth " + csv + " --fits " + bad_frame, "badframe.jsonl:1: frame: expected an integer, got 'x12'"},
      {"--truth " + csv + " --fits " + bad_point, "badpoint.jsonl:2: point: expected a number, got '2e'"},
      {"--truth " + bad_csv + " --fits " + good, "badframe.csv:3: frame: expected an integer, got '4x'"},
      {"--truth " + bad_coord + " --fits " + good, "badcoord.csv:2: y0: expected a number, got '2..5'"},
      {"--truth " + no_truth_pts + " --fits " + good, "holds no .pts files"},
      {"--truth " + Quote(dir + "/frame_%d_%d.pts") + " --fits " + good, "one %d"},
      {"--fits " + good, "--truth"},
  };
  for (const Case& c : cases) {
    const Ran r = Run("aam-score", c.args);
    EXPECT_EQ(r.status, 1) << c.args << ": " << r.out << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << c.args << ": " << r.out << r.err;
  }
}

// A start shape whose points all coincide has no scale to start from.
TEST_F(Tools, FitFromACoincidentShapeIsAClearError) {
  const std::string start = work_ + "/coincident.pts";
  WritePts(start, Shape::Constant(2, Truth().cols(), 50.0));
  const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " --init shape:" + Quote(start) + " " + Quote(Frame("png")));
  EXPECT_EQ(r.status, 1) << r.out << r.err;
  EXPECT_NE(r.err.find(start + ": the shape's points coincide (zero size): cannot start a fit from it"),
            std::string::npos)
      << r.err;
}

// An image above the tools' limit is refused from its header, before it is
// decoded: a PNG whose pixel data is cut off gets the same message.
TEST_F(Tools, ImagesAboveTheSizeLimitAreRefusedFromTheirHeader) {
  const std::string big = work_ + "/big.png", cut = work_ + "/big_cut.png";
  ASSERT_TRUE(cv::imwrite(big, cv::Mat(8000, 8000, CV_8UC1, cv::Scalar(128))));
  {
    std::ifstream in(big, std::ios::binary);
    std::string head(64, '\0');
    in.read(head.data(), 64);
    std::ofstream(cut, std::ios::binary) << head;  // signature + IHDR, no pixels
  }
  for (const std::string& image : {big, cut}) {
    const Ran r = Run("aam-fit", "--model " + Quote(Model()) + " " + Quote(image));
    EXPECT_EQ(r.status, 1) << r.out << r.err;
    EXPECT_NE(r.err.find(image + ": 8000x8000 pixels is above the limit"), std::string::npos) << r.err;
  }
}

// A directory or FIFO where a file is expected is named for what it is,
// and no tool blocks opening a FIFO.
TEST_F(Tools, DirectoryOrFifoInputIsNamedForWhatItIs) {
  const std::string dir = work_ + "/not_files";
  fs::create_directories(dir + "/frame.png");
  const std::string fifo = dir + "/fifo.png", fifo_jsonl = dir + "/fifo.jsonl";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  ASSERT_EQ(mkfifo(fifo_jsonl.c_str(), 0600), 0);
  const std::string model = "--model " + Quote(Model()) + " ";
  const std::string csv = Quote(Sequence() + "/groundtruth.csv");
  struct Case {
    const char* tool;
    std::string args;
    std::string says;
  };
  const Case cases[] = {
      {"aam-fit", model + Quote(dir + "/frame.png"), dir + "/frame.png: is a directory"},
      {"aam-fit", model + Quote(fifo), fifo + ": is not a regular file (a FIFO)"},
      {"aam-build", "--out " + Quote(dir + "/m.aam") + " " + Quote(fifo), fifo + ": is not a regular file (a FIFO)"},
      {"aam-score", "--truth " + csv + " --fits " + Quote(fifo_jsonl), fifo_jsonl + ": is not a regular file (a FIFO)"},
      {"aam-score", "--truth " + csv + " --fits " + Quote(dir), dir + ": is a directory"},
      {"aam-score", "--truth " + Quote(fifo_jsonl) + " --fits " + Quote(fifo_jsonl),
       fifo_jsonl + ": is not a regular file (a FIFO)"},
  };
  for (const Case& c : cases) {
    const Ran r = Run(c.tool, c.args);
    EXPECT_EQ(r.status, 1) << c.tool << " " << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.says), std::string::npos) << c.tool << " " << c.args << ": " << r.err;
  }
}

}  // namespace
}  // namespace aam
