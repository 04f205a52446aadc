// aamoverlay: blending in place vs attaching an overlay composition (needs no
// tracker: the meta is made by hand).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>
#include <utility>

#include "gst_test_util.h"

namespace aam::gsttest {
namespace {

constexpr int kWidth = 176, kHeight = 144;
constexpr guint8 kGreenLuma = 150;  // BT.601 luma of 0xff00ff00, rounded
constexpr int kLumaTol = 1;
// A quadrilateral away from the borders, split in two triangles.
constexpr gfloat kPoints[] = {40, 40, 100, 42, 98, 90, 42, 88};

void AddMeta(GstBuffer* buffer, GstAamFitState state) {
  static const guint32 indices[] = {0, 1, 2, 0, 2, 3};
  GBytes* triangles = g_bytes_new_static(indices, sizeof(indices));
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(buffer, kWidth, kHeight, triangles);
  g_bytes_unref(triangles);
  gst_aam_fit_meta_add_object(meta, 3, state, 4, kPoints, 0, nullptr);
}

class AamOverlay : public ::testing::Test {
 protected:
  void Start(GstVideoFormat format) {
    h_ = gst_harness_new("aamoverlay");
    ASSERT_NE(h_, nullptr);
    gst_harness_set_src_caps_str(h_, CapsFor(format, kWidth, kHeight).c_str());
    format_ = format;
  }
  void TearDown() override {
    gst_clear_buffer(&in_copy_);
    gst_clear_buffer(&out_);
    if (h_ != nullptr) gst_harness_teardown(h_);
  }
  // Pushes a black frame (with a meta in `state`, or none) and pulls it.
  void Run(std::optional<GstAamFitState> state) {
    cv::Mat black(kHeight, kWidth, CV_8UC1, cv::Scalar(0));
    GstBuffer* in = MakeFrame(black, format_);
    if (state) AddMeta(in, *state);
    in_copy_ = gst_buffer_copy_deep(in);
    ASSERT_EQ(gst_harness_push(h_, in), GST_FLOW_OK);
    out_ = gst_harness_pull(h_);
    ASSERT_NE(out_, nullptr);
  }
  // Plane 0 byte at (x, y), component offset `c`.
  guint8 At(GstBuffer* b, int x, int y, int c = 0) {
    GstVideoInfo info;
    gst_video_info_set_format(&info, format_, kWidth, kHeight);
    GstVideoFrame frame;
    EXPECT_TRUE(gst_video_frame_map(&frame, &info, b, GST_MAP_READ));
    const guint8* p =
        static_cast<const guint8*>(GST_VIDEO_FRAME_PLANE_DATA(&frame, 0));
    const guint8 v = p[y * GST_VIDEO_FRAME_PLANE_STRIDE(&frame, 0) +
                       x * GST_VIDEO_FRAME_COMP_PSTRIDE(&frame, 0) + c];
    gst_video_frame_unmap(&frame);
    return v;
  }
  bool SameBytes(GstBuffer* a, GstBuffer* b, guint plane) {
    GstVideoInfo info;
    gst_video_info_set_format(&info, format_, kWidth, kHeight);
    GstVideoFrame fa, fb;
    EXPECT_TRUE(gst_video_frame_map(&fa, &info, a, GST_MAP_READ));
    EXPECT_TRUE(gst_video_frame_map(&fb, &info, b, GST_MAP_READ));
    bool same = true;
    const int stride = GST_VIDEO_FRAME_PLANE_STRIDE(&fa, plane);
    const int row = GST_VIDEO_FRAME_COMP_WIDTH(&fa, plane) *
                    GST_VIDEO_FRAME_COMP_PSTRIDE(&fa, plane);
    const int rows = GST_VIDEO_FRAME_COMP_HEIGHT(&fa, plane);
    for (int y = 0; y < rows && same; y++)
      same = std::memcmp(
                 static_cast<guint8*>(GST_VIDEO_FRAME_PLANE_DATA(&fa, plane)) +
                     y * stride,
                 static_cast<guint8*>(GST_VIDEO_FRAME_PLANE_DATA(&fb, plane)) +
                     y * GST_VIDEO_FRAME_PLANE_STRIDE(&fb, plane),
                 row) == 0;
    gst_video_frame_unmap(&fa);
    gst_video_frame_unmap(&fb);
    return same;
  }

