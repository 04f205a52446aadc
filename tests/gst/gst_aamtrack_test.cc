// aamtrack: formats, accuracy on the synthetic sequence, state resets,
// metadata through videoscale, errors.
#include <gst/app/gstappsink.h>
#include <gst/app/gstappsrc.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <opencv2/imgproc.hpp>

#include "aam/model.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "gst_test_util.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

constexpr double kSameFitPx = 0.1;     // formats must agree to this
constexpr double kTruthPx = 1.0;       // mean landmark error on the sequence
constexpr double kFirstFramePx = 2.0;  // a fresh search on one frame
constexpr double kMessagePx = 1e-4;    // message points vs meta points
constexpr int kSequenceFrames = 300;   // the whole default sequence
constexpr GstClockTime kFrameDuration = GST_SECOND / 25;

int NumPoints() { return aam::test::CassetteModel().num_points(); }

GstBuffer* Timestamped(GstBuffer* buffer, int index) {
  GST_BUFFER_PTS(buffer) = index * kFrameDuration;
  GST_BUFFER_DURATION(buffer) = kFrameDuration;
  return buffer;
}

// Owns a buffer pulled from a harness.
struct Pulled {
  GstBuffer* buffer = nullptr;
  ~Pulled() { gst_clear_buffer(&buffer); }
  const GstAamFitMeta* meta() const {
    return buffer ? gst_buffer_get_aam_fit_meta(buffer) : nullptr;
  }
  // The first object that is not lost, or nullptr.
  const GstAamFitObject* object() const {
    const GstAamFitMeta* m = meta();
    if (m == nullptr) return nullptr;
    for (guint i = 0; i < m->n_objects; i++)
      if (m->objects[i].state != GST_AAM_FIT_STATE_LOST) return &m->objects[i];
    return nullptr;
  }
};

class AamTrack : public ::testing::Test {
 protected:
  void TearDown() override {
    if (h_ != nullptr) gst_harness_teardown(h_);
    if (bus_ != nullptr) {
      gst_bus_set_flushing(bus_, TRUE);
      gst_object_unref(bus_);
    }
  }
  void Start(const std::string& caps) {
    h_ = TrackHarness(CassetteModelPath(), caps, &bus_);
    ASSERT_NE(h_, nullptr);
  }
  // Pushes `buffer` and pulls the result into `out`.
  void PushPull(GstBuffer* buffer, Pulled* out) {
    ASSERT_EQ(gst_harness_push(h_, buffer), GST_FLOW_OK)
        << PopError(bus_).value_or("");
    out->buffer = gst_harness_pull(h_);
    ASSERT_NE(out->buffer, nullptr);
    ASSERT_NE(out->meta(), nullptr) << "no GstAamFitMeta on the output";
  }
  void PushSequenceFrame(int index, Pulled* out, guint flags = 0) {
    GstBuffer* b = Timestamped(
        MakeFrame(SequenceFrame(index).image, GST_VIDEO_FORMAT_GRAY8), index);
    GST_BUFFER_FLAG_SET(b, flags);
    PushPull(b, out);
  }
  // Tracks frames 0..2 so the next frame continues a track.
  void Warm() {
    for (int i = 0; i < 3; i++) {
      Pulled p;
      PushSequenceFrame(i, &p);
      ASSERT_NE(p.object(), nullptr) << "nothing found in frame " << i;
      EXPECT_EQ(p.object()->state, i == 0 ? GST_AAM_FIT_STATE_INITIALISED
                                          : GST_AAM_FIT_STATE_TRACKING)
          << "frame " << i;
    }
  }
  void ExpectState(int index, GstAamFitState state, guint flags = 0) {
    Pulled p;
    PushSequenceFrame(index, &p, flags);
    ASSERT_NE(p.object(), nullptr);
    EXPECT_STREQ(gst_aam_fit_state_get_name(p.object()->state),
                 gst_aam_fit_state_get_name(state));
  }
  GstSegment TimeSegment(GstClockTime start) {
    GstSegment segment;
    gst_segment_init(&segment, GST_FORMAT_TIME);
    segment.start = segment.time = start;
    return segment;
  }

  GstHarness* h_ = nullptr;
  GstBus* bus_ = nullptr;
};

// A 1280x720 frame with the object near its bottom-right corner: with the
// default bound the whole-frame search is split over several frames (the
// first ones report nothing, then the object is found); unbounded, the first
// frame finds it.
TEST_F(AamTrack, LargeFramesAreSearchedInBoundedParts) {
  cv::Mat canvas(720, 1280, CV_8UC1, cv::Scalar(90));
  cv::randu(canvas, 60, 120);
  const cv::Mat& object = SequenceFrame(0).image;
  const cv::Point at(1080, 560);
  object.copyTo(canvas(cv::Rect(at, object.size())));
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, canvas.cols, canvas.rows));
  int first_found = -1;
  for (int i = 0; i < 40 && first_found < 0; i++) {
    Pulled p;
    PushPull(Timestamped(MakeFrame(canvas, GST_VIDEO_FORMAT_GRAY8), i), &p);
    if (p.object() != nullptr) first_found = i;
  }
  ASSERT_GT(first_found, 0) << "found in frame 0: the search was not split";
  gst_harness_teardown(h_);
  h_ = nullptr;
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, canvas.cols, canvas.rows));
  g_object_set(h_->element, "max-search-configurations", 0, nullptr);
  Pulled p;
  PushPull(Timestamped(MakeFrame(canvas, GST_VIDEO_FORMAT_GRAY8), 0), &p);
  ASSERT_NE(p.object(), nullptr) << "unbounded search misses the object";
  aam::Shape truth = SequenceFrame(0).points;
  truth.row(0).array() += at.x;
  truth.row(1).array() += at.y;
  EXPECT_LT(MeanDistance(PointsOf(*p.object()), truth), kFirstFramePx);
}

// gst-inspect's "Origin URL" is the build's package_origin option, not a
// placeholder address.
TEST(AamTrackPlugin, OriginIsTheConfiguredOne) {
  GstPlugin* plugin = gst_registry_find_plugin(gst_registry_get(), "aam");
  ASSERT_NE(plugin, nullptr) << "plugin 'aam' not found: is GST_PLUGIN_PATH set?";
  const std::string origin = gst_plugin_get_origin(plugin);
  gst_object_unref(plugin);
  EXPECT_EQ(origin, AAM_EXPECTED_ORIGIN);
  EXPECT_EQ(origin.find("example.invalid"), std::string::npos) << origin;
}

