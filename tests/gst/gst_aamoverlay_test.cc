// aamoverlay: blending in place vs attaching an overlay composition (needs no
// tracker: the meta is made by hand).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>
#include <string>
#include <tuple>
#include <vector>
#include <utility>

#include "alloc_counter.h"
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

// --- Colour in every accepted format ---------------------------------------
//
// A triangle whose edge 0-1 is the horizontal line y = kLineY, drawn alone
// (no dots, no id, kThickLine wide) in a colour, into a frame of noise: on the line every
// component must hold the colour (R, G, B bytes; for YUV the Y'CbCr of the
// colour under the stream's matrix and range, chroma included; for GRAY8 its
// luma), and every pixel well away from the triangle must be the input's.

// Every format aamoverlay's pads accept: aamtrack's plus packed 4:2:2 YUV.
const std::vector<GstVideoFormat>& OverlayFormats() {
  static const std::vector<GstVideoFormat> formats = [] {
    std::vector<GstVideoFormat> f = AllFormats();
    f.insert(f.end(), {GST_VIDEO_FORMAT_YUY2, GST_VIDEO_FORMAT_UYVY, GST_VIDEO_FORMAT_YVYU});
    return f;
  }();
  return formats;
}

// A colour and what it must become. The Y'CbCr triples are worked out by
// hand from the standard's Kr, Kb (BT.601: 0.299, 0.114; BT.709: 0.2126,
// 0.0722) and range (limited: Y 16 + 219 Y', C 128 + 224 C; full: 0 + 255 Y',
// 128 + 255 C, clipped), not by the code under test.
struct ColourCase {
  const char* name;
  guint32 argb;
  // Added to YUV caps (range:matrix:transfer:primaries as in GstVideoColorimetry
  // strings); nullptr: the default for the size (BT.601, limited range).
  const char* colorimetry;
  guint8 yuv[3];
  guint8 grey;  // BT.601 full-range luma (GRAY8)
};
const ColourCase kColourCases[] = {
    {"Red601", 0xffff0000, nullptr, {81, 90, 240}, 76},
    {"Green601", 0xff00ff00, nullptr, {145, 54, 34}, 150},
    {"Red709", 0xffff0000, "bt709", {63, 102, 240}, 76},
    {"Green601Full", 0xff00ff00, "1:4:5:4", {150, 44, 21}, 150},
    {"Blue709Full", 0xff0000ff, "1:3:5:1", {18, 255, 116}, 29},
};

constexpr int kLineY = 60;
constexpr gfloat kTriangle[] = {20, kLineY, 150, kLineY, 85, 120};
constexpr int kColourTol = 2;
// Thick enough that the line's centre row is fully covered (an
// anti-aliased 1-pixel line covers no pixel fully): the colour is exact
// there, whatever the noise beneath.
constexpr int kThickLine = 3;
// Pixels further than this outside the triangle's bounding box are not
// drawn (anti-aliasing, chroma blocks and the drawn area's margin included).
constexpr int kUntouchedMargin = 8;

std::string ColourCaps(GstVideoFormat format, const ColourCase& c, int width,
                       int height) {
  std::string caps = CapsFor(format, width, height);
  const GstVideoFormatInfo* finfo = gst_video_format_get_info(format);
  if (c.colorimetry != nullptr && GST_VIDEO_FORMAT_INFO_IS_YUV(finfo))
    caps += std::string(",colorimetry=") + c.colorimetry;
  return caps;
}

// Noise in every byte: a component the overlay must not touch shows.
GstBuffer* NoiseFrame(const GstVideoInfo& info) {
  GstBuffer* buffer = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  GstMapInfo map;
  EXPECT_TRUE(gst_buffer_map(buffer, &map, GST_MAP_WRITE));
  cv::Mat bytes(1, static_cast<int>(map.size), CV_8UC1, map.data);
  cv::RNG rng(4242);
  rng.fill(bytes, cv::RNG::UNIFORM, 0, 256);
  gst_buffer_unmap(buffer, &map);
  return buffer;
}

