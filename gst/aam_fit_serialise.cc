#include "aam_fit_serialise.h"

#include <gst/video/video.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace aam::gst {
namespace {

GstAamFitState ToFitState(TrackState s) {
  switch (s) {
    case TrackState::kInitialised:
      return GST_AAM_FIT_STATE_INITIALISED;
    case TrackState::kTracking:
      return GST_AAM_FIT_STATE_TRACKING;
    case TrackState::kLost:
      break;
  }
  return GST_AAM_FIT_STATE_LOST;
}

gboolean RemoveOwn(GstBuffer* buffer, GstMeta** meta, gpointer user_data) {
  (void)buffer;
  (void)user_data;
  const GType api = (*meta)->info->api;
  if (api == GST_AAM_FIT_META_API_TYPE) {
    *meta = nullptr;
  } else if (api == GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE) {
    if (IsOwnRoi(reinterpret_cast<GstVideoRegionOfInterestMeta*>(*meta)))
      *meta = nullptr;
  }
  return TRUE;
}

void AddRoiMeta(GstBuffer* buffer, const GstAamFitObject& o, guint width,
                guint height, const FitLabels& labels) {
  const Box box = PointsBox(o);
  // Pixel i spans [i - 0.5, i + 0.5]: the box is the pixels the fit touches.
  auto pixel = [](double v, guint size) {
    return static_cast<guint>(
        std::clamp(std::floor(v + 0.5), 0.0, static_cast<double>(size)));
  };
  const guint left = pixel(box.x, width), top = pixel(box.y, height);
  const guint right =
      std::max(left, std::min(pixel(box.x + box.width, width) + 1, width));
  const guint bottom =
      std::max(top, std::min(pixel(box.y + box.height, height) + 1, height));
  GstVideoRegionOfInterestMeta* roi =
      gst_buffer_add_video_region_of_interest_meta_id(
          buffer, labels.roi_type, left, top, right - left, bottom - top);
  roi->id = static_cast<gint>(o.id);
  roi->parent_id = labels.ParentOf(o.id);
  gst_video_region_of_interest_meta_add_param(
      roi, FitStructure(o, width, height, roi->parent_id));
}

void AppendNumber(std::string& out, double v, const char* format) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  out += buf;
}

void AppendFitJson(std::string& out, const GstStructure* fit) {
  guint id = 0;
  double error = NAN, visible_fraction = NAN;
  gst_structure_get_uint(fit, "id", &id);
  gst_structure_get_double(fit, "error", &error);
  gst_structure_get_double(fit, "visible-fraction", &visible_fraction);
  const gchar* state = gst_structure_get_string(fit, "state");
  out += "{\"id\": " + std::to_string(id) + ", \"state\": ";
  AppendJsonString(out, state != nullptr ? state : "unknown");
  out += ", \"error\": ";
  AppendNumber(out, error, "%.6g");
  out += ", \"visible_fraction\": ";
  AppendNumber(out, visible_fraction, "%.6g");
  out += ", \"points\": [";
  const GValue* points = gst_structure_get_value(fit, "points");
  const guint n = points != nullptr ? gst_value_array_get_size(points) / 2 : 0;
  for (guint k = 0; k < n; k++) {
    out += k > 0 ? ", [" : "[";
    AppendNumber(out,
                 g_value_get_double(gst_value_array_get_value(points, 2 * k)),
                 "%.3f");
    out += ", ";
    AppendNumber(
        out, g_value_get_double(gst_value_array_get_value(points, 2 * k + 1)),
        "%.3f");
    out += "]";
  }
  out += "], \"visible\": [";
  const GValue* visible = gst_structure_get_value(fit, "point-visible");
  const guint nv = visible != nullptr ? gst_value_array_get_size(visible) : 0;
  for (guint k = 0; k < nv; k++) {
    if (k > 0) out += ", ";
    out += g_value_get_uint(gst_value_array_get_value(visible, k)) != 0 ? '1'
                                                                       : '0';
  }
  out += "]}";
}

template <typename T>
void SetDoubleArray(GstStructure* s, const char* field, const T* values,
                    guint n) {
  GValue array = G_VALUE_INIT;
  g_value_init(&array, GST_TYPE_ARRAY);
  for (guint k = 0; k < n; k++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, G_TYPE_DOUBLE);
    g_value_set_double(&v, values[k]);
    gst_value_array_append_and_take_value(&array, &v);
  }
  gst_structure_take_value(s, field, &array);
}

}  // namespace

