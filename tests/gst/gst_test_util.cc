#include "gst_test_util.h"

#include <gst/app/gstappsink.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "test_util.h"

namespace aam::gsttest {
namespace {

class GstEnvironment : public ::testing::Environment {
 public:
  void SetUp() override { gst_init(nullptr, nullptr); }
};

// Registered before main() runs, as gtest requires.
[[maybe_unused]] const auto* const kGstEnvironment =
    ::testing::AddGlobalTestEnvironment(new GstEnvironment);

int PlaneHeight(const GstVideoInfo& info, int plane) {
  gint comp[GST_VIDEO_MAX_COMPONENTS];
  gst_video_format_info_component(info.finfo, plane, comp);
  return GST_VIDEO_FORMAT_INFO_SCALE_HEIGHT(info.finfo, comp[0],
                                            GST_VIDEO_INFO_HEIGHT(&info));
}

}  // namespace

const std::vector<GstVideoFormat>& AllFormats() {
  static const std::vector<GstVideoFormat> formats = {
      GST_VIDEO_FORMAT_GRAY8, GST_VIDEO_FORMAT_I420, GST_VIDEO_FORMAT_YV12,
      GST_VIDEO_FORMAT_NV12,  GST_VIDEO_FORMAT_NV21, GST_VIDEO_FORMAT_Y42B,
      GST_VIDEO_FORMAT_Y444,  GST_VIDEO_FORMAT_RGB,  GST_VIDEO_FORMAT_BGR,
      GST_VIDEO_FORMAT_RGBx,  GST_VIDEO_FORMAT_BGRx, GST_VIDEO_FORMAT_xRGB,
      GST_VIDEO_FORMAT_xBGR,  GST_VIDEO_FORMAT_RGBA, GST_VIDEO_FORMAT_BGRA,
      GST_VIDEO_FORMAT_ARGB,  GST_VIDEO_FORMAT_ABGR,
  };
  return formats;
}

TrainingSet CassetteTrainingSet() {
  TrainingSet training;
  const std::vector<synth::SyntheticImage> views = synth::RenderCassetteTrainingSet({});
  for (size_t i = 0; i < views.size(); i++)
    training.samples.push_back({"view" + std::to_string(i), views[i].image, views[i].points});
  training.topology = synth::CassetteTopology();
  return training;
}

TrainingSet ColourCassetteTrainingSet() {
  TrainingSet training = CassetteTrainingSet();
  for (TrainingSample& sample : training.samples) {
    cv::Mat bgr;
    cv::cvtColor(sample.image, bgr, cv::COLOR_GRAY2BGR);
    sample.image = bgr;
  }
  return training;
}

std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string AamTrackPath() {
  const char* tool = std::getenv("AAM_TRACK");
  return tool != nullptr ? tool : "";
}

const std::string& CassetteModelPath() {
  static std::once_flag once;
  static std::string path;
  std::call_once(once, [] {
    path = ::testing::TempDir() + "/aam_gst_cassette_" +
           std::to_string(::getpid()) + ".aam";
    aam::test::CassetteModel().Save(path);
    // Removed when the test binary exits.
    static const struct Remover {
      ~Remover() { std::remove(path.c_str()); }
    } remover;
  });
  return path;
}

const synth::SyntheticImage& SequenceFrame(int index) {
  static std::mutex mutex;
  static std::map<int, synth::SyntheticImage> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(index);
  if (it == cache.end())
    it = cache.emplace(index, synth::RenderCassetteFrame({}, index)).first;
  return it->second;
}

GstBuffer* MakeFrame(const cv::Mat& grey, GstVideoFormat format, int stride_pad,
                     bool neutral) {
  GstVideoInfo info;
  gst_video_info_set_format(&info, format, grey.cols, grey.rows);
  if (stride_pad > 0) {
    // Padding on the right, in pixels of plane 0; gst_video_info_align
    // recomputes every plane's stride and offset from it.
    const int pstride = GST_VIDEO_FORMAT_INFO_PSTRIDE(info.finfo, 0);
    GstVideoAlignment align;
    gst_video_alignment_reset(&align);
    align.padding_right =
        static_cast<guint>((stride_pad + pstride - 1) / pstride);
    align.padding_right += align.padding_right % 2;  // chroma subsampling
    gst_video_info_align(&info, &align);
  }
  GstBuffer* buffer = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  gst_buffer_add_video_meta_full(
      buffer, GST_VIDEO_FRAME_FLAG_NONE, format, grey.cols, grey.rows,
      GST_VIDEO_INFO_N_PLANES(&info), info.offset, info.stride);
  GstVideoFrame frame;
  if (!gst_video_frame_map(&frame, &info, buffer, GST_MAP_WRITE)) {
    ADD_FAILURE() << "cannot map a new buffer";
    return buffer;
  }
  const bool rgb = GST_VIDEO_INFO_IS_RGB(&info);
  // Everything the tracker must not read — chroma, alpha, x bytes, row
  // padding — is noise, so reading it by mistake changes the fit.
  cv::RNG rng(12345);
  for (guint p = 0; p < GST_VIDEO_FRAME_N_PLANES(&frame); p++) {
    cv::Mat plane(PlaneHeight(info, static_cast<int>(p)),
                  GST_VIDEO_FRAME_PLANE_STRIDE(&frame, p), CV_8UC1,
                  GST_VIDEO_FRAME_PLANE_DATA(&frame, p));
    if (neutral)
      plane.setTo(cv::Scalar(rgb ? 255 : 128));
    else
      rng.fill(plane, cv::RNG::UNIFORM, 0, 256);
  }
  auto* plane = static_cast<guint8*>(GST_VIDEO_FRAME_PLANE_DATA(&frame, 0));
  const int stride = GST_VIDEO_FRAME_PLANE_STRIDE(&frame, 0);
  const int pstride = GST_VIDEO_FRAME_COMP_PSTRIDE(&frame, 0);
  for (int y = 0; y < grey.rows; y++) {
    for (int x = 0; x < grey.cols; x++) {
      const guint8 v = grey.at<guint8>(y, x);
      guint8* px = plane + y * stride + x * pstride;
      if (rgb) {
        px[GST_VIDEO_FORMAT_INFO_POFFSET(info.finfo, GST_VIDEO_COMP_R)] = v;
        px[GST_VIDEO_FORMAT_INFO_POFFSET(info.finfo, GST_VIDEO_COMP_G)] = v;
        px[GST_VIDEO_FORMAT_INFO_POFFSET(info.finfo, GST_VIDEO_COMP_B)] = v;
      } else {
        px[0] = v;
      }
    }
  }
  gst_video_frame_unmap(&frame);
  return buffer;
}

std::string CapsFor(GstVideoFormat format, int width, int height) {
  return std::string("video/x-raw,format=") +
         gst_video_format_to_string(format) +
         ",width=" + std::to_string(width) +
         ",height=" + std::to_string(height) + ",framerate=25/1";
}

GstBus* AttachBus(GstElement* element) {
  GstBus* bus = gst_bus_new();
  gst_element_set_bus(element, bus);
  return bus;
}

std::optional<std::string> PopError(GstBus* bus) {
  GstMessage* m = gst_bus_pop_filtered(bus, GST_MESSAGE_ERROR);
  if (m == nullptr) return std::nullopt;
  GError* error = nullptr;
  gchar* debug = nullptr;
  gst_message_parse_error(m, &error, &debug);
  std::string text = std::string(error->message) + " | " + (debug ? debug : "");
  g_clear_error(&error);
  g_free(debug);
  gst_message_unref(m);
  return text;
}

std::vector<GstMessage*> PopElementMessages(GstBus* bus, const char* name) {
  std::vector<GstMessage*> out;
  while (GstMessage* m = gst_bus_pop_filtered(bus, GST_MESSAGE_ELEMENT)) {
    if (gst_message_has_name(m, name))
      out.push_back(m);
    else
      gst_message_unref(m);
  }
  return out;
}

GstHarness* TrackHarness(const std::string& model, const std::string& caps,
                         GstBus** bus, bool live) {
  GstElement* element = gst_element_factory_make("aamtrack", nullptr);
  if (element == nullptr) {
    ADD_FAILURE() << "aamtrack not found: is GST_PLUGIN_PATH set?";
    return nullptr;
  }
  g_object_set(element, "model", model.c_str(), nullptr);
  GstBus* b = AttachBus(element);
  GstHarness* h = gst_harness_new_with_element(element, "sink", "src");
  gst_object_unref(element);
  gst_harness_set_live(h, live);
  gst_harness_set_src_caps_str(h, caps.c_str());
  if (bus != nullptr)
    *bus = b;
  else
    gst_object_unref(b);
  return h;
}

Shape PointsOf(const GstAamFitObject& object) {
  Shape s(2, object.n_points);
  for (guint k = 0; k < object.n_points; k++) {
    s(0, k) = object.points[2 * k];
    s(1, k) = object.points[2 * k + 1];
  }
  return s;
}

Shape PointsOf(const GstStructure* s, const char* field) {
  const GValue* array = gst_structure_get_value(s, field);
  if (array == nullptr || !GST_VALUE_HOLDS_ARRAY(array)) return Shape(2, 0);
  const guint n = gst_value_array_get_size(array) / 2;
  Shape out(2, n);
  for (guint k = 0; k < n; k++) {
    out(0, k) = g_value_get_double(gst_value_array_get_value(array, 2 * k));
    out(1, k) = g_value_get_double(gst_value_array_get_value(array, 2 * k + 1));
  }
  return out;
}

double MeanDistance(const Shape& a, const Shape& b) {
  if (a.cols() != b.cols() || a.cols() == 0) return INFINITY;
  return (a - b).colwise().norm().mean();
}

int RunCommand(const std::string& command) {
  const int status = std::system(command.c_str());
  if (status == -1 || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}

int DecodedFrames(const std::string& path) {
  GstElement* pipeline = gst_pipeline_new("decoded-frames");
  GstElement* src = gst_element_factory_make("filesrc", nullptr);
  GstElement* decode = gst_element_factory_make("decodebin", nullptr);
  GstElement* sink = gst_element_factory_make("fakesink", nullptr);
  if (src == nullptr || decode == nullptr || sink == nullptr) {
    ADD_FAILURE() << "filesrc, decodebin or fakesink is missing";
    return 0;
  }
  g_object_set(src, "location", path.c_str(), nullptr);
  g_object_set(sink, "signal-handoffs", TRUE, "sync", FALSE, nullptr);
  gst_bin_add_many(GST_BIN(pipeline), src, decode, sink, nullptr);
  gst_element_link(src, decode);
  g_signal_connect(decode, "pad-added",
                   G_CALLBACK(+[](GstElement*, GstPad* pad, gpointer data) {
                     GstPad* peer = gst_element_get_static_pad(
                         GST_ELEMENT(data), "sink");
                     if (!gst_pad_is_linked(peer)) gst_pad_link(pad, peer);
                     gst_object_unref(peer);
                   }),
                   sink);
  std::atomic<int> frames{0};
  g_signal_connect(
      sink, "handoff",
      G_CALLBACK(+[](GstElement*, GstBuffer*, GstPad*, gpointer data) {
        (*static_cast<std::atomic<int>*>(data))++;
      }),
      &frames);
  gst_element_set_state(pipeline, GST_STATE_PLAYING);
  GstBus* bus = gst_element_get_bus(pipeline);
  GstMessage* m = gst_bus_timed_pop_filtered(
      bus, 60 * GST_SECOND,
      static_cast<GstMessageType>(GST_MESSAGE_EOS | GST_MESSAGE_ERROR));
  if (m != nullptr) gst_message_unref(m);
  gst_object_unref(bus);
  gst_element_set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(pipeline);
  return frames;
}

std::vector<Json> ReadJsonLines(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(text.empty() || text.back() == '\n')
      << path << ": the last line is partial (" << text.size() - text.rfind('\n') - 1
      << " bytes after the last newline)";
  std::vector<Json> lines;
  std::istringstream stream(text);
  std::string line;
  while (std::getline(stream, line)) {
    try {
      lines.push_back(JsonParser(line).Document());
    } catch (const std::exception& e) {
      ADD_FAILURE() << path << ":" << lines.size() + 1 << ": " << e.what() << "\n" << line;
      break;
    }
  }
  return lines;
}

std::vector<cv::Mat> DecodeBgrFrames(const std::string& path,
                                     int max_frames) {
  std::vector<cv::Mat> frames;
  GError* error = nullptr;
  GstElement* pipeline = gst_parse_launch(
      "filesrc name=src ! decodebin ! videoconvert ! "
      "video/x-raw,format=BGR ! appsink name=sink sync=false",
      &error);
  if (pipeline == nullptr) {
    ADD_FAILURE() << "decoding pipeline: "
                  << (error != nullptr ? error->message : "?");
    g_clear_error(&error);
    return frames;
  }
  g_clear_error(&error);
  GstElement* src = gst_bin_get_by_name(GST_BIN(pipeline), "src");
  g_object_set(src, "location", path.c_str(), nullptr);
  gst_object_unref(src);
  GstElement* sink = gst_bin_get_by_name(GST_BIN(pipeline), "sink");
  gst_element_set_state(pipeline, GST_STATE_PLAYING);
  while (static_cast<int>(frames.size()) < max_frames) {
    GstSample* sample =
        gst_app_sink_try_pull_sample(GST_APP_SINK(sink), 30 * GST_SECOND);
    if (sample == nullptr) break;  // EOS, error or time-out
    GstVideoInfo info;
    GstVideoFrame frame;
    if (gst_video_info_from_caps(&info, gst_sample_get_caps(sample)) &&
        gst_video_frame_map(&frame, &info, gst_sample_get_buffer(sample),
                            GST_MAP_READ)) {
      frames.push_back(
          cv::Mat(GST_VIDEO_FRAME_HEIGHT(&frame), GST_VIDEO_FRAME_WIDTH(&frame),
                  CV_8UC3, GST_VIDEO_FRAME_PLANE_DATA(&frame, 0),
                  GST_VIDEO_FRAME_PLANE_STRIDE(&frame, 0))
              .clone());
      gst_video_frame_unmap(&frame);
    }
    gst_sample_unref(sample);
  }
  gst_object_unref(sink);
  gst_element_set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(pipeline);
  return frames;
}

int CountGreenPixels(const cv::Mat& bgr, cv::Rect region) {
  constexpr int kMargin = 60;  // green over red and blue
  region &= cv::Rect(0, 0, bgr.cols, bgr.rows);
  int n = 0;
  for (int y = region.y; y < region.y + region.height; y++)
    for (int x = region.x; x < region.x + region.width; x++) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(y, x);
      if (p[1] > p[0] + kMargin && p[1] > p[2] + kMargin) n++;
    }
  return n;
}

}  // namespace aam::gsttest