TEST_F(AamTrack, PropertiesHaveTheirDocumentedDefaults) {
  GstElement* e = gst_element_factory_make("aamtrack", nullptr);
  ASSERT_NE(e, nullptr) << "aamtrack not found: is GST_PLUGIN_PATH set?";
  gint max_iterations = 0, max_objects = 0, redetect = -1, init = -1,
       max_search = -1;
  gdouble quality = 0;
  gboolean temporal = TRUE, robust = TRUE, draw = TRUE, post = FALSE,
           qos = TRUE;
  gchar* model = nullptr;
  g_object_get(e, "max-iterations", &max_iterations, "max-objects",
               &max_objects, "redetect-interval", &redetect, "init", &init,
               "quality", &quality, "temporal-filter", &temporal, "robust",
               &robust, "draw", &draw, "post-messages", &post, "qos", &qos,
               "model", &model, "max-search-configurations", &max_search,
               nullptr);
  EXPECT_EQ(max_iterations, 3);  // as the paper
  EXPECT_EQ(max_search, 2000);
  EXPECT_EQ(max_objects, 1);
  EXPECT_EQ(redetect, 0);
  EXPECT_EQ(init, 0);  // auto
  EXPECT_DOUBLE_EQ(quality, 1.0);
  EXPECT_TRUE(temporal);  // as TrackerOptions
  EXPECT_TRUE(robust);  // as TrackerOptions: the occlusion-robust norm
  EXPECT_FALSE(draw);
  EXPECT_TRUE(post);
  EXPECT_FALSE(qos) << "QoS would drop frames the tracker needs";
  EXPECT_EQ(model, nullptr);
  for (const char* name :
       {"model", "max-iterations", "init", "max-objects", "redetect-interval",
        "quality", "temporal-filter", "robust", "draw", "post-messages",
        "max-search-configurations"}) {
    GParamSpec* spec =
        g_object_class_find_property(G_OBJECT_GET_CLASS(e), name);
    ASSERT_NE(spec, nullptr) << name;
    EXPECT_TRUE(spec->flags & GST_PARAM_MUTABLE_PLAYING) << name;
  }
  gst_util_set_object_arg(G_OBJECT(e), "init", "roi");
  g_object_get(e, "init", &init, nullptr);
  EXPECT_EQ(init, 1);
  gst_util_set_object_arg(G_OBJECT(e), "init", "none");
  g_object_get(e, "init", &init, nullptr);
  EXPECT_EQ(init, 2);
  g_free(model);
  gst_object_unref(e);
}

// Runs frame 0 at `width` through a fresh element with `model` in `format`
// (optionally with padded rows, or neutral chroma/alpha: see MakeFrame) and
// returns the first object's points (empty if none).
Shape FitFirstFrame(GstVideoFormat format, int width, int stride_pad,
                    const std::string& model = CassetteModelPath(),
                    bool neutral = false) {
  const cv::Mat image = SequenceFrame(0).image.colRange(0, width);
  GstBus* bus = nullptr;
  GstHarness* h =
      TrackHarness(model, CapsFor(format, width, image.rows), &bus);
  Shape points(2, 0);
  if (h == nullptr) return points;
  GstBuffer* in =
      Timestamped(MakeFrame(image, format, stride_pad, neutral), 0);
  EXPECT_EQ(gst_harness_push(h, in), GST_FLOW_OK)
      << gst_video_format_to_string(format) << ": "
      << PopError(bus).value_or("");
  if (GstBuffer* out = gst_harness_try_pull(h)) {
    const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(out);
    EXPECT_NE(meta, nullptr) << gst_video_format_to_string(format);
    if (meta != nullptr && meta->n_objects > 0)
      points = PointsOf(meta->objects[0]);
    gst_buffer_unref(out);
  }
  gst_harness_teardown(h);
  gst_bus_set_flushing(bus, TRUE);
  gst_object_unref(bus);
  return points;
}

TEST_F(AamTrack, EveryFormatGivesTheSameLandmarks) {
  const Shape reference = FitFirstFrame(GST_VIDEO_FORMAT_GRAY8, 176, 0);
  ASSERT_EQ(reference.cols(), NumPoints()) << "GRAY8 found nothing";
  EXPECT_LT(MeanDistance(reference, SequenceFrame(0).points), kFirstFramePx);
  for (GstVideoFormat format : AllFormats()) {
    const Shape points = FitFirstFrame(format, 176, 0);
    ASSERT_EQ(points.cols(), NumPoints()) << gst_video_format_to_string(format);
    EXPECT_LT((points - reference).cwiseAbs().maxCoeff(), kSameFitPx)
        << gst_video_format_to_string(format);
  }
}

TEST_F(AamTrack, OddWidthsAndPaddedStridesGiveTheSameLandmarks) {
  // GRAY8 at width 175 has a default stride of 176; the others pad more.
  const Shape reference = FitFirstFrame(GST_VIDEO_FORMAT_GRAY8, 175, 0);
  ASSERT_EQ(reference.cols(), NumPoints());
  for (GstVideoFormat format :
       {GST_VIDEO_FORMAT_GRAY8, GST_VIDEO_FORMAT_I420, GST_VIDEO_FORMAT_NV12,
        GST_VIDEO_FORMAT_Y444, GST_VIDEO_FORMAT_RGB, GST_VIDEO_FORMAT_BGRx}) {
    for (int pad : {0, 40}) {
      const Shape points = FitFirstFrame(format, 175, pad);
      ASSERT_EQ(points.cols(), NumPoints())
          << gst_video_format_to_string(format) << " pad " << pad;
      EXPECT_LT((points - reference).cwiseAbs().maxCoeff(), kSameFitPx)
          << gst_video_format_to_string(format) << " pad " << pad;
    }
  }
}

