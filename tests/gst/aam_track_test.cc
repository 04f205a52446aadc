// aam-track: JSON lines on synthetic and real sequences, annotated video,
// clean SIGINT, errors. Runs the built binary (env AAM_TRACK).
#include <fcntl.h>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <iterator>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/model_builder.h"
#include "gst_test_util.h"
#include "json_reader.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

namespace fs = std::filesystem;

constexpr double kTruthPx = 1.0;  // mean landmark error, synthetic
constexpr int kSyntheticFrames = 30;
constexpr int kTalkingFaceFrames = 200;
constexpr int kLongSequence = 3000;  // symlinks: long enough to interrupt


// Reads a JSONL file, checking every line against the documented layout.
std::vector<Json> ReadFits(const std::string& path, int num_points) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  std::vector<Json> lines;
  std::string line;
  while (std::getline(in, line)) {
    Json j;
    try {
      j = JsonParser(line).Document();
    } catch (const std::exception& e) {
      ADD_FAILURE() << path << ":" << lines.size() + 1 << ": " << e.what();
      return lines;
    }
    EXPECT_TRUE(j.has("frame") && j.has("pts_ns") && j.has("objects")) << line;
    for (const Json& o : j.at("objects").arr()) {
      EXPECT_TRUE(o.has("id") && o.has("state") && o.has("error")) << line;
      const std::string& state = o.at("state").str();
      EXPECT_TRUE(state == "initialised" || state == "tracking" ||
                  state == "lost")
          << state;
      EXPECT_EQ(static_cast<int>(o.at("points").arr().size()), num_points);
      for (const Json& p : o.at("points").arr()) EXPECT_EQ(p.arr().size(), 2u);
      // Visibility: the fraction seen, in [0, 1], and a 0/1 per landmark.
      EXPECT_TRUE(o.has("visible_fraction") && o.has("visible")) << line;
      if (!o.has("visible_fraction") || !o.has("visible")) continue;
      const double fraction = o.at("visible_fraction").num();
      EXPECT_TRUE(fraction >= 0 && fraction <= 1) << line;
      EXPECT_EQ(static_cast<int>(o.at("visible").arr().size()), num_points)
          << line;
      for (const Json& v : o.at("visible").arr())
        EXPECT_TRUE(v.num() == 0 || v.num() == 1) << line;
    }
    lines.push_back(std::move(j));
  }
  return lines;
}

int CountLines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n++;
  return n;
}

// A model of the cassette with `num_points` landmarks: the 12 of the
// synthetic views plus points that are fixed convex combinations of three of
// them (the same weights in every view), so the dense shapes vary exactly
// as the cassette does. Its JSON lines are several stdio buffers long.
Model DenseCassetteModel(int num_points) {
  const std::vector<synth::SyntheticImage> views =
      synth::RenderCassetteTrainingSet({});
  const int base = static_cast<int>(views[0].points.cols());
  cv::RNG rng(7);
  std::vector<std::array<int, 3>> corners;
  std::vector<std::array<double, 3>> weights;
  for (int k = base; k < num_points; k++) {
    // Three distinct landmarks, so no new point lands on an old one.
    const int a = rng.uniform(0, base);
    const int b = (a + rng.uniform(1, base)) % base;
    int c = rng.uniform(0, base);
    while (c == a || c == b) c = (c + 1) % base;
    corners.push_back({a, b, c});
    std::array<double, 3> w = {rng.uniform(0.05, 1.0), rng.uniform(0.05, 1.0),
                               rng.uniform(0.05, 1.0)};
    const double sum = w[0] + w[1] + w[2];
    for (double& v : w) v /= sum;
    weights.push_back(w);
  }
  TrainingSet training;
  for (size_t v = 0; v < views.size(); v++) {
    Shape dense(2, num_points);
    dense.leftCols(base) = views[v].points;
    for (int k = base; k < num_points; k++) {
      const auto& c = corners[k - base];
      const auto& w = weights[k - base];
      dense.col(k) = w[0] * views[v].points.col(c[0]) +
                     w[1] * views[v].points.col(c[1]) +
                     w[2] * views[v].points.col(c[2]);
    }
    training.samples.push_back(
        {"dense_" + std::to_string(v), views[v].image, dense});
  }
  return BuildModel(training, BuildOptions{});
}