// Component `c` of the sample covering pixel (x, y).
guint8 Comp(const GstVideoFrame* f, int c, int x, int y) {
  const GstVideoFormatInfo* finfo = f->info.finfo;
  const int cx = GST_VIDEO_FORMAT_INFO_SCALE_WIDTH(finfo, c, x + 1) - 1;
  const int cy = GST_VIDEO_FORMAT_INFO_SCALE_HEIGHT(finfo, c, y + 1) - 1;
  return GST_VIDEO_FRAME_COMP_DATA(f, c)[cy * GST_VIDEO_FRAME_COMP_STRIDE(f, c) +
                                         cx * GST_VIDEO_FRAME_COMP_PSTRIDE(f, c)];
}

// Draws `points` (3, one triangle) in `c` into a noise frame of `format`;
// returns the input (a deep copy) and output, mapped by `in`/`out`.
class OverlayRun {
 public:
  OverlayRun(GstVideoFormat format, const ColourCase& c, int width, int height,
             const gfloat* points) {
    h_ = gst_harness_new("aamoverlay");
    const std::string caps = ColourCaps(format, c, width, height);
    gst_harness_set_src_caps_str(h_, caps.c_str());
    g_object_set(h_->element, "points", FALSE, "id", FALSE, "color", c.argb,
                 "line-thickness", kThickLine, nullptr);
    GstCaps* parsed = gst_caps_from_string(caps.c_str());
    EXPECT_TRUE(gst_video_info_from_caps(&info_, parsed));
    gst_caps_unref(parsed);
    GstBuffer* buffer = NoiseFrame(info_);
    static const guint32 indices[] = {0, 1, 2};
    GBytes* triangles = g_bytes_new_static(indices, sizeof(indices));
    GstAamFitMeta* meta =
        gst_buffer_add_aam_fit_meta(buffer, width, height, triangles);
    g_bytes_unref(triangles);
    gst_aam_fit_meta_add_object(meta, 1, GST_AAM_FIT_STATE_TRACKING, 3, points,
                                0, nullptr);
    in_buffer_ = gst_buffer_copy_deep(buffer);
    flow_ = gst_harness_push(h_, buffer);
    if (flow_ == GST_FLOW_OK) out_buffer_ = gst_harness_pull(h_);
    if (out_buffer_ != nullptr) {
      mapped_ = gst_video_frame_map(&in, &info_, in_buffer_, GST_MAP_READ) &&
                gst_video_frame_map(&out, &info_, out_buffer_, GST_MAP_READ);
    }
  }
  ~OverlayRun() {
    if (mapped_) {
      gst_video_frame_unmap(&in);
      gst_video_frame_unmap(&out);
    }
    gst_clear_buffer(&in_buffer_);
    gst_clear_buffer(&out_buffer_);
    gst_harness_teardown(h_);
  }
  bool ok() const { return flow_ == GST_FLOW_OK && mapped_; }
  GstFlowReturn flow() const { return flow_; }

  GstVideoFrame in{}, out{};

 private:
  GstHarness* h_ = nullptr;
  GstVideoInfo info_{};
  GstBuffer* in_buffer_ = nullptr;
  GstBuffer* out_buffer_ = nullptr;
  GstFlowReturn flow_ = GST_FLOW_ERROR;
  bool mapped_ = false;
};

// The colour at (x, y) of `out`, every component checked.
void ExpectColourAt(const GstVideoFrame* out, const ColourCase& c, int x,
                    int y) {
  const GstVideoFormatInfo* finfo = out->info.finfo;
  if (GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    EXPECT_NEAR(Comp(out, GST_VIDEO_COMP_R, x, y), (c.argb >> 16) & 0xff,
                kColourTol)
        << "R at (" << x << ", " << y << ")";
    EXPECT_NEAR(Comp(out, GST_VIDEO_COMP_G, x, y), (c.argb >> 8) & 0xff,
                kColourTol)
        << "G at (" << x << ", " << y << ")";
    EXPECT_NEAR(Comp(out, GST_VIDEO_COMP_B, x, y), c.argb & 0xff, kColourTol)
        << "B at (" << x << ", " << y << ")";
    if (GST_VIDEO_FORMAT_INFO_HAS_ALPHA(finfo)) {
      EXPECT_EQ(Comp(out, GST_VIDEO_COMP_A, x, y), 255)
          << "A at (" << x << ", " << y << ")";
    }
  } else if (GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo)) {
    EXPECT_NEAR(Comp(out, 0, x, y), c.grey, kColourTol)
        << "grey at (" << x << ", " << y << ")";
  } else {
    static const char* kNames[] = {"Y", "U", "V"};
    for (int k = 0; k < 3; k++)
      EXPECT_NEAR(Comp(out, k, x, y), c.yuv[k], kColourTol)
          << kNames[k] << " at (" << x << ", " << y << ")";
  }
}

