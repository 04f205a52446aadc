// Reliability of aamtrack and aam-track: degenerate frames in every format,
// caps renegotiated mid-stream, properties changed from another thread while
// PLAYING, a bounded soak (memory and per-frame time stay flat), and
// truncated or damaged input files. "Nothing crashes, nothing is lost":
// every buffer leaves with a GstAamFitMeta, every number in the meta and the
// bus messages is finite, and an object that cannot be fitted is reported
// lost or absent, never tracked.
#include <gst/app/gstappsrc.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "gst_test_util.h"
#include "json_reader.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

namespace fs = std::filesystem;

constexpr double kFirstFramePx = 2.0;  // a fresh search on one frame
constexpr double kTrackPx = 2.0;       // any frame of a track
constexpr GstClockTime kFrameDuration = GST_SECOND / 25;
constexpr int kWarmFrames = 3;

int NumPoints() { return aam::test::CassetteModel().num_points(); }

GstBuffer* Timestamped(GstBuffer* buffer, int index) {
  GST_BUFFER_PTS(buffer) = index * kFrameDuration;
  GST_BUFFER_DURATION(buffer) = kFrameDuration;
  return buffer;
}

// Every double or float in `value`, recursing into lists, arrays and
// structures, is finite. `where` collects the first offending path.
bool AllFinite(const GValue* value, const std::string& path,
               std::string* where);

bool AllFinite(const GstStructure* s, const std::string& path,
               std::string* where) {
  for (int i = 0; i < gst_structure_n_fields(s); i++) {
    const char* name = gst_structure_nth_field_name(s, static_cast<guint>(i));
    if (!AllFinite(gst_structure_get_value(s, name), path + "." + name, where))
      return false;
  }
  return true;
}

bool AllFinite(const GValue* value, const std::string& path,
               std::string* where) {
  double v = 0;
  if (G_VALUE_HOLDS_DOUBLE(value)) {
    v = g_value_get_double(value);
  } else if (G_VALUE_HOLDS_FLOAT(value)) {
    v = g_value_get_float(value);
  } else if (GST_VALUE_HOLDS_LIST(value) || GST_VALUE_HOLDS_ARRAY(value)) {
    const bool list = GST_VALUE_HOLDS_LIST(value);
    const guint n =
        list ? gst_value_list_get_size(value) : gst_value_array_get_size(value);
    for (guint k = 0; k < n; k++) {
      const GValue* item = list ? gst_value_list_get_value(value, k)
                                : gst_value_array_get_value(value, k);
      if (!AllFinite(item, path + "[" + std::to_string(k) + "]", where))
        return false;
    }
    return true;
  } else if (GST_VALUE_HOLDS_STRUCTURE(value)) {
    return AllFinite(gst_value_get_structure(value), path, where);
  } else {
    return true;
  }
  if (std::isfinite(v)) return true;
  *where = path + " = " + std::to_string(v);
  return false;
}

// Every number of the meta is finite and the points lie near the frame
// (a fit may overhang the border by a model's size, not by 1e30).
void ExpectFiniteMeta(const GstAamFitMeta& m, const std::string& where) {
  const double reach = 4.0 * std::max(m.width, m.height) + 500.0;
  for (guint i = 0; i < m.n_objects; i++) {
    const GstAamFitObject& o = m.objects[i];
    const std::string at = where + ", object " + std::to_string(i);
    for (guint k = 0; k < 2 * o.n_points; k++) {
      ASSERT_TRUE(std::isfinite(o.points[k])) << at << ": point " << k;
      EXPECT_LT(std::abs(o.points[k]), reach) << at << ": point " << k;
    }
    for (guint k = 0; k < o.n_params; k++)
      ASSERT_TRUE(std::isfinite(o.params[k])) << at << ": param " << k;
    EXPECT_TRUE(std::isfinite(o.scale) && std::isfinite(o.rotation) &&
                std::isfinite(o.tx) && std::isfinite(o.ty))
        << at << ": pose " << o.scale << " " << o.rotation << " " << o.tx << " "
        << o.ty;
    EXPECT_TRUE(std::isfinite(o.error)) << at << ": error " << o.error;
    EXPECT_TRUE(std::isfinite(o.error_threshold))
        << at << ": threshold " << o.error_threshold;
    EXPECT_EQ(o.n_points, static_cast<guint>(NumPoints())) << at;
  }
}

// The ROI metas' "aam/fit" parameters are finite; returns how many "aam"
// ROI metas the buffer has.
int CheckRoiMetas(GstBuffer* buffer, const std::string& where) {
  const GQuark aam = g_quark_from_static_string("aam");
  gpointer state = nullptr;
  int n = 0;
  while (GstMeta* meta = gst_buffer_iterate_meta_filtered(
             buffer, &state, GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE)) {
    auto* roi = reinterpret_cast<GstVideoRegionOfInterestMeta*>(meta);
    if (roi->roi_type != aam) continue;
    n++;
    GstStructure* param =
        gst_video_region_of_interest_meta_get_param(roi, "aam/fit");
    EXPECT_NE(param, nullptr) << where;
    std::string bad;
    if (param != nullptr) {
      EXPECT_TRUE(AllFinite(param, "roi", &bad)) << where << ": " << bad;
    }
  }
  return n;
}

int Visible(const GstAamFitMeta& m) {
  int n = 0;
  for (guint i = 0; i < m.n_objects; i++)
    n += m.objects[i].state != GST_AAM_FIT_STATE_LOST;
  return n;
}

const GstAamFitObject* FirstVisible(const GstAamFitMeta& m) {
  for (guint i = 0; i < m.n_objects; i++)
    if (m.objects[i].state != GST_AAM_FIT_STATE_LOST) return &m.objects[i];
  return nullptr;
}

cv::Mat Uniform(int width, int height, int value) {
  return cv::Mat(height, width, CV_8UC1, cv::Scalar(value));
}