TEST_F(AamTrack, TracksTheSyntheticSequenceWithMetaRoiAndMessages) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  const GQuark aam_roi = g_quark_from_static_string("aam");
  double error_sum = 0;
  for (int i = 0; i < kSequenceFrames; i++) {
    Pulled p;
    PushSequenceFrame(i, &p);
    const GstAamFitObject* o = p.object();
    ASSERT_NE(o, nullptr) << "frame " << i << ": no object";
    ASSERT_EQ(o->n_points, static_cast<guint>(NumPoints()));
    EXPECT_EQ(p.meta()->width, static_cast<guint>(synth::kQcifWidth));
    EXPECT_EQ(o->n_params,
              static_cast<guint>(aam::test::CassetteModel().num_params(0)));
    const Shape points = PointsOf(*o);
    error_sum += MeanDistance(points, SequenceFrame(i).points);

    // The ROI meta: same id, a box around the points, the points again.
    const GstVideoRegionOfInterestMeta* roi =
        gst_buffer_get_video_region_of_interest_meta_id(
            p.buffer, static_cast<gint>(o->id));
    ASSERT_NE(roi, nullptr) << "frame " << i << ": no ROI meta";
    EXPECT_EQ(roi->roi_type, aam_roi);
    EXPECT_LE(roi->x, points.row(0).minCoeff() + 0.5);
    EXPECT_GE(roi->x + roi->w, points.row(0).maxCoeff() + 0.5);
    EXPECT_LE(roi->y, points.row(1).minCoeff() + 0.5);
    EXPECT_GE(roi->y + roi->h, points.row(1).maxCoeff() + 0.5);
    GstStructure* param = gst_video_region_of_interest_meta_get_param(
        const_cast<GstVideoRegionOfInterestMeta*>(roi), "aam/fit");
    ASSERT_NE(param, nullptr);
    EXPECT_LT(MeanDistance(PointsOf(param), points), kMessagePx);
    gdouble error = -1;
    EXPECT_TRUE(gst_structure_get_double(param, "error", &error));
    EXPECT_NEAR(error, o->error, 1e-9);

    // The bus message of this frame.
    std::vector<GstMessage*> messages = PopElementMessages(bus_, "aamtrack");
    ASSERT_EQ(messages.size(), 1u) << "frame " << i;
    const GstStructure* s = gst_message_get_structure(messages[0]);
    guint64 timestamp = 0, running_time = 0, stream_time = 0, duration = 0;
    EXPECT_TRUE(gst_structure_get_uint64(s, "timestamp", &timestamp));
    EXPECT_TRUE(gst_structure_get_uint64(s, "running-time", &running_time));
    EXPECT_TRUE(gst_structure_get_uint64(s, "stream-time", &stream_time));
    EXPECT_TRUE(gst_structure_get_uint64(s, "duration", &duration));
    EXPECT_EQ(timestamp, i * kFrameDuration);
    EXPECT_EQ(running_time, i * kFrameDuration);
    EXPECT_EQ(duration, kFrameDuration);
    const GValue* objects = gst_structure_get_value(s, "objects");
    ASSERT_TRUE(objects != nullptr && GST_VALUE_HOLDS_LIST(objects));
    ASSERT_GE(gst_value_list_get_size(objects), 1u);
    const GstStructure* first =
        gst_value_get_structure(gst_value_list_get_value(objects, 0));
    guint id = 0;
    EXPECT_TRUE(gst_structure_get_uint(first, "id", &id));
    EXPECT_EQ(id, o->id);
    EXPECT_STREQ(gst_structure_get_string(first, "state"),
                 gst_aam_fit_state_get_name(o->state));
    EXPECT_LT(MeanDistance(PointsOf(first), points), kMessagePx);
    for (GstMessage* m : messages) gst_message_unref(m);
  }
  EXPECT_LT(error_sum / kSequenceFrames, kTruthPx);
}

// The visibility flags of structure `fit`'s "point-visible" array.
std::vector<guint> PointVisibleOf(const GstStructure* fit) {
  std::vector<guint> flags;
  const GValue* a = gst_structure_get_value(fit, "point-visible");
  if (a == nullptr || !GST_VALUE_HOLDS_ARRAY(a)) return flags;
  for (guint k = 0; k < gst_value_array_get_size(a); k++) {
    const GValue* v = gst_value_array_get_value(a, k);
    flags.push_back(G_VALUE_HOLDS_UINT(v) ? g_value_get_uint(v) : 99u);
  }
  return flags;
}

