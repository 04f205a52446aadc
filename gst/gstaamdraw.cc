#include "gstaamdraw.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "aam_fit_serialise.h"  // PointsBox

namespace aam::gst {
namespace {

using drawing::kSubpixelOne;
using drawing::kSubpixelShift;
constexpr double kFontScale = 0.4;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

bool Visible(const GstAamFitObject& o) {
  return o.state != GST_AAM_FIT_STATE_LOST && o.n_points > 0;
}

cv::Point ToFixed(const GstAamFitObject& o, guint k, cv::Point2d origin) {
  return drawing::Subpixel(o.points[2 * k], o.points[2 * k + 1], origin);
}

cv::Rect2d PointsRect(const GstAamFitObject& o) {
  const Box b = PointsBox(o);
  return {b.x, b.y, b.width, b.height};
}

}  // namespace

bool CanDrawInPlace(GstVideoFormat format) {
  const GstVideoFormatInfo* finfo = gst_video_format_get_info(format);
  if (finfo == nullptr || GST_VIDEO_FORMAT_INFO_BITS(finfo) != 8 ||
      GST_VIDEO_FORMAT_INFO_IS_COMPLEX(finfo) ||
      GST_VIDEO_FORMAT_INFO_HAS_PALETTE(finfo))
    return false;
  if (GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    const int pstride = GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0);
    return GST_VIDEO_FORMAT_INFO_N_PLANES(finfo) == 1 &&
           (pstride == 3 || pstride == 4);
  }
  // Grey and YUV: luma must be its own plane, one byte per pixel.
  return GST_VIDEO_FORMAT_INFO_PLANE(finfo, 0) == 0 &&
         GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0) == 1 &&
         (GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo) ||
          GST_VIDEO_FORMAT_INFO_N_PLANES(finfo) > 1);
}

cv::Scalar ColourFor(const GstVideoFormatInfo* finfo, uint32_t argb) {
  const double a = (argb >> 24) & 0xff, r = (argb >> 16) & 0xff,
               g = (argb >> 8) & 0xff, b = argb & 0xff;
  if (!GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    // The same BT.601 weights aamtrack reads RGB with.
    return cv::Scalar::all(kLumaR * r + kLumaG * g + kLumaB * b);
  }
  // Padding bytes (x) are set to 255 like an opaque alpha.
  cv::Scalar s = cv::Scalar::all(255);
  s[GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_R)] = r;
  s[GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_G)] = g;
  s[GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_B)] = b;
  if (GST_VIDEO_FORMAT_INFO_HAS_ALPHA(finfo))
    s[GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_A)] = a;
  return s;
}

MeshEdgeCache::~MeshEdgeCache() {
  if (triangles_ != nullptr) g_bytes_unref(triangles_);
}

std::span<const drawing::MeshEdge> MeshEdgeCache::For(
    const GstAamFitMeta& meta) {
  if (meta.triangles == triangles_) return edges_;
  // The same triangles in another GBytes (e.g. a meta copied by a
  // transform that rebuilt it): keep the edges, follow the new bytes.
  const bool same = meta.triangles != nullptr && triangles_ != nullptr &&
                    g_bytes_equal(meta.triangles, triangles_);
  if (triangles_ != nullptr) g_bytes_unref(triangles_);
  triangles_ =
      meta.triangles != nullptr ? g_bytes_ref(meta.triangles) : nullptr;
  if (!same) {
    guint n_triangles = 0;
    const guint32* triangles =
        gst_aam_fit_meta_get_triangles(&meta, &n_triangles);
    edges_ = triangles != nullptr ? drawing::MeshEdges(triangles, n_triangles)
                                  : std::vector<drawing::MeshEdge>();
  }
  return edges_;
}

void DrawFits(const GstAamFitMeta& meta,
              std::span<const drawing::MeshEdge> edges, const DrawStyle& style,
              const cv::Scalar& colour, cv::Point2d origin, cv::Mat& image) {
  for (guint i = 0; i < meta.n_objects; i++) {
    const GstAamFitObject& o = meta.objects[i];
    if (!Visible(o)) continue;
    if (style.mesh)
      drawing::DrawMeshEdges(image, edges, o.points, o.n_points, origin, colour,
                             style.line_thickness);
    if (style.points) {
      for (guint k = 0; k < o.n_points; k++) {
        cv::circle(image, ToFixed(o, k, origin),
                   static_cast<int>(style.point_radius * kSubpixelOne), colour,
                   cv::FILLED, cv::LINE_AA, kSubpixelShift);
      }
    }
    const cv::Rect2d box = PointsRect(o);
    if (style.box) {
      const cv::Point tl(
          static_cast<int>(std::lround((box.x - origin.x) * kSubpixelOne)),
          static_cast<int>(std::lround((box.y - origin.y) * kSubpixelOne)));
      const cv::Point br(
          static_cast<int>(std::lround((box.br().x - origin.x) * kSubpixelOne)),
          static_cast<int>(std::lround((box.br().y - origin.y) * kSubpixelOne)));
      cv::rectangle(image, tl, br, colour, style.line_thickness, cv::LINE_8,
                    kSubpixelShift);
    }
    if (style.id) {
      const cv::Point at(static_cast<int>(std::lround(box.x - origin.x)),
                         static_cast<int>(std::lround(box.y - origin.y)) - 3);
      cv::putText(image, std::to_string(o.id), at, kFont, kFontScale, colour, 1,
                  cv::LINE_AA);
    }
  }
}

cv::Rect DrawnArea(const GstAamFitMeta& meta, const DrawStyle& style) {
  cv::Rect2d area;
  bool any = false;
  const cv::Size text = cv::getTextSize("0000", kFont, kFontScale, 1, nullptr);
  for (guint i = 0; i < meta.n_objects; i++) {
    const GstAamFitObject& o = meta.objects[i];
    if (!Visible(o)) continue;
    const double margin =
        std::max(style.point_radius, style.line_thickness) + 2;
    cv::Rect2d box = PointsRect(o);
    box.x -= margin;
    box.y -= margin;
    box.width += 2 * margin;
    box.height += 2 * margin;
    if (style.id) {
      // The id is written above the box's top-left corner.
      const double top = box.y - text.height - 4;
      box.height += box.y - top;
      box.y = top;
      box.width = std::max<double>(box.width, text.width + 2 * margin);
    }
    area = any ? (area | box) : box;
    any = true;
  }
  if (!any) return {};
  const int x0 = static_cast<int>(std::floor(area.x));
  const int y0 = static_cast<int>(std::floor(area.y));
  const int x1 = static_cast<int>(std::ceil(area.br().x));
  const int y1 = static_cast<int>(std::ceil(area.br().y));
  return {x0, y0, x1 - x0, y1 - y0};
}

void DrawFitsInPlace(const GstAamFitMeta& meta,
                     std::span<const drawing::MeshEdge> edges,
                     const DrawStyle& style, GstVideoFrame* frame) {
  cv::Mat plane = WrapPlane0(frame);
  DrawFits(meta, edges, style, ColourFor(frame->info.finfo, style.argb), {0, 0},
           plane);
}

}  // namespace aam::gst