cv::Mat Noise(int width, int height) {
  cv::Mat m(height, width, CV_8UC1);
  cv::RNG rng(static_cast<uint64_t>(width) * 31 +
              static_cast<uint64_t>(height));
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

// Frame `index` of the sequence at `width` x `height`, with its truth
// scaled about pixel centres.
struct Scaled {
  cv::Mat image;
  Shape truth;
};
Scaled ScaledFrame(int index, int width, int height) {
  const synth::SyntheticImage& f = SequenceFrame(index);
  Scaled out;
  const double sx = static_cast<double>(width) / f.image.cols;
  const double sy = static_cast<double>(height) / f.image.rows;
  cv::resize(f.image, out.image, cv::Size(width, height), 0, 0,
             sx < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  out.truth = f.points;
  out.truth.row(0) = ((f.points.row(0).array() + 0.5) * sx - 0.5).matrix();
  out.truth.row(1) = ((f.points.row(1).array() + 0.5) * sy - 0.5).matrix();
  return out;
}

double RssMiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024;
  return -1;
}

// A buffer pulled from a harness, with its bus message of that frame.
struct Out {
  GstBuffer* buffer = nullptr;
  std::vector<GstMessage*> messages;
  ~Out() {
    gst_clear_buffer(&buffer);
    for (GstMessage* m : messages) gst_message_unref(m);
  }
  const GstAamFitMeta* meta() const {
    return buffer != nullptr ? gst_buffer_get_aam_fit_meta(buffer) : nullptr;
  }
  // The "objects" list of the frame's message (nullptr if none).
  const GValue* message_objects() const {
    if (messages.size() != 1) return nullptr;
    return gst_structure_get_value(gst_message_get_structure(messages[0]),
                                   "objects");
  }
};

// A second valid model that differs in every way the element cares about:
// colour (so I420 frames go through the converter), 3 levels.
const std::string& ColourModelPath() {
  static std::once_flag once;
  static std::string path;
  std::call_once(once, [] {
    const TrainingSet training = ColourCassetteTrainingSet();
    BuildOptions options;
    options.colour = true;
    options.levels = 3;
    path = ::testing::TempDir() + "/aam_gst_colour3_" +
           std::to_string(::getpid()) + ".aam";
    BuildModel(training, options).Save(path);
    static const struct Remover {
      ~Remover() { std::remove(path.c_str()); }
    } remover;
  });
  return path;
}

struct Stage {
  GstVideoFormat format;
  int width, height, pad;
};

class Reliability : public ::testing::Test {
 protected:
  void TearDown() override { Stop(); }
  void Start(GstVideoFormat format, int width, int height,
             const std::string& model = CassetteModelPath()) {
    Stop();
    h_ = TrackHarness(model, CapsFor(format, width, height), &bus_);
    ASSERT_NE(h_, nullptr);
    width_ = width;
    height_ = height;
  }
  void Stop() {
    if (h_ != nullptr) gst_harness_teardown(h_);
    h_ = nullptr;
    if (bus_ != nullptr) {
      gst_bus_set_flushing(bus_, TRUE);
      gst_object_unref(bus_);
    }
    bus_ = nullptr;
  }
  void Caps(GstVideoFormat format, int width, int height) {
    gst_harness_set_src_caps_str(h_, CapsFor(format, width, height).c_str());
    width_ = width;
    height_ = height;
  }
  // Pushes one frame and checks what every output must satisfy: it comes
  // out, carries one meta for this frame size, one bus message, and nothing
  // non-finite anywhere.
  void Push(const cv::Mat& grey, GstVideoFormat format, int pad, int index,
            const std::string& where, Out* out) {
    ASSERT_EQ(
        gst_harness_push(h_, Timestamped(MakeFrame(grey, format, pad), index)),
        GST_FLOW_OK)
        << where << ": " << PopError(bus_).value_or("no error message");
    out->buffer = gst_harness_pull(h_);
    ASSERT_NE(out->buffer, nullptr) << where;
    const GstAamFitMeta* m = out->meta();
    ASSERT_NE(m, nullptr) << where << ": no GstAamFitMeta";
    EXPECT_EQ(m->width, static_cast<guint>(width_)) << where;
    EXPECT_EQ(m->height, static_cast<guint>(height_)) << where;
    ExpectFiniteMeta(*m, where);
    EXPECT_EQ(CheckRoiMetas(out->buffer, where), Visible(*m)) << where;
    out->messages = PopElementMessages(bus_, "aamtrack");
    ASSERT_EQ(out->messages.size(), 1u) << where;
    std::string bad;
    EXPECT_TRUE(
        AllFinite(gst_message_get_structure(out->messages[0]), "message", &bad))
        << where << ": " << bad;
    const GValue* objects = out->message_objects();
    ASSERT_TRUE(objects != nullptr && GST_VALUE_HOLDS_LIST(objects)) << where;
    EXPECT_EQ(gst_value_list_get_size(objects), m->n_objects) << where;
  }

  void PushBadFrames(const std::string& model,
                     const std::vector<GstVideoFormat>& formats,
                     const std::vector<std::pair<int, int>>& sizes);
  void RunStages(const std::vector<Stage>& stages);

  GstHarness* h_ = nullptr;
  GstBus* bus_ = nullptr;
  int width_ = 0, height_ = 0;
};

struct Content {
  const char* name;
  cv::Mat (*make)(int width, int height);
};
const Content kContents[] = {
    {"black", [](int w, int h) { return Uniform(w, h, 0); }},
    {"saturated", [](int w, int h) { return Uniform(w, h, 255); }},
    {"noise", Noise},
};

// Pushes every size x content through one harness per format and padding,
// renegotiating the size: nothing is ever visible.
void Reliability::PushBadFrames(const std::string& model,
                                const std::vector<GstVideoFormat>& formats,
                                const std::vector<std::pair<int, int>>& sizes) {
  int index = 0;
  for (GstVideoFormat format : formats) {
    for (int pad : {0, 40}) {
      Start(format, sizes[0].first, sizes[0].second, model);
      for (const auto& [w, h] : sizes) {
        Caps(format, w, h);
        for (const Content& c : kContents) {
          const std::string where =
              std::string(gst_video_format_to_string(format)) + " pad " +
              std::to_string(pad) + " " + std::to_string(w) + "x" +
              std::to_string(h) + " " + c.name;
          Out out;
          ASSERT_NO_FATAL_FAILURE(
              Push(c.make(w, h), format, pad, index++, where, &out));
          EXPECT_EQ(Visible(*out.meta()), 0) << where;
        }
      }
    }
  }
}

// Every format, with and without padded rows, at sizes from 1x1 to QCIF
// (the model's reference frame is 69x55).
TEST_F(Reliability, BadFramesInEveryFormatGiveFiniteMetaAndNoObject) {
  const ModelSummary summary = aam::test::CassetteModel().Summary();
  const int ref_w = summary.levels[0].reference_width;
  const int ref_h = summary.levels[0].reference_height;
  PushBadFrames(CassetteModelPath(), AllFormats(),
                {{1, 1},
                 {2, 2},
                 {33, 17},
                 {ref_w - 1, ref_h - 1},
                 {175, 143},
                 {176, 144}});
}

// A colour model reads each format family its own way (plane 0 as BGR, a
// byte permutation, GstVideoConverter, replicated luma): the same bad frames
// through each.
TEST_F(Reliability, BadFramesThroughAColourModel) {
  PushBadFrames(
      ColourModelPath(),
      {GST_VIDEO_FORMAT_BGR, GST_VIDEO_FORMAT_RGBA, GST_VIDEO_FORMAT_I420,
       GST_VIDEO_FORMAT_NV21, GST_VIDEO_FORMAT_GRAY8},
      {{1, 1}, {2, 2}, {33, 17}, {175, 143}});
}

// A tracked object meets a bad frame of the same caps: it is reported lost
// there (once, with its id, in the meta and the message, without an ROI),
// is gone on the next bad frame, and a good frame starts a new track.
TEST_F(Reliability, TrackedObjectIsReportedLostOnABadFrameThenRecovered) {
  for (GstVideoFormat format :
       {GST_VIDEO_FORMAT_GRAY8, GST_VIDEO_FORMAT_I420, GST_VIDEO_FORMAT_BGRx}) {
    for (int pad : {0, 40}) {
      for (const Content& c : kContents) {
        const std::string where =
            std::string(gst_video_format_to_string(format)) + " pad " +
            std::to_string(pad) + " " + c.name;
        Start(format, synth::kQcifWidth, synth::kQcifHeight);
        guint id = 0;
        for (int i = 0; i < kWarmFrames; i++) {
          Out out;
          ASSERT_NO_FATAL_FAILURE(
              Push(SequenceFrame(i).image, format, pad, i, where, &out));
          const GstAamFitObject* o = FirstVisible(*out.meta());
          ASSERT_NE(o, nullptr) << where << ": frame " << i;
          id = o->id;
        }
        const cv::Mat bad = c.make(synth::kQcifWidth, synth::kQcifHeight);
        {
          Out out;
          ASSERT_NO_FATAL_FAILURE(
              Push(bad, format, pad, kWarmFrames, where + " (1st)", &out));
          const GstAamFitMeta& m = *out.meta();
          ASSERT_EQ(m.n_objects, 1u) << where;
          EXPECT_EQ(m.objects[0].id, id) << where;
          EXPECT_EQ(m.objects[0].state, GST_AAM_FIT_STATE_LOST) << where;
          const GstStructure* s = gst_value_get_structure(
              gst_value_list_get_value(out.message_objects(), 0));
          EXPECT_STREQ(gst_structure_get_string(s, "state"), "lost") << where;
        }
        {
          Out out;
          ASSERT_NO_FATAL_FAILURE(
              Push(bad, format, pad, kWarmFrames + 1, where + " (2nd)", &out));
          EXPECT_EQ(out.meta()->n_objects, 0u) << where;
        }
        Out out;
        ASSERT_NO_FATAL_FAILURE(Push(SequenceFrame(kWarmFrames + 2).image,
                                     format, pad, kWarmFrames + 2, where,
                                     &out));
        const GstAamFitObject* o = FirstVisible(*out.meta());
        ASSERT_NE(o, nullptr) << where << ": not re-acquired";
        EXPECT_EQ(o->state, GST_AAM_FIT_STATE_INITIALISED) << where;
        EXPECT_NE(o->id, id) << where;
        EXPECT_LT(
            MeanDistance(PointsOf(*o), SequenceFrame(kWarmFrames + 2).points),
            kFirstFramePx)
            << where;
      }
    }
  }
}

// Runs 5 frames per stage, renegotiating the caps between stages. At QCIF
// the object is tracked (initialised on the stage's first frame: a caps
// change resets); elsewhere it may be out of the search's scale range, but
// whatever is visible must be at the object.
void Reliability::RunStages(const std::vector<Stage>& stages) {
  constexpr int kFramesPerStage = 5;
  Start(stages[0].format, stages[0].width, stages[0].height);
  int index = 0;
  for (size_t k = 0; k < stages.size(); k++) {
    const Stage& st = stages[k];
    Caps(st.format, st.width, st.height);
    for (int j = 0; j < kFramesPerStage; j++, index++) {
      const std::string where =
          "stage " + std::to_string(k) + " (" +
          gst_video_format_to_string(st.format) + " " +
          std::to_string(st.width) + "x" + std::to_string(st.height) + " pad " +
          std::to_string(st.pad) + ") frame " + std::to_string(index);
      const Scaled f = ScaledFrame(index, st.width, st.height);
      Out out;
      ASSERT_NO_FATAL_FAILURE(
          Push(f.image, st.format, st.pad, index, where, &out));
      const GstAamFitMeta& m = *out.meta();
      if (st.width == synth::kQcifWidth && st.height == synth::kQcifHeight) {
        ASSERT_EQ(Visible(m), 1) << where;
        EXPECT_EQ(FirstVisible(m)->state, j == 0 ? GST_AAM_FIT_STATE_INITIALISED
                                                 : GST_AAM_FIT_STATE_TRACKING)
            << where;
      }
      const double scale = static_cast<double>(st.width) / synth::kQcifWidth;
      for (guint i = 0; i < m.n_objects; i++) {
        if (m.objects[i].state == GST_AAM_FIT_STATE_LOST) continue;
        EXPECT_LT(MeanDistance(PointsOf(m.objects[i]), f.truth),
                  kTrackPx * std::max(1.0, scale))
            << where << ": a visible object away from the object";
      }
    }
  }
}

TEST_F(Reliability, CapsRenegotiatedMidStreamInSizeAndFormat) {
  const std::vector<std::vector<Stage>> runs = {
      // Size only.
      {{GST_VIDEO_FORMAT_GRAY8, 176, 144, 0},
       {GST_VIDEO_FORMAT_GRAY8, 64, 48, 0},
       {GST_VIDEO_FORMAT_GRAY8, 352, 288, 0},
       {GST_VIDEO_FORMAT_GRAY8, 176, 144, 0}},
      // Format only: plane 0 in place, the packed mix, back.
      {{GST_VIDEO_FORMAT_GRAY8, 176, 144, 0},
       {GST_VIDEO_FORMAT_I420, 176, 144, 0},
       {GST_VIDEO_FORMAT_BGRx, 176, 144, 0},
       {GST_VIDEO_FORMAT_GRAY8, 176, 144, 0}},
      // Both at once, with strides changing too.
      {{GST_VIDEO_FORMAT_GRAY8, 176, 144, 0},
       {GST_VIDEO_FORMAT_I420, 64, 48, 40},
       {GST_VIDEO_FORMAT_BGRx, 352, 288, 16},
       {GST_VIDEO_FORMAT_NV12, 33, 17, 40},
       {GST_VIDEO_FORMAT_RGB, 176, 144, 40},
       {GST_VIDEO_FORMAT_Y444, 1, 1, 0},
       {GST_VIDEO_FORMAT_GRAY8, 176, 144, 8}},
  };
  for (const std::vector<Stage>& stages : runs) {
    RunStages(stages);
    if (HasFatalFailure()) return;
  }
}

// --- Properties changed from another thread while PLAYING ----------------

// What the streaming thread saw in one buffer.
struct FrameRecord {
  int index = -1;
  bool has_meta = false;
  bool finite = true;
  int visible = 0;
  double mean_error_px = INFINITY;  // first visible object vs the truth
  std::vector<double> thresholds;   // each object's error_threshold
};

struct ProbeLog {
  std::mutex mutex;
  std::vector<FrameRecord> frames;
};

GstPadProbeReturn RecordFrame(GstPad*, GstPadProbeInfo* info, gpointer data) {
  auto* log = static_cast<ProbeLog*>(data);
  GstBuffer* buffer = GST_PAD_PROBE_INFO_BUFFER(info);
  FrameRecord r;
  r.index = static_cast<int>(GST_BUFFER_PTS(buffer) / kFrameDuration);
  if (const GstAamFitMeta* m = gst_buffer_get_aam_fit_meta(buffer)) {
    r.has_meta = true;
    r.visible = Visible(*m);
    for (guint i = 0; i < m->n_objects; i++) {
      const GstAamFitObject& o = m->objects[i];
      r.thresholds.push_back(o.error_threshold);
      r.finite = r.finite && std::isfinite(o.error) &&
                 std::isfinite(o.error_threshold) && std::isfinite(o.scale) &&
                 std::isfinite(o.rotation) && std::isfinite(o.tx) &&
                 std::isfinite(o.ty);
      for (guint k = 0; k < 2 * o.n_points; k++)
        r.finite = r.finite && std::isfinite(o.points[k]);
      for (guint k = 0; k < o.n_params; k++)
        r.finite = r.finite && std::isfinite(o.params[k]);
    }
    if (const GstAamFitObject* o = FirstVisible(*m))
      r.mean_error_px = MeanDistance(
          PointsOf(*o),
          SequenceFrame(r.index % synth::CassetteOptions{}.frames).points);
  }
  std::lock_guard<std::mutex> lock(log->mutex);
  log->frames.push_back(std::move(r));
  return GST_PAD_PROBE_OK;
}

TEST_F(Reliability, PropertiesChangedFromAnotherThreadWhilePlaying) {
  constexpr auto kHammer = std::chrono::seconds(2);
  constexpr int kSettleFrames = 10;  // pushed after the hammer stops
  constexpr int kMinFramesDuringHammer = 10;
  const std::vector<int> iterations = {1, 3, 7, 20};
  const std::vector<double> qualities = {0.5, 1.0, 2.0, 4.0};
  const std::vector<int> objects = {1, 2, 4};
  const std::vector<int> searches = {0, 300, 2000};
  const std::vector<std::string> models = {CassetteModelPath(),
                                           ColourModelPath()};
  // E/m threshold at level 0 of each model: an object's threshold is its
  // model's times one quality value (times the tracker's keep factor for a
  // propagated track), never a mix.
  const std::vector<double> base = {
      Model::Load(models[0]).Summary().levels[0].fit_error_threshold,
      Model::Load(models[1]).Summary().levels[0].fit_error_threshold};
  const std::vector<double> hysteresis = {1.0, TrackerOptions().keep_factor};
  auto is_threshold = [&](double t, double b, double q) {
    for (double k : hysteresis)
      if (std::abs(t - b * q * k) <= 1e-9 * b * q * k) return true;
    return false;
  };

  const std::string launch =
      "appsrc name=src format=time block=true max-bytes=120000 ! "
      "aamtrack name=track ! fakesink sync=false";
  GError* error = nullptr;
  GstElement* pipeline = gst_parse_launch(launch.c_str(), &error);
  ASSERT_EQ(error, nullptr) << error->message;
  GstElement* src = gst_bin_get_by_name(GST_BIN(pipeline), "src");
  GstElement* track = gst_bin_get_by_name(GST_BIN(pipeline), "track");
  g_object_set(track, "model", models[0].c_str(), nullptr);
  GstCaps* caps = gst_caps_from_string(
      CapsFor(GST_VIDEO_FORMAT_I420, synth::kQcifWidth, synth::kQcifHeight)
          .c_str());
  g_object_set(src, "caps", caps, nullptr);
  gst_caps_unref(caps);
  ProbeLog log;
  GstPad* pad = gst_element_get_static_pad(track, "src");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, RecordFrame, &log, nullptr);
  gst_object_unref(pad);
  ASSERT_NE(gst_element_set_state(pipeline, GST_STATE_PLAYING),
            GST_STATE_CHANGE_FAILURE);

  std::atomic<bool> stop{false};
  std::atomic<long> sets{0}, reads{0}, torn{0};
  std::string torn_example;
  std::mutex torn_mutex;
  auto contains = [](const auto& set, const auto& v) {
    return std::find(set.begin(), set.end(), v) != set.end();
  };
  std::thread hammer([&] {
    std::mt19937 rng(7);
    while (!stop) {
      switch (rng() % 7) {
        case 0:
          g_object_set(track, "max-iterations",
                       iterations[rng() % iterations.size()], nullptr);
          break;
        case 1:
          g_object_set(track, "quality", qualities[rng() % qualities.size()],
                       nullptr);
          break;
        case 2:
          g_object_set(track, "robust", static_cast<gboolean>(rng() % 2),
                       nullptr);
          break;
        case 3:
          g_object_set(track, "temporal-filter",
                       static_cast<gboolean>(rng() % 2), nullptr);
          break;
        case 4:
          g_object_set(track, "max-objects", objects[rng() % objects.size()],
                       nullptr);
          break;
        case 5:
          g_object_set(track, "model", models[rng() % 2].c_str(), nullptr);
          break;
        case 6:
          g_object_set(track, "max-search-configurations",
                       searches[rng() % searches.size()], nullptr);
          break;
      }
      sets++;
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  });
  std::thread reader([&] {
    while (!stop) {
      gint it = 0, n = 0, search = -1;
      gdouble q = 0;
      gboolean robust = 2, temporal = 2;
      gchar* model = nullptr;
      g_object_get(track, "max-iterations", &it, "quality", &q, "robust",
                   &robust, "temporal-filter", &temporal, "max-objects", &n,
                   "model", &model, "max-search-configurations", &search,
                   nullptr);
      const bool ok = contains(iterations, it) && contains(qualities, q) &&
                      (robust == TRUE || robust == FALSE) &&
                      (temporal == TRUE || temporal == FALSE) &&
                      contains(objects, n) && contains(searches, search) &&
                      model != nullptr &&
                      contains(models, std::string(model));
      if (!ok) {
        torn++;
        std::lock_guard<std::mutex> lock(torn_mutex);
        torn_example = "max-iterations " + std::to_string(it) + ", quality " +
                       std::to_string(q) + ", max-objects " +
                       std::to_string(n) + ", model " +
                       (model != nullptr ? model : "(null)");
      }
      g_free(model);
      reads++;
      std::this_thread::sleep_for(std::chrono::microseconds(20));
    }
  });

  int pushed = 0;
  auto push = [&] {
    GstBuffer* b =
        MakeFrame(SequenceFrame(pushed % synth::CassetteOptions{}.frames).image,
                  GST_VIDEO_FORMAT_I420);
    EXPECT_EQ(gst_app_src_push_buffer(GST_APP_SRC(src), Timestamped(b, pushed)),
              GST_FLOW_OK)
        << "frame " << pushed;
    pushed++;
  };
  const auto until = std::chrono::steady_clock::now() + kHammer;
  while (std::chrono::steady_clock::now() < until) push();
  stop = true;
  hammer.join();
  reader.join();
  const int hammered = pushed;

  // Settle on known values; every frame pushed from now on sees them.
  g_object_set(track, "model", models[0].c_str(), "max-iterations", 3,
               "quality", 1.0, "robust", FALSE, "temporal-filter", FALSE,
               "max-objects", 1, nullptr);
  for (int i = 0; i < kSettleFrames; i++) push();
  gst_app_src_end_of_stream(GST_APP_SRC(src));

  GstBus* bus = gst_element_get_bus(pipeline);
  GstMessage* end = gst_bus_timed_pop_filtered(
      bus, 60 * GST_SECOND,
      static_cast<GstMessageType>(GST_MESSAGE_EOS | GST_MESSAGE_ERROR));
  ASSERT_NE(end, nullptr) << "no EOS within 60 s: frames stopped flowing";
  if (GST_MESSAGE_TYPE(end) == GST_MESSAGE_ERROR) {
    GError* e = nullptr;
    gchar* debug = nullptr;
    gst_message_parse_error(end, &e, &debug);
    ADD_FAILURE() << e->message << " | " << (debug ? debug : "");
    g_clear_error(&e);
    g_free(debug);
  }
  gst_message_unref(end);
  gst_object_unref(bus);
  gst_element_set_state(pipeline, GST_STATE_NULL);

  std::cout << "hammer: " << sets.load() << " property sets, " << reads.load()
            << " read-backs, " << hammered << " frames while hammering\n";
  EXPECT_EQ(torn.load(), 0) << "read back a value never set: " << torn_example;
  EXPECT_GT(sets.load(), 100);
  EXPECT_GE(hammered, kMinFramesDuringHammer);
  ASSERT_EQ(static_cast<int>(log.frames.size()), pushed) << "frames lost";
  for (size_t i = 0; i < log.frames.size(); i++) {
    const FrameRecord& r = log.frames[i];
    ASSERT_EQ(r.index, static_cast<int>(i)) << "out of order";
    ASSERT_TRUE(r.has_meta) << "frame " << i;
    EXPECT_TRUE(r.finite) << "frame " << i;
    EXPECT_LE(r.visible, 4) << "frame " << i;
    for (double t : r.thresholds) {
      bool one_setting = false;
      for (double b : base)
        for (double q : qualities)
          one_setting = one_setting || is_threshold(t, b, q);
      EXPECT_TRUE(one_setting) << "frame " << i << ": threshold " << t
                               << " is no model's threshold x a quality set";
    }
    if (r.index >= hammered) {
      for (double t : r.thresholds)
        EXPECT_TRUE(is_threshold(t, base[0], 1.0))
            << "frame " << i << " after settling: threshold " << t;
      if (r.index >= hammered + kWarmFrames) {
        EXPECT_EQ(r.visible, 1) << "frame " << i << " after settling";
        EXPECT_LT(r.mean_error_px, kTrackPx) << "frame " << i;
      }
    }
  }
  gst_object_unref(track);
  gst_object_unref(src);
  gst_object_unref(pipeline);
}

// --- A bounded soak ---------------------------------------------------------

// ASan keeps freed memory in quarantine, so RSS says nothing about leaks.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

double ThreadCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2),
                   v.end());
  return v[v.size() / 2];
}