// Pixels outside `keep_out` (frame pixels) are unchanged in every component.
void ExpectUntouchedOutside(const GstVideoFrame* in, const GstVideoFrame* out,
                            cv::Rect keep_out) {
  const int n = GST_VIDEO_FRAME_N_COMPONENTS(out);
  int changed = 0;
  for (int y = 0; y < GST_VIDEO_FRAME_HEIGHT(out); y++)
    for (int x = 0; x < GST_VIDEO_FRAME_WIDTH(out); x++) {
      if (keep_out.contains({x, y})) continue;
      for (int c = 0; c < n; c++)
        if (Comp(in, c, x, y) != Comp(out, c, x, y) && changed++ < 5)
          ADD_FAILURE() << "component " << c << " at (" << x << ", " << y
                        << ") changed";
    }
  EXPECT_EQ(changed, 0);
}

using ColourParam = std::tuple<GstVideoFormat, ColourCase>;

class AamOverlayColour : public ::testing::TestWithParam<ColourParam> {};

TEST_P(AamOverlayColour, LineHasTheColourAndTheRestIsUntouched) {
  const auto& [format, c] = GetParam();
  OverlayRun run(format, c, kWidth, kHeight, kTriangle);
  ASSERT_EQ(run.flow(), GST_FLOW_OK)
      << gst_video_format_to_string(format) << " refused";
  ASSERT_TRUE(run.ok());
  for (int x : {30, 31, 60, 85, 110, 139, 140})
    ExpectColourAt(&run.out, c, x, kLineY);
  // Well away: outside the box, and inside the triangle far from its edges.
  ExpectUntouchedOutside(&run.in, &run.out,
                         cv::Rect(20 - kUntouchedMargin, kLineY - kUntouchedMargin,
                                  130 + 2 * kUntouchedMargin,
                                  60 + 2 * kUntouchedMargin));
  for (int y = 84; y < 96; y++)
    for (int x = 78; x < 92; x++)
      for (int k = 0; k < static_cast<int>(GST_VIDEO_FRAME_N_COMPONENTS(&run.out)); k++)
        ASSERT_EQ(Comp(&run.in, k, x, y), Comp(&run.out, k, x, y))
            << "component " << k << " inside the triangle at (" << x << ", "
            << y << ")";
}

// Odd sizes: the last column and row have chroma samples of their own (a
// 1-pixel block); lines along them get the colour there too.
TEST_P(AamOverlayColour, ColoursTheLastColumnAndRowOfAnOddFrame) {
  const auto& [format, c] = GetParam();
  const GstVideoFormatInfo* finfo = gst_video_format_get_info(format);
  constexpr int kOddW = 75, kOddH = 51;
  const int w = GST_VIDEO_FORMAT_INFO_W_SUB(finfo, 1) > 0 &&
                        GST_VIDEO_FORMAT_INFO_N_PLANES(finfo) == 1
                    ? kOddW + 1  // packed 4:2:2 needs an even width
                    : kOddW;
  const gfloat corner[] = {0, static_cast<gfloat>(kOddH - 1),
                           static_cast<gfloat>(w - 1),
                           static_cast<gfloat>(kOddH - 1),
                           static_cast<gfloat>(w - 1), 0};
  OverlayRun run(format, c, w, kOddH, corner);
  ASSERT_EQ(run.flow(), GST_FLOW_OK);
  ASSERT_TRUE(run.ok());
  ExpectColourAt(&run.out, c, w - 1, kOddH - 1);
  ExpectColourAt(&run.out, c, w / 2, kOddH - 1);
  ExpectColourAt(&run.out, c, w - 1, kOddH / 2);
}

