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

// An occluded landmark (point_visible 0) is drawn as a hollow ring of
// this radius and 1 pixel wide, a visible one as a filled dot: the ring's
// centre keeps the frame's pixels even where the dots are tiny.
int OccludedRadius(const DrawStyle& style) {
  return std::max(style.point_radius, 2);
}

bool PointVisible(const GstAamFitObject& o, guint k) {
  return o.point_visible == nullptr || o.point_visible[k] != 0;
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
      GST_VIDEO_FORMAT_INFO_HAS_PALETTE(finfo) ||
      GST_VIDEO_FORMAT_INFO_IS_TILED(finfo))
    return false;
  if (GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    const int pstride = GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0);
    return GST_VIDEO_FORMAT_INFO_N_PLANES(finfo) == 1 &&
           (pstride == 3 || pstride == 4);
  }
  if (GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo))
    return GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0) == 1;
  if (!GST_VIDEO_FORMAT_INFO_IS_YUV(finfo) ||
      GST_VIDEO_FORMAT_INFO_N_COMPONENTS(finfo) < 3)
    return false;
  // Y, U and V each a whole byte of its sample.
  for (int c = 0; c < 3; c++) {
    if (GST_VIDEO_FORMAT_INFO_DEPTH(finfo, c) != 8 ||
        GST_VIDEO_FORMAT_INFO_SHIFT(finfo, c) != 0 ||
        GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, c) < 1)
      return false;
  }
  return true;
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