// 3000 frames (the sequence looped 10 times) through one element: memory
// after the first pass and the per-frame time stay flat, every frame is
// tracked. Time is the thread's CPU time and the windows are compared by
// their medians, so other processes on a shared machine do not count.
TEST_F(Reliability, SoakKeepsMemoryAndTimeFlat) {
  constexpr int kFrames = 3000;
  constexpr int kWindow = 1000;
  constexpr int kWarmUp = 300;  // one pass through the sequence
  constexpr double kMaxGrowthMiB = 5.0;
  constexpr double kMaxSlowdown = 1.5;
  const int period = synth::CassetteOptions{}.frames;
  Start(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight);
  std::vector<GstBuffer*> frames;
  for (int i = 0; i < period; i++)
    frames.push_back(MakeFrame(SequenceFrame(i).image, GST_VIDEO_FORMAT_GRAY8));

  std::vector<double> ms(kFrames);
  double rss_warm = 0;
  int untracked = 0;
  for (int i = 0; i < kFrames; i++) {
    // A shallow copy: the element writes only metadata.
    GstBuffer* in = Timestamped(gst_buffer_copy(frames[i % period]), i);
    // The harness runs the element in this thread: its CPU time is the
    // element's, whatever else the machine runs.
    const double t0 = ThreadCpuMs();
    ASSERT_EQ(gst_harness_push(h_, in), GST_FLOW_OK)
        << "frame " << i << ": " << PopError(bus_).value_or("");
    GstBuffer* out = gst_harness_pull(h_);
    ms[i] = ThreadCpuMs() - t0;
    ASSERT_NE(out, nullptr) << "frame " << i;
    const GstAamFitMeta* m = gst_buffer_get_aam_fit_meta(out);
    ASSERT_NE(m, nullptr) << "frame " << i;
    ExpectFiniteMeta(*m, "frame " + std::to_string(i));
    untracked += Visible(*m) != 1;
    gst_buffer_unref(out);
    int messages = 0;
    while (GstMessage* message = gst_bus_pop(bus_)) {
      messages += GST_MESSAGE_TYPE(message) == GST_MESSAGE_ELEMENT;
      gst_message_unref(message);
    }
    ASSERT_EQ(messages, 1) << "frame " << i;
    if (i + 1 == kWarmUp) rss_warm = RssMiB();
  }
  const double rss_end = RssMiB();
  for (GstBuffer* b : frames) gst_buffer_unref(b);

  const std::vector<double> first(ms.begin(), ms.begin() + kWindow);
  const std::vector<double> last(ms.end() - kWindow, ms.end());
  std::printf(
      "soak: %d frames; RSS %.1f MiB after %d, %.1f MiB at the end; per-frame "
      "CPU median %.3f ms (first %d), %.3f ms (last %d)\n",
      kFrames, rss_warm, kWarmUp, rss_end, Median(first), kWindow, Median(last),
      kWindow);
  EXPECT_EQ(untracked, 0) << "frames without exactly one tracked object";
  if (kAddressSanitizer) {
    std::printf("soak: RSS growth not checked under AddressSanitizer\n");
  } else {
    EXPECT_LT(rss_end - rss_warm, kMaxGrowthMiB);
  }
  EXPECT_LE(Median(last), kMaxSlowdown * Median(first));
}