class AamTrackTool : public ::testing::Test {
 protected:
  void SetUp() override {
    if (AamTrackPath().empty())
      GTEST_SKIP() << "AAM_TRACK is not set (run via meson test)";
    dir_ = aam::test::TempDir();
  }
  // The synthetic sequence on disk (PNG + .pts), once per test.
  std::string SyntheticPattern() {
    synth::CassetteOptions options;
    options.frames = kSyntheticFrames;
    synth::WriteCassetteDataset(dir_ + "/synth", options);
    return dir_ + "/synth/sequence/frame_%05d.png";
  }
  int Run(const std::string& args) {
    return RunCommand(Quote(AamTrackPath()) + " " + args + " 2> " +
                      Quote(dir_ + "/stderr.txt"));
  }
  std::string Stderr() { return ReadText(dir_ + "/stderr.txt"); }
  // kLongSequence symlinks to the synthetic frames; its pattern.
  std::string LongPattern() {
    SyntheticPattern();
    fs::create_directories(dir_ + "/long");
    for (int i = 0; i < kLongSequence; i++) {
      char from[64], to[64];
      std::snprintf(from, sizeof(from), "../synth/sequence/frame_%05d.png",
                    i % kSyntheticFrames);
      std::snprintf(to, sizeof(to), "/long/f_%05d.png", i);
      fs::create_symlink(from, dir_ + to);
    }
    return dir_ + "/long/f_%05d.png";
  }
  // Starts aam-track with `args` (stderr to stderr.txt); returns its pid.
  pid_t Spawn(const std::vector<std::string>& args) {
    const std::string err = dir_ + "/stderr.txt";
    const std::string tool = AamTrackPath();
    const pid_t pid = fork();
    if (pid == 0) {
      const int fd = open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 2);
      std::vector<char*> argv = {const_cast<char*>(tool.c_str())};
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(tool.c_str(), argv.data());
      _exit(127);
    }
    return pid;
  }
  // Waits until `path` has `lines` lines (or a minute passed).
  static void WaitForLines(const std::string& path, int lines) {
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (CountLines(path) < lines &&
           std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }

  std::string dir_;
};

TEST_F(AamTrackTool, SyntheticSequenceGivesOneAccurateLinePerFrame) {
  const std::string pattern = SyntheticPattern();
  const std::string out = dir_ + "/fits.jsonl";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(out) + " " + Quote(pattern)),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(out, synth::kCassettePoints);
  ASSERT_EQ(static_cast<int>(lines.size()), kSyntheticFrames);
  double error = 0;
  for (int i = 0; i < kSyntheticFrames; i++) {
    EXPECT_EQ(lines[i].at("frame").num(), i);
    EXPECT_EQ(lines[i].at("pts_ns").num(), i * 40e6);
    ASSERT_EQ(lines[i].at("objects").arr().size(), 1u) << "frame " << i;
    char pts[64];
    std::snprintf(pts, sizeof(pts), "/synth/sequence/frame_%05d.pts", i);
    error += MeanDistance(PointsOf(lines[i].at("objects").arr()[0]),
                          ReadPts(dir_ + pts).points);
  }
  EXPECT_LT(error / kSyntheticFrames, kTruthPx);
}

// The landmarks flagged 0 in an object's "visible".
int Occluded(const Json& object) {
  int n = 0;
  for (const Json& v : object.at("visible").arr()) n += v.num() == 0;
  return n;
}

// Textured clutter over 30 % of the cassette in the middle of the sequence:
// with --robust the lines of the occluded frames where it is tracked flag
// hidden landmarks 0 (and see less of the object), clean frames flag none;
// with --no-robust no landmark is ever flagged.
TEST_F(AamTrackTool, RobustLinesFlagTheOccludedLandmarks) {
  synth::CassetteOptions options;
  options.frames = 100;
  options.occluder = synth::Occluder::kClutter;
  options.occluded_fraction = 0.3;
  const synth::FrameRange window = synth::DisturbanceWindow(options);
  synth::WriteCassetteDataset(dir_ + "/occluded", options);
  const std::string pattern = dir_ + "/occluded/sequence/frame_%05d.png";
  const std::string robust = dir_ + "/robust.jsonl", plain = dir_ + "/l2.jsonl";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --robust --out " +
                Quote(robust) + " " + Quote(pattern)),
            0)
      << Stderr();
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --no-robust --out " +
                Quote(plain) + " " + Quote(pattern)),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(robust, synth::kCassettePoints);
  ASSERT_EQ(static_cast<int>(lines.size()), options.frames);
  int tracked_in_window = 0, flagged_in_window = 0;
  for (int i = 0; i < options.frames; i++) {
    for (const Json& o : lines[i].at("objects").arr()) {
      if (o.at("state").str() == "lost") continue;
      const int occluded = Occluded(o);
      if (window.contains(i)) {
        tracked_in_window++;
        flagged_in_window += occluded > 0;
        if (occluded > 0) {
          EXPECT_LT(o.at("visible_fraction").num(), 0.95) << "frame " << i;
        }
      } else {
        EXPECT_EQ(occluded, 0) << "frame " << i << ": a clean frame";
      }
    }
  }
  EXPECT_GE(tracked_in_window, (window.end - window.begin) / 2);
  EXPECT_GE(flagged_in_window, tracked_in_window * 9 / 10);
  for (const Json& line : ReadFits(plain, synth::kCassettePoints))
    for (const Json& o : line.at("objects").arr())
      EXPECT_EQ(Occluded(o), 0) << "frame " << line.at("frame").num();
}