bool IsOwnRoi(GstVideoRegionOfInterestMeta* roi) {
  return gst_video_region_of_interest_meta_get_param(roi, kFitStructureName) !=
         nullptr;
}

int FitLabels::ParentOf(guint id) const {
  for (const TrackParent& p : parents)
    if (p.track_id == static_cast<int>(id)) return p.parent_id;
  return -1;
}

Box PointsBox(const GstAamFitObject& o) {
  if (o.n_points == 0) return {};
  double x0 = o.points[0], x1 = x0, y0 = o.points[1], y1 = y0;
  for (guint k = 1; k < o.n_points; k++) {
    x0 = std::min<double>(x0, o.points[2 * k]);
    x1 = std::max<double>(x1, o.points[2 * k]);
    y0 = std::min<double>(y0, o.points[2 * k + 1]);
    y1 = std::max<double>(y1, o.points[2 * k + 1]);
  }
  return {x0, y0, x1 - x0, y1 - y0};
}

void RemoveFitMetas(GstBuffer* buffer) {
  gst_buffer_foreach_meta(buffer, RemoveOwn, nullptr);
}

GstAamFitMeta* AttachFits(GstBuffer* buffer, guint width, guint height,
                          GBytes* triangles,
                          const std::vector<TrackedObject>& objects,
                          const FitLabels& labels, std::vector<float>& scratch) {
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(buffer, width, height, triangles);
  for (const TrackedObject& obj : objects) {
    const Shape& shape = obj.fit.shape_in_image;
    const guint n = static_cast<guint>(shape.cols());
    scratch.resize(2 * n);
    for (guint k = 0; k < n; k++) {
      scratch[2 * k] = static_cast<float>(shape(0, k));
      scratch[2 * k + 1] = static_cast<float>(shape(1, k));
    }
    const Eigen::VectorXd& c = obj.fit.state.params;
    GstAamFitObject* o = gst_aam_fit_meta_add_object(
        meta, static_cast<guint>(obj.id), ToFitState(obj.state), n,
        scratch.data(), static_cast<guint>(c.size()), c.data());
    const Similarity& pose = obj.fit.state.image_from_model;
    o->scale = pose.scale();
    o->rotation = pose.rotation();
    o->tx = pose.tx;
    o->ty = pose.ty;
    o->error = obj.fit.error;
    o->error_threshold = obj.fit.error_threshold;
    o->iterations = static_cast<guint>(obj.fit.total_iterations());
    o->converged = obj.fit.termination == Termination::kConverged;
    o->visible_fraction = obj.fit.visible_fraction;
    // Every point starts visible (gst_aam_fit_meta_add_object); a fit
    // always holds one flag per landmark.
    if (obj.fit.point_visible.size() == n && o->point_visible != nullptr)
      std::copy(obj.fit.point_visible.begin(), obj.fit.point_visible.end(),
                o->point_visible);
  }
  for (guint i = 0; i < meta->n_objects; i++) {
    const GstAamFitObject& o = meta->objects[i];
    if (o.state != GST_AAM_FIT_STATE_LOST && o.n_points > 0)
      AddRoiMeta(buffer, o, width, height, labels);
  }
  return meta;
}

GstStructure* FitStructure(const GstAamFitObject& o, guint frame_width,
                           guint frame_height, int parent_id) {
  GstStructure* s = gst_structure_new(
      kFitStructureName, "id", G_TYPE_UINT, o.id, "state", G_TYPE_STRING,
      gst_aam_fit_state_get_name(o.state), "error", G_TYPE_DOUBLE, o.error,
      "converged", G_TYPE_BOOLEAN, o.converged, "iterations", G_TYPE_UINT,
      o.iterations, "frame-width", G_TYPE_UINT, frame_width, "frame-height",
      G_TYPE_UINT, frame_height, "parent-id", G_TYPE_INT, parent_id, "scale",
      G_TYPE_DOUBLE, o.scale, "rotation", G_TYPE_DOUBLE, o.rotation, "tx",
      G_TYPE_DOUBLE, o.tx, "ty", G_TYPE_DOUBLE, o.ty, nullptr);
  SetDoubleArray(s, "points", o.points, 2 * o.n_points);
  SetDoubleArray(s, "params", o.params, o.n_params);
  gst_structure_set(s, "visible-fraction", G_TYPE_DOUBLE, o.visible_fraction,
                    nullptr);
  // One flag per landmark (1 visible, 0 occluded), as the points.
  GValue visible = G_VALUE_INIT;
  g_value_init(&visible, GST_TYPE_ARRAY);
  for (guint k = 0; k < o.n_points; k++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, G_TYPE_UINT);
    g_value_set_uint(&v, o.point_visible != nullptr ? o.point_visible[k] : 1u);
    gst_value_array_append_and_take_value(&visible, &v);
  }
  gst_structure_take_value(s, "point-visible", &visible);
  return s;
}