// --- aam-track on truncated and damaged inputs ------------------------------


// Lines numbered 0, 1, ... with increasing timestamps, each object with the
// model's point count.
void ExpectConsecutive(const std::vector<Json>& lines) {
  for (size_t i = 0; i < lines.size(); i++) {
    EXPECT_EQ(lines[i].at("frame").num(), static_cast<double>(i));
    if (i > 0 && !lines[i].at("pts_ns").is_null() &&
        !lines[i - 1].at("pts_ns").is_null()) {
      EXPECT_GT(lines[i].at("pts_ns").num(), lines[i - 1].at("pts_ns").num())
          << "line " << i;
    }
    for (const Json& o : lines[i].at("objects").arr())
      EXPECT_EQ(static_cast<int>(o.at("points").arr().size()), NumPoints());
  }
}

// Runs `launch` to EOS in this process; returns the error text, if any.
std::optional<std::string> RunPipeline(const std::string& launch) {
  GError* error = nullptr;
  GstElement* pipeline = gst_parse_launch(launch.c_str(), &error);
  if (error != nullptr) {
    std::string why = error->message;
    g_clear_error(&error);
    if (pipeline != nullptr) gst_object_unref(pipeline);
    return why;
  }
  gst_element_set_state(pipeline, GST_STATE_PLAYING);
  GstBus* bus = gst_element_get_bus(pipeline);
  GstMessage* m = gst_bus_timed_pop_filtered(
      bus, 120 * GST_SECOND,
      static_cast<GstMessageType>(GST_MESSAGE_EOS | GST_MESSAGE_ERROR));
  std::optional<std::string> result;
  if (m == nullptr) {
    result = "timeout";
  } else if (GST_MESSAGE_TYPE(m) == GST_MESSAGE_ERROR) {
    GError* e = nullptr;
    gst_message_parse_error(m, &e, nullptr);
    result = e->message;
    g_clear_error(&e);
  }
  if (m != nullptr) gst_message_unref(m);
  gst_object_unref(bus);
  gst_element_set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(pipeline);
  return result;
}