// robust=true on the cassette sequence with textured clutter over 30 % of
// the object in frames [70, 130): per object, the meta's visible fraction
// and landmark flags (getters and fields), the bus message's and those of
// an aam::Tracker run on the same frames with the element's options (the
// defaults with ErrorNorm::kRobust and max-search-configurations 2000) are
// the same; frames of the window where the object is tracked flag hidden
// landmarks 0, and no landmark is flagged on a clean frame.
TEST_F(AamTrack, RobustFitsReportVisibilityAsTheTrackerInMetaAndMessage) {
  synth::CassetteOptions so;
  so.frames = 200;
  so.occluder = synth::Occluder::kClutter;
  so.occluded_fraction = 0.3;
  const synth::FrameRange window = synth::DisturbanceWindow(so);
  ASSERT_EQ(window.begin, 70);
  ASSERT_EQ(window.end, 130);
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  g_object_set(h_->element, "robust", TRUE, nullptr);
  TrackerOptions options;
  options.fit.norm = ErrorNorm::kRobust;
  options.init.max_configurations = 2000;
  Tracker tracker(Model::Load(CassetteModelPath()), options);
  const guint n_points = static_cast<guint>(NumPoints());

  int tracked_in_window = 0, flagged_frames = 0, tracked_clean = 0;
  int hidden = 0, hidden_flagged = 0;
  double min_window_fraction = 1, min_clean_fraction = 1;
  for (int i = 0; i < so.frames; i++) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const synth::SyntheticImage f = synth::RenderCassetteFrame(so, i);
    Pulled p;
    PushPull(Timestamped(MakeFrame(f.image, GST_VIDEO_FORMAT_GRAY8), i), &p);
    const std::vector<TrackedObject>& expected = tracker.Process(f.image);
    std::vector<GstMessage*> messages = PopElementMessages(bus_, "aamtrack");
    ASSERT_EQ(messages.size(), 1u);
    const GValue* list = gst_structure_get_value(
        gst_message_get_structure(messages[0]), "objects");
    ASSERT_TRUE(list != nullptr && GST_VALUE_HOLDS_LIST(list));
    const GstAamFitMeta* meta = p.meta();
    ASSERT_EQ(meta->n_objects, expected.size());
    ASSERT_EQ(gst_value_list_get_size(list), expected.size());
    for (guint j = 0; j < meta->n_objects; j++) {
      const GstAamFitObject* o = &meta->objects[j];
      const FitResult& fit = expected[j].fit;
      const GstStructure* m =
          gst_value_get_structure(gst_value_list_get_value(list, j));
      ASSERT_EQ(o->id, static_cast<guint>(expected[j].id));
      ASSERT_EQ(gst_aam_fit_object_get_n_points(o), n_points);
      // The fit is the tracker's.
      EXPECT_LT(MeanDistance(PointsOf(*o), fit.shape_in_image), 1e-4);
      // Visible fraction: getter, field, message, tracker.
      const double fraction = gst_aam_fit_object_get_visible_fraction(o);
      EXPECT_EQ(fraction, o->visible_fraction);
      EXPECT_EQ(fraction, fit.visible_fraction);
      EXPECT_GE(fraction, 0.0);
      EXPECT_LE(fraction, 1.0);
      double message_fraction = -1;
      EXPECT_TRUE(gst_structure_get_double(m, "visible-fraction",
                                           &message_fraction));
      EXPECT_EQ(message_fraction, fraction);
      // Landmark flags: getter, field, message, tracker.
      guint n = 0;
      const guint8* flags = gst_aam_fit_object_get_point_visible(o, &n);
      ASSERT_EQ(n, n_points);
      ASSERT_NE(flags, nullptr);
      EXPECT_EQ(flags, o->point_visible);
      const std::vector<guint> from_meta(flags, flags + n);
      ASSERT_EQ(fit.point_visible.size(), n_points);
      EXPECT_EQ(from_meta, std::vector<guint>(fit.point_visible.begin(),
                                              fit.point_visible.end()));
      EXPECT_EQ(PointVisibleOf(m), from_meta);
    }
    for (GstMessage* msg : messages) gst_message_unref(msg);

    const GstAamFitObject* o = p.object();
    if (o == nullptr) continue;
    int zeros = 0;
    for (guint k = 0; k < n_points; k++) {
      zeros += o->point_visible[k] == 0;
      if (window.contains(i) && f.occluded[k]) {
        hidden++;
        hidden_flagged += o->point_visible[k] == 0;
      }
    }
    if (window.contains(i)) {
      tracked_in_window++;
      flagged_frames += zeros > 0;
      min_window_fraction = std::min(min_window_fraction, o->visible_fraction);
    } else {
      tracked_clean++;
      EXPECT_EQ(zeros, 0) << "landmarks flagged occluded on a clean frame";
      min_clean_fraction = std::min(min_clean_fraction, o->visible_fraction);
    }
  }
  std::cout << "tracked " << tracked_in_window << " of the "
            << window.end - window.begin << " occluded frames, "
            << flagged_frames << " with landmarks flagged; hidden landmarks "
            << "flagged " << hidden_flagged << "/" << hidden
            << "; smallest visible fraction " << min_window_fraction
            << " occluded, " << min_clean_fraction << " clean\n";
  EXPECT_GE(tracked_in_window, (window.end - window.begin) / 2);
  EXPECT_GE(flagged_frames, tracked_in_window * 9 / 10);
  EXPECT_GE(hidden_flagged, hidden * 9 / 10);
  EXPECT_GT(hidden, 0);
  EXPECT_GE(tracked_clean, so.frames - (window.end - window.begin) - 5);
  EXPECT_LT(min_window_fraction, 0.9);
}

TEST_F(AamTrack, NoMessagesWhenPostMessagesIsOff) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  g_object_set(h_->element, "post-messages", FALSE, nullptr);
  Pulled p;
  PushSequenceFrame(0, &p);
  EXPECT_TRUE(PopElementMessages(bus_, "aamtrack").empty());
}

TEST_F(AamTrack, FlushResetsTheTracks) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  // A flushing seek: FLUSH_START, FLUSH_STOP, then the new segment.
  ASSERT_TRUE(gst_harness_push_event(h_, gst_event_new_flush_start()));
  ASSERT_TRUE(gst_harness_push_event(h_, gst_event_new_flush_stop(TRUE)));
  GstSegment segment = TimeSegment(3 * kFrameDuration);
  ASSERT_TRUE(gst_harness_push_event(h_, gst_event_new_segment(&segment)));
  ExpectState(3, GST_AAM_FIT_STATE_INITIALISED);
  ExpectState(4, GST_AAM_FIT_STATE_TRACKING);
}

TEST_F(AamTrack, NewSegmentResetsTheTracks) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  // A non-flushing seek sends only a segment.
  GstSegment segment = TimeSegment(3 * kFrameDuration);
  ASSERT_TRUE(gst_harness_push_event(h_, gst_event_new_segment(&segment)));
  ExpectState(3, GST_AAM_FIT_STATE_INITIALISED);
}

TEST_F(AamTrack, StreamStartResetsTheTracks) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  ASSERT_TRUE(gst_harness_push_event(h_, gst_event_new_stream_start("second")));
  GstCaps* caps = gst_caps_from_string(
      CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight)
          .c_str());
  gst_harness_push_event(h_, gst_event_new_caps(caps));
  gst_caps_unref(caps);
  GstSegment segment = TimeSegment(0);
  gst_harness_push_event(h_, gst_event_new_segment(&segment));
  ExpectState(3, GST_AAM_FIT_STATE_INITIALISED);
}

TEST_F(AamTrack, DiscontReinitialises) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  ExpectState(3, GST_AAM_FIT_STATE_INITIALISED, GST_BUFFER_FLAG_DISCONT);
  ExpectState(4, GST_AAM_FIT_STATE_TRACKING);
}

