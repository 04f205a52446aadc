/* aamoverlay: renders the AAM fits carried by GstAamFitMeta.
 *
 * SPDX-License-Identifier: LGPL-2.1-or-later
 */
// clang-format off
/**
 * SECTION:element-aamoverlay
 *
 * Draws what `aamtrack` found — landmarks, the model's triangle mesh (carried
 * in the meta), the bounding box and the track id — so analysis and
 * rendering stay separate elements. Buffers without a GstAamFitMeta pass
 * untouched.
 *
 * When downstream announces GstVideoOverlayCompositionMeta support in its
 * ALLOCATION query (hardware sinks, compositors), the drawing is attached as
 * a GstVideoOverlayComposition (one premultiplied BGRA rectangle around the
 * fits) and the frame is not written; otherwise it is blended into the frame
 * in place, in colour in every accepted format: packed RGB directly, YUV
 * (planar, semi-planar and packed) as the colour's Y'CbCr under the stream's
 * colour matrix and range (BT.601, BT.709, ...; limited or full), the chroma
 * at its subsampled resolution (a chroma sample takes the largest coverage of
 * the luma pixels it spans). GRAY8 gets the colour's luma.
 *
 * Landmarks the fit flagged occluded (point_visible 0 in the meta: aamtrack
 * robust=true) are drawn as hollow rings (radius max(point-radius, 2), one
 * pixel wide), visible ones as filled dots, in every format and in overlay
 * compositions alike.
 *
 * Objects in state "lost" are not drawn.
 *
 * |[
 * gst-launch-1.0 v4l2src ! videoconvert ! aamtrack model=face.aam ! aamoverlay ! videoconvert ! autovideosink
 * ]|
 */
// clang-format on
#include "gstaamoverlay.h"

#include <gst/video/video.h>
#include <gstaammeta.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <opencv2/core.hpp>
#include <span>
#include <string>

#include "aam_frame_input.h"
#include "gstaamdraw.h"

GST_DEBUG_CATEGORY_STATIC(gst_aam_overlay_debug);
#define GST_CAT_DEFAULT gst_aam_overlay_debug

namespace {

constexpr gboolean kDefaultPoints = TRUE;
constexpr gboolean kDefaultMesh = TRUE;
constexpr gboolean kDefaultBox = FALSE;
constexpr gboolean kDefaultId = TRUE;
constexpr guint kDefaultColor = 0xff00ff00;  // opaque green, ARGB
constexpr int kDefaultPointRadius = 2;
constexpr int kDefaultLineThickness = 1;
constexpr int kMaxPointRadius = 64;
constexpr int kMaxLineThickness = 32;

enum {
  PROP_0,
  PROP_POINTS,
  PROP_MESH,
  PROP_BOX,
  PROP_ID,
  PROP_COLOR,
  PROP_POINT_RADIUS,
  PROP_LINE_THICKNESS,
};

}  // namespace

struct _GstAamOverlay {
  GstVideoFilter parent;
  aam::gst::DrawStyle style;  // guarded by GST_OBJECT_LOCK
  // Set on caps changes and RECONFIGURE (any thread), read by the streaming
  // thread, which then re-asks downstream about overlay compositions.
  gint query_downstream;
  bool attach_composition;  // streaming thread only
  aam::gst::MeshEdgeCache* edges;  // streaming thread only
  // Coverage of the drawing, for blending into YUV frames; sized at
  // set_info (streaming thread only).
  cv::Mat* coverage;
};

#define gst_aam_overlay_parent_class parent_class
G_DEFINE_TYPE(GstAamOverlay, gst_aam_overlay, GST_TYPE_VIDEO_FILTER);
GST_ELEMENT_REGISTER_DEFINE(aamoverlay, "aamoverlay", GST_RANK_NONE,
                            GST_TYPE_AAM_OVERLAY);