void Truncate(const std::string& from, const std::string& to, double keep) {
  const auto size = fs::file_size(from);
  std::ifstream in(from, std::ios::binary);
  std::string bytes(static_cast<size_t>(size * keep), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  std::ofstream(to, std::ios::binary) << bytes;
}

class AamTrackBadInput : public ::testing::Test {
 protected:
  static constexpr int kFrames = 40;
  static constexpr int kDamaged = 15;  // the file damaged in a sequence

  void SetUp() override {
    const char* tool = std::getenv("AAM_TRACK");
    if (tool == nullptr)
      GTEST_SKIP() << "AAM_TRACK is not set (run via meson test)";
    tool_ = tool;
    dir_ = aam::test::TempDir();
    synth::CassetteOptions options;
    options.frames = kFrames;
    synth::WriteCassetteDataset(dir_ + "/synth", options);
  }
  std::string Png(int i) const {
    char name[64];
    std::snprintf(name, sizeof(name), "/synth/sequence/frame_%05d.png", i);
    return dir_ + name;
  }
  Shape Truth(int i) const {
    char name[64];
    std::snprintf(name, sizeof(name), "/synth/sequence/frame_%05d.pts", i);
    return ReadPts(dir_ + name).points;
  }
  // The sequence as H.264 in MP4 with the given mp4mux options.
  std::string Mp4(const std::string& name, const std::string& mux) {
    const std::string path = dir_ + "/" + name;
    const std::optional<std::string> error = RunPipeline(
        "multifilesrc location=\"" + dir_ +
        "/synth/sequence/frame_%05d.png\" caps=image/png,framerate=25/1 ! "
        "pngdec ! videoconvert ! x264enc speed-preset=ultrafast key-int-max=10 "
        "! mp4mux " +
        mux + " ! filesink location=\"" + path + "\"");
    EXPECT_FALSE(error.has_value()) << *error;
    return path;
  }
  int Run(const std::string& input, const std::string& out) {
    return RunCommand(Quote(tool_) + " --model " + Quote(CassetteModelPath()) +
                      " --out " + Quote(out) + " " + Quote(input) + " 2> " +
                      Quote(dir_ + "/stderr.txt"));
  }
  std::string Stderr() const { return ReadText(dir_ + "/stderr.txt"); }

  std::string tool_, dir_;
};

// MP4s whose index survives truncation (moov first, or fragmented) cut in
// half: a clean exit, and exactly the frames a plain decoder gets out of the
// same bytes, each on a valid line.
TEST_F(AamTrackBadInput, TruncatedMp4GivesEveryDecodableFrame) {
  for (const char* mux : {"faststart=true", "fragment-duration=400"}) {
    const std::string full = Mp4("full.mp4", mux);
    ASSERT_EQ(DecodedFrames(full), kFrames) << mux;
    const std::string cut = dir_ + "/cut.mp4";
    Truncate(full, cut, 0.5);
    const int decodable = DecodedFrames(cut);
    ASSERT_GT(decodable, 0) << mux;
    ASSERT_LT(decodable, kFrames) << mux << ": the cut removed no frame";
    const std::string out = dir_ + "/fits.jsonl";
    ASSERT_EQ(Run(cut, out), 0) << mux << ": " << Stderr();
    const std::vector<Json> lines = ReadJsonLines(out);
    EXPECT_EQ(static_cast<int>(lines.size()), decodable) << mux;
    ExpectConsecutive(lines);
  }
}

// Damage inside an MP4 (not at its end): whatever the decoder gets out.
TEST_F(AamTrackBadInput, CorruptBytesInsideAnMp4GiveEveryDecodableFrame) {
  const std::string path = Mp4("damaged.mp4", "faststart=true");
  {
    const auto size = fs::file_size(path);
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 2));
    std::mt19937 rng(3);
    for (int i = 0; i < 20000; i++) f.put(static_cast<char>(rng()));
  }
  const int decodable = DecodedFrames(path);
  ASSERT_GT(decodable, 0);
  const std::string out = dir_ + "/fits.jsonl";
  ASSERT_EQ(Run(path, out), 0) << Stderr();
  const std::vector<Json> lines = ReadJsonLines(out);
  EXPECT_EQ(static_cast<int>(lines.size()), decodable);
  ExpectConsecutive(lines);
}