TEST_F(AamTrack, CapsChangeResetsTheTracks) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  gst_harness_set_src_caps_str(
      h_, CapsFor(GST_VIDEO_FORMAT_I420, synth::kQcifWidth, synth::kQcifHeight)
              .c_str());
  Pulled p;
  PushPull(
      Timestamped(MakeFrame(SequenceFrame(3).image, GST_VIDEO_FORMAT_I420), 3),
      &p);
  ASSERT_NE(p.object(), nullptr);
  EXPECT_EQ(p.object()->state, GST_AAM_FIT_STATE_INITIALISED);
}

TEST_F(AamTrack, DrawWritesIntoTheFrameOnlyWhenOn) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  const cv::Mat& image = SequenceFrame(0).image;
  auto changed_pixels = [&](GstBuffer* out) {
    GstMapInfo map;
    EXPECT_TRUE(gst_buffer_map(out, &map, GST_MAP_READ));
    int changed = 0;
    for (int y = 0; y < image.rows; y++)
      for (int x = 0; x < image.cols; x++)
        changed += map.data[y * 176 + x] != image.at<guint8>(y, x);
    gst_buffer_unmap(out, &map);
    return changed;
  };
  {
    Pulled p;
    PushSequenceFrame(0, &p);
    EXPECT_EQ(changed_pixels(p.buffer), 0);
  }
  g_object_set(h_->element, "draw", TRUE, nullptr);
  Pulled p;
  PushSequenceFrame(1, &p);
  EXPECT_GT(changed_pixels(p.buffer), 0);
}

// draw=true shares aamoverlay's drawing: on I420 the fit is drawn in colour
// (default green: U 54, V 34 under the default BT.601 limited range), not
// only into luma.
TEST_F(AamTrack, DrawIsInColourOnYuv) {
  constexpr int kGreenU = 54, kGreenV = 34;
  constexpr int kTol = 2;
  Start(CapsFor(GST_VIDEO_FORMAT_I420, synth::kQcifWidth, synth::kQcifHeight));
  g_object_set(h_->element, "draw", TRUE, nullptr);
  Pulled p;
  PushPull(Timestamped(MakeFrame(SequenceFrame(0).image, GST_VIDEO_FORMAT_I420,
                                 0, /*neutral=*/true),
                       0),
           &p);
  ASSERT_NE(p.object(), nullptr);
  GstVideoInfo info;
  gst_video_info_set_format(&info, GST_VIDEO_FORMAT_I420, synth::kQcifWidth,
                            synth::kQcifHeight);
  GstVideoFrame frame;
  ASSERT_TRUE(gst_video_frame_map(&frame, &info, p.buffer, GST_MAP_READ));
  int green = 0;
  for (int y = 0; y < GST_VIDEO_FRAME_COMP_HEIGHT(&frame, 1); y++) {
    const guint8* u = GST_VIDEO_FRAME_COMP_DATA(&frame, 1) +
                      y * GST_VIDEO_FRAME_COMP_STRIDE(&frame, 1);
    const guint8* v = GST_VIDEO_FRAME_COMP_DATA(&frame, 2) +
                      y * GST_VIDEO_FRAME_COMP_STRIDE(&frame, 2);
    for (int x = 0; x < GST_VIDEO_FRAME_COMP_WIDTH(&frame, 1); x++)
      green += std::abs(u[x] - kGreenU) <= kTol &&
               std::abs(v[x] - kGreenV) <= kTol;
  }
  gst_video_frame_unmap(&frame);
  EXPECT_GE(green, 20) << "chroma samples holding the drawing's green";
}

TEST_F(AamTrack, InitRoiSearchesOnlyInsideUpstreamBoxes) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  gst_util_set_object_arg(G_OBJECT(h_->element), "init", "roi");
  {
    // No detector box: nothing may be started.
    Pulled p;
    PushSequenceFrame(0, &p);
    EXPECT_EQ(p.object(), nullptr);
  }
  // A detector's "face"-like box around the object: found there.
  const Box truth = BoundingBox(SequenceFrame(1).points);
  GstBuffer* in =
      Timestamped(MakeFrame(SequenceFrame(1).image, GST_VIDEO_FORMAT_GRAY8), 1);
  gst_buffer_add_video_region_of_interest_meta(
      in, "face", static_cast<guint>(truth.x), static_cast<guint>(truth.y),
      static_cast<guint>(truth.width), static_cast<guint>(truth.height));
  Pulled p;
  PushPull(in, &p);
  ASSERT_NE(p.object(), nullptr);
  EXPECT_EQ(p.object()->state, GST_AAM_FIT_STATE_INITIALISED);
  EXPECT_LT(MeanDistance(PointsOf(*p.object()), SequenceFrame(1).points),
            kFirstFramePx);
}

