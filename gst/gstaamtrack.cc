/* aamtrack: Active Appearance Model tracking as a GStreamer video filter.
 *
 * SPDX-License-Identifier: LGPL-2.1-or-later
 */
// clang-format off
/**
 * SECTION:element-aamtrack
 *
 * Fits an Active Appearance Model (Cootes, Edwards & Taylor; tracking as in
 * Stegmann's section 4) to every frame and carries the fits from frame to
 * frame with one aam::Tracker per stream. The frame is not modified unless
 * draw=true; the results leave as metadata and bus messages:
 *
 * - one GstAamFitMeta per buffer (<gstaammeta.h>, pkg-config gstaammeta-1.0)
 *   holding every object of the frame (possibly none): id, state, landmarks
 *   in frame pixels, pose, combined parameters, error, iterations; scalers
 *   such as videoscale rescale it;
 * - one GstVideoRegionOfInterestMeta per visible object (roi-type "aam",
 *   id = track id, the fit's bounding box) with an "aam/fit" parameter
 *   structure (id, state, error, converged, iterations, frame-width,
 *   frame-height, points = flat x0, y0, x1, y1, ... array of doubles) for
 *   consumers that do not know our header. The points of that structure
 *   are in the pixels of a frame-width x frame-height frame and are not
 *   rescaled by scalers (the box is);
 * - an element message "aamtrack" per frame (post-messages=true) laid out as
 *   facedetect's: timestamp, stream-time, running-time, duration and a list
 *   "objects" of "aam/fit" structures.
 *
 * Input: GRAY8 and planar/semi-planar YUV are read in place through the luma
 * plane (any stride); packed RGB is converted to luma (or BGR for a colour
 * model) into a buffer allocated once per stream.
 *
 * Tracks restart on FLUSH_STOP, STREAM_START, SEGMENT (seeks), caps changes,
 * DISCONT buffers and stop. QoS is disabled: frames dropped for lateness
 * would break frame-to-frame tracking.
 *
 * ## Example launch lines
 * |[
 * gst-launch-1.0 v4l2src ! videoconvert ! aamtrack model=face.aam ! aamoverlay ! videoconvert ! autovideosink
 * gst-launch-1.0 filesrc location=in.mp4 ! decodebin ! aamtrack model=face.aam ! fakesink
 * ]|
 */
// clang-format on
#include "gstaamtrack.h"

#include <gst/video/video.h>
#include <gstaammeta.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "aam/error.h"
#include "aam/model.h"
#include "aam/shape.h"
#include "aam/tracker.h"
#include "gstaamdraw.h"

GST_DEBUG_CATEGORY_STATIC(gst_aam_track_debug);
#define GST_CAT_DEFAULT gst_aam_track_debug

namespace {

// Property defaults. max-iterations = 3 is what the paper's tracking
// experiment uses per frame once a track exists.
constexpr int kDefaultMaxIterations = 3;
constexpr GstAamTrackInit kDefaultInit = GST_AAM_TRACK_INIT_AUTO;
constexpr int kDefaultMaxObjects = 1;
constexpr int kDefaultRedetectInterval = 0;
constexpr double kDefaultQuality = 1.0;
constexpr gboolean kDefaultTemporalFilter = FALSE;
constexpr gboolean kDefaultRobust = FALSE;
constexpr gboolean kDefaultDraw = FALSE;
constexpr gboolean kDefaultPostMessages = TRUE;
// Whole-frame searches examine at most this many configurations per frame
// (25-45 ms on one core, by model), the rest in the following frames: a 1080p
// frame without the object costs a bounded time, not seconds.
constexpr int kDefaultMaxSearchConfigurations = 2000;

constexpr int kMaxIterationsLimit = 1000;
constexpr int kMaxObjectsLimit = 64;
constexpr double kMinQuality = 0.01, kMaxQuality = 100.0;

constexpr char kRoiType[] = "aam";
constexpr char kFitStructure[] = "aam/fit";
constexpr char kMessageName[] = "aamtrack";

// BT.601 luma: the weights GStreamer uses for GRAY8, so RGB input and its
// videoconvert'ed GRAY8 give the tracker the same image.
constexpr float kLumaR = 0.299f, kLumaG = 0.587f, kLumaB = 0.114f;

enum {
  PROP_0,
  PROP_MODEL,
  PROP_MAX_ITERATIONS,
  PROP_INIT,
  PROP_MAX_OBJECTS,
  PROP_REDETECT_INTERVAL,
  PROP_QUALITY,
  PROP_TEMPORAL_FILTER,
  PROP_ROBUST,
  PROP_DRAW,
  PROP_POST_MESSAGES,
  PROP_MAX_SEARCH_CONFIGURATIONS,
};

// The properties that shape aam::TrackerOptions.
struct TrackSettings {
  int max_iterations = kDefaultMaxIterations;
  int max_objects = kDefaultMaxObjects;
  int redetect_interval = kDefaultRedetectInterval;
  double quality = kDefaultQuality;
  bool temporal_filter = kDefaultTemporalFilter;
  bool robust = kDefaultRobust;
  int max_search_configurations = kDefaultMaxSearchConfigurations;
  bool operator==(const TrackSettings&) const = default;
};

// What a frame needs from the properties: copied under the object lock once
// per frame, so a property changed while PLAYING applies from a frame
// boundary on and never mid-frame.
struct FrameSettings {
  TrackSettings track;
  GstAamTrackInit init = kDefaultInit;
  bool draw = kDefaultDraw;
  bool post_messages = kDefaultPostMessages;
  guint64 model_generation = 0;
};

// How a frame reaches the tracker (decided per caps and model channels).
enum class Input {
  kPlane0,     // grey/YUV luma, or BGR for a colour model: plane 0 as is
  kPackedMix,  // packed RGB family: per-pixel weighted bytes (cv::transform)
  kConverter,  // YUV for a colour model: GstVideoConverter to BGR
};

// RAII for gst_video_frame_map(): unmapped on every exit path.
class MappedFrame {
 public:
  MappedFrame() = default;
  MappedFrame(const MappedFrame&) = delete;
  MappedFrame& operator=(const MappedFrame&) = delete;
  ~MappedFrame() {
    if (mapped_) gst_video_frame_unmap(&frame_);
  }
  bool Map(const GstVideoInfo* info, GstBuffer* buffer, int flags) {
    mapped_ = gst_video_frame_map(&frame_, const_cast<GstVideoInfo*>(info),
                                  buffer, static_cast<GstMapFlags>(flags));
    return mapped_;
  }
  GstVideoFrame* get() { return &frame_; }