TEST_F(AamTrackTool, StartNumberAndVideoOutput) {
  const std::string pattern = SyntheticPattern();
  const std::string out = dir_ + "/fits.jsonl", video = dir_ + "/out.mp4";
  constexpr int kStart = 10;
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(out) + " --video " + Quote(video) +
                " --start-number 10 --max-iterations 5 " + Quote(pattern)),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(out, synth::kCassettePoints);
  ASSERT_EQ(static_cast<int>(lines.size()), kSyntheticFrames - kStart);
  EXPECT_EQ(lines.front().at("frame").num(), kStart);  // matches file names
  // The annotated video decodes to as many frames.
  const std::string again = dir_ + "/again.jsonl";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(again) + " " + Quote(video)),
            0)
      << Stderr();
  EXPECT_EQ(CountLines(again), kSyntheticFrames - kStart);
}

// The annotated video is drawn in aamoverlay's colour (green by default),
// not grey, even though the synthetic frames are grey (GRAY8 through the
// tracker) and H.264 stores I420: green in the decoded video surrounds
// each frame's fit and appears nowhere far from it.
TEST_F(AamTrackTool, VideoOutputDrawsTheFitInColour) {
  constexpr int kCheckedFrames = 5;
  constexpr int kMinGreen = 100;  // mesh lines and dots, well above noise
  constexpr int kNear = 12;       // px around the fit (dots, AA, chroma)
  constexpr int kIdAbove = 24;    // the id is written above the fit
  const std::string pattern = SyntheticPattern();
  const std::string out = dir_ + "/fits.jsonl", video = dir_ + "/out.mp4";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(out) + " --video " + Quote(video) +
                " --max-iterations 5 " + Quote(pattern)),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(out, synth::kCassettePoints);
  const std::vector<cv::Mat> frames = DecodeBgrFrames(video, kCheckedFrames);
  ASSERT_EQ(static_cast<int>(frames.size()), kCheckedFrames);
  ASSERT_GE(static_cast<int>(lines.size()), kCheckedFrames);
  for (int i = 0; i < kCheckedFrames; i++) {
    ASSERT_EQ(lines[i].at("objects").arr().size(), 1u) << "frame " << i;
    const Json& object = lines[i].at("objects").arr()[0];
    ASSERT_NE(object.at("state").str(), "lost") << "frame " << i;
    const Shape points = PointsOf(object);
    const int x0 = static_cast<int>(points.row(0).minCoeff()) - kNear;
    const int y0 = static_cast<int>(points.row(1).minCoeff()) - kNear - kIdAbove;
    const int x1 = static_cast<int>(points.row(0).maxCoeff()) + kNear;
    const int y1 = static_cast<int>(points.row(1).maxCoeff()) + kNear;
    const cv::Rect near(x0, y0, x1 - x0, y1 - y0);
    const cv::Mat& frame = frames[i];
    const int inside = CountGreenPixels(frame, near);
    const int all = CountGreenPixels(frame, {0, 0, frame.cols, frame.rows});
    EXPECT_GE(inside, kMinGreen) << "frame " << i << ": the fit is not green";
    EXPECT_EQ(all - inside, 0) << "frame " << i << ": green far from the fit";
  }
}