// A model built with a class name: its boxes carry it as roi-type, the
// message as "class"; with init=roi each track's ROI names the upstream box
// that started it (parent_id = that box's id) for as long as it lives, also
// when the detector's boxes have the same roi-type as ours.
TEST_F(AamTrack, RoiTypeIsTheClassNameAndParentIdTheBoxThatStartedTheTrack) {
  BuildOptions options;
  options.name = "cassette";
  const std::string path = aam::test::TempDir() + "/named.aam";
  BuildModel(CassetteTrainingSet(), options).Save(path);
  h_ = TrackHarness(path, CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth,
                                  synth::kQcifHeight),
                    &bus_);
  ASSERT_NE(h_, nullptr);
  gst_util_set_object_arg(G_OBJECT(h_->element), "init", "roi");
  const GQuark cassette = g_quark_from_static_string("cassette");

  auto roi_of = [](GstBuffer* b, guint id) {
    return gst_buffer_get_video_region_of_interest_meta_id(
        b, static_cast<gint>(id));
  };
  guint track = 0;
  for (int i = 0; i < 5; i++) {
    GstBuffer* in = Timestamped(
        MakeFrame(SequenceFrame(i).image, GST_VIDEO_FORMAT_GRAY8), i);
    if (i == 0) {
      // Two detections: a far-away one (id 3) and the object's (id 7), both
      // of our own roi-type.
      GstVideoRegionOfInterestMeta* far =
          gst_buffer_add_video_region_of_interest_meta(in, "cassette", 0, 0,
                                                       20, 20);
      far->id = 3;
      const Box truth = BoundingBox(SequenceFrame(0).points);
      GstVideoRegionOfInterestMeta* box =
          gst_buffer_add_video_region_of_interest_meta(
              in, "cassette", static_cast<guint>(truth.x),
              static_cast<guint>(truth.y), static_cast<guint>(truth.width),
              static_cast<guint>(truth.height));
      box->id = 7;
    }
    Pulled p;
    PushPull(in, &p);
    ASSERT_NE(p.object(), nullptr) << "frame " << i;
    if (i == 0) track = p.object()->id;
    EXPECT_EQ(p.object()->id, track) << "frame " << i;
    EXPECT_LT(MeanDistance(PointsOf(*p.object()), SequenceFrame(i).points),
              kFirstFramePx)
        << "frame " << i;
    // Our ROI: the class as type, the starting box as parent; the input's
    // detections pass through untouched.
    guint ours = 0;
    gpointer state = nullptr;
    while (GstMeta* m = gst_buffer_iterate_meta_filtered(
               p.buffer, &state, GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE)) {
      auto* roi = reinterpret_cast<GstVideoRegionOfInterestMeta*>(m);
      EXPECT_EQ(roi->roi_type, cassette);
      if (gst_video_region_of_interest_meta_get_param(roi, "aam/fit")) ours++;
    }
    EXPECT_EQ(ours, 1u) << "frame " << i;
    const GstVideoRegionOfInterestMeta* roi = roi_of(p.buffer, track);
    ASSERT_NE(roi, nullptr);
    ASSERT_NE(gst_video_region_of_interest_meta_get_param(
                  const_cast<GstVideoRegionOfInterestMeta*>(roi), "aam/fit"),
              nullptr)
        << "frame " << i << ": the id names a detection, not our fit";
    EXPECT_EQ(roi->parent_id, 7) << "frame " << i;

    std::vector<GstMessage*> messages = PopElementMessages(bus_, "aamtrack");
    ASSERT_EQ(messages.size(), 1u);
    const GstStructure* s = gst_message_get_structure(messages[0]);
    EXPECT_STREQ(gst_structure_get_string(s, "class"), "cassette");
    const GValue* objects = gst_structure_get_value(s, "objects");
    ASSERT_NE(objects, nullptr);
    ASSERT_EQ(gst_value_list_get_size(objects), 1u);
    gint parent = 0;
    EXPECT_TRUE(gst_structure_get_int(
        gst_value_get_structure(gst_value_list_get_value(objects, 0)),
        "parent-id", &parent));
    EXPECT_EQ(parent, 7) << "frame " << i;
    for (GstMessage* m : messages) gst_message_unref(m);
  }
}

// model= takes a short name: NAME.aam in $AAM_MODEL_PATH (then the shipped
// models), so model=face works without a path.
TEST_F(AamTrack, ModelPropertyTakesAShortName) {
  const std::string dir = aam::test::TempDir();
  std::filesystem::copy_file(CassetteModelPath(), dir + "/mine.aam");
  g_setenv("AAM_MODEL_PATH", dir.c_str(), TRUE);
  h_ = TrackHarness("mine", CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth,
                                    synth::kQcifHeight),
                    &bus_);
  g_unsetenv("AAM_MODEL_PATH");
  ASSERT_NE(h_, nullptr);
  Pulled p;
  PushSequenceFrame(0, &p);
  ASSERT_NE(p.object(), nullptr);
  EXPECT_LT(MeanDistance(PointsOf(*p.object()), SequenceFrame(0).points),
            kFirstFramePx);
}

// Our own ROIs (they carry "aam/fit") are never priors, whatever their
// type; a buffer run through the element again still starts nothing from
// them, and carries one set of our metas.
TEST_F(AamTrack, OwnRoisAreNotPriors) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Pulled first;
  PushSequenceFrame(0, &first);
  ASSERT_NE(first.object(), nullptr);
  gst_harness_teardown(h_);
  h_ = nullptr;
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  gst_util_set_object_arg(G_OBJECT(h_->element), "init", "roi");
  Pulled again;
  PushPull(gst_buffer_copy(first.buffer), &again);
  EXPECT_EQ(again.object(), nullptr) << "started from its own ROI";
  EXPECT_EQ(again.meta()->n_objects, 0u);
  EXPECT_EQ(gst_buffer_get_n_meta(again.buffer,
                                  GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE),
            0u);
  // The default class of an unnamed model.
  const GstVideoRegionOfInterestMeta* roi =
      gst_buffer_get_video_region_of_interest_meta_id(
          first.buffer, static_cast<gint>(first.object()->id));
  ASSERT_NE(roi, nullptr);
  EXPECT_STREQ(g_quark_to_string(roi->roi_type), kDefaultModelName);
  EXPECT_EQ(roi->parent_id, -1);
}

// GST_DEBUG=aamtrack:6: a line per frame with its objects by state and its
// time; at 5 the objects found and lost.
TEST_F(AamTrack, LogLevelDebugOutputNamesFoundLostAndTime) {
  struct Log {
    std::mutex mutex;
    std::vector<std::pair<GstDebugLevel, std::string>> lines;
  } log;
  auto capture = [](GstDebugCategory* category, GstDebugLevel level,
                    const gchar*, const gchar*, gint, GObject*,
                    GstDebugMessage* message, gpointer data) {
    if (std::string(gst_debug_category_get_name(category)) != "aamtrack")
      return;
    auto* l = static_cast<Log*>(data);
    std::lock_guard<std::mutex> lock(l->mutex);
    l->lines.emplace_back(level, gst_debug_message_get(message));
  };
  // Called as functions: the header's macros of the same names do not
  // compile as C++ (they compare a function pointer with void*).
  const GstLogFunction function = +capture;
  (gst_debug_add_log_function)(function, &log, nullptr);
  const GstDebugLevel before = gst_debug_get_default_threshold();
  gst_debug_set_threshold_for_name("aamtrack", GST_LEVEL_LOG);
  const bool active = gst_debug_is_active();
  gst_debug_set_active(TRUE);
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  for (int i = 0; i < 3; i++) {
    Pulled p;
    PushSequenceFrame(i, &p);
  }
  // An empty frame: the track is lost.
  Pulled empty;
  PushPull(Timestamped(MakeFrame(cv::Mat(synth::kQcifHeight, synth::kQcifWidth,
                                         CV_8UC1, cv::Scalar(128)),
                                 GST_VIDEO_FORMAT_GRAY8),
                       3),
           &empty);
  (gst_debug_remove_log_function)(function);
  gst_debug_unset_threshold_for_name("aamtrack");
  gst_debug_set_default_threshold(before);
  gst_debug_set_active(active);

  int frames = 0, found = 0, lost = 0;
  for (const auto& [level, text] : log.lines) {
    if (level == GST_LEVEL_LOG && text.find("frame ") == 0 &&
        text.find(" ms") != std::string::npos)
      frames++;
    if (level == GST_LEVEL_DEBUG && text.find("found") != std::string::npos)
      found++;
    if (level == GST_LEVEL_DEBUG && text.find("lost") != std::string::npos)
      lost++;
  }
  EXPECT_EQ(frames, 4);
  EXPECT_EQ(found, 1);
  EXPECT_EQ(lost, 1);
}