#define AAM_OVERLAY_FORMATS                                             \
  "{ GRAY8, I420, YV12, NV12, NV21, YUY2, UYVY, YVYU, Y42B, Y444, RGB, " \
  "BGR, RGBx, BGRx, xRGB, xBGR, RGBA, BGRA, ARGB, ABGR }"

static GstStaticPadTemplate sink_template = GST_STATIC_PAD_TEMPLATE(
    "sink", GST_PAD_SINK, GST_PAD_ALWAYS,
    GST_STATIC_CAPS(GST_VIDEO_CAPS_MAKE(AAM_OVERLAY_FORMATS)));
static GstStaticPadTemplate src_template = GST_STATIC_PAD_TEMPLATE(
    "src", GST_PAD_SRC, GST_PAD_ALWAYS,
    GST_STATIC_CAPS(GST_VIDEO_CAPS_MAKE(AAM_OVERLAY_FORMATS)));

// Asks downstream whether it renders GstVideoOverlayCompositionMeta. An
// in-place GstBaseTransform never queries downstream itself, so we do, once
// per caps.
static bool downstream_supports_composition(GstAamOverlay* self) {
  GstBaseTransform* trans = GST_BASE_TRANSFORM(self);
  GstCaps* caps = gst_pad_get_current_caps(trans->srcpad);
  if (caps == nullptr) return false;
  GstQuery* query = gst_query_new_allocation(caps, FALSE);
  gst_caps_unref(caps);
  bool supported = false;
  if (gst_pad_peer_query(trans->srcpad, query)) {
    supported = gst_query_find_allocation_meta(
        query, GST_VIDEO_OVERLAY_COMPOSITION_META_API_TYPE, nullptr);
  }
  gst_query_unref(query);
  GST_DEBUG_OBJECT(self, "downstream %s overlay compositions",
                   supported ? "renders" : "does not render");
  return supported;
}

// The drawing as one BGRA rectangle covering just the fits.
static GstVideoOverlayRectangle* render_rectangle(
    const GstAamFitMeta& meta, std::span<const aam::drawing::MeshEdge> edges,
    const aam::gst::DrawStyle& style, int width, int height) {
  const cv::Rect area =
      aam::gst::DrawnArea(meta, style) & cv::Rect(0, 0, width, height);
  if (area.empty()) return nullptr;

  GstVideoInfo info;
  gst_video_info_set_format(&info, GST_VIDEO_OVERLAY_COMPOSITION_FORMAT_RGB,
                            area.width, area.height);
  GstBuffer* pixels = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  gst_buffer_add_video_meta_full(pixels, GST_VIDEO_FRAME_FLAG_NONE,
                                 GST_VIDEO_INFO_FORMAT(&info), area.width,
                                 area.height, GST_VIDEO_INFO_N_PLANES(&info),
                                 info.offset, info.stride);
  aam::gst::MappedFrame frame;
  if (!frame.Map(&info, pixels, GST_MAP_WRITE)) {
    gst_buffer_unref(pixels);
    return nullptr;
  }
  cv::Mat image = aam::gst::WrapPlane0(frame.get());
  image.setTo(cv::Scalar::all(0));
  // Anti-aliased drawing over transparent black yields premultiplied alpha
  // if the colour itself is premultiplied.
  const double alpha = ((style.argb >> 24) & 0xff) / 255.0;
  cv::Scalar colour = aam::gst::ColourFor(info.finfo, style.argb);
  const int a = GST_VIDEO_FORMAT_INFO_POFFSET(info.finfo, GST_VIDEO_COMP_A);
  for (int c = 0; c < 4; c++)
    if (c != a) colour[c] *= alpha;
  aam::gst::DrawFits(meta, edges, style, colour, cv::Point2d(area.x, area.y),
                     image);
  frame.Unmap();

  GstVideoOverlayRectangle* rect = gst_video_overlay_rectangle_new_raw(
      pixels, area.x, area.y, area.width, area.height,
      GST_VIDEO_OVERLAY_FORMAT_FLAG_PREMULTIPLIED_ALPHA);
  gst_buffer_unref(pixels);
  return rect;
}