std::string ColourParamName(const ::testing::TestParamInfo<ColourParam>& p) {
  return std::string(gst_video_format_to_string(std::get<0>(p.param))) + "_" +
         std::get<1>(p.param).name;
}

INSTANTIATE_TEST_SUITE_P(EveryFormat, AamOverlayColour,
                         ::testing::Combine(::testing::ValuesIn(OverlayFormats()),
                                            ::testing::ValuesIn(kColourCases)),
                         ColourParamName);

// --- Occluded landmarks ----------------------------------------------------
//
// Two landmarks, one visible and one flagged occluded (point_visible 0, as
// aamtrack robust=true reports a hidden one), drawn alone as dots of radius
// kDotRadius: the visible one is a filled dot (its centre takes the colour),
// the occluded one a hollow ring of that radius (its centre keeps the
// frame's pixels in every component, the ring itself is drawn).
constexpr int kDotRadius = 6;
constexpr int kDotY = 60, kVisibleX = 50, kOccludedX = 120;
constexpr gfloat kTwoDots[] = {kVisibleX, kDotY, kOccludedX, kDotY};

GstBuffer* TwoDotsFrame(const GstVideoInfo& info) {
  GstBuffer* buffer = NoiseFrame(info);
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(buffer, GST_VIDEO_INFO_WIDTH(&info),
                                  GST_VIDEO_INFO_HEIGHT(&info), nullptr);
  GstAamFitObject* o = gst_aam_fit_meta_add_object(
      meta, 1, GST_AAM_FIT_STATE_TRACKING, 2, kTwoDots, 0, nullptr);
  o->point_visible[1] = 0;
  return buffer;
}

GstHarness* TwoDotsHarness(GstVideoFormat format) {
  GstHarness* h = gst_harness_new("aamoverlay");
  g_object_set(h->element, "mesh", FALSE, "id", FALSE, "point-radius",
               kDotRadius, nullptr);
  gst_harness_set_src_caps_str(h, CapsFor(format, kWidth, kHeight).c_str());
  return h;
}

bool SamePixel(const GstVideoFrame* a, const GstVideoFrame* b, int x, int y) {
  for (guint c = 0; c < GST_VIDEO_FRAME_N_COMPONENTS(a); c++)
    if (Comp(a, c, x, y) != Comp(b, c, x, y)) return false;
  return true;
}

class AamOverlayOccluded : public ::testing::TestWithParam<GstVideoFormat> {};

TEST_P(AamOverlayOccluded, OccludedPointIsAHollowRingVisibleOneAFilledDot) {
  const GstVideoFormat format = GetParam();
  GstHarness* h = TwoDotsHarness(format);
  GstVideoInfo info;
  gst_video_info_set_format(&info, format, kWidth, kHeight);
  GstBuffer* in = TwoDotsFrame(info);
  GstBuffer* in_copy = gst_buffer_copy_deep(in);
  ASSERT_EQ(gst_harness_push(h, in), GST_FLOW_OK);
  GstBuffer* out = gst_harness_pull(h);
  ASSERT_NE(out, nullptr);
  GstVideoFrame fin, fout;
  ASSERT_TRUE(gst_video_frame_map(&fin, &info, in_copy, GST_MAP_READ));
  ASSERT_TRUE(gst_video_frame_map(&fout, &info, out, GST_MAP_READ));
  // The visible landmark: a filled dot, the default colour at its centre.
  ExpectColourAt(&fout, kColourCases[1], kVisibleX, kDotY);
  ExpectColourAt(&fout, kColourCases[1], kVisibleX + 2, kDotY + 2);
  // The occluded one: its centre and surroundings untouched (chroma
  // samples spanning them included), its ring drawn.
  for (int dy = -2; dy <= 2; dy++)
    for (int dx = -2; dx <= 2; dx++)
      EXPECT_TRUE(SamePixel(&fin, &fout, kOccludedX + dx, kDotY + dy))
          << "inside the ring at (" << kOccludedX + dx << ", " << kDotY + dy
          << ")";
  for (const auto& [dx, dy] : {std::pair{kDotRadius, 0}, {-kDotRadius, 0},
                               {0, kDotRadius}, {0, -kDotRadius}})
    EXPECT_FALSE(SamePixel(&fin, &fout, kOccludedX + dx, kDotY + dy))
        << "ring not drawn at (" << kOccludedX + dx << ", " << kDotY + dy
        << ")";
  gst_video_frame_unmap(&fin);
  gst_video_frame_unmap(&fout);
  gst_buffer_unref(in_copy);
  gst_buffer_unref(out);
  gst_harness_teardown(h);
}