YuvColour YuvColourFor(const GstVideoInfo& info, uint32_t argb) {
  gdouble kr = kLumaR, kb = kLumaB;
  if (!gst_video_color_matrix_get_Kr_Kb(info.colorimetry.matrix, &kr, &kb)) {
    kr = kLumaR;
    kb = kLumaB;
  }
  gint offset[GST_VIDEO_MAX_COMPONENTS] = {};
  gint scale[GST_VIDEO_MAX_COMPONENTS] = {};
  gst_video_color_range_offsets(info.colorimetry.range, info.finfo, offset,
                                scale);
  const double r = ((argb >> 16) & 0xff) / 255.0,
               g = ((argb >> 8) & 0xff) / 255.0, b = (argb & 0xff) / 255.0;
  const double y = kr * r + (1 - kr - kb) * g + kb * b;
  const double cb = (b - y) / (2 * (1 - kb)), cr = (r - y) / (2 * (1 - kr));
  const auto byte = [](double v) {
    return static_cast<uint8_t>(std::clamp<long>(std::lround(v), 0, 255));
  };
  return {byte(offset[0] + scale[0] * y), byte(offset[1] + scale[1] * cb),
          byte(offset[2] + scale[2] * cr)};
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
        if (PointVisible(o, k)) {
          cv::circle(image, ToFixed(o, k, origin),
                     static_cast<int>(style.point_radius * kSubpixelOne),
                     colour, cv::FILLED, cv::LINE_AA, kSubpixelShift);
        } else {
          cv::circle(image, ToFixed(o, k, origin),
                     static_cast<int>(OccludedRadius(style) * kSubpixelOne),
                     colour, 1, cv::LINE_AA, kSubpixelShift);
        }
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
  for (guint i = 0; i < meta.n_objects; i++) {
    const GstAamFitObject& o = meta.objects[i];
    if (!Visible(o)) continue;
    const double margin =
        std::max({style.point_radius, OccludedRadius(style),
                  style.line_thickness}) +
        2;
    cv::Rect2d box = PointsRect(o);
    box.x -= margin;
    box.y -= margin;
    box.width += 2 * margin;
    box.height += 2 * margin;
    if (style.id) {
      // The id is written above the box's top-left corner (at least four
      // digits wide; an id fits the small-string buffer, no allocation).
      const cv::Size text = cv::getTextSize(
          std::to_string(std::max(o.id, 1000u)), kFont, kFontScale, 1, nullptr);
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

namespace {

// p + (value - p) * a / 255, rounded: exact for a = 0 (p unchanged) and
// a = 255 (value), branch-free. The sum is at most 255 * 255 + 127, where
// (x + 1 + (x >> 8)) >> 8 is x / 255.
// Computed in 16 bits (8 lanes per SSE2 vector once vectorised).
inline guint8 Blend(guint8 p, guint8 value, guint8 a) {
  const auto x = static_cast<uint16_t>(
      static_cast<uint16_t>(p * static_cast<uint16_t>(255 - a)) +
      static_cast<uint16_t>(value * a) + 127);
  return static_cast<guint8>(static_cast<uint16_t>(x + 1 + (x >> 8)) >> 8);
}

// Component `comp` (full resolution) of `frame` blended towards `value` by
// `coverage` (one byte per pixel, frame coordinates) over `area`.
void BlendFull(GstVideoFrame* frame, int comp, guint8 value,
               const cv::Mat& coverage, const cv::Rect& area) {
  guint8* data = GST_VIDEO_FRAME_COMP_DATA(frame, comp);
  const int stride = GST_VIDEO_FRAME_COMP_STRIDE(frame, comp);
  const int ps = GST_VIDEO_FRAME_COMP_PSTRIDE(frame, comp);
  // Locals: stores through guint8* may alias anything, `area` included.
  const int x0 = area.x, y0 = area.y, width = area.width, height = area.height;
  for (int y = y0; y < y0 + height; y++) {
    const uchar* m = coverage.ptr<uchar>(y) + x0;
    guint8* row = data + static_cast<ptrdiff_t>(y) * stride +
                  static_cast<ptrdiff_t>(x0) * ps;
    if (ps == 1) {  // planar: contiguous, vectorised
      for (int i = 0; i < width; i++) row[i] = Blend(row[i], value, m[i]);
    } else {
      for (int i = 0; i < width; i++)
        row[i * ps] = Blend(row[i * ps], value, m[i]);
    }
  }
}

// Samples of one chroma row blended towards `value` by `alpha`, n of them
// from `row` (pixel stride `ps`).
void BlendRow(guint8* row, int ps, guint8 value, const uchar* alpha, int n) {
  if (ps == 1) {  // planar: contiguous, vectorised
    for (int i = 0; i < n; i++) row[i] = Blend(row[i], value, alpha[i]);
  } else {
    for (int i = 0; i < n; i++) row[i * ps] = Blend(row[i * ps], value, alpha[i]);
  }
}

// The U and V samples (subsampled by 2 horizontally and 2^HS vertically,
// HS <= 1) blended towards (u, v), each by the largest coverage of the luma
// pixels it spans (a block cut by the frame's right or bottom edge spans
// fewer). A row's coverage is reduced once, in chunks on the stack, for U
// and V.
template <int HS>
void BlendChroma(GstVideoFrame* frame, guint8 u, guint8 v,
                 const cv::Mat& coverage, const cv::Rect& area) {
  constexpr int kChunk = 256;
  guint8* du = GST_VIDEO_FRAME_COMP_DATA(frame, GST_VIDEO_COMP_U);
  guint8* dv = GST_VIDEO_FRAME_COMP_DATA(frame, GST_VIDEO_COMP_V);
  const int su = GST_VIDEO_FRAME_COMP_STRIDE(frame, GST_VIDEO_COMP_U);
  const int sv = GST_VIDEO_FRAME_COMP_STRIDE(frame, GST_VIDEO_COMP_V);
  const int pu = GST_VIDEO_FRAME_COMP_PSTRIDE(frame, GST_VIDEO_COMP_U);
  const int pv = GST_VIDEO_FRAME_COMP_PSTRIDE(frame, GST_VIDEO_COMP_V);
  const int x_end = area.x + area.width, y_end = area.y + area.height;
  const int cx0 = area.x >> 1, cy0 = area.y >> HS;
  const int cx_full = x_end >> 1;  // samples whose block is whole
  const int cx1 = (x_end + 1) >> 1;
  const int cy1 = (y_end + (1 << HS) - 1) >> HS;
  uchar alpha[kChunk];
  for (int cy = cy0; cy < cy1; cy++) {
    const int ly = cy << HS;
    const uchar* m0 = coverage.ptr<uchar>(ly);
    const uchar* m1 =
        HS != 0 && ly + 1 < y_end ? coverage.ptr<uchar>(ly + 1) : m0;
    guint8* ru = du + static_cast<ptrdiff_t>(cy) * su;
    guint8* rv = dv + static_cast<ptrdiff_t>(cy) * sv;
    for (int c = cx0; c < cx1; c += kChunk) {
      const int n = std::min(kChunk, cx1 - c);
      const int full = std::clamp(cx_full - c, 0, n);
      const uchar* a0 = m0 + 2 * c;
      const uchar* a1 = m1 + 2 * c;
      for (int i = 0; i < full; i++)
        alpha[i] = std::max(std::max(a0[2 * i], a0[2 * i + 1]),
                            std::max(a1[2 * i], a1[2 * i + 1]));
      if (full < n)  // the last, cut block: one luma column
        alpha[full] = std::max(a0[2 * full], a1[2 * full]);
      BlendRow(ru + static_cast<ptrdiff_t>(c) * pu, pu, u, alpha, n);
      BlendRow(rv + static_cast<ptrdiff_t>(c) * pv, pv, v, alpha, n);
    }
  }
}

// Any subsampling (e.g. Y41B, YUV9): component `comp` blended sample by
// sample, each by the largest coverage of the luma pixels it spans.
void BlendComponentAnySub(GstVideoFrame* frame, int comp, guint8 value,
                          const cv::Mat& coverage, const cv::Rect& area) {
  const GstVideoFormatInfo* finfo = frame->info.finfo;
  const int ws = GST_VIDEO_FORMAT_INFO_W_SUB(finfo, comp);
  const int hs = GST_VIDEO_FORMAT_INFO_H_SUB(finfo, comp);
  guint8* data = GST_VIDEO_FRAME_COMP_DATA(frame, comp);
  const int stride = GST_VIDEO_FRAME_COMP_STRIDE(frame, comp);
  const int ps = GST_VIDEO_FRAME_COMP_PSTRIDE(frame, comp);
  const int x_end = area.x + area.width, y_end = area.y + area.height;
  const int cx1 = GST_VIDEO_FORMAT_INFO_SCALE_WIDTH(finfo, comp, x_end);
  const int cy1 = GST_VIDEO_FORMAT_INFO_SCALE_HEIGHT(finfo, comp, y_end);
  for (int cy = area.y >> hs; cy < cy1; cy++) {
    const int ly0 = cy << hs, ly1 = std::min(ly0 + (1 << hs), y_end);
    guint8* row = data + static_cast<ptrdiff_t>(cy) * stride;
    for (int cx = area.x >> ws; cx < cx1; cx++) {
      const int lx0 = cx << ws, lx1 = std::min(lx0 + (1 << ws), x_end);
      int a = 0;
      for (int ly = ly0; ly < ly1; ly++) {
        const uchar* m = coverage.ptr<uchar>(ly);
        for (int lx = lx0; lx < lx1; lx++) a = std::max<int>(a, m[lx]);
      }
      row[cx * ps] = Blend(row[cx * ps], value, static_cast<guint8>(a));
    }
  }
}

// Every YUV component blended (see DrawFitsInPlace); `area` is inside the
// frame and aligned to the chroma blocks.
void BlendYuv(GstVideoFrame* frame, const YuvColour& colour,
              const cv::Mat& coverage, const cv::Rect& area) {
  const GstVideoFormatInfo* finfo = frame->info.finfo;
  BlendFull(frame, GST_VIDEO_COMP_Y, colour.y, coverage, area);
  const guint ws = GST_VIDEO_FORMAT_INFO_W_SUB(finfo, GST_VIDEO_COMP_U);
  const guint hs = GST_VIDEO_FORMAT_INFO_H_SUB(finfo, GST_VIDEO_COMP_U);
  const bool same = ws == GST_VIDEO_FORMAT_INFO_W_SUB(finfo, GST_VIDEO_COMP_V) &&
                    hs == GST_VIDEO_FORMAT_INFO_H_SUB(finfo, GST_VIDEO_COMP_V);
  if (same && ws == 0 && hs == 0) {  // 4:4:4
    BlendFull(frame, GST_VIDEO_COMP_U, colour.u, coverage, area);
    BlendFull(frame, GST_VIDEO_COMP_V, colour.v, coverage, area);
  } else if (same && ws == 1 && hs == 1) {  // 4:2:0
    BlendChroma<1>(frame, colour.u, colour.v, coverage, area);
  } else if (same && ws == 1 && hs == 0) {  // 4:2:2
    BlendChroma<0>(frame, colour.u, colour.v, coverage, area);
  } else {
    BlendComponentAnySub(frame, GST_VIDEO_COMP_U, colour.u, coverage, area);
    BlendComponentAnySub(frame, GST_VIDEO_COMP_V, colour.v, coverage, area);
  }
}

bool DrawsDirectly(const GstVideoFormatInfo* finfo) {
  return GST_VIDEO_FORMAT_INFO_IS_RGB(finfo) ||
         GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo);
}

}  // namespace

void PrepareInPlace(const GstVideoInfo& info, cv::Mat& coverage) {
  if (DrawsDirectly(info.finfo)) {
    coverage.release();
    return;
  }
  coverage.create(GST_VIDEO_INFO_HEIGHT(&info), GST_VIDEO_INFO_WIDTH(&info),
                  CV_8UC1);
}

void DrawFitsInPlace(const GstAamFitMeta& meta,
                     std::span<const drawing::MeshEdge> edges,
                     const DrawStyle& style, GstVideoFrame* frame,
                     cv::Mat& coverage) {
  const GstVideoFormatInfo* finfo = frame->info.finfo;
  if (DrawsDirectly(finfo)) {
    cv::Mat plane = WrapPlane0(frame);
    DrawFits(meta, edges, style, ColourFor(finfo, style.argb), {0, 0}, plane);
    return;
  }
  const int width = GST_VIDEO_FRAME_WIDTH(frame);
  const int height = GST_VIDEO_FRAME_HEIGHT(frame);
  cv::Rect area = DrawnArea(meta, style) & cv::Rect(0, 0, width, height);
  if (area.empty()) return;
  // Whole chroma blocks, so that every sample blended reads coverage drawn
  // for this frame (the rest of `coverage` holds earlier frames' drawings).
  int bw = 1, bh = 1;
  for (int c = 1; c < 3; c++) {
    bw = std::max(bw, 1 << GST_VIDEO_FORMAT_INFO_W_SUB(finfo, c));
    bh = std::max(bh, 1 << GST_VIDEO_FORMAT_INFO_H_SUB(finfo, c));
  }
  const int x0 = area.x / bw * bw, y0 = area.y / bh * bh;
  const int x1 = std::min(width, (area.x + area.width + bw - 1) / bw * bw);
  const int y1 = std::min(height, (area.y + area.height + bh - 1) / bh * bh);
  area = cv::Rect(x0, y0, x1 - x0, y1 - y0);
  if (coverage.type() != CV_8UC1 || coverage.cols < width ||
      coverage.rows < height)
    coverage.create(height, width, CV_8UC1);
  cv::Mat drawn = coverage(area);
  drawn.setTo(cv::Scalar::all(0));
  DrawFits(meta, edges, style, cv::Scalar::all(255),
           cv::Point2d(area.x, area.y), drawn);
  BlendYuv(frame, YuvColourFor(frame->info, style.argb), coverage, area);
}

}  // namespace aam::gst
