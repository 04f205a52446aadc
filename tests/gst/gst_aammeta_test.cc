// GstAamFitMeta: API, copy and scale transforms (needs no tracker).
#include <gst/app/gstappsink.h>
#include <gst/app/gstappsrc.h>
#include <gtest/gtest.h>

#include <vector>

#include "gst_test_util.h"

namespace aam::gsttest {
namespace {

constexpr double kTolPx = 1e-4;  // float storage of the points

GBytes* Triangles() {
  static const guint32 indices[] = {0, 1, 2, 0, 2, 3};
  return g_bytes_new_static(indices, sizeof(indices));
}

// A meta with one tracked object of 4 points.
GstAamFitMeta* AddExampleMeta(GstBuffer* buffer) {
  GBytes* triangles = Triangles();
  GstAamFitMeta* meta =
      gst_buffer_add_aam_fit_meta(buffer, 176, 144, triangles);
  g_bytes_unref(triangles);
  const gfloat points[] = {10, 20, 60.5f, 20, 60.5f, 70.25f, 10, 70.25f};
  const gdouble params[] = {0.5, -1.0};
  GstAamFitObject* o = gst_aam_fit_meta_add_object(
      meta, 7, GST_AAM_FIT_STATE_TRACKING, 4, points, 2, params);
  o->scale = 30;
  o->rotation = 0.1;
  o->tx = 35;
  o->ty = 45;
  o->error = 0.25;
  o->error_threshold = 1.5;
  o->iterations = 6;
  o->converged = TRUE;
  o->visible_fraction = 0.75;
  o->point_visible[1] = 0;  // point 1 occluded
  return meta;
}

// The example object's visibility, as AddExampleMeta() set it.
void ExpectExampleVisibility(const GstAamFitObject& o) {
  EXPECT_DOUBLE_EQ(gst_aam_fit_object_get_visible_fraction(&o), 0.75);
  guint n = 0;
  const guint8* flags = gst_aam_fit_object_get_point_visible(&o, &n);
  ASSERT_EQ(n, 4u);
  ASSERT_NE(flags, nullptr);
  EXPECT_EQ(std::vector<int>(flags, flags + n), (std::vector<int>{1, 0, 1, 1}));
}

TEST(GstAamFitMeta, AddGetAndFields) {
  GstBuffer* buffer = gst_buffer_new();
  EXPECT_EQ(gst_buffer_get_aam_fit_meta(buffer), nullptr);
  AddExampleMeta(buffer);
  const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(buffer);
  ASSERT_NE(meta, nullptr);
  EXPECT_EQ(meta->width, 176u);
  EXPECT_EQ(meta->height, 144u);
  ASSERT_EQ(meta->n_objects, 1u);
  const GstAamFitObject& o = meta->objects[0];
  EXPECT_EQ(o.id, 7u);
  EXPECT_STREQ(gst_aam_fit_state_get_name(o.state), "tracking");
  ASSERT_EQ(o.n_points, 4u);
  EXPECT_FLOAT_EQ(o.points[4], 60.5f);
  EXPECT_FLOAT_EQ(o.points[5], 70.25f);
  ASSERT_EQ(o.n_params, 2u);
  EXPECT_DOUBLE_EQ(o.params[1], -1.0);
  guint n_triangles = 0;
  const guint32* t = gst_aam_fit_meta_get_triangles(meta, &n_triangles);
  ASSERT_EQ(n_triangles, 2u);
  EXPECT_EQ(t[5], 3u);
  ExpectExampleVisibility(o);
  EXPECT_EQ(gst_aam_fit_object_get_n_points(&o), 4u);
  gst_buffer_unref(buffer);
}

// A new object is wholly visible until the caller says otherwise; its flags
// follow its points (one per landmark), none for an object without points.
TEST(GstAamFitMeta, NewObjectsAreVisible) {
  GstBuffer* buffer = gst_buffer_new();
  GstAamFitMeta* meta = gst_buffer_add_aam_fit_meta(buffer, 10, 10, nullptr);
  const gfloat p[] = {1, 2, 3, 4, 5, 6};
  GstAamFitObject* o = gst_aam_fit_meta_add_object(
      meta, 1, GST_AAM_FIT_STATE_INITIALISED, 3, p, 0, nullptr);
  EXPECT_DOUBLE_EQ(gst_aam_fit_object_get_visible_fraction(o), 1.0);
  guint n = 0;
  const guint8* flags = gst_aam_fit_object_get_point_visible(o, &n);
  ASSERT_EQ(n, 3u);
  EXPECT_EQ(std::vector<int>(flags, flags + n), (std::vector<int>{1, 1, 1}));
  // Writing the flags does not touch the points they are stored after.
  o->point_visible[2] = 0;
  EXPECT_FLOAT_EQ(o->points[5], 6.0f);
  GstAamFitObject* empty = gst_aam_fit_meta_add_object(
      meta, 2, GST_AAM_FIT_STATE_INITIALISED, 0, nullptr, 0, nullptr);
  n = 99;
  EXPECT_EQ(gst_aam_fit_object_get_point_visible(empty, &n), nullptr);
  EXPECT_EQ(n, 0u);
  EXPECT_EQ(gst_aam_fit_object_get_n_points(empty), 0u);
  gst_buffer_unref(buffer);
}

// The boxed copy owns its flags: they outlive the meta.
TEST(GstAamFitMeta, BoxedCopyCarriesTheVisibility) {
  GstBuffer* buffer = gst_buffer_new();
  GstAamFitMeta* meta = AddExampleMeta(buffer);
  GstAamFitObject* copy = static_cast<GstAamFitObject*>(
      g_boxed_copy(GST_AAM_TYPE_FIT_OBJECT, &meta->objects[0]));
  EXPECT_NE(copy->point_visible, meta->objects[0].point_visible);
  gst_buffer_unref(buffer);
  ExpectExampleVisibility(*copy);
  EXPECT_FLOAT_EQ(copy->points[5], 70.25f);
  g_boxed_free(GST_AAM_TYPE_FIT_OBJECT, copy);
}

TEST(GstAamFitMeta, ManyObjectsGrowTheArray) {
  GstBuffer* buffer = gst_buffer_new();
  GstAamFitMeta* meta = gst_buffer_add_aam_fit_meta(buffer, 10, 10, nullptr);
  for (guint i = 0; i < 20; i++) {
    const gfloat p[] = {static_cast<gfloat>(i), 0};
    gst_aam_fit_meta_add_object(meta, i, GST_AAM_FIT_STATE_INITIALISED, 1, p, 0,
                                nullptr);
  }
  ASSERT_EQ(meta->n_objects, 20u);
  for (guint i = 0; i < 20; i++) EXPECT_FLOAT_EQ(meta->objects[i].points[0], i);
  guint n_triangles = 99;
  EXPECT_EQ(gst_aam_fit_meta_get_triangles(meta, &n_triangles), nullptr);
  EXPECT_EQ(n_triangles, 0u);
  gst_buffer_unref(buffer);
}

TEST(GstAamFitMeta, RegisteredWithVideoSizeOrientationTags) {
  const GType api = GST_AAM_FIT_META_API_TYPE;
  EXPECT_TRUE(gst_meta_api_type_has_tag(
      api, g_quark_from_string(GST_META_TAG_VIDEO_STR)));
  EXPECT_TRUE(gst_meta_api_type_has_tag(
      api, g_quark_from_string(GST_META_TAG_VIDEO_SIZE_STR)));
  EXPECT_TRUE(gst_meta_api_type_has_tag(
      api, g_quark_from_string(GST_META_TAG_VIDEO_ORIENTATION_STR)));
}

TEST(GstAamFitMeta, CopyIsDeepAndSharesTriangles) {
  GstBuffer* buffer = gst_buffer_new();
  GstAamFitMeta* original = AddExampleMeta(buffer);
  GstBuffer* copy = gst_buffer_copy(buffer);
  GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(copy);
  ASSERT_NE(meta, nullptr);
  ASSERT_EQ(meta->n_objects, 1u);
  EXPECT_NE(meta->objects[0].points, original->objects[0].points);
  EXPECT_EQ(meta->triangles, original->triangles);
  EXPECT_EQ(
      MeanDistance(PointsOf(meta->objects[0]), PointsOf(original->objects[0])),
      0.0);
  EXPECT_DOUBLE_EQ(meta->objects[0].params[0], 0.5);
  EXPECT_DOUBLE_EQ(meta->objects[0].error_threshold, 1.5);
  EXPECT_EQ(meta->objects[0].iterations, 6u);
  EXPECT_TRUE(meta->objects[0].converged);
  EXPECT_NE(meta->objects[0].point_visible,
            original->objects[0].point_visible);
  gst_buffer_unref(buffer);
  // The copy outlives the original.
  EXPECT_FLOAT_EQ(meta->objects[0].points[2], 60.5f);
  ExpectExampleVisibility(meta->objects[0]);
  gst_buffer_unref(copy);
}

// Pushes one buffer with the example meta through `launch` (appsrc name=src
// ... appsink name=sink) and returns the output buffer.
GstBuffer* RunThrough(const std::string& launch, const std::string& caps) {
  GError* error = nullptr;
  GstElement* pipeline = gst_parse_launch(launch.c_str(), &error);
  EXPECT_EQ(error, nullptr) << (error ? error->message : "");
  if (pipeline == nullptr) return nullptr;
  GstElement* src = gst_bin_get_by_name(GST_BIN(pipeline), "src");
  GstElement* sink = gst_bin_get_by_name(GST_BIN(pipeline), "sink");
  GstCaps* c = gst_caps_from_string(caps.c_str());
  g_object_set(src, "caps", c, "format", GST_FORMAT_TIME, nullptr);
  gst_caps_unref(c);
  EXPECT_NE(gst_element_set_state(pipeline, GST_STATE_PLAYING),
            GST_STATE_CHANGE_FAILURE);
  cv::Mat grey(144, 176, CV_8UC1, cv::Scalar(100));
  GstBuffer* in = MakeFrame(grey, GST_VIDEO_FORMAT_GRAY8);
  GST_BUFFER_PTS(in) = 0;
  GST_BUFFER_DURATION(in) = GST_SECOND / 25;
  AddExampleMeta(in);
  gst_app_src_push_buffer(GST_APP_SRC(src), in);
  gst_app_src_end_of_stream(GST_APP_SRC(src));
  GstSample* sample =
      gst_app_sink_try_pull_sample(GST_APP_SINK(sink), 10 * GST_SECOND);
  GstBuffer* out = nullptr;
  if (sample != nullptr) {
    out = gst_buffer_ref(gst_sample_get_buffer(sample));
    gst_sample_unref(sample);
  }
  gst_element_set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(src);
  gst_object_unref(sink);
  gst_object_unref(pipeline);
  return out;
}

TEST(GstAamFitMeta, VideoscaleRescalesPoints) {
  GstBuffer* out = RunThrough(
      "appsrc name=src ! videoscale ! video/x-raw,width=352,height=216 ! "
      "appsink name=sink",
      CapsFor(GST_VIDEO_FORMAT_GRAY8, 176, 144));
  ASSERT_NE(out, nullptr);
  const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(out);
  ASSERT_NE(meta, nullptr) << "videoscale dropped the meta";
  EXPECT_EQ(meta->width, 352u);
  EXPECT_EQ(meta->height, 216u);
  ASSERT_EQ(meta->n_objects, 1u);
  const GstAamFitObject& o = meta->objects[0];
  // Pixel centres: x' = sx (x + 0.5) - 0.5 with sx = 2, sy = 1.5.
  const double expected[] = {10, 20, 60.5, 20, 60.5, 70.25, 10, 70.25};
  for (int k = 0; k < 4; k++) {
    EXPECT_NEAR(o.points[2 * k], 2.0 * (expected[2 * k] + 0.5) - 0.5, kTolPx);
    EXPECT_NEAR(o.points[2 * k + 1], 1.5 * (expected[2 * k + 1] + 0.5) - 0.5,
                kTolPx);
  }
  EXPECT_NEAR(o.tx, 2.0 * 35.5 - 0.5, kTolPx);
  EXPECT_NEAR(o.ty, 1.5 * 45.5 - 0.5, kTolPx);
  EXPECT_NEAR(o.scale, 30 * std::sqrt(3.0), kTolPx);
  EXPECT_DOUBLE_EQ(o.rotation, 0.1);
  ExpectExampleVisibility(o);  // not a geometric quantity: unscaled
  guint n_triangles = 0;
  EXPECT_NE(gst_aam_fit_meta_get_triangles(meta, &n_triangles), nullptr);
  EXPECT_EQ(n_triangles, 2u);
  gst_buffer_unref(out);
}

TEST(GstAamFitMeta, VideoconvertKeepsPoints) {
  GstBuffer* out = RunThrough(
      "appsrc name=src ! videoconvert ! video/x-raw,format=I420 ! "
      "appsink name=sink",
      CapsFor(GST_VIDEO_FORMAT_GRAY8, 176, 144));
  ASSERT_NE(out, nullptr);
  const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(out);
  ASSERT_NE(meta, nullptr) << "videoconvert dropped the meta";
  ASSERT_EQ(meta->n_objects, 1u);
  EXPECT_FLOAT_EQ(meta->objects[0].points[4], 60.5f);
  ExpectExampleVisibility(meta->objects[0]);
  gst_buffer_unref(out);
}

}  // namespace
}  // namespace aam::gsttest
