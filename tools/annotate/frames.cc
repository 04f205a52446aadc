// Video frames to PNGs through uridecodebin ! videoconvert ! appsink.
#include "frames.h"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>

#include <gst/app/gstappsink.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "aam/error.h"
#include "folder.h"

namespace aam::annotate {
namespace {

namespace fs = std::filesystem;

// A decoder that produces nothing for this long is taken as stuck.
constexpr GstClockTime kStallTimeout = 30 * GST_SECOND;
constexpr GstClockTime kPollInterval = 100 * GST_MSECOND;

struct GstUnref {
  void operator()(gpointer p) const {
    if (p) gst_object_unref(p);
  }
};
using ElementPtr = std::unique_ptr<GstElement, GstUnref>;

bool LooksLikeUri(const std::string& s) { return gst_uri_is_valid(s.c_str()); }

// The first error on the bus, as "message (debug detail)".
std::string BusError(GstElement* pipeline) {
  std::unique_ptr<GstBus, GstUnref> bus(gst_element_get_bus(pipeline));
  GstMessage* msg = gst_bus_pop_filtered(bus.get(), GST_MESSAGE_ERROR);
  if (!msg) return "";
  GError* err = nullptr;
  gchar* debug = nullptr;
  gst_message_parse_error(msg, &err, &debug);
  std::string text = err ? err->message : "unknown error";
  g_clear_error(&err);
  g_free(debug);
  gst_message_unref(msg);
  return text;
}

}  // namespace

std::string FrameFileName(int index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05d.png", index);
  return name;
}

std::string VideoUri(const std::string& video) {
  if (LooksLikeUri(video)) return video;
  struct stat st {};
  if (::stat(video.c_str(), &st) != 0) throw Error(video + ": no such file or directory");
  if (!S_ISREG(st.st_mode)) throw Error(video + ": not a regular file (a video file, a folder of images or a URI)");
  GError* err = nullptr;
  gchar* uri = gst_filename_to_uri(video.c_str(), &err);
  if (!uri) {
    std::string why = err ? err->message : "invalid path";
    g_clear_error(&err);
    throw Error(video + ": " + why);
  }
  std::string result = uri;
  g_free(uri);
  return result;
}

std::string DefaultFramesFolder(const std::string& video) {
  if (!LooksLikeUri(video)) {
    fs::path p(video);
    return (p.parent_path() / p.stem()).string() + ".frames";
  }
  std::string last = video;
  while (!last.empty() && last.back() == '/') last.pop_back();
  last = last.substr(last.find_last_of('/') + 1);
  last = last.substr(0, last.find_first_of("?#"));
  last = fs::path(last).stem().string();
  return (last.empty() ? std::string("video") : last) + ".frames";
}

ExtractionResult ExtractFrames(const std::string& video, const std::string& folder, const FrameSelection& selection) {
  const std::string uri = VideoUri(video);
  GError* err = nullptr;
  ElementPtr pipeline(gst_parse_launch(
      "uridecodebin name=src caps=video/x-raw(ANY) ! videoconvert ! video/x-raw,format=BGR "
      "! appsink name=sink sync=false max-buffers=4",
      &err));
  if (!pipeline || err) {
    std::string why = err ? err->message : "cannot create the pipeline";
    g_clear_error(&err);
    throw Error(video + ": " + why + " (are gstreamer1.0-plugins-base installed?)");
  }
  ElementPtr src(gst_bin_get_by_name(GST_BIN(pipeline.get()), "src"));
  ElementPtr sink(gst_bin_get_by_name(GST_BIN(pipeline.get()), "sink"));
  g_object_set(src.get(), "uri", uri.c_str(), nullptr);

  struct StopPipeline {
    GstElement* p;
    ~StopPipeline() { gst_element_set_state(p, GST_STATE_NULL); }
  } stop{pipeline.get()};
  if (gst_element_set_state(pipeline.get(), GST_STATE_PLAYING) == GST_STATE_CHANGE_FAILURE) {
    const std::string why = BusError(pipeline.get());
    throw Error(video + ": cannot be decoded: " + (why.empty() ? "the pipeline did not start" : why));
  }

  ExtractionResult result;
  const int last_picked = selection.picked.empty() ? -1 : *selection.picked.rbegin();
  bool folder_ready = false;
  GstClockTime stalled = 0;
  for (int index = 0;;) {
    GstSample* sample = gst_app_sink_try_pull_sample(GST_APP_SINK(sink.get()), kPollInterval);
    if (!sample) {
      const std::string why = BusError(pipeline.get());
      if (!why.empty()) {
        if (result.frames_decoded == 0) throw Error(video + ": cannot be decoded: " + why);
        throw Error(video + ": decoding failed after frame " + std::to_string(result.frames_decoded - 1) + ": " + why +
                    " (the " + std::to_string(result.written.size()) + " frames written before are kept)");
      }
      if (gst_app_sink_is_eos(GST_APP_SINK(sink.get()))) break;
      stalled += kPollInterval;
      if (stalled >= kStallTimeout)
        throw Error(video + ": no frame decoded for " + std::to_string(kStallTimeout / GST_SECOND) + " s");
      continue;
    }
    stalled = 0;
    std::unique_ptr<GstSample, void (*)(GstSample*)> owned(sample, [](GstSample* s) { gst_sample_unref(s); });
    if (result.frames_decoded == 0) {
      GstVideoInfo info;
      if (gst_video_info_from_caps(&info, gst_sample_get_caps(sample)) && GST_VIDEO_INFO_FPS_D(&info) > 0)
        result.fps = static_cast<double>(GST_VIDEO_INFO_FPS_N(&info)) / GST_VIDEO_INFO_FPS_D(&info);
      if (selection.picked.empty()) {
        result.every = selection.every > 0 ? selection.every
                                           : (result.fps >= 1 ? static_cast<int>(result.fps + 0.5) : 25);
      }
    }
    ++result.frames_decoded;
    const bool wanted = selection.picked.empty() ? index % result.every == 0 : selection.picked.count(index) > 0;
    if (wanted && !fs::exists(fs::path(folder) / FrameFileName(index))) {
      GstVideoInfo info;
      if (!gst_video_info_from_caps(&info, gst_sample_get_caps(sample)))
        throw Error(video + ": frame " + std::to_string(index) + " has unreadable caps");
      GstVideoFrame frame;
      if (!gst_video_frame_map(&frame, &info, gst_sample_get_buffer(sample), GST_MAP_READ))
        throw Error(video + ": frame " + std::to_string(index) + " cannot be mapped");
      // The frame's own stride, not width * 3.
      const cv::Mat bgr(GST_VIDEO_INFO_HEIGHT(&info), GST_VIDEO_INFO_WIDTH(&info), CV_8UC3,
                        GST_VIDEO_FRAME_PLANE_DATA(&frame, 0),
                        static_cast<size_t>(GST_VIDEO_FRAME_PLANE_STRIDE(&frame, 0)));
      std::vector<unsigned char> png;
      const bool encoded = cv::imencode(".png", bgr, png);
      gst_video_frame_unmap(&frame);
      if (!encoded) throw Error(video + ": frame " + std::to_string(index) + " cannot be encoded as PNG");
      if (!folder_ready) {
        // Created at the first frame, so a video that does not decode leaves nothing behind.
        std::error_code ec;
        fs::create_directory(folder, ec);
        if (ec) throw Error(folder + ": cannot create the frames folder: " + ec.message());
        folder_ready = true;
      }
      WriteFileAtomically(folder, FrameFileName(index), std::string(png.begin(), png.end()));
      result.written.push_back(FrameFileName(index));
    }
    ++index;
    if (last_picked >= 0 && index > last_picked) break;
  }
  if (result.frames_decoded == 0) throw Error(video + ": cannot be decoded: it holds no video frames");
  return result;
}

}  // namespace aam::annotate
