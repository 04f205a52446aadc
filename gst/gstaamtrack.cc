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
 *   in frame pixels, pose, combined parameters, error, iterations, the
 *   fraction of the object the fit saw and a visibility flag per landmark
 *   (0 = occluded; only robust=true flags any); scalers such as videoscale
 *   rescale it;
 * - one GstVideoRegionOfInterestMeta per visible object (roi-type = the
 *   model's class name, `aam-build --name`, "aam" by default; id = track
 *   id; parent_id = the id of the upstream ROI that started the track with
 *   init=roi, else -1; the fit's bounding box) with an "aam/fit" parameter
 *   structure (id, state, error, converged, iterations, frame-width,
 *   frame-height, parent-id, scale, rotation, tx, ty, points = flat x0, y0,
 *   x1, y1, ... array of doubles, params = the combined parameters,
 *   visible-fraction = double, point-visible = array of uints, 1 per
 *   visible landmark and 0 per occluded one) for
 *   consumers that do not know our header. The points of that structure
 *   are in the pixels of a frame-width x frame-height frame and are not
 *   rescaled by scalers (the box is);
 * - an element message "aamtrack" per frame (post-messages=true) laid out as
 *   facedetect's: timestamp, stream-time, running-time, duration, class
 *   (the model's class name), triangles (flat point indices) and a list
 *   "objects" of "aam/fit" structures (lost objects included).
 *
 * GST_DEBUG=aamtrack:5 logs the objects found and lost, aamtrack:6 a line
 * per frame with the objects by state and the frame's processing time.
 *
 * Input: GRAY8 and planar/semi-planar YUV are read in place through the luma
 * plane (any stride); packed RGB is converted to luma (or BGR for a colour
 * model) into a buffer allocated once per stream.
 *
 * Live streams: with search=auto (the default) and a live upstream, the
 * search for new or lost objects runs on a thread of the element (at a
 * lower priority) over the latest frame, never a backlog, and the streaming
 * thread only tracks: a frame with nothing in view costs about as much as a
 * tracked one. An object found on frame t is brought up to date on newer
 * frames and joins as a new track. Offline (sync) the search runs in the
 * frame itself and the output depends on the input alone; search-budget
 * bounds a sync frame by time instead. Every meta and message says whether
 * its frame was tracked, searched, truncated (by the budget) or skipped
 * (the search thread was busy). The latency query adds kAsyncLatency
 * (async) or the search budget (sync).
 *
 * Tracks restart on FLUSH_STOP, STREAM_START, SEGMENT (seeks), caps changes,
 * DISCONT buffers and stop; a running search is cancelled then (and on a
 * model change), and its result never used. QoS is disabled: frames dropped
 * for lateness would break frame-to-frame tracking.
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

#include <exception>
#include <string>

#include "aam/model.h"
#include "aam_fit_serialise.h"
#include "aam_frame_input.h"
#include "aam_track_glue.h"

GST_DEBUG_CATEGORY_STATIC(gst_aam_track_debug);
#define GST_CAT_DEFAULT gst_aam_track_debug

using aam::gst::kDefaultDraw;
using aam::gst::kDefaultInit;
using aam::gst::kDefaultMaxIterations;
using aam::gst::kDefaultMaxObjects;
using aam::gst::kDefaultMaxSearchConfigurations;
using aam::gst::kDefaultPostMessages;
using aam::gst::kDefaultQuality;
using aam::gst::kDefaultRedetectInterval;
using aam::gst::kDefaultRobust;
using aam::gst::kDefaultSearch;
using aam::gst::kDefaultSearchBudgetMs;
using aam::gst::kDefaultTemporalFilter;

namespace {

constexpr int kMaxIterationsLimit = 1000;
constexpr int kMaxObjectsLimit = 64;
constexpr double kMinQuality = 0.01, kMaxQuality = 100.0;
constexpr double kMaxSearchBudgetMs = 60000.0;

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
  PROP_SEARCH,
  PROP_SEARCH_BUDGET,
};

}  // namespace

struct _GstAamTrack {
  GstVideoFilter parent;
  // Settings guarded by GST_OBJECT_LOCK, the stream by the streaming thread
  // (see aam_track_glue.h).
  aam::gst::TrackerGlue* glue;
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

GType gst_aam_track_search_get_type(void) {
  static GType type = 0;
  static const GEnumValue values[] = {
      {GST_AAM_TRACK_SEARCH_SYNC,
       "Search for new objects in the streaming thread, in the frame itself "
       "(reproducible)", "sync"},
      {GST_AAM_TRACK_SEARCH_ASYNC,
       "Search on a thread of the element over the latest frame; the "
       "streaming thread only tracks", "async"},
      {GST_AAM_TRACK_SEARCH_AUTO, "async for live sources, sync otherwise",
       "auto"},
      {0, nullptr, nullptr},
  };
  if (g_once_init_enter(&type)) {
    GType t = g_enum_register_static("GstAamTrackSearch", values);
    g_once_init_leave(&type, t);
  }
  return type;
}

// A model that fails to load mid-stream: the element keeps the one it has.
static void post_model_warning(GstAamTrack* self, const std::string& path,
                               const std::string& why) {
  if (!g_file_test(path.c_str(), G_FILE_TEST_EXISTS))
    GST_ELEMENT_WARNING(self, RESOURCE, NOT_FOUND,
                        ("AAM model file \"%s\" not found; still tracking "
                         "with the previous model.", path.c_str()),
                        ("%s", why.c_str()));
  else
    GST_ELEMENT_WARNING(self, RESOURCE, OPEN_READ,
                        ("Could not read AAM model file \"%s\"; still "
                         "tracking with the previous model.", path.c_str()),
                        ("%s", why.c_str()));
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

/* ------------------------------------------------------------------------ */
/* GstBaseTransform / GstVideoFilter vfuncs                                  */

// GST_DEBUG=aamtrack:5 logs every object found or lost, aamtrack:6 one
// line per frame (objects by state and the time the frame took).
static void log_frame(GstAamTrack* self, GstBuffer* buffer,
                      const GstAamFitMeta& meta, gint64 elapsed_us) {
  if (gst_debug_category_get_threshold(GST_CAT_DEFAULT) < GST_LEVEL_DEBUG)
    return;
  guint counts[3] = {0, 0, 0};
  for (guint i = 0; i < meta.n_objects; i++) {
    const GstAamFitObject& o = meta.objects[i];
    counts[o.state]++;
    if (o.state == GST_AAM_FIT_STATE_INITIALISED)
      GST_DEBUG_OBJECT(self, "%" GST_TIME_FORMAT ": object %u found, error %.4g",
                       GST_TIME_ARGS(GST_BUFFER_PTS(buffer)), o.id, o.error);
    else if (o.state == GST_AAM_FIT_STATE_LOST)
      GST_DEBUG_OBJECT(self, "%" GST_TIME_FORMAT ": object %u lost",
                       GST_TIME_ARGS(GST_BUFFER_PTS(buffer)), o.id);
  }
  GST_LOG_OBJECT(self,
                 "frame %" GST_TIME_FORMAT ": %u tracking, %u found, %u lost, "
                 "%.3f ms",
                 GST_TIME_ARGS(GST_BUFFER_PTS(buffer)),
                 counts[GST_AAM_FIT_STATE_TRACKING],
                 counts[GST_AAM_FIT_STATE_INITIALISED],
                 counts[GST_AAM_FIT_STATE_LOST], elapsed_us / 1000.0);
}

static gboolean gst_aam_track_start(GstBaseTransform* trans) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  aam::gst::Settings settings;
  std::string path, why;

  GST_OBJECT_LOCK(self);
  path = self->glue->model_path;
  settings = self->glue->settings;
  GST_OBJECT_UNLOCK(self);

  if (path.empty()) goto no_model;
  try {
    self->glue->Start(path, settings);
    GST_INFO_OBJECT(self, "loaded model %s: %d points, %d channel(s)",
                    path.c_str(), self->glue->model().num_points(),
                    self->glue->model().channels());
    return TRUE;
  } catch (const std::exception& e) {
    why = e.what();
  } catch (...) {
    why = "unknown exception";
  }
  goto load_failed;

  /* ERRORS */
no_model:
  {
    post_model_error(self, path, nullptr);
    return FALSE;
  }
load_failed:
  {
    post_model_error(self, path, why.c_str());
    return FALSE;
  }
}

static gboolean gst_aam_track_stop(GstBaseTransform* trans) {
  GST_AAM_TRACK(trans)->glue->Stop();
  return TRUE;
}

// Decides, per format and model, how frames reach the tracker.
static gboolean gst_aam_track_set_info(GstVideoFilter* filter, GstCaps* incaps,
                                       GstVideoInfo* in_info, GstCaps* outcaps,
                                       GstVideoInfo* out_info) {
  GstAamTrack* self = GST_AAM_TRACK(filter);
  std::string why;
  (void)outcaps;
  (void)out_info;

  // search=auto: live upstream (a camera, a network stream) means async.
  // Asked here, on the streaming thread once caps are known, when a live
  // source can answer.
  {
    GstQuery* query = gst_query_new_latency();
    gboolean live = FALSE;
    if (gst_pad_peer_query(GST_BASE_TRANSFORM_SINK_PAD(filter), query))
      gst_query_parse_latency(query, &live, nullptr, nullptr);
    gst_query_unref(query);
    self->glue->SetLive(live);
    GST_DEBUG_OBJECT(self, "upstream is %slive", live ? "" : "not ");
  }
  try {
    self->glue->SetInfo(*in_info);
  } catch (const std::exception& e) {
    why = e.what();
    goto unsupported;
  } catch (...) {
    why = "unknown exception";
    goto unsupported;
  }
  GST_DEBUG_OBJECT(self, "negotiated %s %dx%d", GST_VIDEO_INFO_NAME(in_info),
                   GST_VIDEO_INFO_WIDTH(in_info),
                   GST_VIDEO_INFO_HEIGHT(in_info));
  return TRUE;

  /* ERRORS */
unsupported:
  {
    GST_ELEMENT_ERROR(self, CORE, NEGOTIATION,
                      ("Cannot read %s frames.", GST_VIDEO_INFO_NAME(in_info)),
                      ("caps %" GST_PTR_FORMAT ": %s", incaps, why.c_str()));
    return FALSE;
  }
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
      self->glue->RequestReset();
      break;
    default:
      break;
  }
  return GST_BASE_TRANSFORM_CLASS(parent_class)->sink_event(trans, event);
}

// The latency query: upstream's, plus how long we may hold a frame (see
// TrackerGlue::Latency).
static gboolean gst_aam_track_query(GstBaseTransform* trans,
                                    GstPadDirection direction,
                                    GstQuery* query) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  if (!GST_BASE_TRANSFORM_CLASS(parent_class)->query(trans, direction, query))
    return FALSE;
  if (direction == GST_PAD_SRC && GST_QUERY_TYPE(query) == GST_QUERY_LATENCY) {
    gboolean live;
    GstClockTime min, max;
    gst_query_parse_latency(query, &live, &min, &max);
    GST_OBJECT_LOCK(self);
    const aam::gst::TrackSettings settings = self->glue->settings.track;
    GST_OBJECT_UNLOCK(self);
    self->glue->SetLive(live);
    const GstClockTime ours = self->glue->Latency(settings);
    min += ours;
    if (GST_CLOCK_TIME_IS_VALID(max)) max += ours;
    gst_query_set_latency(query, live, min, max);
    GST_DEBUG_OBJECT(self, "latency: ours %" GST_TIME_FORMAT ", total min %"
                     GST_TIME_FORMAT, GST_TIME_ARGS(ours), GST_TIME_ARGS(min));
  }
  return TRUE;
}