TEST_F(AamTrackTool, FramesWithoutObjectsStillGetALine) {
  // Blank frames: nothing to find, one line each with no objects.
  fs::create_directories(dir_ + "/blank");
  for (int i = 0; i < 5; i++) {
    char name[64];
    std::snprintf(name, sizeof(name), "/blank/b_%03d.png", i);
    cv::imwrite(dir_ + name, cv::Mat(144, 176, CV_8UC1, cv::Scalar(90)));
  }
  const std::string out = dir_ + "/fits.jsonl";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(out) + " " + Quote(dir_ + "/blank/b_%03d.png")),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(out, synth::kCassettePoints);
  ASSERT_EQ(lines.size(), 5u);
  for (const Json& l : lines) EXPECT_TRUE(l.at("objects").arr().empty());
}

// SIGINT, SIGTERM and SIGHUP all end a run the same way: the pipeline
// drains, every line is whole, the video is finalised and holds exactly the
// frames written, and the exit status is the conventional 128 + signal.
TEST_F(AamTrackTool, IntTermAndHupEndCleanlyWithStatus128PlusSignal) {
  const std::string input = LongPattern();
  const std::string out = dir_ + "/fits.jsonl", video = dir_ + "/out.mp4";
  const std::string model = CassetteModelPath();
  for (const int signum : {SIGINT, SIGTERM, SIGHUP}) {
    SCOPED_TRACE(strsignal(signum));
    fs::remove(out);  // WaitForLines must see this run's lines
    const pid_t pid = Spawn(
        {"--model", model, "--out", out, "--video", video, input});
    ASSERT_GT(pid, 0);
    WaitForLines(out, 20);  // some frames out, long before the end
    kill(pid, signum);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFEXITED(status))
        << "killed by signal " << WTERMSIG(status) << "\n" << Stderr();
    EXPECT_EQ(WEXITSTATUS(status), 128 + signum) << Stderr();

    const std::vector<Json> lines = ReadJsonLines(out);
    ASSERT_GE(lines.size(), 20u);
    ASSERT_LT(static_cast<int>(lines.size()), kLongSequence)
        << "not interrupted";
    for (size_t i = 0; i < lines.size(); i++)
      ASSERT_EQ(lines[i].at("frame").num(), static_cast<double>(i));
    // The video was finalised and holds exactly the frames written.
    EXPECT_EQ(DecodedFrames(video), static_cast<int>(lines.size()));
  }
}

// SIGKILL cannot be handled: what is on disk must already be usable. Every
// line is one write(2), so none is cut; the video is fragmented, so the part
// written plays. The model has many points so a line spans several stdio
// buffers.
TEST_F(AamTrackTool, SigkillLeavesWholeLinesAndAPlayableVideo) {
  constexpr int kDensePoints = 600;
  const std::string model = dir_ + "/dense.aam";
  DenseCassetteModel(kDensePoints).Save(model);
  const std::string input = LongPattern();
  for (const char* name : {"out.mp4", "out.mkv"}) {
    SCOPED_TRACE(name);
    const std::string out = dir_ + "/fits.jsonl", video = dir_ + "/" + name;
    fs::remove(out);  // WaitForLines must see this run's lines
    const pid_t pid =
        Spawn({"--model", model, "--out", out, "--video", video, input});
    ASSERT_GT(pid, 0);
    WaitForLines(out, 150);  // a few video fragments past the encoder delay
    kill(pid, SIGKILL);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << Stderr();

    const std::vector<Json> lines = ReadJsonLines(out);
    ASSERT_GE(lines.size(), 150u);
    ASSERT_LT(static_cast<int>(lines.size()), kLongSequence);
    for (size_t i = 0; i < lines.size(); i++)
      ASSERT_EQ(lines[i].at("frame").num(), static_cast<double>(i));
    for (const Json& o : lines.back().at("objects").arr())
      EXPECT_EQ(static_cast<int>(o.at("points").arr().size()), kDensePoints);
    EXPECT_GT(DecodedFrames(video), 0) << video << " does not play";
  }
}