// A plain MP4 (index at the end) cut in half has nothing playable: a clear
// error and an empty, valid output, not a hang.
TEST_F(AamTrackBadInput, Mp4WithoutItsIndexIsAClearError) {
  const std::string full = Mp4("full.mp4", "");
  const std::string cut = dir_ + "/cut.mp4";
  Truncate(full, cut, 0.5);
  const std::string out = dir_ + "/fits.jsonl";
  EXPECT_EQ(Run(cut, out), 1);
  EXPECT_NE(Stderr().find("error"), std::string::npos) << Stderr();
  EXPECT_TRUE(ReadJsonLines(out).empty());
}

// An image sequence with one damaged file. `damage` rewrites file kDamaged.
void Damage(const std::string& path, const std::string& how) {
  if (how == "empty") {
    std::ofstream(path, std::ios::binary | std::ios::trunc);
  } else if (how == "garbage") {
    std::mt19937 rng(5);
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    for (int i = 0; i < 5000; i++) f.put(static_cast<char>(rng()));
  } else {  // "truncated"
    Truncate(path, path + ".cut", 0.5);
    fs::rename(path + ".cut", path);
  }
}

// An image above the tools' size limit in a sequence is refused from its
// header (not decoded: 8000x8000 is 64 MP): its line says why, the others
// are tracked.
TEST_F(AamTrackBadInput, OversizedImageInASequenceIsRefusedFromItsHeader) {
  const std::string seq = dir_ + "/oversized";
  fs::create_directories(seq);
  constexpr int kFiles = 5, kBig = 2;
  for (int i = 0; i < kFiles; i++) {
    char name[32];
    std::snprintf(name, sizeof(name), "/f_%05d.png", i);
    if (i == kBig) cv::imwrite(seq + name, cv::Mat(8000, 8000, CV_8UC1, cv::Scalar(90)));
    else cv::imwrite(seq + name, cv::imread(Png(i), cv::IMREAD_GRAYSCALE));
  }
  const std::string out = dir_ + "/oversized.jsonl";
  ASSERT_EQ(Run(seq + "/f_%05d.png", out), 0) << Stderr();
  const std::vector<Json> lines = ReadJsonLines(out);
  ASSERT_EQ(static_cast<int>(lines.size()), kFiles);
  ExpectConsecutive(lines);
  for (int i = 0; i < kFiles; i++) {
    const Json& line = lines[static_cast<size_t>(i)];
    if (i == kBig) {
      ASSERT_TRUE(line.has("error"));
      EXPECT_NE(line.at("error").str().find("8000x8000 pixels is above the limit"), std::string::npos)
          << line.at("error").str();
      EXPECT_TRUE(line.at("objects").arr().empty());
    } else {
      EXPECT_FALSE(line.has("error")) << "line " << i;
      EXPECT_EQ(line.at("objects").arr().size(), 1u) << "line " << i;
    }
  }
}