 private:
  GstVideoFrame frame_{};
  bool mapped_ = false;
};

aam::TrackerOptions MakeOptions(const TrackSettings& t) {
  aam::TrackerOptions options;
  options.fit.max_iterations = t.max_iterations;
  options.fit.quality_factor = t.quality;
  options.fit.norm = t.robust ? aam::ErrorNorm::kHuber : aam::ErrorNorm::kL2;
  options.max_objects = t.max_objects;
  options.init.max_objects = t.max_objects;
  options.redetect_interval = t.redetect_interval;
  options.temporal_filter = t.temporal_filter;
  options.init.max_configurations = t.max_search_configurations;
  options.Validate();
  return options;
}

GstAamFitState ToFitState(aam::TrackState s) {
  switch (s) {
    case aam::TrackState::kInitialised:
      return GST_AAM_FIT_STATE_INITIALISED;
    case aam::TrackState::kTracking:
      return GST_AAM_FIT_STATE_TRACKING;
    case aam::TrackState::kLost:
      break;
  }
  return GST_AAM_FIT_STATE_LOST;
}

}  // namespace

// Everything the streaming thread owns between start() and stop().
struct AamStream {
  std::optional<aam::Model> model;
  guint64 model_generation = 0;
  GBytes* triangles = nullptr;  // shared by every meta of the stream
  aam::Box start_box;           // mean shape at training size, at the origin
  std::optional<aam::Tracker> tracker;
  TrackSettings applied;
  // Set from events (FLUSH_STOP arrives on the seeking thread, serialised
  // with buffers by the pad's stream lock); consumed by the next frame.
  std::atomic<bool> reset_pending{true};

  // Input plan for the negotiated caps.
  GstVideoInfo info;
  bool replan = true;
  int planned_channels = 0;
  Input input = Input::kPlane0;
  cv::Mat mix;        // CV_32F, channels x bytes-per-pixel
  cv::Mat converted;  // the converted frame, allocated once per stream
  GstVideoConverter* converter = nullptr;
  GstVideoInfo converted_info;
  GstBuffer* converted_buffer = nullptr;

  // Per-frame scratch, kept to avoid reallocations.
  std::vector<float> points;
  std::vector<aam::Box> priors;

  void ClearInput() {
    if (converter != nullptr) gst_video_converter_free(converter);
    converter = nullptr;
    gst_clear_buffer(&converted_buffer);
    converted.release();
    mix.release();
    replan = true;
  }
  void Clear() {
    ClearInput();
    tracker.reset();
    model.reset();
    if (triangles != nullptr) g_bytes_unref(triangles);
    triangles = nullptr;
    reset_pending = true;
  }
};

struct _GstAamTrack {
  GstVideoFilter parent;

  // Guarded by GST_OBJECT_LOCK.
  std::string* model_path;
  FrameSettings* settings;

  // Streaming thread only (and start/stop, when streaming is off).
  AamStream* stream;
};

#define gst_aam_track_parent_class parent_class
G_DEFINE_TYPE(GstAamTrack, gst_aam_track, GST_TYPE_VIDEO_FILTER);
GST_ELEMENT_REGISTER_DEFINE(aamtrack, "aamtrack", GST_RANK_NONE,
                            GST_TYPE_AAM_TRACK);

#define AAM_TRACK_FORMATS                                               \
  "{ GRAY8, I420, YV12, NV12, NV21, Y42B, Y444, RGB, BGR, RGBx, BGRx, " \
  "xRGB, xBGR, RGBA, BGRA, ARGB, ABGR }"

static GstStaticPadTemplate sink_template = GST_STATIC_PAD_TEMPLATE(
    "sink", GST_PAD_SINK, GST_PAD_ALWAYS,
    GST_STATIC_CAPS(GST_VIDEO_CAPS_MAKE(AAM_TRACK_FORMATS)));
static GstStaticPadTemplate src_template = GST_STATIC_PAD_TEMPLATE(
    "src", GST_PAD_SRC, GST_PAD_ALWAYS,
    GST_STATIC_CAPS(GST_VIDEO_CAPS_MAKE(AAM_TRACK_FORMATS)));