// --model takes a short name: NAME.aam in $AAM_MODEL_PATH (then the shipped
// models); one found nowhere is named with the places searched.
TEST_F(AamTrackTool, ModelByShortName) {
  const std::string pattern = SyntheticPattern();
  fs::create_directories(dir_ + "/models");
  fs::copy_file(CassetteModelPath(), dir_ + "/models/mine.aam");
  const std::string out = dir_ + "/fits.jsonl";
  EXPECT_EQ(RunCommand("AAM_MODEL_PATH=" + Quote(dir_ + "/models") + " " + Quote(AamTrackPath()) +
                       " --model mine --out " + Quote(out) + " " + Quote(pattern) + " 2> " +
                       Quote(dir_ + "/stderr.txt")),
            0)
      << Stderr();
  EXPECT_EQ(static_cast<int>(ReadFits(out, synth::kCassettePoints).size()), kSyntheticFrames);
  EXPECT_EQ(Run("--model nosuchmodel --out " + Quote(dir_ + "/none.jsonl") + " " + Quote(pattern)), 1);
  EXPECT_NE(Stderr().find("model 'nosuchmodel'"), std::string::npos) << Stderr();
  EXPECT_FALSE(fs::exists(dir_ + "/none.jsonl"));
}

TEST_F(AamTrackTool, CorruptModelIsAClearError) {
  const std::string pattern = SyntheticPattern();
  const std::string model = dir_ + "/corrupt.aam";
  std::ofstream(model) << "not a model";
  EXPECT_NE(Run("--model " + Quote(model) + " --out " +
                Quote(dir_ + "/fits.jsonl") + " " + Quote(pattern)),
            0);
  EXPECT_NE(Stderr().find(model), std::string::npos) << Stderr();
}

TEST_F(AamTrackTool, MissingInputsAndBadArgumentsAreClearErrors) {
  const std::string model = Quote(CassetteModelPath());
  const std::string out = Quote(dir_ + "/fits.jsonl");
  EXPECT_NE(Run("--model " + model + " --out " + out + " " +
                Quote(dir_ + "/missing.mp4")),
            0);
  EXPECT_NE(Stderr().find("missing.mp4"), std::string::npos) << Stderr();
  EXPECT_NE(Run("--model " + model + " --out " + out + " " +
                Quote(dir_ + "/none_%05d.png")),
            0);
  EXPECT_NE(Stderr().find("none_00000.png"), std::string::npos) << Stderr();
  EXPECT_NE(Run("--model " + Quote(dir_ + "/missing.aam") + " --out " + out +
                " x.mp4"),
            0);
  EXPECT_NE(Stderr().find("missing.aam"), std::string::npos) << Stderr();
  EXPECT_EQ(Run("--model " + model + " --out " + out + " --init sideways x"),
            1);
  EXPECT_EQ(Run("--out " + out + " x"), 1);
}

// A directory or a FIFO given as the model is named for what it is (it
// used to be "not found"); the FIFO is not opened, so nothing blocks.
TEST_F(AamTrackTool, ADirectoryOrFifoAsTheModelIsNamed) {
  const std::string out = Quote(dir_ + "/fits.jsonl");
  EXPECT_NE(Run("--model " + Quote(dir_) + " --out " + out + " x.mp4"), 0);
  EXPECT_NE(Stderr().find("model file '" + dir_ + "' is a directory"), std::string::npos) << Stderr();
  const std::string fifo = dir_ + "/model.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << fifo;
  EXPECT_NE(Run("--model " + Quote(fifo) + " --out " + out + " x.mp4"), 0);
  EXPECT_NE(Stderr().find("model file '" + fifo + "' is not a regular file"), std::string::npos) << Stderr();
}

// An output that is a link, under another name, to an image of the
// sequence is refused and the image kept; a FIFO output without a reader,
// or as --video, is an error at once (opening it used to block for ever,
// deaf to signals); a directory output is named.
TEST_F(AamTrackTool, LinkedFifoOrDirectoryOutputsAreRefused) {
  const std::string pattern = SyntheticPattern();
  const std::string frame = dir_ + "/synth/sequence/frame_00003.png";
  const auto size = fs::file_size(frame);
  fs::create_symlink(frame, dir_ + "/sym.jsonl");
  fs::create_hard_link(frame, dir_ + "/hard.jsonl");
  for (const char* link : {"/sym.jsonl", "/hard.jsonl"}) {
    EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(dir_ + link) + " " + Quote(pattern)), 1)
        << link;
    EXPECT_NE(Stderr().find("frame_00003.png"), std::string::npos) << Stderr();
    EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(dir_ + "/f.jsonl") + " --video " +
                  Quote(dir_ + link) + " " + Quote(pattern)),
              1)
        << link;
  }
  EXPECT_EQ(fs::file_size(frame), size) << "the image was overwritten";
  const std::string fifo = dir_ + "/out.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(fifo) + " " + Quote(pattern)), 1);
  EXPECT_NE(Stderr().find("a FIFO with no reader"), std::string::npos) << Stderr();
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(dir_ + "/f.jsonl") + " --video " +
                Quote(fifo) + " " + Quote(pattern)),
            1);
  EXPECT_NE(Stderr().find("is not a regular file"), std::string::npos) << Stderr();
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(dir_) + " " + Quote(pattern)), 1);
  EXPECT_NE(Stderr().find("is a directory"), std::string::npos) << Stderr();
}

