// Drawing AAM fits (landmarks, mesh, box, id) into video frames: shared by
// `aamtrack draw=true` and `aamoverlay`. Internal to the plugin.
#pragma once

#include <gst/video/video.h>
#include <gstaammeta.h>

#include <cstdint>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "aam_frame_input.h"  // WrapPlane0
#include "mesh_drawing.h"

namespace aam::gst {

// What to draw and how. `argb` is 0xAARRGGBB; alpha is honoured only where
// the target has an alpha channel (overlay rectangles).
struct DrawStyle {
  bool points = true;
  bool mesh = true;
  bool box = false;
  bool id = true;
  uint32_t argb = 0xff00ff00;
  int point_radius = 2;    // pixels
  int line_thickness = 1;  // pixels
};

// True for the formats DrawFitsInPlace() can draw into: GRAY8, packed 8-bit
// RGB with 3 or 4 bytes per pixel, and 8-bit YUV whose components are whole
// bytes — planar, semi-planar (NV12/NV21) and packed (YUY2/UYVY/YVYU), any
// chroma subsampling.
bool CanDrawInPlace(GstVideoFormat format);

// The drawing colour for `image` whose pixels are laid out as `finfo`
// (packed RGB: per-byte components; YUV/grey: the colour's BT.601 luma).
cv::Scalar ColourFor(const GstVideoFormatInfo* finfo, uint32_t argb);

// The 0xAARRGGBB colour (alpha ignored) as 8-bit Y'CbCr under the colour
// matrix and range of `info` (gst_video_color_matrix_get_Kr_Kb,
// gst_video_color_range_offsets); BT.601 when the matrix is unknown or RGB.
struct YuvColour {
  uint8_t y = 0, u = 128, v = 128;
};
YuvColour YuvColourFor(const GstVideoInfo& info, uint32_t argb);

// The unique edges of the triangles a meta carries, computed once per
// triangle set: a stream's metas share one GBytes, so a steady stream finds
// its edges by pointer and draws without allocating. Holds a reference to
// the last triangles seen. Not thread-safe (one per streaming thread).
class MeshEdgeCache {
 public:
  MeshEdgeCache() = default;
  MeshEdgeCache(const MeshEdgeCache&) = delete;
  MeshEdgeCache& operator=(const MeshEdgeCache&) = delete;
  ~MeshEdgeCache();
  // The edges of meta.triangles (none when the meta carries none).
  std::span<const drawing::MeshEdge> For(const GstAamFitMeta& meta);

 private:
  GBytes* triangles_ = nullptr;
  std::vector<drawing::MeshEdge> edges_;
};

// Draws the non-lost objects of `meta` into `image` (CV_8UC1/3/4), the mesh
// as `edges` (see MeshEdgeCache); `origin` is the frame position of image
// pixel (0, 0). Visible landmarks are filled dots of style.point_radius,
// occluded ones (point_visible 0) hollow 1-pixel rings of radius
// max(point_radius, 2), whose centre is left as it was. Allocates nothing
// large.
void DrawFits(const GstAamFitMeta& meta,
              std::span<const drawing::MeshEdge> edges, const DrawStyle& style,
              const cv::Scalar& colour, cv::Point2d origin, cv::Mat& image);

// Sizes `coverage`, the scratch DrawFitsInPlace() needs for YUV frames of
// `info` (one byte per luma pixel; released for other formats). Call when
// the caps are set, so that drawing allocates nothing.
void PrepareInPlace(const GstVideoInfo& info, cv::Mat& coverage);

// Draws into a frame mapped for writing (precondition:
// CanDrawInPlace(GST_VIDEO_FRAME_FORMAT(frame))), opaque, anti-aliased.
// Packed RGB and GRAY8 are drawn into directly. YUV: the drawing's coverage
// (0..255) is rendered into `coverage` around the fits, then every component
// is blended towards YuvColourFor(): luma per pixel, chroma per sample with
// the largest coverage of the luma pixels it spans, so thin lines keep their
// hue. `coverage` is (re)sized to the frame only if PrepareInPlace() did
// not size it.
void DrawFitsInPlace(const GstAamFitMeta& meta,
                     std::span<const drawing::MeshEdge> edges,
                     const DrawStyle& style, GstVideoFrame* frame,
                     cv::Mat& coverage);

// Bounding box, in frame pixels, of everything DrawFits() would touch, or an
// empty rect when there is nothing to draw.
cv::Rect DrawnArea(const GstAamFitMeta& meta, const DrawStyle& style);

}  // namespace aam::gst