TEST_F(AamTrack, InitNoneStartsFromTheFrameCentre) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  gst_util_set_object_arg(G_OBJECT(h_->element), "init", "none");
  // Frame 0 of the sequence has the object near the centre.
  Pulled p;
  PushSequenceFrame(0, &p);
  ASSERT_NE(p.object(), nullptr);
  EXPECT_LT(MeanDistance(PointsOf(*p.object()), SequenceFrame(0).points),
            kFirstFramePx);
}

// A colour model (model.channels() == 3) is fed BGR: directly for BGR, by
// byte permutation for packed RGB, through GstVideoConverter for YUV, and
// from replicated luma for GRAY8. Grey content gives the same fit in all
// (YUV only up to its limited range, a gain the normalised texture ignores).
TEST_F(AamTrack, ColourModelReadsEveryFormatFamily) {
  constexpr double kColourPx = 0.5;
  const TrainingSet training = ColourCassetteTrainingSet();
  BuildOptions options;
  options.colour = true;
  const Model model = BuildModel(training, options);
  ASSERT_EQ(model.channels(), 3);
  const std::string path = aam::test::TempDir() + "/colour.aam";
  model.Save(path);

  auto fit = [&](GstVideoFormat format) {
    return FitFirstFrame(format, synth::kQcifWidth, 0, path, true);
  };
  const Shape reference = fit(GST_VIDEO_FORMAT_BGR);
  ASSERT_EQ(reference.cols(), NumPoints());
  EXPECT_LT(MeanDistance(reference, SequenceFrame(0).points), kFirstFramePx);
  for (GstVideoFormat format :
       {GST_VIDEO_FORMAT_RGB, GST_VIDEO_FORMAT_xRGB, GST_VIDEO_FORMAT_BGRA,
        GST_VIDEO_FORMAT_I420, GST_VIDEO_FORMAT_NV21, GST_VIDEO_FORMAT_Y444,
        GST_VIDEO_FORMAT_GRAY8}) {
    const Shape points = fit(format);
    ASSERT_EQ(points.cols(), NumPoints()) << gst_video_format_to_string(format);
    EXPECT_LT((points - reference).cwiseAbs().maxCoeff(), kColourPx)
        << gst_video_format_to_string(format);
  }
}

// appsrc ! aamtrack ! videoscale ! 352x288 ! appsink: the meta's points are
// the tracker's, rescaled about pixel centres (x' = 2 (x + 0.5) - 0.5).
TEST_F(AamTrack, VideoscaleAfterAamtrackScalesThePoints) {
  const std::string launch =
      "appsrc name=src format=time ! aamtrack name=track model=\"" +
      CassetteModelPath() +
      "\" ! videoscale ! video/x-raw,width=352,height=288 ! appsink name=sink";
  GError* error = nullptr;
  GstElement* pipeline = gst_parse_launch(launch.c_str(), &error);
  ASSERT_EQ(error, nullptr) << error->message;
  GstElement* src = gst_bin_get_by_name(GST_BIN(pipeline), "src");
  GstElement* sink = gst_bin_get_by_name(GST_BIN(pipeline), "sink");
  GstElement* track = gst_bin_get_by_name(GST_BIN(pipeline), "track");
  GstCaps* caps = gst_caps_from_string(
      CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight)
          .c_str());
  g_object_set(src, "caps", caps, nullptr);
  gst_caps_unref(caps);

  // What aamtrack produced, before videoscale.
  std::vector<Shape> before;
  GstPad* pad = gst_element_get_static_pad(track, "src");
  gst_pad_add_probe(
      pad, GST_PAD_PROBE_TYPE_BUFFER,
      [](GstPad*, GstPadProbeInfo* info, gpointer data) {
        auto* out = static_cast<std::vector<Shape>*>(data);
        const GstAamFitMeta* m =
            gst_buffer_get_aam_fit_meta(GST_PAD_PROBE_INFO_BUFFER(info));
        out->push_back(m && m->n_objects ? PointsOf(m->objects[0]) : Shape());
        return GST_PAD_PROBE_OK;
      },
      &before, nullptr);
  gst_object_unref(pad);

  ASSERT_NE(gst_element_set_state(pipeline, GST_STATE_PLAYING),
            GST_STATE_CHANGE_FAILURE);
  constexpr int kFrames = 3;
  for (int i = 0; i < kFrames; i++)
    gst_app_src_push_buffer(
        GST_APP_SRC(src),
        Timestamped(MakeFrame(SequenceFrame(i).image, GST_VIDEO_FORMAT_GRAY8),
                    i));
  gst_app_src_end_of_stream(GST_APP_SRC(src));
  for (int i = 0; i < kFrames; i++) {
    GstSample* sample =
        gst_app_sink_try_pull_sample(GST_APP_SINK(sink), 30 * GST_SECOND);
    ASSERT_NE(sample, nullptr) << "frame " << i;
    const GstAamFitMeta* m =
        gst_buffer_get_aam_fit_meta(gst_sample_get_buffer(sample));
    ASSERT_NE(m, nullptr) << "videoscale dropped the meta";
    EXPECT_EQ(m->width, 352u);
    EXPECT_EQ(m->height, 288u);
    ASSERT_EQ(m->n_objects, 1u);
    ASSERT_LT(static_cast<size_t>(i), before.size());
    ASSERT_EQ(before[i].cols(), NumPoints());
    const Shape expected = (2.0 * (before[i].array() + 0.5) - 0.5).matrix();
    EXPECT_LT((PointsOf(m->objects[0]) - expected).cwiseAbs().maxCoeff(), 1e-3);
    gst_sample_unref(sample);
  }
  gst_element_set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(track);
  gst_object_unref(src);
  gst_object_unref(sink);
  gst_object_unref(pipeline);
}