// An output that is the model, an input or the other output is refused
// before anything is opened, naming both paths; the model survives.
TEST_F(AamTrackTool, OutputThatIsAnInputIsRefused) {
  const std::string pattern = SyntheticPattern();
  const std::string model = dir_ + "/m.aam";
  fs::copy_file(CassetteModelPath(), model);
  const auto size = fs::file_size(model);
  fs::create_symlink("m.aam", dir_ + "/link.aam");
  const std::string first = dir_ + "/synth/sequence/frame_00000.png";
  const auto first_size = fs::file_size(first);
  const std::string fits = dir_ + "/fits.jsonl";
  struct Case {
    std::string args, named;
  };
  const std::vector<Case> cases = {
      {"--out " + Quote(model), model},
      {"--out " + Quote(dir_ + "/./m.aam"), "m.aam"},
      {"--out " + Quote(dir_ + "/link.aam"), "link.aam"},  // same inode
      {"--out " + Quote(fits) + " --video " + Quote(model), model},
      {"--out " + Quote(fits) + " --video " + Quote(fits), fits},
      {"--out " + Quote(first), first},  // a file of the sequence
      {"--out " + Quote(fits) + " --video " +
           Quote(dir_ + "/synth/sequence/frame_00007.png"),
       "frame_00007.png"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Run("--model " + Quote(model) + " " + c.args + " " +
                  Quote(pattern)),
              1)
        << c.args;
    EXPECT_NE(Stderr().find(c.named), std::string::npos) << Stderr();
    EXPECT_NE(Stderr().find("same file"),
              std::string::npos)
        << Stderr();
    EXPECT_EQ(fs::file_size(model), size) << c.args;
    EXPECT_EQ(fs::file_size(first), first_size) << c.args;
  }
}

// Outputs are created only once the model is loaded and the input opened:
// a run that fails to start leaves existing files as they were.
TEST_F(AamTrackTool, FailedStartLeavesExistingOutputsAlone) {
  const std::string pattern = SyntheticPattern();
  const std::string corrupt = dir_ + "/corrupt.aam";
  std::ofstream(corrupt) << "not a model";
  const std::string fits = dir_ + "/fits.jsonl", video = dir_ + "/out.mp4";
  const std::string kept = "{\"frame\": 0, \"pts_ns\": 0, \"objects\": []}\n";
  std::ofstream(fits) << kept;
  std::ofstream(video) << "an older video";
  EXPECT_EQ(Run("--model " + Quote(corrupt) + " --out " + Quote(fits) +
                " --video " + Quote(video) + " " + Quote(pattern)),
            1);
  EXPECT_NE(Stderr().find(corrupt), std::string::npos) << Stderr();
  EXPECT_EQ(ReadText(fits), kept);
  EXPECT_EQ(ReadText(video), "an older video");
  // Failures after the model loaded: a video that cannot be created, an
  // input that does not decode (both truncated the outputs before).
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(fits) + " --video " +
                Quote(dir_ + "/no/such/dir/x.mp4") + " " + Quote(pattern)),
            1);
  EXPECT_EQ(ReadText(fits), kept);
  const std::string garbage = dir_ + "/garbage.mp4";
  std::ofstream(garbage) << "garbage, not a video";
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(fits) + " --video " + Quote(video) +
                " " + Quote(garbage)),
            1);
  EXPECT_EQ(ReadText(fits), kept);
  EXPECT_EQ(ReadText(video), "an older video");
  for (const auto& entry : fs::directory_iterator(dir_))
    EXPECT_EQ(entry.path().filename().string().find(".aam-track-"), std::string::npos)
        << "a temporary output was left: " << entry.path();
  // A run that starts replaces them.
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(fits) + " --video " + Quote(video) + " " +
                Quote(pattern)),
            0)
      << Stderr();
  EXPECT_EQ(CountLines(fits), kSyntheticFrames);
  EXPECT_EQ(DecodedFrames(video), kSyntheticFrames);
}

