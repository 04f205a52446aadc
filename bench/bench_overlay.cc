// aamoverlay's in-place drawing cost per 640x480 frame, per format: a
// face-sized fit (a 9 x 8 grid of landmarks, 112 triangles, dots, mesh, box
// and id) pushed through the element in a GstHarness, the same buffer every
// iteration. Uses the plugin found on GST_PLUGIN_PATH, so one binary measures
// any build of it:
//   GST_PLUGIN_PATH=build/gst build/bench/bench_overlay --benchmark_repetitions=9
// Formats the plugin refuses are reported as skipped. BM_Passthrough is the
// harness's own cost (a buffer without a meta).
#include <benchmark/benchmark.h>
#include <gst/check/gstharness.h>
#include <gst/video/video.h>
#include <gstaammeta.h>

#include <string>
#include <vector>

namespace {

constexpr int kWidth = 640, kHeight = 480;
constexpr int kCols = 9, kRows = 8;

struct Fit {
  std::vector<float> points;
  std::vector<guint32> triangles;
};

// A grid of landmarks over a 200 x 220 region, two triangles per cell.
const Fit& FaceFit() {
  static const Fit fit = [] {
    Fit f;
    for (int r = 0; r < kRows; r++)
      for (int c = 0; c < kCols; c++) {
        f.points.push_back(220.0f + 25.0f * c + 0.37f * r);
        f.points.push_back(130.0f + 31.0f * r + 0.21f * c);
      }
    for (int r = 0; r + 1 < kRows; r++)
      for (int c = 0; c + 1 < kCols; c++) {
        const guint32 a = r * kCols + c, b = a + 1, d = a + kCols, e = d + 1;
        f.triangles.insert(f.triangles.end(), {a, b, e, a, e, d});
      }
    return f;
  }();
  return fit;
}

GstBuffer* Frame(GstVideoFormat format, bool with_meta) {
  GstVideoInfo info;
  gst_video_info_set_format(&info, format, kWidth, kHeight);
  GstBuffer* buffer = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  gst_buffer_memset(buffer, 0, 100, info.size);
  if (with_meta) {
    const Fit& fit = FaceFit();
    GBytes* triangles = g_bytes_new(
        fit.triangles.data(), fit.triangles.size() * sizeof(guint32));
    GstAamFitMeta* meta =
        gst_buffer_add_aam_fit_meta(buffer, kWidth, kHeight, triangles);
    g_bytes_unref(triangles);
    gst_aam_fit_meta_add_object(meta, 7, GST_AAM_FIT_STATE_TRACKING,
                                kCols * kRows, fit.points.data(), 0, nullptr);
  }
  return buffer;
}

void Run(benchmark::State& state, GstVideoFormat format, bool with_meta) {
  GstHarness* h = gst_harness_new("aamoverlay");
  if (h == nullptr) {
    state.SkipWithError("no aamoverlay (set GST_PLUGIN_PATH)");
    return;
  }
  g_object_set(h->element, "box", TRUE, nullptr);
  const std::string caps = std::string("video/x-raw,format=") +
                           gst_video_format_to_string(format) +
                           ",width=640,height=480,framerate=30/1";
  gst_harness_set_src_caps_str(h, caps.c_str());
  GstBuffer* buffer = Frame(format, with_meta);
  if (gst_harness_push(h, buffer) != GST_FLOW_OK) {
    state.SkipWithError("format refused");
    gst_harness_teardown(h);
    return;
  }
  buffer = gst_harness_pull(h);
  for (auto _ : state) {
    gst_harness_push(h, buffer);
    buffer = gst_harness_pull(h);
    benchmark::DoNotOptimize(buffer);
  }
  gst_buffer_unref(buffer);
  gst_harness_teardown(h);
}

void BM_Overlay(benchmark::State& state, GstVideoFormat format) {
  Run(state, format, true);
}
void BM_Passthrough(benchmark::State& state) {
  Run(state, GST_VIDEO_FORMAT_I420, false);
}

BENCHMARK_CAPTURE(BM_Overlay, GRAY8, GST_VIDEO_FORMAT_GRAY8)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, I420, GST_VIDEO_FORMAT_I420)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, NV12, GST_VIDEO_FORMAT_NV12)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, Y444, GST_VIDEO_FORMAT_Y444)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, YUY2, GST_VIDEO_FORMAT_YUY2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, RGB, GST_VIDEO_FORMAT_RGB)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Overlay, BGRx, GST_VIDEO_FORMAT_BGRx)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Passthrough)->Unit(benchmark::kMicrosecond);

}  // namespace

int main(int argc, char** argv) {
  gst_init(&argc, &argv);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