GType gst_aam_track_init_get_type(void) {
  static GType type = 0;
  static const GEnumValue values[] = {
      {GST_AAM_TRACK_INIT_AUTO,
       "Search the whole frame at several scales (Algorithm 1)", "auto"},
      {GST_AAM_TRACK_INIT_ROI,
       "Search only inside upstream region-of-interest boxes", "roi"},
      {GST_AAM_TRACK_INIT_NONE,
       "No frame search: start from the mean shape at the frame centre",
       "none"},
      {0, nullptr, nullptr},
  };
  if (g_once_init_enter(&type)) {
    GType t = g_enum_register_static("GstAamTrackInit", values);
    g_once_init_leave(&type, t);
  }
  return type;
}

/* ------------------------------------------------------------------------ */
/* Model and input plan                                                      */

// Loads `path` into the stream with a fresh tracker. Throws aam::Error; the
// stream is unchanged when it does.
static void load_model(AamStream& s, const std::string& path,
                       guint64 generation, const TrackSettings& track) {
  aam::Model model = aam::Model::Load(path);
  aam::TrackerOptions options = MakeOptions(track);

  std::vector<guint32> indices;
  indices.reserve(3 * model.triangles().size());
  for (const std::array<int, 3>& t : model.triangles())
    for (int v : t) indices.push_back(static_cast<guint32>(v));
  GBytes* triangles =
      g_bytes_new(indices.data(), indices.size() * sizeof(guint32));

  // The init=none start: the mean shape at the training object size.
  const aam::Shape mean =
      model.ShapeInstance(0, Eigen::VectorXd::Zero(model.num_params(0)));
  const aam::Shape sized = mean * model.Summary().mean_size;
  const aam::Box box = aam::BoundingBox(sized);

  s.tracker.emplace(model, options);
  s.model.emplace(std::move(model));
  if (s.triangles != nullptr) g_bytes_unref(s.triangles);
  s.triangles = triangles;
  s.start_box = {-box.width / 2, -box.height / 2, box.width, box.height};
  s.model_generation = generation;
  s.applied = track;
  s.reset_pending = true;
  s.replan = true;
}

// One message for the three ways a model can fail to load.
static void post_model_error(GstAamTrack* self, const std::string& path,
                             const char* why) {
  if (path.empty()) {
    GST_ELEMENT_ERROR(
        self, RESOURCE, NOT_FOUND, ("No AAM model file set."),
        ("Set the 'model' property to a file written by aam-build."));
  } else if (!g_file_test(path.c_str(), G_FILE_TEST_EXISTS)) {
    GST_ELEMENT_ERROR(self, RESOURCE, NOT_FOUND,
                      ("AAM model file \"%s\" not found.", path.c_str()),
                      ("%s", why != nullptr ? why : "no such file"));
  } else {
    GST_ELEMENT_ERROR(self, RESOURCE, OPEN_READ,
                      ("Could not read AAM model file \"%s\".", path.c_str()),
                      ("%s", why != nullptr ? why : "unknown error"));
  }
}

// Decides how frames of `s.info` reach a model with `channels` channels and
// allocates the conversion buffers once.
static void plan_input(AamStream& s, int channels) {
  const GstVideoInfo& info = s.info;
  const GstVideoFormatInfo* finfo = info.finfo;
  const int width = GST_VIDEO_INFO_WIDTH(&info);
  const int height = GST_VIDEO_INFO_HEIGHT(&info);

  s.ClearInput();
  if (!GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    // Grey model: the luma plane is the image. A grey frame has no colour to
    // give a colour model either; the pyramid replicates it.
    if (channels == 1 || GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo)) {
      s.input = Input::kPlane0;
    } else {
      s.input = Input::kConverter;
      // The converter only changes the format: rate, aspect and interlacing
      // must match the input's.
      gst_video_info_set_interlaced_format(
          &s.converted_info, GST_VIDEO_FORMAT_BGR,
          GST_VIDEO_INFO_INTERLACE_MODE(&info), width, height);
      GST_VIDEO_INFO_FPS_N(&s.converted_info) = GST_VIDEO_INFO_FPS_N(&info);
      GST_VIDEO_INFO_FPS_D(&s.converted_info) = GST_VIDEO_INFO_FPS_D(&info);
      GST_VIDEO_INFO_PAR_N(&s.converted_info) = GST_VIDEO_INFO_PAR_N(&info);
      GST_VIDEO_INFO_PAR_D(&s.converted_info) = GST_VIDEO_INFO_PAR_D(&info);
      s.converter = gst_video_converter_new(const_cast<GstVideoInfo*>(&info),
                                            &s.converted_info, nullptr);
      if (s.converter == nullptr)
        throw aam::Error(std::string("cannot convert ") +
                         GST_VIDEO_INFO_NAME(&info) + " to BGR");
      s.converted_buffer = gst_buffer_new_allocate(
          nullptr, GST_VIDEO_INFO_SIZE(&s.converted_info), nullptr);
    }
  } else if (channels == 3 &&
             GST_VIDEO_INFO_FORMAT(&info) == GST_VIDEO_FORMAT_BGR) {
    s.input = Input::kPlane0;
  } else {
    // Luma (grey model) or a byte permutation to BGR (colour model) of each
    // 3- or 4-byte pixel: one cv::transform into a buffer of this stream.
    const int pstride = GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0);
    const int r = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_R);
    const int g = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_G);
    const int b = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_B);
    s.input = Input::kPackedMix;
    s.mix = cv::Mat::zeros(channels, pstride, CV_32F);
    if (channels == 1) {
      s.mix.at<float>(0, r) = kLumaR;
      s.mix.at<float>(0, g) = kLumaG;
      s.mix.at<float>(0, b) = kLumaB;
    } else {
      s.mix.at<float>(0, b) = 1.0f;
      s.mix.at<float>(1, g) = 1.0f;
      s.mix.at<float>(2, r) = 1.0f;
    }
    s.converted.create(height, width, CV_8UC(channels));
  }
  s.planned_channels = channels;
  s.replan = false;
}