// A video output that fails mid-run (Matroska refuses a frame size change)
// is an error, not the "input ended early" of a damaged input.
TEST_F(AamTrackTool, AVideoOutputFailingMidRunIsAnError) {
  SyntheticPattern();
  const std::string seq = dir_ + "/mixed";
  fs::create_directories(seq);
  for (int i = 0; i < 4; i++) {
    char from[64], to[64];
    std::snprintf(from, sizeof(from), "/synth/sequence/frame_%05d.png", i);
    std::snprintf(to, sizeof(to), "/f_%05d.png", i);
    cv::Mat image = cv::imread(dir_ + from, cv::IMREAD_GRAYSCALE);
    if (i == 2) cv::resize(image, image, cv::Size(), 2, 2);
    cv::imwrite(seq + to, image);
  }
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " + Quote(dir_ + "/m.jsonl") + " --video " +
                Quote(dir_ + "/m.mkv") + " " + Quote(seq + "/f_%05d.png")),
            1)
      << Stderr();
  EXPECT_NE(Stderr().find("error"), std::string::npos) << Stderr();
}

// A field width printf would turn into gigabytes is refused before any
// formatting, quickly, with a short message naming the pattern.
TEST_F(AamTrackTool, HugePatternWidthIsAUsageErrorWithAShortMessage) {
  constexpr size_t kMaxMessage = 2000;  // bytes of stderr
  constexpr double kMaxSeconds = 10;
  for (const char* name : {"/f_%0100000000d.png", "/f_%0999999999d.png",
                           "/f_%33d.png"}) {
    const auto start = std::chrono::steady_clock::now();
    EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                  Quote(dir_ + "/fits.jsonl") + " " + Quote(dir_ + name)),
              1)
        << name;
    const double seconds = std::chrono::duration<double>(
                               std::chrono::steady_clock::now() - start)
                               .count();
    ASSERT_LT(Stderr().size(), kMaxMessage) << name;
    EXPECT_LT(seconds, kMaxSeconds) << name;
    EXPECT_NE(Stderr().find(name), std::string::npos) << Stderr();
    EXPECT_NE(Stderr().find("width"), std::string::npos) << Stderr();
  }
  // A huge argument anywhere else is shown by a bounded prefix too.
  const std::string huge(100000, 'x');  // under the kernel's 128 KiB per argument
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(dir_ + "/fits.jsonl") + " --init " + huge + " x"),
            1);
  EXPECT_LT(Stderr().size(), kMaxMessage);
  EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(dir_ + "/fits.jsonl") + " --max-iterations " + huge +
                " x"),
            1);
  EXPECT_LT(Stderr().size(), kMaxMessage);
}

// Every numeric option that sets an aamtrack property takes exactly the
// property's range: outside it is a usage error, not a GLib warning and a
// default.
TEST_F(AamTrackTool, NumericOptionsTakeTheElementsRange) {
  gst_init(nullptr, nullptr);
  GstElement* track = gst_element_factory_make("aamtrack", nullptr);
  ASSERT_NE(track, nullptr);
  GParamSpec* spec =
      g_object_class_find_property(G_OBJECT_GET_CLASS(track), "max-iterations");
  ASSERT_NE(spec, nullptr);
  const int lo = G_PARAM_SPEC_INT(spec)->minimum;
  const int hi = G_PARAM_SPEC_INT(spec)->maximum;
  gst_object_unref(track);
  const std::string pattern = SyntheticPattern();
  for (const int bad : {lo - 1, hi + 1}) {
    EXPECT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                  Quote(dir_ + "/fits.jsonl") + " --max-iterations " +
                  std::to_string(bad) + " " + Quote(pattern)),
              1)
        << bad;
    EXPECT_NE(Stderr().find("--max-iterations"), std::string::npos)
        << Stderr();
    EXPECT_NE(Stderr().find(std::to_string(hi)), std::string::npos)
        << Stderr();
  }
}