INSTANTIATE_TEST_SUITE_P(
    EveryFormat, AamOverlayOccluded, ::testing::ValuesIn(OverlayFormats()),
    [](const ::testing::TestParamInfo<GstVideoFormat>& p) {
      return std::string(gst_video_format_to_string(p.param));
    });

// The same in an overlay composition: opaque at the visible dot's centre,
// transparent at the occluded one's, its ring drawn.
TEST(AamOverlayOccludedComposition, OccludedPointIsAHollowRing) {
  GstHarness* h = TwoDotsHarness(GST_VIDEO_FORMAT_NV12);
  gst_harness_add_propose_allocation_meta(
      h, GST_VIDEO_OVERLAY_COMPOSITION_META_API_TYPE, nullptr);
  GstVideoInfo info;
  gst_video_info_set_format(&info, GST_VIDEO_FORMAT_NV12, kWidth, kHeight);
  ASSERT_EQ(gst_harness_push(h, TwoDotsFrame(info)), GST_FLOW_OK);
  GstBuffer* out = gst_harness_pull(h);
  ASSERT_NE(out, nullptr);
  GstVideoOverlayCompositionMeta* cm =
      gst_buffer_get_video_overlay_composition_meta(out);
  ASSERT_NE(cm, nullptr);
  ASSERT_EQ(gst_video_overlay_composition_n_rectangles(cm->overlay), 1u);
  GstVideoOverlayRectangle* rect =
      gst_video_overlay_composition_get_rectangle(cm->overlay, 0);
  gint x = 0, y = 0;
  guint w = 0, hh = 0;
  ASSERT_TRUE(
      gst_video_overlay_rectangle_get_render_rectangle(rect, &x, &y, &w, &hh));
  GstBuffer* pixels = gst_video_overlay_rectangle_get_pixels_unscaled_argb(
      rect, GST_VIDEO_OVERLAY_FORMAT_FLAG_PREMULTIPLIED_ALPHA);
  ASSERT_NE(pixels, nullptr);
  GstVideoMeta* vm = gst_buffer_get_video_meta(pixels);
  ASSERT_NE(vm, nullptr);
  GstVideoInfo argb;
  gst_video_info_set_format(&argb, GST_VIDEO_OVERLAY_COMPOSITION_FORMAT_RGB, 1,
                            1);
  const int a = GST_VIDEO_INFO_COMP_POFFSET(&argb, GST_VIDEO_COMP_A);
  GstMapInfo map;
  ASSERT_TRUE(gst_buffer_map(pixels, &map, GST_MAP_READ));
  const auto alpha = [&](int fx, int fy) {
    EXPECT_TRUE(fx >= x && fx < x + static_cast<int>(w) && fy >= y &&
                fy < y + static_cast<int>(hh))
        << "(" << fx << ", " << fy << ") outside the rectangle";
    return map.data[vm->offset[0] + (fy - y) * vm->stride[0] +
                    (fx - x) * 4 + a];
  };
  EXPECT_EQ(alpha(kVisibleX, kDotY), 255);
  EXPECT_EQ(alpha(kOccludedX, kDotY), 0);
  EXPECT_EQ(alpha(kOccludedX + 2, kDotY + 2), 0);
  EXPECT_GT(alpha(kOccludedX + kDotRadius, kDotY), 100);
  EXPECT_GT(alpha(kOccludedX, kDotY - kDotRadius), 100);
  gst_buffer_unmap(pixels, &map);
  gst_buffer_unref(out);
  gst_harness_teardown(h);
}

