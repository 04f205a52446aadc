// The pipelines/ scripts, run headless (VIDEO_SINK=fakesink) on synthetic
// data written by the test: each must exit 0.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <vector>

#include "gst_test_util.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

namespace fs = std::filesystem;

constexpr int kFrames = 20;
constexpr int kSkipped = 77;  // the scripts' "skipped" status

class Pipelines : public ::testing::Test {
 protected:
  void SetUp() override {
    const char* scripts = std::getenv("AAM_PIPELINES_DIR");
    if (scripts == nullptr || std::getenv("AAM_BUILD_DIR") == nullptr)
      GTEST_SKIP()
          << "AAM_PIPELINES_DIR/AAM_BUILD_DIR unset (run via meson test)";
    scripts_ = scripts;
    dir_ = aam::test::TempDir();
    synth::CassetteOptions options;
    options.frames = kFrames;
    synth::WriteCassetteDataset(dir_ + "/synth", options);
    png_ = dir_ + "/synth/sequence/frame_%05d.png";
  }
  // Runs a script with `args`; its output goes to a log shown on failure.
  int Script(const std::string& name, const std::string& args,
             const std::string& env = "") {
    log_ = dir_ + "/" + name + ".log";
    return RunCommand("VIDEO_SINK=fakesink " + env + " bash " +
                      Quote(scripts_ + "/" + name) + " " + args + " > " +
                      Quote(log_) + " 2>&1");
  }
  std::string Log() const {
    std::ifstream in(log_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  std::string Model() const { return Quote(CassetteModelPath()); }

  std::string scripts_, dir_, png_, log_;
};

TEST_F(Pipelines, PngSequence) {
  EXPECT_EQ(Script("sequence.sh", Model() + " " + Quote(png_)), 0) << Log();
}

TEST_F(Pipelines, JpegSequenceWithStartNumber) {
  fs::create_directories(dir_ + "/jpg");
  for (int i = 5; i < kFrames; i++) {
    char name[64];
    std::snprintf(name, sizeof(name), "/jpg/img_%03d.jpg", i);
    cv::imwrite(dir_ + name, SequenceFrame(i).image);
  }
  EXPECT_EQ(Script("sequence.sh",
                   Model() + " " + Quote(dir_ + "/jpg/img_%03d.jpg") + " 5"),
            0)
      << Log();
}

TEST_F(Pipelines, FileAndAnnotatedMp4) {
  const std::string video = dir_ + "/sequence.mp4";
  const std::string annotated = dir_ + "/annotated.mp4";
  ASSERT_EQ(Script("make_synth_video.sh", Quote(png_) + " " + Quote(video)), 0)
      << Log();
  ASSERT_TRUE(fs::exists(video));
  const std::vector<cv::Mat> plain = DecodeBgrFrames(video, 1);
  ASSERT_EQ(plain.size(), 1u);
  ASSERT_EQ(CountGreenPixels(plain[0], {0, 0, plain[0].cols, plain[0].rows}),
            0)
      << "the synthetic video itself has green";
  EXPECT_EQ(Script("file.sh", Model() + " " + Quote(video)), 0) << Log();
  EXPECT_EQ(Script("annotate_mp4.sh",
                   Model() + " " + Quote(video) + " " + Quote(annotated)),
            0)
      << Log();
  ASSERT_TRUE(fs::exists(annotated));
  EXPECT_GT(fs::file_size(annotated), 1000u);
  // Drawn in colour (aamoverlay's default green) on the decoded I420, not
  // grey: the synthetic content itself has no green at all.
  constexpr int kMinGreen = 100;
  const std::vector<cv::Mat> frames = DecodeBgrFrames(annotated, 3);
  ASSERT_EQ(frames.size(), 3u);
  for (const cv::Mat& frame : frames)
    EXPECT_GE(CountGreenPixels(frame, {0, 0, frame.cols, frame.rows}),
              kMinGreen);
}

TEST_F(Pipelines, Throughput) {
  ASSERT_EQ(Script("throughput.sh", Model() + " " + Quote(png_)), 0) << Log();
  EXPECT_NE(Log().find("fps"), std::string::npos) << Log();
}

TEST_F(Pipelines, WebcamChainWithATestSource) {
  EXPECT_EQ(
      Script("webcam.sh", Model(), "WEBCAM_SRC='videotestsrc num-buffers=10'"),
      0)
      << Log();
}

TEST_F(Pipelines, DetectorPrior) {
  const int status = Script("detector.sh", Model() + " " + Quote(png_));
  if (status == kSkipped) GTEST_SKIP() << Log();
  EXPECT_EQ(status, 0) << Log();
}

// detector.sh takes a video file too, and facedetect runs without OpenCV's
// missing-cascade errors.
TEST_F(Pipelines, DetectorPriorOnAVideoFileWithAQuietLog) {
  const std::string video = dir_ + "/sequence.mp4";
  ASSERT_EQ(Script("make_synth_video.sh", Quote(png_) + " " + Quote(video)), 0)
      << Log();
  const int status = Script("detector.sh", Model() + " " + Quote(video));
  if (status == kSkipped) GTEST_SKIP() << Log();
  EXPECT_EQ(status, 0) << Log();
  EXPECT_NE(Log().find("filesrc"), std::string::npos) << Log();
  EXPECT_EQ(Log().find("Can't open file"), std::string::npos) << Log();
  EXPECT_EQ(Log().find("ERROR"), std::string::npos) << Log();
}

// An unsupported image type ends the script with status 1 and one clear
// message (it once ended only a subshell, then failed on an unset array).
TEST_F(Pipelines, UnsupportedImageTypeEndsTheScript) {
  cv::imwrite(dir_ + "/frame_00000.bmp", SequenceFrame(0).image);
  for (const char* script : {"sequence.sh", "detector.sh", "throughput.sh"}) {
    const int status =
        Script(script, Model() + " " + Quote(dir_ + "/frame_%05d.bmp"));
    if (status == kSkipped) continue;
    EXPECT_EQ(status, 1) << script << ": " << Log();
    EXPECT_EQ(Log().find("unbound variable"), std::string::npos) << Log();
    EXPECT_NE(Log().find("unsupported image type"), std::string::npos)
        << script << ": " << Log();
    EXPECT_EQ(Log().find("+ gst-launch"), std::string::npos)
        << script << " went on to run a pipeline: " << Log();
  }
  const int missing =
      Script("detector.sh", Model() + " " + Quote(dir_ + "/none.mp4"));
  if (missing != kSkipped) {
    EXPECT_EQ(missing, 1) << Log();
    EXPECT_NE(Log().find("none.mp4' not found"), std::string::npos) << Log();
  }
}

// VIDEO_SINK may be a chain of elements.
TEST_F(Pipelines, VideoSinkMayBeAChain) {
  log_ = dir_ + "/chain.log";
  EXPECT_EQ(RunCommand("VIDEO_SINK='videoscale ! video/x-raw,width=88 ! "
                       "fakesink' bash " +
                       Quote(scripts_ + "/sequence.sh") + " " + Model() + " " +
                       Quote(png_) + " > " + Quote(log_) + " 2>&1"),
            0)
      << Log();
  EXPECT_NE(Log().find("width=88"), std::string::npos) << Log();
}

// The scripts take a shipped or AAM_MODEL_PATH model by its short name, as
// aamtrack does; a directory as the input is named as such.
TEST_F(Pipelines, ShortModelNamesAndDirectoryInputs) {
  fs::create_directories(dir_ + "/models");
  fs::copy_file(CassetteModelPath(), dir_ + "/models/mine.aam");
  EXPECT_EQ(Script("sequence.sh", "mine " + Quote(png_),
                   "AAM_MODEL_PATH=" + Quote(dir_ + "/models")),
            0)
      << Log();
  // Resolved by the element: gst-launch's own failure status.
  EXPECT_NE(Script("sequence.sh", "nosuchmodel " + Quote(png_)), 0) << Log();
  EXPECT_NE(Log().find("model 'nosuchmodel'"), std::string::npos) << Log();
  const int status = Script("detector.sh", Model() + " " + Quote(dir_));
  if (status != kSkipped) {
    EXPECT_EQ(status, 1) << Log();
    EXPECT_NE(Log().find("is a directory"), std::string::npos) << Log();
  }
}

// capture.sh keeps RATE frames per second as numbered PNGs (2 s of a 30 fps
// source at 5 fps: 10 frames); a second capture numbers on after them.
TEST_F(Pipelines, CaptureKeepsRateFramesPerSecondAsPngs) {
  const std::string out = dir_ + "/capture";
  const std::string src =
      "WEBCAM_SRC='videotestsrc num-buffers=60 ! video/x-raw,width=160,height=120,framerate=30/1'";
  ASSERT_EQ(Script("capture.sh", Quote(out) + " 5", src), 0) << Log();
  auto count = [&] {
    int n = 0;
    for (const auto& e : fs::directory_iterator(out)) n += e.path().extension() == ".png";
    return n;
  };
  EXPECT_EQ(count(), 10);
  const cv::Mat first = cv::imread(out + "/frame_00000.png");
  EXPECT_EQ(first.cols, 160);
  EXPECT_EQ(first.rows, 120);
  ASSERT_EQ(Script("capture.sh", Quote(out) + " 5", src), 0) << Log();
  EXPECT_EQ(count(), 20);
  EXPECT_TRUE(fs::exists(out + "/frame_00019.png"));
  EXPECT_EQ(Script("capture.sh", Quote(out) + " fast", src), 1);
  EXPECT_NE(Log().find("RATE 'fast'"), std::string::npos) << Log();
}

TEST_F(Pipelines, MissingModelIsAClearError) {
  EXPECT_EQ(
      Script("sequence.sh", Quote(dir_ + "/none.aam") + " " + Quote(png_)), 1);
  EXPECT_NE(Log().find("none.aam"), std::string::npos) << Log();
}

// The same as sequence.sh, as a plain gst-launch line.
TEST_F(Pipelines, GstLaunchLine) {
  log_ = dir_ + "/launch.log";
  EXPECT_EQ(
      RunCommand("gst-launch-1.0 -q multifilesrc location=" + Quote(png_) +
                 " caps=image/png,framerate=25/1 ! pngdec ! videoconvert"
                 " ! aamtrack model=" +
                 Model() + " ! aamoverlay ! fakesink > " + Quote(log_) +
                 " 2>&1"),
      0)
      << Log();
}

}  // namespace
}  // namespace aam::gsttest