static void attach_composition(GstBuffer* buffer,
                               GstVideoOverlayRectangle* rect) {
  GstVideoOverlayCompositionMeta* existing =
      gst_buffer_get_video_overlay_composition_meta(buffer);
  GstVideoOverlayComposition* comp;
  if (existing != nullptr) {
    // Keep what upstream overlays attached (e.g. textoverlay) under ours.
    comp = gst_video_overlay_composition_copy(existing->overlay);
    gst_video_overlay_composition_add_rectangle(comp, rect);
    gst_buffer_remove_meta(buffer, reinterpret_cast<GstMeta*>(existing));
  } else {
    comp = gst_video_overlay_composition_new(rect);
  }
  gst_buffer_add_video_overlay_composition_meta(buffer, comp);
  gst_video_overlay_composition_unref(comp);
}

static gboolean gst_aam_overlay_set_info(GstVideoFilter* filter,
                                         GstCaps* incaps, GstVideoInfo* in_info,
                                         GstCaps* outcaps,
                                         GstVideoInfo* out_info) {
  (void)incaps;
  (void)outcaps;
  (void)out_info;
  GstAamOverlay* self = GST_AAM_OVERLAY(filter);
  try {
    aam::gst::PrepareInPlace(*in_info, *self->coverage);
  } catch (const std::exception& e) {
    GST_ELEMENT_ERROR(self, RESOURCE, FAILED, (nullptr), ("%s", e.what()));
    return FALSE;
  }
  g_atomic_int_set(&self->query_downstream, TRUE);
  return TRUE;
}

static gboolean gst_aam_overlay_src_event(GstBaseTransform* trans,
                                          GstEvent* event) {
  // A new sink or a changed downstream may render compositions differently.
  if (GST_EVENT_TYPE(event) == GST_EVENT_RECONFIGURE)
    g_atomic_int_set(&GST_AAM_OVERLAY(trans)->query_downstream, TRUE);
  return GST_BASE_TRANSFORM_CLASS(parent_class)->src_event(trans, event);
}

static GstFlowReturn gst_aam_overlay_transform_ip(GstBaseTransform* trans,
                                                  GstBuffer* buffer) {
  GstAamOverlay* self = GST_AAM_OVERLAY(trans);
  GstVideoFilter* filter = GST_VIDEO_FILTER(trans);
  aam::gst::DrawStyle style;
  aam::gst::MappedFrame frame;
  GstAamFitMeta* meta = nullptr;
  std::string why;

  if (G_UNLIKELY(!filter->negotiated)) goto not_negotiated;
  meta = gst_buffer_get_aam_fit_meta(buffer);
  if (meta == nullptr || meta->n_objects == 0) return GST_FLOW_OK;

  GST_OBJECT_LOCK(self);
  style = self->style;
  GST_OBJECT_UNLOCK(self);

  try {
    if (g_atomic_int_compare_and_exchange(&self->query_downstream, TRUE, FALSE))
      self->attach_composition = downstream_supports_composition(self);
    const std::span<const aam::drawing::MeshEdge> edges =
        self->edges->For(*meta);
    if (self->attach_composition) {
      GstVideoOverlayRectangle* rect = render_rectangle(
          *meta, edges, style, GST_VIDEO_INFO_WIDTH(&filter->in_info),
          GST_VIDEO_INFO_HEIGHT(&filter->in_info));
      if (rect != nullptr) {
        attach_composition(buffer, rect);
        gst_video_overlay_rectangle_unref(rect);
      }
      return GST_FLOW_OK;
    }
    if (!frame.Map(&filter->in_info, buffer,
                   GST_MAP_READWRITE | GST_VIDEO_FRAME_MAP_FLAG_NO_REF))
      goto map_failed;
    aam::gst::DrawFitsInPlace(*meta, edges, style, frame.get(),
                              *self->coverage);
  } catch (const std::exception& e) {
    why = e.what();
    goto failed;
  } catch (...) {
    why = "unknown exception";
    goto failed;
  }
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
    GST_ELEMENT_ERROR(self, STREAM, FAILED, ("Drawing the AAM fits failed."),
                      ("%s", why.c_str()));
    return GST_FLOW_ERROR;
  }
}