// Replaces GstVideoFilter's transform_ip so the frame is mapped read-only
// unless we draw: the analysis alone never forces a copy of shared memory.
static GstFlowReturn gst_aam_track_transform_ip(GstBaseTransform* trans,
                                                GstBuffer* buffer) {
  GstAamTrack* self = GST_AAM_TRACK(trans);
  GstVideoFilter* filter = GST_VIDEO_FILTER(trans);
  aam::gst::TrackerGlue& glue = *self->glue;
  aam::gst::Settings settings;
  aam::gst::MappedFrame frame;
  GstMessage* message = nullptr;
  std::string path, why;
  bool reload = false;

  if (G_UNLIKELY(!filter->negotiated)) goto not_negotiated;

  GST_OBJECT_LOCK(self);
  settings = glue.settings;
  reload = glue.ModelChanged(settings);
  if (reload) path = glue.model_path;
  GST_OBJECT_UNLOCK(self);

  if (reload) {
    try {
      glue.LoadModel(path, settings);
      GST_INFO_OBJECT(self, "reloaded model %s", path.c_str());
      reload = false;
    } catch (const std::exception& e) {
      why = e.what();
    } catch (...) {
      why = "unknown exception";
    }
    // A bad swap must not end a running stream: warn, keep the old model
    // (and its tracks: nothing changed for them).
    if (reload && !glue.KeepModel(settings)) goto failed;
    if (reload) {
      post_model_warning(self, path, why);
      reload = false;
      why.clear();
    }
  }

  try {
    if (GST_BUFFER_FLAG_IS_SET(buffer, GST_BUFFER_FLAG_DISCONT)) {
      GST_DEBUG_OBJECT(self, "discont: tracks reset");
      glue.RequestReset();
    }
    const int flags = GST_VIDEO_FRAME_MAP_FLAG_NO_REF |
                      (settings.draw ? GST_MAP_READWRITE : GST_MAP_READ);
    if (!frame.Map(&filter->in_info, buffer, flags)) goto map_failed;

    const gint64 start_us = g_get_monotonic_time();
    const GstAamFitMeta* meta = glue.Track(buffer, frame.get(), settings);
    log_frame(self, buffer, *meta, g_get_monotonic_time() - start_us);
    if (settings.draw) glue.Draw(*meta, frame.get());
    if (settings.post_messages)
      message = gst_message_new_element(
          GST_OBJECT(self),
          aam::gst::TrackMessageStructure(*meta, buffer, trans->segment,
                                          glue.labels()));
  } catch (const std::exception& e) {
    why = e.what();
    goto failed;
  } catch (...) {
    why = "unknown exception";
    goto failed;
  }

  // Posted with no lock held and the frame unmapped: bus handlers may call
  // back into the element.
  frame.Unmap();
  if (message != nullptr) gst_element_post_message(GST_ELEMENT(self), message);
  return GST_FLOW_OK;

  /* ERRORS */
not_negotiated:
  {
    GST_ELEMENT_ERROR(self, CORE, NEGOTIATION, (nullptr),
                      ("buffer before caps"));
    return GST_FLOW_NOT_NEGOTIATED;
  }
map_failed:
  {
    GST_ELEMENT_ERROR(self, STREAM, FAILED, ("Could not map the frame."),
                      ("gst_video_frame_map failed"));
    return GST_FLOW_ERROR;
  }
failed:
  {
    if (reload)  // still set: loading the new model failed
      post_model_error(self, path, why.c_str());
    else
      GST_ELEMENT_ERROR(self, STREAM, FAILED, ("AAM tracking failed."),
                        ("%s", why.c_str()));
    return GST_FLOW_ERROR;
  }
}