// The contract of aam-track --help for every kind of damage, PNG and JPEG:
// a clean exit and one valid line per file, numbered as the files are, in
// order; every intact file tracked under its own number; a file that cannot
// be decoded keeps its line, with no objects and an "error" naming it.
// (Through multifilesrc ! pngdec a truncated PNG swallowed every later file
// and an undecodable one shifted the later numbers by one.)
TEST_F(AamTrackBadInput, DamagedFileInAnImageSequenceLosesNothing) {
  for (const char* ext : {"png", "jpg"}) {
    for (const char* how : {"truncated", "empty", "garbage"}) {
      const std::string where = std::string(how) + " ." + ext;
      const std::string seq = dir_ + "/" + how + "_" + ext;
      fs::create_directories(seq);
      for (int i = 0; i < kFrames; i++) {
        char name[32];
        std::snprintf(name, sizeof(name), "/f_%05d.%s", i, ext);
        cv::imwrite(seq + name, cv::imread(Png(i), cv::IMREAD_GRAYSCALE));
        if (i == kDamaged) Damage(seq + name, how);
      }
      const std::string pattern = seq + "/f_%05d." + ext;
      const std::string out = dir_ + "/" + how + "_" + ext + ".jsonl";
      ASSERT_EQ(Run(pattern, out), 0) << where << ": " << Stderr();
      const std::vector<Json> lines = ReadJsonLines(out);
      ASSERT_EQ(static_cast<int>(lines.size()), kFrames) << where;
      ExpectConsecutive(lines);
      for (int i = 0; i < kFrames; i++) {
        const Json& line = lines[static_cast<size_t>(i)];
        const std::vector<Json>& objects = line.at("objects").arr();
        if (i == kDamaged) {
          // A truncated JPEG still decodes (grey below the cut); the rest
          // do not, and say so on the line and on stderr.
          if (objects.empty()) {
            ASSERT_TRUE(line.has("error")) << where;
            EXPECT_NE(line.at("error").str().find("f_00015"),
                      std::string::npos)
                << where << ": " << line.at("error").str();
            EXPECT_NE(Stderr().find("frame 15"), std::string::npos)
                << where << ": " << Stderr();
          }
          continue;
        }
        EXPECT_FALSE(line.has("error")) << where << ": line " << i;
        ASSERT_EQ(objects.size(), 1u) << where << ": line " << i;
        // The object moves under a pixel per frame, so a line holding the
        // wrong file's fit shows as a larger error.
        EXPECT_LT(MeanDistance(PointsOf(objects[0]), Truth(i)), kTrackPx)
            << where << ": line " << i;
      }
    }
  }
}