// File names are bytes, JSON is UTF-8: a line naming a Latin-1 path stays
// valid UTF-8 (the bad byte becomes U+FFFD).
TEST_F(AamTrackTool, NonUtf8PathGivesValidUtf8Lines) {
  SyntheticPattern();
  const std::string dir = dir_ + "/lat\xe9n";
  fs::create_directories(dir);
  fs::copy_file(dir_ + "/synth/sequence/frame_00000.png", dir + "/f_000.png");
  std::ofstream(dir + "/f_001.png") << "not a png";
  fs::copy_file(dir_ + "/synth/sequence/frame_00002.png", dir + "/f_002.png");
  const std::string out = dir_ + "/fits.jsonl";
  ASSERT_EQ(Run("--model " + Quote(CassetteModelPath()) + " --out " +
                Quote(out) + " " + Quote(dir + "/f_%03d.png")),
            0)
      << Stderr();
  std::ifstream in(out);
  std::string line;
  int n = 0, errors = 0;
  while (std::getline(in, line)) {
    n++;
    EXPECT_TRUE(g_utf8_validate(line.data(), static_cast<gssize>(line.size()),
                                nullptr))
        << "line " << n << " is not UTF-8: " << line;
    const Json j = JsonParser(line).Document();
    if (j.has("error")) {
      errors++;
      EXPECT_NE(j.at("error").str().find("lat\xef\xbf\xbdn/f_001.png"),
                std::string::npos)
          << j.at("error").str();
    }
  }
  EXPECT_EQ(n, 3);
  EXPECT_EQ(errors, 1);
}

// A directory or FIFO is named as such, never "not found", and a FIFO is
// never opened (that would block until someone writes to it).
TEST_F(AamTrackTool, DirectoryOrFifoInputsAreNamedAsSuch) {
  const std::string pattern = SyntheticPattern();
  const std::string model = Quote(CassetteModelPath());
  const std::string out = Quote(dir_ + "/fits.jsonl");
  const std::string fifo = dir_ + "/fifo";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
  fs::create_directories(dir_ + "/seq/f_00000.png");
  struct Case {
    std::string args, expect;
  };
  const std::vector<Case> cases = {
      {"--model " + Quote(dir_) + " --out " + out + " " + Quote(pattern),
       "is a directory"},
      {"--model " + Quote(fifo) + " --out " + out + " " + Quote(pattern),
       "is not a regular file"},
      {"--model " + model + " --out " + out + " " + Quote(dir_ + "/synth"),
       "is a directory"},
      {"--model " + model + " --out " + out + " " + Quote(fifo),
       "is not a regular file"},
      {"--model " + model + " --out " + out + " " +
           Quote(dir_ + "/seq/f_%05d.png"),
       "is a directory"},
  };
  for (const Case& c : cases) {
    // timeout: a FIFO opened by mistake would block forever.
    EXPECT_EQ(RunCommand("timeout 30 " + Quote(AamTrackPath()) + " " + c.args +
                         " 2> " + Quote(dir_ + "/stderr.txt")),
              1)
        << c.args;
    EXPECT_NE(Stderr().find(c.expect), std::string::npos)
        << c.args << ": " << Stderr();
    EXPECT_EQ(Stderr().find("not found"), std::string::npos) << Stderr();
  }
}

// The real sequence: a person-specific model from every 10th of the first
// 100 frames, then all 200 frames tracked.
TEST_F(AamTrackTool, TalkingFaceGivesTwoHundredValidLines) {
  AAM_REQUIRE_DATA("talking_face");
  const std::string data = aam::test::DataDir() + "/talking_face";
  if (!fs::is_directory(data + "/images"))
    GTEST_SKIP() << data << "/images is absent: real-data test skipped";
  TrainingSet training;
  for (int i = 0; i < 100; i += 10) {
    char image[64], points[64];
    std::snprintf(image, sizeof(image), "/images/franck_%05d.jpg", i);
    std::snprintf(points, sizeof(points), "/points/franck_%05d.pts", i);
    training.samples.push_back({data + image,
                                cv::imread(data + image, cv::IMREAD_GRAYSCALE),
                                ReadPts(data + points).points});
    ASSERT_FALSE(training.samples.back().image.empty()) << image;
  }
  const std::string model = dir_ + "/franck.aam";
  BuildModel(training, BuildOptions{}).Save(model);
  const std::string out = dir_ + "/franck.jsonl";
  ASSERT_EQ(Run("--model " + Quote(model) + " --out " + Quote(out) + " " +
                Quote(data + "/images/franck_%05d.jpg")),
            0)
      << Stderr();
  const std::vector<Json> lines = ReadFits(out, 68);
  ASSERT_EQ(static_cast<int>(lines.size()), kTalkingFaceFrames);
  for (int i = 0; i < kTalkingFaceFrames; i++)
    EXPECT_EQ(lines[i].at("frame").num(), i);
}

}  // namespace
}  // namespace aam::gsttest