static void gst_aam_overlay_set_property(GObject* object, guint prop_id,
                                         const GValue* value,
                                         GParamSpec* pspec) {
  GstAamOverlay* self = GST_AAM_OVERLAY(object);
  GST_OBJECT_LOCK(self);
  aam::gst::DrawStyle& s = self->style;
  switch (prop_id) {
    case PROP_POINTS:
      s.points = g_value_get_boolean(value);
      break;
    case PROP_MESH:
      s.mesh = g_value_get_boolean(value);
      break;
    case PROP_BOX:
      s.box = g_value_get_boolean(value);
      break;
    case PROP_ID:
      s.id = g_value_get_boolean(value);
      break;
    case PROP_COLOR:
      s.argb = g_value_get_uint(value);
      break;
    case PROP_POINT_RADIUS:
      s.point_radius = g_value_get_int(value);
      break;
    case PROP_LINE_THICKNESS:
      s.line_thickness = g_value_get_int(value);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
}

static void gst_aam_overlay_get_property(GObject* object, guint prop_id,
                                         GValue* value, GParamSpec* pspec) {
  GstAamOverlay* self = GST_AAM_OVERLAY(object);
  GST_OBJECT_LOCK(self);
  const aam::gst::DrawStyle& s = self->style;
  switch (prop_id) {
    case PROP_POINTS:
      g_value_set_boolean(value, s.points);
      break;
    case PROP_MESH:
      g_value_set_boolean(value, s.mesh);
      break;
    case PROP_BOX:
      g_value_set_boolean(value, s.box);
      break;
    case PROP_ID:
      g_value_set_boolean(value, s.id);
      break;
    case PROP_COLOR:
      g_value_set_uint(value, s.argb);
      break;
    case PROP_POINT_RADIUS:
      g_value_set_int(value, s.point_radius);
      break;
    case PROP_LINE_THICKNESS:
      g_value_set_int(value, s.line_thickness);
      break;
    default:
      G_OBJECT_WARN_INVALID_PROPERTY_ID(object, prop_id, pspec);
      break;
  }
  GST_OBJECT_UNLOCK(self);
}

static void gst_aam_overlay_finalize(GObject* object) {
  GstAamOverlay* self = GST_AAM_OVERLAY(object);
  delete self->edges;
  delete self->coverage;
  G_OBJECT_CLASS(parent_class)->finalize(object);
}

static void gst_aam_overlay_init(GstAamOverlay* self) {
  new (&self->style) aam::gst::DrawStyle();
  self->style.points = kDefaultPoints;
  self->style.mesh = kDefaultMesh;
  self->style.box = kDefaultBox;
  self->style.id = kDefaultId;
  self->style.argb = kDefaultColor;
  self->style.point_radius = kDefaultPointRadius;
  self->style.line_thickness = kDefaultLineThickness;
  self->query_downstream = TRUE;
  self->attach_composition = false;
  self->edges = new aam::gst::MeshEdgeCache();
  self->coverage = new cv::Mat();
  // Rendering a late frame costs little and dropping it would make the
  // overlay flicker; leave QoS to the sink.
  gst_base_transform_set_qos_enabled(GST_BASE_TRANSFORM(self), FALSE);
  gst_base_transform_set_in_place(GST_BASE_TRANSFORM(self), TRUE);
}

static void gst_aam_overlay_class_init(GstAamOverlayClass* klass) {
  GObjectClass* gobject_class = G_OBJECT_CLASS(klass);
  GstElementClass* element_class = GST_ELEMENT_CLASS(klass);
  GstBaseTransformClass* trans_class = GST_BASE_TRANSFORM_CLASS(klass);
  GstVideoFilterClass* filter_class = GST_VIDEO_FILTER_CLASS(klass);
  const auto rw = static_cast<GParamFlags>(
      G_PARAM_READWRITE | G_PARAM_STATIC_STRINGS | GST_PARAM_MUTABLE_PLAYING);

  GST_DEBUG_CATEGORY_INIT(gst_aam_overlay_debug, "aamoverlay", 0,
                          "AAM fit renderer");

  gobject_class->set_property = gst_aam_overlay_set_property;
  gobject_class->get_property = gst_aam_overlay_get_property;
  gobject_class->finalize = gst_aam_overlay_finalize;

  g_object_class_install_property(
      gobject_class, PROP_POINTS,
      g_param_spec_boolean("points", "Points",
                           "Draw the landmarks: visible ones as filled dots, "
                           "those flagged occluded as hollow rings.",
                           kDefaultPoints, rw));
  g_object_class_install_property(
      gobject_class, PROP_MESH,
      g_param_spec_boolean(
          "mesh", "Mesh",
          "Draw the model's triangulation (carried in the meta; "
          "nothing when the meta has none).",
          kDefaultMesh, rw));
  g_object_class_install_property(
      gobject_class, PROP_BOX,
      g_param_spec_boolean("box", "Box", "Draw each fit's bounding box.",
                           kDefaultBox, rw));
  g_object_class_install_property(
      gobject_class, PROP_ID,
      g_param_spec_boolean("id", "Id", "Write each track id above its fit.",
                           kDefaultId, rw));
  g_object_class_install_property(
      gobject_class, PROP_COLOR,
      g_param_spec_uint("color", "Color",
                        "Drawing colour as 0xAARRGGBB, in every format: YUV "
                        "gets its Y'CbCr under the stream's colour matrix and "
                        "range (chroma included), GRAY8 its luma. Alpha is "
                        "used for overlay compositions; blending in place "
                        "draws opaque.",
                        0, G_MAXUINT32, kDefaultColor, rw));
  g_object_class_install_property(
      gobject_class, PROP_POINT_RADIUS,
      g_param_spec_int("point-radius", "Point radius",
                       "Landmark dot radius, pixels (an occluded "
                       "landmark's ring: at least 2).",
                       0, kMaxPointRadius,
                       kDefaultPointRadius, rw));
  g_object_class_install_property(
      gobject_class, PROP_LINE_THICKNESS,
      g_param_spec_int("line-thickness", "Line thickness",
                       "Mesh and box line width, pixels.", 1, kMaxLineThickness,
                       kDefaultLineThickness, rw));

  gst_element_class_set_static_metadata(
      element_class, "AAM overlay", "Filter/Editor/Video",
      "Draws the Active Appearance Model fits of GstAamFitMeta (from "
      "aamtrack): "
      "landmarks (filled dots; hollow rings where the fit flagged the point "
      "occluded), mesh, box and id. Attaches a GstVideoOverlayComposition "
      "when downstream supports it, otherwise blends into the frame "
      "in colour (RGB, YUV planar/semi-planar/packed; luma for GRAY8).",
      "aamtrack developers");
  gst_element_class_add_static_pad_template(element_class, &sink_template);
  gst_element_class_add_static_pad_template(element_class, &src_template);

  trans_class->transform_ip = GST_DEBUG_FUNCPTR(gst_aam_overlay_transform_ip);
  trans_class->src_event = GST_DEBUG_FUNCPTR(gst_aam_overlay_src_event);
  trans_class->transform_ip_on_passthrough = FALSE;
  filter_class->set_info = GST_DEBUG_FUNCPTR(gst_aam_overlay_set_info);
}
