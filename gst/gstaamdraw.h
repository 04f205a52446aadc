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

// True for the formats DrawFitsInPlace() can draw into: GRAY8, the planar and
// semi-planar 8-bit YUV formats (drawn into luma only) and packed 8-bit RGB
// with 3 or 4 bytes per pixel.
bool CanDrawInPlace(GstVideoFormat format);

// The drawing colour for `image` whose pixels are laid out as `finfo`
// (packed RGB: per-byte components; YUV/grey: the colour's luma).
cv::Scalar ColourFor(const GstVideoFormatInfo* finfo, uint32_t argb);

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
// pixel (0, 0). Allocates nothing large.
void DrawFits(const GstAamFitMeta& meta,
              std::span<const drawing::MeshEdge> edges, const DrawStyle& style,
              const cv::Scalar& colour, cv::Point2d origin, cv::Mat& image);

// Draws into a frame mapped for writing (precondition:
// CanDrawInPlace(GST_VIDEO_FRAME_FORMAT(frame))).
void DrawFitsInPlace(const GstAamFitMeta& meta,
                     std::span<const drawing::MeshEdge> edges,
                     const DrawStyle& style, GstVideoFrame* frame);

// Bounding box, in frame pixels, of everything DrawFits() would touch, or an
// empty rect when there is nothing to draw.
cv::Rect DrawnArea(const GstAamFitMeta& meta, const DrawStyle& style);

}  // namespace aam::gst