void SetObjects(GstStructure* s, const GstAamFitMeta& meta,
                const FitLabels* labels) {
  GValue list = G_VALUE_INIT;
  g_value_init(&list, GST_TYPE_LIST);
  for (guint i = 0; i < meta.n_objects; i++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, GST_TYPE_STRUCTURE);
    const GstAamFitObject& o = meta.objects[i];
    g_value_take_boxed(&v, FitStructure(o, meta.width, meta.height,
                                        labels ? labels->ParentOf(o.id) : -1));
    gst_value_list_append_and_take_value(&list, &v);
  }
  gst_structure_take_value(s, "objects", &list);
}

const char* FitSearchName(GstAamFitSearch s) {
  switch (s) {
    case GST_AAM_FIT_SEARCH_NONE: return "tracked";
    case GST_AAM_FIT_SEARCH_SEARCHED: return "searched";
    case GST_AAM_FIT_SEARCH_TRUNCATED: return "truncated";
    case GST_AAM_FIT_SEARCH_SKIPPED: return "skipped";
  }
  return "tracked";
}

GstStructure* TrackMessageStructure(const GstAamFitMeta& meta,
                                    GstBuffer* buffer,
                                    const GstSegment& segment,
                                    const FitLabels& labels) {
  const GstClockTime pts = GST_BUFFER_PTS(buffer);
  GstStructure* s = gst_structure_new(
      kMessageName, "timestamp", G_TYPE_UINT64, pts, "stream-time",
      G_TYPE_UINT64, gst_segment_to_stream_time(&segment, GST_FORMAT_TIME, pts),
      "running-time", G_TYPE_UINT64,
      gst_segment_to_running_time(&segment, GST_FORMAT_TIME, pts), "duration",
      G_TYPE_UINT64, GST_BUFFER_DURATION(buffer), "class", G_TYPE_STRING,
      g_quark_to_string(labels.roi_type), "search", G_TYPE_STRING,
      FitSearchName(meta.search), nullptr);
  SetObjects(s, meta, &labels);
  guint n_triangles = 0;
  const guint32* triangles = gst_aam_fit_meta_get_triangles(&meta, &n_triangles);
  GValue array = G_VALUE_INIT;
  g_value_init(&array, GST_TYPE_ARRAY);
  for (guint k = 0; k < 3 * n_triangles; k++) {
    GValue v = G_VALUE_INIT;
    g_value_init(&v, G_TYPE_UINT);
    g_value_set_uint(&v, triangles[k]);
    gst_value_array_append_and_take_value(&array, &v);
  }
  gst_structure_take_value(s, "triangles", &array);
  return s;
}

void AppendJsonString(std::string& out, std::string_view text) {
  // Bytes from the outside (file names above all) need not be UTF-8; JSON
  // must be. g_utf8_make_valid puts U+FFFD where a sequence is invalid, so
  // the line stays valid and the rest of the text readable.
  gchar* valid = g_utf8_make_valid(text.data(), static_cast<gssize>(text.size()));
  out += '"';
  for (const gchar* p = valid; *p != '\0'; p++) {
    const unsigned char c = static_cast<unsigned char>(*p);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  out += '"';
  g_free(valid);
}

std::string ObjectsJson(const GstStructure* s) {
  std::string out = "[";
  const GValue* list = gst_structure_get_value(s, "objects");
  const guint n = list != nullptr ? gst_value_list_get_size(list) : 0;
  for (guint i = 0; i < n; i++) {
    if (i > 0) out += ", ";
    AppendFitJson(out,
                  gst_value_get_structure(gst_value_list_get_value(list, i)));
  }
  out += "]";
  return out;
}

}  // namespace aam::gst