// READY -> PAUSED with `model` (or none): must fail with an element error
// whose text contains `expect`.
void ExpectStartFails(const char* model, const std::string& expect) {
  GstElement* e = gst_element_factory_make("aamtrack", nullptr);
  ASSERT_NE(e, nullptr);
  if (model != nullptr) g_object_set(e, "model", model, nullptr);
  GstBus* bus = AttachBus(e);
  EXPECT_EQ(gst_element_set_state(e, GST_STATE_PAUSED),
            GST_STATE_CHANGE_FAILURE);
  const std::optional<std::string> error = PopError(bus);
  ASSERT_TRUE(error.has_value()) << "no element error";
  EXPECT_NE(error->find(expect), std::string::npos) << *error;
  gst_element_set_state(e, GST_STATE_NULL);
  gst_bus_set_flushing(bus, TRUE);
  gst_object_unref(bus);
  gst_object_unref(e);
}

TEST_F(AamTrack, MissingModelFailsTheStateChangeNamingTheFile) {
  const std::string path = aam::test::TempDir() + "/no_such_model.aam";
  ExpectStartFails(path.c_str(), path);
}

TEST_F(AamTrack, CorruptModelFailsTheStateChangeNamingTheFile) {
  const std::string path = aam::test::TempDir() + "/corrupt.aam";
  std::ofstream(path) << "this is not a model\n";
  ExpectStartFails(path.c_str(), path);
}

TEST_F(AamTrack, TruncatedModelFailsTheStateChange) {
  const std::string path = aam::test::TempDir() + "/truncated.aam";
  std::ifstream in(CassetteModelPath(), std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)),
                    std::istreambuf_iterator<char>());
  std::ofstream(path, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  ExpectStartFails(path.c_str(), path);
}

TEST_F(AamTrack, NoModelSetFailsTheStateChange) {
  ExpectStartFails(nullptr, "model");
}

TEST_F(AamTrack, ReplacingTheModelWhilePlayingReloadsIt) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  const std::string copy = aam::test::TempDir() + "/copy.aam";
  aam::test::CassetteModel().Save(copy);
  g_object_set(h_->element, "model", copy.c_str(), nullptr);
  ExpectState(3, GST_AAM_FIT_STATE_INITIALISED);  // a new model, new tracks
  ExpectState(4, GST_AAM_FIT_STATE_TRACKING);
}

// The warnings and errors currently on `bus`, each as "message | debug"
// (one pass: gst_bus_pop_filtered would drop the other kind).
struct BusReport {
  std::vector<std::string> warnings, errors;
};
BusReport PopWarningsAndErrors(GstBus* bus) {
  BusReport report;
  while (GstMessage* m = gst_bus_pop(bus)) {
    GError* error = nullptr;
    gchar* debug = nullptr;
    if (GST_MESSAGE_TYPE(m) == GST_MESSAGE_WARNING)
      gst_message_parse_warning(m, &error, &debug);
    else if (GST_MESSAGE_TYPE(m) == GST_MESSAGE_ERROR)
      gst_message_parse_error(m, &error, &debug);
    if (error != nullptr)
      (GST_MESSAGE_TYPE(m) == GST_MESSAGE_WARNING ? report.warnings
                                                  : report.errors)
          .push_back(std::string(error->message) + " | " +
                     (debug != nullptr ? debug : ""));
    g_clear_error(&error);
    g_free(debug);
    gst_message_unref(m);
  }
  return report;
}

// A swap to a model that cannot be loaded (missing, corrupt, a directory)
// must not end a running stream: flow stays OK, the old model keeps the same
// track going, and one warning names the file. A later valid swap applies.
TEST_F(AamTrack, BadModelWhilePlayingIsAWarningAndTrackingGoesOn) {
  Start(CapsFor(GST_VIDEO_FORMAT_GRAY8, synth::kQcifWidth, synth::kQcifHeight));
  Warm();
  const std::string dir = aam::test::TempDir();
  const std::string corrupt = dir + "/corrupt.aam";
  std::ofstream(corrupt) << "garbage";
  int frame = 3;
  for (const std::string& path :
       {dir + "/no_such_model.aam", corrupt, dir}) {
    SCOPED_TRACE(path);
    g_object_set(h_->element, "model", path.c_str(), nullptr);
    for (int i = 0; i < 3; i++) {
      Pulled p;
      PushSequenceFrame(frame, &p);  // asserts GST_FLOW_OK
      ASSERT_NE(p.object(), nullptr) << "frame " << frame;
      EXPECT_STREQ(gst_aam_fit_state_get_name(p.object()->state), "tracking")
          << "frame " << frame;
      EXPECT_EQ(p.object()->n_points, static_cast<guint>(NumPoints()));
      frame++;
    }
    const BusReport report = PopWarningsAndErrors(bus_);
    EXPECT_TRUE(report.errors.empty()) << report.errors[0];
    ASSERT_EQ(report.warnings.size(), 1u) << "one warning per bad swap";
    EXPECT_NE(report.warnings[0].find(path), std::string::npos)
        << report.warnings[0];
  }
  const std::string copy = dir + "/copy.aam";
  aam::test::CassetteModel().Save(copy);
  g_object_set(h_->element, "model", copy.c_str(), nullptr);
  ExpectState(frame++, GST_AAM_FIT_STATE_INITIALISED);  // a new model
  ExpectState(frame++, GST_AAM_FIT_STATE_TRACKING);
  EXPECT_TRUE(PopWarningsAndErrors(bus_).warnings.empty());
}

}  // namespace
}  // namespace aam::gsttest