/* ------------------------------------------------------------------------ */
/* GObject                                                                   */

static void gst_aam_track_set_property(GObject* object, guint prop_id,
                                       const GValue* value, GParamSpec* pspec) {
  GstAamTrack* self = GST_AAM_TRACK(object);

  bool latency_changed = false;
  GST_OBJECT_LOCK(self);
  aam::gst::Settings& s = self->glue->settings;
  switch (prop_id) {
    case PROP_MODEL: {
      const gchar* path = g_value_get_string(value);
      self->glue->model_path = path != nullptr ? path : "";
      s.model_generation++;
      break;
    }
    case PROP_MAX_ITERATIONS:
      s.track.max_iterations = g_value_get_int(value);
      break;
    case PROP_INIT:
      s.track.init = static_cast<GstAamTrackInit>(g_value_get_enum(value));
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
    case PROP_SEARCH:
      s.track.search = static_cast<GstAamTrackSearch>(g_value_get_enum(value));
      latency_changed = true;
      break;
    case PROP_SEARCH_BUDGET:
      s.track.search_budget_ms = g_value_get_double(value);
      latency_changed = true;
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
  // The pipeline asks every element for its latency again.
  if (latency_changed)
    gst_element_post_message(GST_ELEMENT(self),
                             gst_message_new_latency(GST_OBJECT(self)));
}

static void gst_aam_track_get_property(GObject* object, guint prop_id,
                                       GValue* value, GParamSpec* pspec) {
  GstAamTrack* self = GST_AAM_TRACK(object);

  GST_OBJECT_LOCK(self);
  const aam::gst::Settings& s = self->glue->settings;
  const std::string& path = self->glue->model_path;
  switch (prop_id) {
    case PROP_MODEL:
      g_value_set_string(value, path.empty() ? nullptr : path.c_str());
      break;
    case PROP_MAX_ITERATIONS:
      g_value_set_int(value, s.track.max_iterations);
      break;
    case PROP_INIT:
      g_value_set_enum(value, s.track.init);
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
    case PROP_SEARCH:
      g_value_set_enum(value, s.track.search);
      break;
    case PROP_SEARCH_BUDGET:
      g_value_set_double(value, s.track.search_budget_ms);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
}

static void gst_aam_track_finalize(GObject* object) {
  GstAamTrack* self = GST_AAM_TRACK(object);
  delete self->glue;
  G_OBJECT_CLASS(parent_class)->finalize(object);
}

static void gst_aam_track_init(GstAamTrack* self) {
  self->glue = new aam::gst::TrackerGlue();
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
          "Model file written by aam-build, or the short name of a shipped "
          "model (face: NAME.aam in $AAM_MODEL_PATH, then in the models "
          "directory of the build tree or installation). Loaded when the element starts "
          "(READY->PAUSED): a missing or unreadable file is an element error "
          "naming the file and the state change fails. Set while PLAYING, "
          "the new model is loaded at the next frame and tracking restarts; "
          "a file that cannot be loaded then is a warning naming it, and "
          "tracking goes on with the model already loaded.",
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
          "first searched for around their last position in every mode "
          "(search=async: fitted again with more iterations). "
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
          "Start each object's fit from a constant-velocity Kalman prediction "
          "of its pose and shape (the default) instead of its last fit; it "
          "keeps tracks under moving shadows and occluders. Applies from the "
          "next frame.",
          kDefaultTemporalFilter, rw));
  g_object_class_install_property(
      gobject_class, PROP_ROBUST,
      g_param_spec_boolean(
          "robust", "Robust error",
          "Occlusion-robust fitting (the default) instead of least squares: "
          "square cells of the object whose residual is far above what a "
          "good fit leaves there are outliers, left out of the update, "
          "the photometric normalisation and the quality test, so "
          "occluders and highlights pull the fit less (at under 2x the "
          "cost per frame). "
          "The meta, message and aam/fit structure then give the fraction "
          "of the object seen (visible-fraction) and flag each landmark "
          "found occluded with 0 (point-visible). With robust=false every "
          "flag is 1 and the fraction is the part inside the frame. "
          "Applies from the next frame.",
          kDefaultRobust, rw));
  g_object_class_install_property(
      gobject_class, PROP_DRAW,
      g_param_spec_boolean(
          "draw", "Draw",
          "Draw the landmarks and mesh into the frame in place, in green "
          "(as aamoverlay: chroma too for YUV, luma for GRAY8). Off, the "
          "frame is mapped read-only and left untouched; "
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
  g_object_class_install_property(
      gobject_class, PROP_SEARCH,
      g_param_spec_enum(
          "search", "Search",
          "Where the search for new or lost objects runs. sync: in the "
          "streaming thread, so a frame without a track costs the search "
          "(offline: the output depends on the input alone); async: on a "
          "thread of the element over the latest frame (never a backlog), "
          "the streaming thread only tracks and found objects join a few "
          "frames later; auto: async when upstream is live (latency query), "
          "else sync. Each frame's meta and message say whether it was "
          "tracked, searched, truncated or skipped. Applies from the next "
          "frame.",
          GST_TYPE_AAM_TRACK_SEARCH, kDefaultSearch, rw));
  g_object_class_install_property(
      gobject_class, PROP_SEARCH_BUDGET,
      g_param_spec_double(
          "search-budget", "Search budget",
          "search=sync: about the most time in ms one frame takes; the "
          "objects tracked are always tracked, the search for new ones "
          "(prior boxes in turn, a whole-frame search resuming where it "
          "stopped) gets what is left and the frame is reported truncated. "
          "Reported as the element's latency. 0 = no bound (reproducible "
          "output). Applies from the next frame.",
          0.0, kMaxSearchBudgetMs, kDefaultSearchBudgetMs, rw));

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
  trans_class->query = GST_DEBUG_FUNCPTR(gst_aam_track_query);
  trans_class->transform_ip = GST_DEBUG_FUNCPTR(gst_aam_track_transform_ip);
  trans_class->transform_ip_on_passthrough = FALSE;
  filter_class->set_info = GST_DEBUG_FUNCPTR(gst_aam_track_set_info);

  gst_type_mark_as_plugin_api(GST_TYPE_AAM_TRACK_INIT,
                              static_cast<GstPluginAPIFlags>(0));
  gst_type_mark_as_plugin_api(GST_TYPE_AAM_TRACK_SEARCH,
                              static_cast<GstPluginAPIFlags>(0));
}