// The frame as the tracker sees it; `scratch` holds the converted frame's
// mapping while the result is in use.
static cv::Mat tracker_image(AamStream& s, GstVideoFrame* frame,
                             MappedFrame& scratch) {
  switch (s.input) {
    case Input::kPlane0:
      return aam::gst::WrapPlane0(frame);
    case Input::kPackedMix:
      cv::transform(aam::gst::WrapPlane0(frame), s.converted, s.mix);
      return s.converted;
    case Input::kConverter:
      if (!scratch.Map(&s.converted_info, s.converted_buffer, GST_MAP_WRITE))
        throw aam::Error("cannot map the conversion buffer");
      gst_video_converter_frame(s.converter, frame, scratch.get());
      return aam::gst::WrapPlane0(scratch.get());
  }
  return {};
}

/* ------------------------------------------------------------------------ */
/* Output                                                                    */

static gboolean remove_own_meta(GstBuffer* buffer, GstMeta** meta,
                                gpointer user_data) {
  (void)buffer;
  (void)user_data;
  const GType api = (*meta)->info->api;
  if (api == GST_AAM_FIT_META_API_TYPE) {
    *meta = nullptr;
  } else if (api == GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE) {
    auto roi = reinterpret_cast<GstVideoRegionOfInterestMeta*>(*meta);
    if (roi->roi_type == g_quark_from_static_string(kRoiType)) *meta = nullptr;
  }
  return TRUE;
}

// One object as a structure: the ROI parameter and a message list entry.
static GstStructure* fit_structure(const GstAamFitObject& o, guint width,
                                   guint height) {
  GstStructure* s = gst_structure_new(
      kFitStructure, "id", G_TYPE_UINT, o.id, "state", G_TYPE_STRING,
      gst_aam_fit_state_get_name(o.state), "error", G_TYPE_DOUBLE, o.error,
      "converged", G_TYPE_BOOLEAN, o.converged, "iterations", G_TYPE_UINT,
      o.iterations, "frame-width", G_TYPE_UINT, width, "frame-height",
      G_TYPE_UINT, height, nullptr);
  GValue points = G_VALUE_INIT;
  g_value_init(&points, GST_TYPE_ARRAY);
  for (guint k = 0; k < 2 * o.n_points; k++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, G_TYPE_DOUBLE);
    g_value_set_double(&v, o.points[k]);
    gst_value_array_append_and_take_value(&points, &v);
  }
  gst_structure_take_value(s, "points", &points);
  return s;
}

static void add_roi_meta(GstBuffer* buffer, const GstAamFitObject& o,
                         guint width, guint height) {
  double x0 = o.points[0], x1 = x0, y0 = o.points[1], y1 = y0;
  for (guint k = 1; k < o.n_points; k++) {
    x0 = std::min<double>(x0, o.points[2 * k]);
    x1 = std::max<double>(x1, o.points[2 * k]);
    y0 = std::min<double>(y0, o.points[2 * k + 1]);
    y1 = std::max<double>(y1, o.points[2 * k + 1]);
  }
  // Pixel i spans [i - 0.5, i + 0.5]: the box is the pixels the fit touches.
  auto pixel = [](double v, guint size) {
    return static_cast<guint>(
        std::clamp(std::floor(v + 0.5), 0.0, static_cast<double>(size)));
  };
  const guint left = pixel(x0, width), top = pixel(y0, height);
  const guint right = std::max(left, std::min(pixel(x1, width) + 1, width));
  const guint bottom = std::max(top, std::min(pixel(y1, height) + 1, height));
  GstVideoRegionOfInterestMeta* roi =
      gst_buffer_add_video_region_of_interest_meta(buffer, kRoiType, left, top,
                                                   right - left, bottom - top);
  roi->id = static_cast<gint>(o.id);
  gst_video_region_of_interest_meta_add_param(roi,
                                              fit_structure(o, width, height));
}