// One sequence of PNG files in every layout OpenCV writes: 8-bit grey,
// 16-bit grey, colour, and one file larger than the rest (the object
// offset in it): every file has its line, and each is tracked or
// re-acquired to the truth.
TEST_F(AamTrackBadInput, MixedImageLayoutsInASequenceAreAllTracked) {
  const std::string seq = dir_ + "/mixed";
  fs::create_directories(seq);
  constexpr int kMixed = 12, kLarger = 9;
  const cv::Point offset(30, 20);
  for (int i = 0; i < kMixed; i++) {
    cv::Mat grey = cv::imread(Png(i), cv::IMREAD_GRAYSCALE), image;
    switch (i % 3) {
      case 0: image = grey; break;
      case 1: grey.convertTo(image, CV_16U, 257.0); break;
      default: cv::cvtColor(grey, image, cv::COLOR_GRAY2BGR); break;
    }
    if (i == kLarger) {
      cv::Mat larger(image.rows + 40, image.cols + 60, image.type(), cv::Scalar::all(0));
      image.copyTo(larger(cv::Rect(offset, image.size())));
      image = larger;
    }
    char name[32];
    std::snprintf(name, sizeof(name), "/f_%05d.png", i);
    ASSERT_TRUE(cv::imwrite(seq + name, image));
  }
  const std::string out = dir_ + "/mixed.jsonl";
  ASSERT_EQ(Run(seq + "/f_%05d.png", out), 0) << Stderr();
  const std::vector<Json> lines = ReadJsonLines(out);
  ASSERT_EQ(static_cast<int>(lines.size()), kMixed);
  ExpectConsecutive(lines);
  for (int i = 0; i < kMixed; i++) {
    const std::vector<Json>& objects = lines[static_cast<size_t>(i)].at("objects").arr();
    ASSERT_EQ(objects.size(), 1u) << "line " << i;
    Shape truth = Truth(i);
    if (i == kLarger) {
      truth.row(0).array() += offset.x;
      truth.row(1).array() += offset.y;
    }
    EXPECT_LT(MeanDistance(PointsOf(objects[0]), truth), kTrackPx) << "line " << i;
  }
}

// A sequence in which no file decodes: a line per file saying so, and a
// clear error (exit 1), as for an MP4 with nothing playable.
TEST_F(AamTrackBadInput, SequenceWithNothingDecodableIsAClearError) {
  const std::string seq = dir_ + "/garbage";
  fs::create_directories(seq);
  for (int i = 0; i < 3; i++) {
    char name[32];
    std::snprintf(name, sizeof(name), "/f_%05d.png", i);
    std::ofstream(seq + name) << "not an image " << i;
  }
  const std::string out = dir_ + "/garbage.jsonl";
  EXPECT_EQ(Run(seq + "/f_%05d.png", out), 1) << Stderr();
  EXPECT_NE(Stderr().find("could be decoded"), std::string::npos) << Stderr();
  const std::vector<Json> lines = ReadJsonLines(out);
  ASSERT_EQ(lines.size(), 3u);
  ExpectConsecutive(lines);
  for (const Json& line : lines) EXPECT_TRUE(line.has("error"));
}

// An image pattern that printf cannot take with one int is refused before
// anything runs (multifilesrc would have passed "%s" to printf).
TEST_F(AamTrackBadInput, UnsafePatternIsAUsageError) {
  for (const char* pattern : {"/f_%s.png", "/f_%d_%d.png", "/f_%n.png",
                              "/f_%.png"}) {
    const std::string out = dir_ + "/pattern.jsonl";
    EXPECT_EQ(Run(dir_ + pattern, out), 1) << pattern;
    EXPECT_NE(Stderr().find("image pattern"), std::string::npos)
        << pattern << ": " << Stderr();
  }
}

}  // namespace
}  // namespace aam::gsttest
