// Reliability of the library on bad frames: Tracker::Process and Fitter::Fit
// on degenerate images (tiny, odd-sized, smaller than the model's reference
// frame, padded rows, black, saturated, pure noise). Every number they
// return is finite; a frame the object cannot be fitted to fails the quality
// test (Fitter) or reports the track lost (Tracker); the tracker recovers on
// the next good frame. Images of the wrong type are aam::Error.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/tracker.h"
#include "synthetic.h"
#include "test_util.h"

namespace aam {
namespace {

// A fresh search on one frame of the sequence lands this close.
constexpr double kFirstFramePx = 2.0;
// Frames of the sequence tracked before a bad frame.
constexpr int kWarmFrames = 3;

struct BadFrame {
  std::string name;
  cv::Mat image;
};

const synth::SyntheticImage& SequenceFrame(int index) {
  static std::vector<synth::SyntheticImage> frames;
  while (static_cast<int>(frames.size()) <= index)
    frames.push_back(synth::RenderCassetteFrame({}, static_cast<int>(frames.size())));
  return frames[static_cast<size_t>(index)];
}

cv::Mat Uniform(int width, int height, int value, int type = CV_8UC1) {
  return cv::Mat(height, width, type, cv::Scalar::all(value));
}

cv::Mat Noise(int width, int height, int type = CV_8UC1) {
  cv::Mat m(height, width, type);
  cv::RNG rng(static_cast<uint64_t>(width) * 7919 + static_cast<uint64_t>(height));
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

// A view into a wider image: step > cols * elemSize, as a padded GStreamer
// plane. The padding is noise a stride bug would read.
cv::Mat Padded(const cv::Mat& image, int pad) {
  cv::Mat wide = Noise(image.cols + pad, image.rows, image.type());
  cv::Mat view = wide(cv::Rect(0, 0, image.cols, image.rows));
  image.copyTo(view);
  return view;
}

// Frames on which the cassette cannot be fitted. The model's reference frame
// is 69x55 and the object ~31 px RMS radius at QCIF.
std::vector<BadFrame> BadFrames() {
  const ModelSummary summary = test::CassetteModel().Summary();
  const int ref_w = summary.levels[0].reference_width;
  const int ref_h = summary.levels[0].reference_height;
  cv::Mat quarter;  // the sequence at 1/4 scale: the object is far too small
  cv::resize(SequenceFrame(0).image, quarter, cv::Size(44, 36), 0, 0, cv::INTER_AREA);
  return {
      {"1x1 black", Uniform(1, 1, 0)},
      {"1x1 saturated", Uniform(1, 1, 255)},
      {"2x2 noise", Noise(2, 2)},
      {"33x17 noise", Noise(33, 17)},
      {"33x17 saturated", Uniform(33, 17, 255)},
      {"below reference frame, noise", Noise(ref_w - 1, ref_h - 1)},
      {"below reference frame, grey", Uniform(ref_w / 2, ref_h / 2, 128)},
      {"sequence at 1/4 scale", quarter},
      {"QCIF black", Uniform(176, 144, 0)},
      {"QCIF saturated", Uniform(176, 144, 255)},
      {"QCIF noise", Noise(176, 144)},
      {"175x143 noise, padded rows", Padded(Noise(175, 143), 40)},
      {"QCIF black, padded rows", Padded(Uniform(176, 144, 0), 24)},
      {"QCIF BGR noise", Noise(176, 144, CV_8UC3)},
      {"QCIF BGR saturated", Uniform(176, 144, 255, CV_8UC3)},
      {"33x17 BGR black, padded rows", Padded(Uniform(33, 17, 0, CV_8UC3), 9)},
  };
}

// Every number of a fit is finite; `where` names the case on failure.
void ExpectFinite(const FitResult& r, const std::string& where) {
  const Similarity& pose = r.state.image_from_model;
  EXPECT_TRUE(std::isfinite(r.error)) << where << ": error " << r.error;
  EXPECT_TRUE(std::isfinite(r.error_threshold)) << where << ": threshold " << r.error_threshold;
  EXPECT_TRUE(std::isfinite(pose.a) && std::isfinite(pose.b) && std::isfinite(pose.tx) && std::isfinite(pose.ty))
      << where << ": pose " << pose.a << " " << pose.b << " " << pose.tx << " " << pose.ty;
  EXPECT_TRUE(r.state.params.allFinite()) << where << ": params " << r.state.params.transpose();
  EXPECT_TRUE(r.shape_in_image.allFinite()) << where << ": shape\n" << r.shape_in_image;
  EXPECT_EQ(r.shape_in_image.cols(), test::CassetteModel().num_points()) << where;
}

using test::MeanError;

TEST(BadFrames, FitterResultsAreFiniteAndFailTheQualityTest) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const double size = model.Summary().mean_size;
  for (const BadFrame& f : BadFrames()) {
    // Starts at the training size: in the frame centre, and where the
    // object is in the sequence (mostly outside the small frames).
    const FitState centred{Similarity{size, 0, 0.5 * f.image.cols, 0.5 * f.image.rows}, {}};
    const FitState truth = StartFromShape(model, SequenceFrame(0).points);
    for (const FitState& start : {centred, truth}) {
      FitResult r;
      ASSERT_NO_THROW(r = fitter.Fit(f.image, start)) << f.name;
      ExpectFinite(r, f.name);
      EXPECT_FALSE(r.passed_quality) << f.name << ": E/m " << r.error << " threshold " << r.error_threshold;
    }
  }
}

// Tracks the first frames, then one bad frame: the object is reported lost
// there (once, with its id), nothing is found on a second bad frame, and the
// next good frame starts a new track at the object.
TEST(BadFrames, TrackerReportsTheTrackLostAndRecovers) {
  const Model& model = test::CassetteModel();
  for (const BadFrame& f : BadFrames()) {
    Tracker tracker(model);
    int id = 0;
    for (int i = 0; i < kWarmFrames; ++i) {
      const std::vector<TrackedObject>& out = tracker.Process(SequenceFrame(i).image);
      ASSERT_EQ(out.size(), 1u) << f.name << ": frame " << i;
      ASSERT_NE(out[0].state, TrackState::kLost) << f.name << ": frame " << i;
      id = out[0].id;
    }
    {
      std::vector<TrackedObject> out;
      ASSERT_NO_THROW(out = tracker.Process(f.image)) << f.name;
      ASSERT_EQ(out.size(), 1u) << f.name;
      EXPECT_EQ(out[0].id, id) << f.name;
      EXPECT_EQ(out[0].state, TrackState::kLost) << f.name;
      ExpectFinite(out[0].fit, f.name + " (lost)");
    }
    {
      std::vector<TrackedObject> out;
      ASSERT_NO_THROW(out = tracker.Process(f.image)) << f.name;
      EXPECT_TRUE(out.empty()) << f.name << ": " << out.size() << " object(s) on the second bad frame, "
                               << (out.empty() ? "" : TrackStateName(out[0].state));
      for (const TrackedObject& o : out) ExpectFinite(o.fit, f.name + " (second)");
    }
    const std::vector<TrackedObject>& out = tracker.Process(SequenceFrame(kWarmFrames).image);
    ASSERT_EQ(out.size(), 1u) << f.name << ": not re-acquired";
    EXPECT_EQ(out[0].state, TrackState::kInitialised) << f.name;
    EXPECT_NE(out[0].id, id) << f.name << ": a new track has a new id";
    EXPECT_LT(MeanError(out[0].fit.shape_in_image, SequenceFrame(kWarmFrames).points), kFirstFramePx) << f.name;
  }
}

// One tracker, every option that changes the search path (a robust norm,
// no temporal filter, several objects with re-detection), fed the bad frames
// interleaved with good ones: always finite, nothing visible on a bad frame,
// the object found on every good frame.
TEST(BadFrames, InterleavedWithGoodFramesInOneTracker) {
  TrackerOptions options;
  options.fit.norm = ErrorNorm::kHuber;
  options.temporal_filter = false;  // the default is on: this covers the other path
  options.max_objects = 2;
  options.redetect_interval = 2;
  options.init.max_objects = 2;
  Tracker tracker(test::CassetteModel(), options);
  int frame = 0;
  for (const BadFrame& f : BadFrames()) {
    for (int k = 0; k < 2; ++k, ++frame) {
      const std::vector<TrackedObject>& good = tracker.Process(SequenceFrame(frame).image);
      int visible = 0;
      for (const TrackedObject& o : good) {
        ExpectFinite(o.fit, "good frame " + std::to_string(frame));
        if (o.state != TrackState::kLost) {
          ++visible;
          EXPECT_LT(MeanError(o.fit.shape_in_image, SequenceFrame(frame).points), kFirstFramePx)
              << "frame " << frame << " after " << f.name;
        }
      }
      EXPECT_EQ(visible, 1) << "frame " << frame << " after " << f.name;
    }
    std::vector<TrackedObject> bad;
    ASSERT_NO_THROW(bad = tracker.Process(f.image)) << f.name;
    for (const TrackedObject& o : bad) {
      ExpectFinite(o.fit, f.name);
      EXPECT_EQ(o.state, TrackState::kLost) << f.name << ": object " << o.id;
    }
  }
}

TEST(BadFrames, EmptyAndNon8BitImagesAreClearErrorsAndLeaveTheTrackerUsable) {
  const Model& model = test::CassetteModel();
  const Fitter fitter(model);
  const FitState start = StartFromShape(model, SequenceFrame(0).points);
  Tracker tracker(model);
  ASSERT_EQ(tracker.Process(SequenceFrame(0).image).size(), 1u);

  cv::Mat deep;
  SequenceFrame(1).image.convertTo(deep, CV_16U, 256);
  cv::Mat real;
  SequenceFrame(1).image.convertTo(real, CV_32F);
  const struct {
    const char* name;
    cv::Mat image;
    const char* says;  // what the message must name
  } cases[] = {
      {"empty cv::Mat", cv::Mat(), "empty"},
      {"0x0 CV_8UC1", cv::Mat(0, 0, CV_8UC1), "empty"},
      {"CV_16UC1", deep, "8-bit"},
      {"CV_32FC1", real, "8-bit"},
      {"CV_8UC2", cv::Mat(144, 176, CV_8UC2, cv::Scalar::all(0)), "channels"},
  };
  for (const auto& c : cases) {
    const std::string from_tracker = test::ErrorOf([&] { tracker.Process(c.image); });
    EXPECT_NE(from_tracker.find(c.says), std::string::npos)
        << c.name << ": Tracker::Process threw \"" << from_tracker << "\"";
    const std::string from_fitter = test::ErrorOf([&] { (void)fitter.Fit(c.image, start); });
    EXPECT_NE(from_fitter.find(c.says), std::string::npos) << c.name << ": Fitter::Fit threw \"" << from_fitter << "\"";
  }
  // The rejected frames changed nothing: the track continues.
  const std::vector<TrackedObject>& out = tracker.Process(SequenceFrame(1).image);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].state, TrackState::kTracking);
  EXPECT_LT(MeanError(out[0].fit.shape_in_image, SequenceFrame(1).points), kFirstFramePx);
}

}  // namespace
}  // namespace aam