static GstAamFitMeta* attach_results(
    GstAamTrack* self, GstBuffer* buffer,
    const std::vector<aam::TrackedObject>& objects) {
  AamStream& s = *self->stream;
  const guint width = GST_VIDEO_INFO_WIDTH(&s.info);
  const guint height = GST_VIDEO_INFO_HEIGHT(&s.info);

  gst_buffer_foreach_meta(buffer, remove_own_meta, nullptr);
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(buffer, width, height, s.triangles);
  for (const aam::TrackedObject& obj : objects) {
    const aam::Shape& shape = obj.fit.shape_in_image;
    const guint n = static_cast<guint>(shape.cols());
    s.points.resize(2 * n);
    for (guint k = 0; k < n; k++) {
      s.points[2 * k] = static_cast<float>(shape(0, k));
      s.points[2 * k + 1] = static_cast<float>(shape(1, k));
    }
    const Eigen::VectorXd& c = obj.fit.state.params;
    GstAamFitObject* o = gst_aam_fit_meta_add_object(
        meta, static_cast<guint>(obj.id), ToFitState(obj.state), n,
        s.points.data(), static_cast<guint>(c.size()), c.data());
    const aam::Similarity& pose = obj.fit.state.image_from_model;
    o->scale = pose.scale();
    o->rotation = pose.rotation();
    o->tx = pose.tx;
    o->ty = pose.ty;
    o->error = obj.fit.error;
    o->error_threshold = obj.fit.error_threshold;
    o->iterations = static_cast<guint>(obj.fit.total_iterations());
    o->converged = obj.fit.termination == aam::Termination::kConverged;
  }
  for (guint i = 0; i < meta->n_objects; i++) {
    const GstAamFitObject& o = meta->objects[i];
    if (o.state != GST_AAM_FIT_STATE_LOST && o.n_points > 0)
      add_roi_meta(buffer, o, width, height);
  }
  return meta;
}

static GstMessage* make_message(GstAamTrack* self, GstBuffer* buffer,
                                const GstAamFitMeta& meta) {
  const GstSegment* segment = &GST_BASE_TRANSFORM(self)->segment;
  const GstClockTime pts = GST_BUFFER_PTS(buffer);
  GstStructure* s = gst_structure_new(
      kMessageName, "timestamp", G_TYPE_UINT64, pts, "stream-time",
      G_TYPE_UINT64, gst_segment_to_stream_time(segment, GST_FORMAT_TIME, pts),
      "running-time", G_TYPE_UINT64,
      gst_segment_to_running_time(segment, GST_FORMAT_TIME, pts), "duration",
      G_TYPE_UINT64, GST_BUFFER_DURATION(buffer), nullptr);
  GValue list = G_VALUE_INIT;
  g_value_init(&list, GST_TYPE_LIST);
  for (guint i = 0; i < meta.n_objects; i++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, GST_TYPE_STRUCTURE);
    g_value_take_boxed(&v,
                       fit_structure(meta.objects[i], meta.width, meta.height));
    gst_value_list_append_and_take_value(&list, &v);
  }
  gst_structure_take_value(s, "objects", &list);
  return gst_message_new_element(GST_OBJECT(self), s);
}

/* ------------------------------------------------------------------------ */
/* GstBaseTransform / GstVideoFilter vfuncs                                  */

static gboolean gst_aam_track_start(GstBaseTransform* trans) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  std::string path;
  FrameSettings settings;

  GST_OBJECT_LOCK(self);
  path = *self->model_path;
  settings = *self->settings;
  GST_OBJECT_UNLOCK(self);

  if (path.empty()) {
    post_model_error(self, path, nullptr);
    return FALSE;
  }
  try {
    self->stream->Clear();
    load_model(*self->stream, path, settings.model_generation, settings.track);
    GST_INFO_OBJECT(self, "loaded model %s: %d points, %d channel(s)",
                    path.c_str(), self->stream->model->num_points(),
                    self->stream->model->channels());
    return TRUE;
  } catch (const std::exception& e) {
    post_model_error(self, path, e.what());
  } catch (...) {
    post_model_error(self, path, "unknown exception");
  }
  return FALSE;
}

static gboolean gst_aam_track_stop(GstBaseTransform* trans) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  self->stream->Clear();
  return TRUE;
}

static gboolean gst_aam_track_set_info(GstVideoFilter* filter, GstCaps* incaps,
                                       GstVideoInfo* in_info, GstCaps* outcaps,
                                       GstVideoInfo* out_info) {
  GstAamTrack* self = GST_AAM_TRACK(filter);
  (void)incaps;
  (void)outcaps;
  (void)out_info;

  // New caps, new stream geometry: the old tracks mean nothing here.
  self->stream->info = *in_info;
  self->stream->replan = true;
  self->stream->reset_pending = true;
  GST_DEBUG_OBJECT(self, "negotiated %s %dx%d", GST_VIDEO_INFO_NAME(in_info),
                   GST_VIDEO_INFO_WIDTH(in_info),
                   GST_VIDEO_INFO_HEIGHT(in_info));
  return TRUE;
}

static gboolean gst_aam_track_sink_event(GstBaseTransform* trans,
                                         GstEvent* event) {
  GstAamTrack* self = GST_AAM_TRACK(trans);

  switch (GST_EVENT_TYPE(event)) {
    case GST_EVENT_FLUSH_STOP:
    case GST_EVENT_STREAM_START:
    case GST_EVENT_SEGMENT:
      // A seek (flushing or not) or a new stream: the next frame is not the
      // successor of the last one, so it must re-initialise.
      GST_DEBUG_OBJECT(self, "%s: tracks reset", GST_EVENT_TYPE_NAME(event));
      self->stream->reset_pending = true;
      break;
    default:
      break;
  }
  return GST_BASE_TRANSFORM_CLASS(parent_class)->sink_event(trans, event);
}