  GstHarness* h_ = nullptr;
  GstVideoFormat format_ = GST_VIDEO_FORMAT_GRAY8;
  GstBuffer* in_copy_ = nullptr;
  GstBuffer* out_ = nullptr;
};

TEST_F(AamOverlay, BlendsLandmarksIntoGray8) {
  Start(GST_VIDEO_FORMAT_GRAY8);
  Run(GST_AAM_FIT_STATE_TRACKING);
  EXPECT_NEAR(At(out_, 40, 40), kGreenLuma, kLumaTol);
  EXPECT_NEAR(At(out_, 98, 90), kGreenLuma, kLumaTol);
  EXPECT_NEAR(At(out_, 70, 41), kGreenLuma, 40) << "mesh edge 0-1";
  EXPECT_EQ(At(out_, 5, 130), 0) << "far from the fit";
  EXPECT_EQ(gst_buffer_get_video_overlay_composition_meta(out_), nullptr);
}

// A square with its centre, each triangle listed so that one or two of its
// edges run from the higher index to the lower, including every outline
// edge (0-1, 1-2, 2-3 and 3-0 belong to one triangle each): every unique
// edge of the mesh must be drawn, whatever order its triangle lists it in.
// Every edge midpoint is a whole pixel, so it lies on the drawn line.
TEST_F(AamOverlay, DrawsEveryEdgeOfTheMesh) {
  constexpr gfloat kMesh[] = {40, 30, 130, 30, 130, 120, 40, 120, 84, 74};
  constexpr guint kMeshPoints = 5;
  static const guint32 kTriangles[] = {1, 0, 4, 2, 1, 4, 3, 2, 4, 0, 3, 4};
  constexpr size_t kUniqueEdges = 8;
  constexpr int kMinEdgeLuma = kGreenLuma / 2;  // AA line through the pixel

  Start(GST_VIDEO_FORMAT_GRAY8);
  g_object_set(h_->element, "points", FALSE, "id", FALSE, nullptr);
  cv::Mat black(kHeight, kWidth, CV_8UC1, cv::Scalar(0));
  GstBuffer* in = MakeFrame(black, GST_VIDEO_FORMAT_GRAY8);
  GBytes* triangles = g_bytes_new_static(kTriangles, sizeof(kTriangles));
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(in, kWidth, kHeight, triangles);
  g_bytes_unref(triangles);
  gst_aam_fit_meta_add_object(meta, 1, GST_AAM_FIT_STATE_TRACKING, kMeshPoints,
                              kMesh, 0, nullptr);
  ASSERT_EQ(gst_harness_push(h_, in), GST_FLOW_OK);
  out_ = gst_harness_pull(h_);
  ASSERT_NE(out_, nullptr);

  std::set<std::pair<guint32, guint32>> edges;
  for (size_t t = 0; t < std::size(kTriangles); t += 3)
    for (size_t e = 0; e < 3; e++)
      edges.insert(std::minmax(kTriangles[t + e],
                               kTriangles[t + (e + 1) % 3]));
  ASSERT_EQ(edges.size(), kUniqueEdges);
  for (const auto& [p, q] : edges) {
    const int x = static_cast<int>(
        std::lround((kMesh[2 * p] + kMesh[2 * q]) / 2));
    const int y = static_cast<int>(
        std::lround((kMesh[2 * p + 1] + kMesh[2 * q + 1]) / 2));
    EXPECT_GE(At(out_, x, y), kMinEdgeLuma)
        << "edge " << p << "-" << q << ": midpoint (" << x << ", " << y
        << ") not drawn";
  }
  EXPECT_EQ(At(out_, 85, 110), 0) << "inside triangle 3-2-4";
}

TEST_F(AamOverlay, BlendsIntoLumaOnlyForI420) {
  Start(GST_VIDEO_FORMAT_I420);
  Run(GST_AAM_FIT_STATE_INITIALISED);
  EXPECT_NEAR(At(out_, 40, 40), kGreenLuma, kLumaTol);
  EXPECT_TRUE(SameBytes(in_copy_, out_, 1));
  EXPECT_TRUE(SameBytes(in_copy_, out_, 2));
}

TEST_F(AamOverlay, BlendsColourIntoBgrx) {
  Start(GST_VIDEO_FORMAT_BGRx);
  Run(GST_AAM_FIT_STATE_TRACKING);
  EXPECT_EQ(At(out_, 40, 40, 0), 0);    // B
  EXPECT_EQ(At(out_, 40, 40, 1), 255);  // G
  EXPECT_EQ(At(out_, 40, 40, 2), 0);    // R
}

TEST_F(AamOverlay, BlendsColourIntoRgb) {
  Start(GST_VIDEO_FORMAT_RGB);
  Run(GST_AAM_FIT_STATE_TRACKING);
  EXPECT_EQ(At(out_, 98, 90, 0), 0);    // R
  EXPECT_EQ(At(out_, 98, 90, 1), 255);  // G
  EXPECT_EQ(At(out_, 98, 90, 2), 0);    // B
}

TEST_F(AamOverlay, LostObjectsAndBuffersWithoutMetaAreUntouched) {
  Start(GST_VIDEO_FORMAT_GRAY8);
  Run(GST_AAM_FIT_STATE_LOST);
  EXPECT_TRUE(SameBytes(in_copy_, out_, 0));
  gst_clear_buffer(&in_copy_);
  gst_clear_buffer(&out_);
  Run(std::nullopt);
  EXPECT_TRUE(SameBytes(in_copy_, out_, 0));
}

TEST_F(AamOverlay, AttachesACompositionWhenDownstreamRendersIt) {
  Start(GST_VIDEO_FORMAT_NV12);
  gst_harness_add_propose_allocation_meta(
      h_, GST_VIDEO_OVERLAY_COMPOSITION_META_API_TYPE, nullptr);
  Run(GST_AAM_FIT_STATE_TRACKING);
  EXPECT_TRUE(SameBytes(in_copy_, out_, 0)) << "the frame must not be drawn";
  GstVideoOverlayCompositionMeta* cm =
      gst_buffer_get_video_overlay_composition_meta(out_);
  ASSERT_NE(cm, nullptr);
  ASSERT_EQ(gst_video_overlay_composition_n_rectangles(cm->overlay), 1u);
  GstVideoOverlayRectangle* rect =
      gst_video_overlay_composition_get_rectangle(cm->overlay, 0);
  gint x = 0, y = 0;
  guint w = 0, h = 0;
  ASSERT_TRUE(
      gst_video_overlay_rectangle_get_render_rectangle(rect, &x, &y, &w, &h));
  for (int k = 0; k < 4; k++) {
    EXPECT_LE(x, kPoints[2 * k]);
    EXPECT_GT(x + static_cast<int>(w), kPoints[2 * k]);
    EXPECT_LE(y, kPoints[2 * k + 1]);
    EXPECT_GT(y + static_cast<int>(h), kPoints[2 * k + 1]);
  }
  EXPECT_LT(w * h, static_cast<guint>(kWidth * kHeight)) << "only the fits";
  // The landmark (40, 40) is opaque green in the premultiplied BGRA pixels.
  GstBuffer* pixels = gst_video_overlay_rectangle_get_pixels_unscaled_argb(
      rect, GST_VIDEO_OVERLAY_FORMAT_FLAG_PREMULTIPLIED_ALPHA);
  ASSERT_NE(pixels, nullptr);
  GstVideoMeta* vm = gst_buffer_get_video_meta(pixels);
  ASSERT_NE(vm, nullptr);
  GstMapInfo map;
  ASSERT_TRUE(gst_buffer_map(pixels, &map, GST_MAP_READ));
  const guint8* px =
      map.data + vm->offset[0] + (40 - y) * vm->stride[0] + (40 - x) * 4;
  GstVideoInfo argb;
  gst_video_info_set_format(&argb, GST_VIDEO_OVERLAY_COMPOSITION_FORMAT_RGB, 1,
                            1);
  EXPECT_EQ(px[GST_VIDEO_INFO_COMP_POFFSET(&argb, GST_VIDEO_COMP_G)], 255);
  EXPECT_EQ(px[GST_VIDEO_INFO_COMP_POFFSET(&argb, GST_VIDEO_COMP_A)], 255);
  EXPECT_EQ(px[GST_VIDEO_INFO_COMP_POFFSET(&argb, GST_VIDEO_COMP_R)], 0);
  gst_buffer_unmap(pixels, &map);
}

TEST_F(AamOverlay, KeepsUpstreamCompositionRectangles) {
  Start(GST_VIDEO_FORMAT_GRAY8);
  gst_harness_add_propose_allocation_meta(
      h_, GST_VIDEO_OVERLAY_COMPOSITION_META_API_TYPE, nullptr);
  cv::Mat black(kHeight, kWidth, CV_8UC1, cv::Scalar(0));
  GstBuffer* in = MakeFrame(black, GST_VIDEO_FORMAT_GRAY8);
  AddMeta(in, GST_AAM_FIT_STATE_TRACKING);
  GstVideoInfo info;
  gst_video_info_set_format(&info, GST_VIDEO_OVERLAY_COMPOSITION_FORMAT_RGB, 8,
                            8);
  GstBuffer* pixels = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  gst_buffer_memset(pixels, 0, 0, info.size);
  gst_buffer_add_video_meta(pixels, GST_VIDEO_FRAME_FLAG_NONE,
                            GST_VIDEO_INFO_FORMAT(&info), 8, 8);
  GstVideoOverlayRectangle* upstream = gst_video_overlay_rectangle_new_raw(
      pixels, 0, 0, 8, 8, GST_VIDEO_OVERLAY_FORMAT_FLAG_NONE);
  gst_buffer_unref(pixels);
  GstVideoOverlayComposition* comp =
      gst_video_overlay_composition_new(upstream);
  gst_video_overlay_rectangle_unref(upstream);
  gst_buffer_add_video_overlay_composition_meta(in, comp);
  gst_video_overlay_composition_unref(comp);
  ASSERT_EQ(gst_harness_push(h_, in), GST_FLOW_OK);
  out_ = gst_harness_pull(h_);
  GstVideoOverlayCompositionMeta* cm =
      gst_buffer_get_video_overlay_composition_meta(out_);
  ASSERT_NE(cm, nullptr);
  EXPECT_EQ(gst_video_overlay_composition_n_rectangles(cm->overlay), 2u);
}

}  // namespace
}  // namespace aam::gsttest