// The pad templates list every format above (decoders' YUV included), so
// `decodebin ! aamoverlay` negotiates without a converter.
TEST(AamOverlayCaps, AcceptsEveryFormatDirectly) {
  GstElementFactory* factory = gst_element_factory_find("aamoverlay");
  ASSERT_NE(factory, nullptr);
  for (GstVideoFormat format : OverlayFormats()) {
    GstCaps* caps =
        gst_caps_from_string(CapsFor(format, kWidth, kHeight).c_str());
    EXPECT_TRUE(gst_element_factory_can_sink_all_caps(factory, caps))
        << gst_video_format_to_string(format);
    EXPECT_TRUE(gst_element_factory_can_src_all_caps(factory, caps))
        << gst_video_format_to_string(format);
    gst_caps_unref(caps);
  }
  gst_object_unref(factory);
}

// Drawing in place allocates nothing per frame once the caps are set: the
// coverage mask of the YUV blend is the element's, sized in set_info. A
// frame with a fit costs as many heap allocations as one without (the
// harness's own queueing), counted over steady-state frames. Mesh lines
// only: OpenCV's anti-aliased dots and text allocate inside OpenCV.
class AamOverlayAllocations
    : public ::testing::TestWithParam<GstVideoFormat> {};

TEST_P(AamOverlayAllocations, DrawingAllocatesNothingPerFrame) {
  if (!aam::test::AllocationCountingWorks())
    GTEST_SKIP() << "allocation counting is off under sanitizers";
  constexpr int kFrames = 10;
  const GstVideoFormat format = GetParam();
  GstHarness* h = gst_harness_new("aamoverlay");
  g_object_set(h->element, "points", FALSE, "id", FALSE, nullptr);
  gst_harness_set_src_caps_str(h, CapsFor(format, kWidth, kHeight).c_str());
  GstVideoInfo info;
  gst_video_info_set_format(&info, format, kWidth, kHeight);
  GstBuffer* drawn = NoiseFrame(info);
  static const guint32 indices[] = {0, 1, 2, 0, 2, 3};
  GBytes* triangles = g_bytes_new_static(indices, sizeof(indices));
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(drawn, kWidth, kHeight, triangles);
  g_bytes_unref(triangles);
  gst_aam_fit_meta_add_object(meta, 3, GST_AAM_FIT_STATE_TRACKING, 4, kPoints,
                              0, nullptr);
  GstBuffer* plain = NoiseFrame(info);
  // Pushes `*buffer` kFrames times (getting it back each time); returns the
  // allocations counted.
  const auto count = [&](GstBuffer** buffer) {
    for (int i = 0; i < 3; i++) {  // warm-up: caps, queues, edge cache
      EXPECT_EQ(gst_harness_push(h, *buffer), GST_FLOW_OK);
      *buffer = gst_harness_pull(h);
    }
    aam::test::g_allocations = 0;
    aam::test::g_counting = true;
    for (int i = 0; i < kFrames; i++) {
      gst_harness_push(h, *buffer);
      *buffer = gst_harness_pull(h);
    }
    aam::test::g_counting = false;
    return aam::test::g_allocations.load();
  };
  const long without_fit = count(&plain);
  const long with_fit = count(&drawn);
  EXPECT_EQ(with_fit, without_fit)
      << "allocations over " << kFrames << " frames with a fit drawn";
  // It was drawn.
  GstVideoFrame in, out;
  ASSERT_TRUE(gst_video_frame_map(&in, &info, plain, GST_MAP_READ));
  ASSERT_TRUE(gst_video_frame_map(&out, &info, drawn, GST_MAP_READ));
  EXPECT_NE(Comp(&in, 0, 70, 41), Comp(&out, 0, 70, 41)) << "edge 0-1";
  gst_video_frame_unmap(&in);
  gst_video_frame_unmap(&out);
  gst_buffer_unref(plain);
  gst_buffer_unref(drawn);
  gst_harness_teardown(h);
}

INSTANTIATE_TEST_SUITE_P(
    Formats, AamOverlayAllocations,
    ::testing::Values(GST_VIDEO_FORMAT_I420, GST_VIDEO_FORMAT_NV12,
                      GST_VIDEO_FORMAT_YUY2, GST_VIDEO_FORMAT_Y444,
                      GST_VIDEO_FORMAT_RGB, GST_VIDEO_FORMAT_GRAY8),
    [](const ::testing::TestParamInfo<GstVideoFormat>& p) {
      return std::string(gst_video_format_to_string(p.param));
    });

}  // namespace
}  // namespace aam::gsttest