// Replaces GstVideoFilter's transform_ip so the frame is mapped read-only
// unless we draw: the analysis alone never forces a copy of shared memory.
static GstFlowReturn gst_aam_track_transform_ip(GstBaseTransform* trans,
                                                GstBuffer* buffer) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  GstVideoFilter* filter = GST_VIDEO_FILTER(trans);
  AamStream& s = *self->stream;
  FrameSettings settings;
  std::string path;
  GstMessage* message = nullptr;

  if (G_UNLIKELY(!filter->negotiated)) {
    GST_ELEMENT_ERROR(self, CORE, NEGOTIATION, (nullptr),
                      ("buffer before caps"));
    return GST_FLOW_NOT_NEGOTIATED;
  }

  GST_OBJECT_LOCK(self);
  settings = *self->settings;
  if (settings.model_generation != s.model_generation) path = *self->model_path;
  GST_OBJECT_UNLOCK(self);

  if (settings.model_generation != s.model_generation) {
    try {
      if (path.empty()) throw aam::Error("no model file set");
      load_model(s, path, settings.model_generation, settings.track);
      GST_INFO_OBJECT(self, "reloaded model %s", path.c_str());
    } catch (const std::exception& e) {
      post_model_error(self, path, e.what());
      return GST_FLOW_ERROR;
    }
  }

  try {
    if (!(settings.track == s.applied)) {
      s.tracker->set_options(MakeOptions(settings.track));
      s.applied = settings.track;
    }
    if (s.replan || s.planned_channels != s.model->channels())
      plan_input(s, s.model->channels());
    if (GST_BUFFER_FLAG_IS_SET(buffer, GST_BUFFER_FLAG_DISCONT)) {
      GST_DEBUG_OBJECT(self, "discont: tracks reset");
      s.reset_pending = true;
    }
    if (s.reset_pending.exchange(false)) s.tracker->Reset();

    MappedFrame frame;
    const int flags = GST_VIDEO_FRAME_MAP_FLAG_NO_REF |
                      (settings.draw ? GST_MAP_READWRITE : GST_MAP_READ);
    if (!frame.Map(&filter->in_info, buffer, flags)) {
      GST_ELEMENT_ERROR(self, STREAM, FAILED, ("Could not map the frame."),
                        ("gst_video_frame_map failed"));
      return GST_FLOW_ERROR;
    }
    MappedFrame scratch;
    const cv::Mat image = tracker_image(s, frame.get(), scratch);

    s.priors.clear();
    switch (settings.init) {
      case GST_AAM_TRACK_INIT_ROI: {
        const GQuark own = g_quark_from_static_string(kRoiType);
        gpointer state = nullptr;
        GstMeta* m;
        while (
            (m = gst_buffer_iterate_meta_filtered(
                 buffer, &state, GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE))) {
          auto roi = reinterpret_cast<GstVideoRegionOfInterestMeta*>(m);
          if (roi->roi_type != own)
            s.priors.push_back(
                {static_cast<double>(roi->x), static_cast<double>(roi->y),
                 static_cast<double>(roi->w), static_cast<double>(roi->h)});
        }
        // Tracker::Process searches the whole frame when given no prior and
        // tracking nothing; an empty box is a prior that starts nothing, so
        // without a detection no new object is started.
        if (s.priors.empty()) s.priors.push_back(aam::Box{});
        break;
      }
      case GST_AAM_TRACK_INIT_NONE: {
        aam::Box box = s.start_box;
        box.x += GST_VIDEO_INFO_WIDTH(&s.info) / 2.0;
        box.y += GST_VIDEO_INFO_HEIGHT(&s.info) / 2.0;
        s.priors.push_back(box);
        break;
      }
      case GST_AAM_TRACK_INIT_AUTO:
        break;
    }
    const std::vector<aam::TrackedObject>& objects =
        settings.init == GST_AAM_TRACK_INIT_AUTO
            ? s.tracker->Process(image)
            : s.tracker->Process(image, s.priors);

    GstAamFitMeta* meta = attach_results(self, buffer, objects);
    if (settings.draw)
      aam::gst::DrawFitsInPlace(*meta, aam::gst::DrawStyle{}, frame.get());
    if (settings.post_messages) message = make_message(self, buffer, *meta);
  } catch (const std::exception& e) {
    GST_ELEMENT_ERROR(self, STREAM, FAILED, ("AAM tracking failed."),
                      ("%s", e.what()));
    return GST_FLOW_ERROR;
  } catch (...) {
    GST_ELEMENT_ERROR(self, STREAM, FAILED, ("AAM tracking failed."),
                      ("unknown exception"));
    return GST_FLOW_ERROR;
  }

  // Posted with no lock held and the frame unmapped: bus handlers may call
  // back into the element.
  if (message != nullptr) gst_element_post_message(GST_ELEMENT(self), message);
  return GST_FLOW_OK;
}

/* ------------------------------------------------------------------------ */
/* GObject                                                                   */

static void gst_aam_track_set_property(GObject* object, guint prop_id,
                                       const GValue* value, GParamSpec* pspec) {
  GstAamTrack* self = GST_AAM_TRACK(object);

  GST_OBJECT_LOCK(self);
  FrameSettings& s = *self->settings;
  switch (prop_id) {
    case PROP_MODEL: {
      const gchar* path = g_value_get_string(value);
      *self->model_path = path != nullptr ? path : "";
      s.model_generation++;
      break;
    }
    case PROP_MAX_ITERATIONS:
      s.track.max_iterations = g_value_get_int(value);
      break;
    case PROP_INIT:
      s.init = static_cast<GstAamTrackInit>(g_value_get_enum(value));
      break;
    case PROP_MAX_OBJECTS:
      s.track.max_objects = g_value_get_int(value);
      break;
    case PROP_REDETECT_INTERVAL:
      s.track.redetect_interval = g_value_get_int(value);
      break;
    case PROP_QUALITY:
      s.track.quality = g_value_get_double(value);
      break;
    case PROP_TEMPORAL_FILTER:
      s.track.temporal_filter = g_value_get_boolean(value);
      break;
    case PROP_ROBUST:
      s.track.robust = g_value_get_boolean(value);
      break;
    case PROP_DRAW:
      s.draw = g_value_get_boolean(value);
      break;
    case PROP_POST_MESSAGES:
      s.post_messages = g_value_get_boolean(value);
      break;
    case PROP_MAX_SEARCH_CONFIGURATIONS:
      s.track.max_search_configurations = g_value_get_int(value);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
}

static void gst_aam_track_get_property(GObject* object, guint prop_id,
                                       GValue* value, GParamSpec* pspec) {
  GstAamTrack* self = GST_AAM_TRACK(object);

  GST_OBJECT_LOCK(self);
  const FrameSettings& s = *self->settings;
  switch (prop_id) {
    case PROP_MODEL:
      g_value_set_string(value, self->model_path->empty()
                                    ? nullptr
                                    : self->model_path->c_str());
      break;
    case PROP_MAX_ITERATIONS:
      g_value_set_int(value, s.track.max_iterations);
      break;
    case PROP_INIT:
      g_value_set_enum(value, s.init);
      break;
    case PROP_MAX_OBJECTS:
      g_value_set_int(value, s.track.max_objects);
      break;
    case PROP_REDETECT_INTERVAL:
      g_value_set_int(value, s.track.redetect_interval);
      break;
    case PROP_QUALITY:
      g_value_set_double(value, s.track.quality);
      break;
    case PROP_TEMPORAL_FILTER:
      g_value_set_boolean(value, s.track.temporal_filter);
      break;
    case PROP_ROBUST:
      g_value_set_boolean(value, s.track.robust);
      break;
    case PROP_DRAW:
      g_value_set_boolean(value, s.draw);
      break;
    case PROP_POST_MESSAGES:
      g_value_set_boolean(value, s.post_messages);
      break;
    case PROP_MAX_SEARCH_CONFIGURATIONS:
      g_value_set_int(value, s.track.max_search_configurations);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
}

static void gst_aam_track_finalize(GObject* object) {
  GstAamTrack* self = GST_AAM_TRACK(object);
  delete self->stream;
  delete self->settings;
  delete self->model_path;
  G_OBJECT_CLASS(parent_class)->finalize(object);
}

static void gst_aam_track_init(GstAamTrack* self) {
  self->model_path = new std::string();
  self->settings = new FrameSettings();
  self->stream = new AamStream();
  gst_video_info_init(&self->stream->info);
  // QoS would let the base class drop late frames before we see them; a
  // tracker that misses frames loses its object, so every frame is
  // processed and lateness is left to downstream.
  gst_base_transform_set_qos_enabled(GST_BASE_TRANSFORM(self), FALSE);
  gst_base_transform_set_in_place(GST_BASE_TRANSFORM(self), TRUE);
}

static void gst_aam_track_class_init(GstAamTrackClass* klass) {
  GObjectClass* gobject_class = G_OBJECT_CLASS(klass);
  GstElementClass* element_class = GST_ELEMENT_CLASS(klass);
  GstBaseTransformClass* trans_class = GST_BASE_TRANSFORM_CLASS(klass);
  GstVideoFilterClass* filter_class = GST_VIDEO_FILTER_CLASS(klass);
  const GParamFlags rw = static_cast<GParamFlags>(
      G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING);

  GST_DEBUG_CATEGORY_INIT(gst_aam_track_debug, "aamtrack", 0,
                          "Active Appearance Model tracker");

  gobject_class->set_property = gst_aam_track_set_property;
  gobject_class->get_property = gst_aam_track_get_property;
  gobject_class->finalize = gst_aam_track_finalize;

  g_object_class_install_property(
      gobject_class, PROP_MODEL,
      g_param_spec_string(
          "model", "Model",
          "Model file written by aam-build. Loaded when the element starts "
          "(READY->PAUSED): a missing or unreadable file is an element error "
          "naming the file and the state change fails. Set while PLAYING, "
          "the new model is loaded at the next frame and tracking restarts.",
          nullptr, rw));
  g_object_class_install_property(
      gobject_class, PROP_MAX_ITERATIONS,
      g_param_spec_int(
          "max-iterations", "Max iterations",
          "Search iterations per pyramid level and frame while tracking "
          "(the paper uses 3). Applies from the next frame.",
          1, kMaxIterationsLimit, kDefaultMaxIterations, rw));
  g_object_class_install_property(
      gobject_class, PROP_INIT,
      g_param_spec_enum(
          "init", "Initialisation",
          "How new objects are found. auto: multi-scale search of the whole "
          "frame (Algorithm 1 of the paper); roi: search only inside the "
          "boxes of upstream GstVideoRegionOfInterestMeta (e.g. facedetect's "
          "\"face\"; our own \"aam\" boxes are ignored): a frame without "
          "a box starts nothing; none: no search of the frame, a new track "
          "starts from the model's mean shape at its training size at the "
          "frame centre (refined by a local search there). Lost tracks are "
          "first searched for around their last position in every mode. "
          "Applies from the next frame.",
          GST_TYPE_AAM_TRACK_INIT, kDefaultInit, rw));
  g_object_class_install_property(
      gobject_class, PROP_MAX_OBJECTS,
      g_param_spec_int(
          "max-objects", "Max objects",
          "Most objects tracked at once. Applies from the next frame.", 1,
          kMaxObjectsLimit, kDefaultMaxObjects, rw));
  g_object_class_install_property(
      gobject_class, PROP_REDETECT_INTERVAL,
      g_param_spec_int(
          "redetect-interval", "Re-detect interval",
          "With max-objects > 1: frames between searches for more objects "
          "while some are tracked; 0 = search only when nothing is "
          "tracked. Applies from the next frame.",
          0, G_MAXINT, kDefaultRedetectInterval, rw));
  g_object_class_install_property(
      gobject_class, PROP_QUALITY,
      g_param_spec_double(
          "quality", "Quality factor",
          "Factor on the model's fit-error threshold (learnt at build time) "
          "above which a fit is rejected and the object lost: > 1 is more "
          "tolerant, < 1 stricter. Applies from the next frame.",
          kMinQuality, kMaxQuality, kDefaultQuality, rw));
  g_object_class_install_property(
      gobject_class, PROP_TEMPORAL_FILTER,
      g_param_spec_boolean(
          "temporal-filter", "Temporal filter",
          "Predict each object's pose with a constant-velocity Kalman filter "
          "before fitting. Applies from the next frame.",
          kDefaultTemporalFilter, rw));
  g_object_class_install_property(
      gobject_class, PROP_ROBUST,
      g_param_spec_boolean(
          "robust", "Robust error",
          "Use a Huber error norm instead of least squares, so occlusions "
          "and highlights pull the fit less. Applies from the next frame.",
          kDefaultRobust, rw));
  g_object_class_install_property(
      gobject_class, PROP_DRAW,
      g_param_spec_boolean(
          "draw", "Draw",
          "Draw the landmarks and mesh into the frame in place (luma only "
          "for YUV). Off, the frame is mapped read-only and left untouched; "
          "prefer aamoverlay downstream. Applies from the next frame.",
          kDefaultDraw, rw));
  g_object_class_install_property(
      gobject_class, PROP_POST_MESSAGES,
      g_param_spec_boolean(
          "post-messages", "Post messages",
          "Post an element message \"aamtrack\" per frame with timestamp, "
          "stream-time, running-time, duration and a list \"objects\" of "
          "\"aam/fit\" structures (id, state, error, converged, iterations, "
          "frame-width, frame-height, points = x0, y0, x1, y1, ...). "
          "Applies from the next frame.",
          kDefaultPostMessages, rw));
  g_object_class_install_property(
      gobject_class, PROP_MAX_SEARCH_CONFIGURATIONS,
      g_param_spec_int(
          "max-search-configurations", "Max search configurations",
          "Most Algorithm 1 configurations (position, scale, rotation, "
          "parameters) a whole-frame search examines in one frame; a larger "
          "search is split into parts searched in consecutive frames while "
          "nothing is tracked, so each frame costs a bounded time (2000 is "
          "25-45 ms on one core, by model; a 640x480 face search fits in one "
          "part). 0 = the whole search in every frame. Applies from the "
          "next frame.",
          0, G_MAXINT, kDefaultMaxSearchConfigurations, rw));

  gst_element_class_set_static_metadata(
      element_class, "AAM tracker", "Filter/Analyzer/Video",
      "Tracks objects with an Active Appearance Model. Attaches to each "
      "buffer a GstAamFitMeta (all objects: id, state, landmarks in frame "
      "pixels, pose, parameters, error; see gstaammeta-1.0) and, per "
      "visible object, a GstVideoRegionOfInterestMeta of type \"aam\" with "
      "an \"aam/fit\" parameter. Tracks are reset on flush, seek, new "
      "stream, caps change and DISCONT. QoS is disabled: dropping late "
      "frames would break the frame-to-frame tracking.",
      "aamtrack developers");
  gst_element_class_add_static_pad_template(element_class, &sink_template);
  gst_element_class_add_static_pad_template(element_class, &src_template);

  trans_class->start = GST_DEBUG_FUNCPTR(gst_aam_track_start);
  trans_class->stop = GST_DEBUG_FUNCPTR(gst_aam_track_stop);
  trans_class->sink_event = GST_DEBUG_FUNCPTR(gst_aam_track_sink_event);
  trans_class->transform_ip = GST_DEBUG_FUNCPTR(gst_aam_track_transform_ip);
  trans_class->transform_ip_on_passthrough = FALSE;
  filter_class->set_info = GST_DEBUG_FUNCPTR(gst_aam_track_set_info);

  gst_type_mark_as_plugin_api(GST_TYPE_AAM_TRACK_INIT,
                              static_cast<GstPluginAPIFlags>(0));
}
