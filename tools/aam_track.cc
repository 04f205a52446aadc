// aam-track: tracks an AAM through a video, an image sequence or a camera
// and writes one JSON line per frame. The pipeline is built in code around
// the aamtrack element (registered statically: no plugin path needed).
//
//   aam-track --model MODEL --out FITS.jsonl [--video OUT.mp4|OUT.mkv]
//             [--start-number N] [--max-iterations N] [--init auto|none]
//             INPUT
#include <glib-unix.h>
#include <gst/app/gstappsrc.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <fcntl.h>
#include <gstaammeta.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <csignal>
#include <exception>
#include <filesystem>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>
#include <vector>

#include "aam/error.h"
#include "aam/image_io.h"
#include "aam_fit_serialise.h"
#include "gstaamoverlay.h"
#include "gstaamtrack.h"
#include "tool_common.h"

namespace {

namespace fs = std::filesystem;
using aam::tools::UsageError;

constexpr char kTool[] = "aam-track";
constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;  // also bad arguments, as in every tool
constexpr int kExitSignalBase = 128;  // ended by signal N: 128 + N, as sh
constexpr int kSequenceFps = 25;  // timestamps for image sequences
constexpr double kProgressPeriodS = 0.5;
// Widest printf field an image pattern may ask for: file names need a
// handful of digits, and "%0999999999d" would make printf build gigabytes.
constexpr int kMaxPatternWidth = 32;
// Longest prefix of a user's string an error message shows: an argument
// can be megabytes long.
constexpr size_t kMaxShownBytes = 256;
// MP4 fragment / Matroska cluster length: a SIGKILL loses about this much
// of the video (plus the encoder's delay).
constexpr guint kVideoFragmentMs = 1000;

constexpr char kUsage[] =
    "Usage: aam-track --model MODEL --out FITS.jsonl [--video OUT.mp4|.mkv]\n"
    "                 [--start-number N] [--max-iterations N]\n"
    "                 [--init auto|none] INPUT\n"
    "\n"
    "Tracks an Active Appearance Model through INPUT and writes one JSON line\n"
    "per frame, also for frames without objects:\n"
    "  {\"frame\": n, \"pts_ns\": t, \"objects\": [{\"id\": k, \"state\": s,\n"
    "   \"error\": e, \"points\": [[x, y], ...]}]}\n"
    "Each line goes to the file whole, in one write(2), as soon as it is\n"
    "made, so a run ended in any way (even kill -9) leaves a valid file of\n"
    "complete lines. FITS.jsonl and OUT are created (an existing file\n"
    "replaced) only once the model is loaded and INPUT found, so a run that\n"
    "fails to start leaves them as they were; no output may be the model,\n"
    "INPUT (or a file of its pattern) or the other output.\n"
    "`frame` counts from 0, or from --start-number for an image\n"
    "sequence (so it matches the file names); `pts_ns` is null when unknown.\n"
    "\n"
    "INPUT is one of:\n"
    "  a video file             decoded with uridecodebin\n"
    "  a URI (contains \"://\")   e.g. rtsp://..., http://...\n"
    "  an image pattern         one printf-style %d conversion (field\n"
    "                           width at most 32), e.g.\n"
    "                           frames/img_%05d.jpg (any format OpenCV\n"
    "                           reads); the sequence ends at the first\n"
    "                           missing file. A file that cannot be\n"
    "                           decoded keeps its line, with \"objects\": []\n"
    "                           and an \"error\" saying why.\n"
    "  v4l2:///dev/videoN       a camera\n"
    "\n"
    "Options:\n"
    "  --model MODEL        model file written by aam-build (required)\n"
    "  --out FITS.jsonl     where the fits go (required; '-' = stdout)\n"
    "  --video OUT          also write the annotated video, H.264 in\n"
    "                       Matroska for OUT.mkv, else in fragmented MP4\n"
    "                       (one fragment a second); both play when cut\n"
    "  --start-number N     first index of an image pattern (default 0)\n"
    "  --max-iterations N   search iterations per level and frame (default 3;\n"
    "                       the range of aamtrack's max-iterations)\n"
    "  --init auto|none     auto: search the frame (Algorithm 1); none: start\n"
    "                       from the mean shape at the frame centre\n"
    "\n"
    "Ctrl-C (SIGINT), SIGTERM and SIGHUP stop cleanly: the pipeline\n"
    "drains, every processed frame is written and the video is finalised.\n"
    "A second signal aborts at once (the lines and the video written so far\n"
    "stay valid).\n"
    "Exit status: 0 success, 1 error or bad arguments, 128 + N when ended\n"
    "by signal N (130 SIGINT, 143 SIGTERM, 129 SIGHUP).\n";

struct Options {
  std::string model, out, video, input;
  int start_number = 0;
  int max_iterations = 3;
  std::string init = "auto";
};

// At most kMaxShownBytes of `s`, for a message.
std::string Shown(const std::string& s) {
  if (s.size() <= kMaxShownBytes) return s;
  return s.substr(0, kMaxShownBytes) + "... (" + std::to_string(s.size()) +
         " bytes)";
}

// The value of an integer option that sets the aamtrack property `property`:
// the range is the property's own (its GParamSpec), so the tool and the
// element cannot disagree. Throws UsageError. Precondition: aamtrack is
// registered.
int ParsePropertyInt(const std::string& option, const std::string& text,
                     const char* property) {
  gpointer klass = g_type_class_ref(GST_TYPE_AAM_TRACK);
  GParamSpec* spec =
      g_object_class_find_property(G_OBJECT_CLASS(klass), property);
  g_assert(spec != nullptr && G_IS_PARAM_SPEC_INT(spec));
  const int lo = G_PARAM_SPEC_INT(spec)->minimum;
  const int hi = G_PARAM_SPEC_INT(spec)->maximum;
  g_type_class_unref(klass);
  // ParseInt quotes the text: keep a huge one out of the message.
  if (text.size() > kMaxShownBytes)
    throw UsageError(option + ": '" + Shown(text) + "' is not an integer");
  return aam::tools::ParseInt(option, text, lo, hi);
}

// Parses the command line; throws UsageError. --help prints the usage and
// exits. Precondition: aamtrack is registered (for the ranges).
Options ParseArgs(int argc, char** argv) {
  Options o;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    if (args.Is("-h") || args.Is("--help")) {
      std::fputs(kUsage, stdout);
      std::exit(kExitOk);
    } else if (args.Is("--model")) {
      o.model = args.Value();
    } else if (args.Is("--out")) {
      o.out = args.Value();
    } else if (args.Is("--video")) {
      o.video = args.Value();
    } else if (args.Is("--start-number")) {
      const std::string text = args.Value();
      if (text.size() > kMaxShownBytes)
        throw UsageError(args.arg() + ": '" + Shown(text) +
                         "' is not an integer");
      o.start_number = aam::tools::ParseInt(args.arg(), text, 0, 1000000000);
    } else if (args.Is("--max-iterations")) {
      o.max_iterations =
          ParsePropertyInt(args.arg(), args.Value(), "max-iterations");
    } else if (args.Is("--init")) {
      o.init = args.Value();
      if (o.init != "auto" && o.init != "none")
        throw UsageError("--init must be auto or none, not '" + Shown(o.init) +
                         "'");
    } else if (args.IsOption()) {
      throw UsageError("unknown option " + Shown(args.arg()));
    } else if (o.input.empty()) {
      o.input = args.arg();
    } else {
      throw UsageError("more than one INPUT: '" + Shown(o.input) + "' and '" +
                       Shown(args.arg()) + "'");
    }
  }
  if (o.model.empty()) throw UsageError("--model is required");
  if (o.out.empty()) throw UsageError("--out is required");
  if (o.input.empty()) throw UsageError("INPUT is required");
  return o;
}

enum class InputKind { kFile, kUri, kSequence, kCamera };

// True when `input` is a printf pattern with exactly one integer conversion
// (%d, %05d, %i, %u; "%%" is a literal '%'): the only kind that is safe to
// hand to printf with one int. Throws UsageError for a conversion wider than
// kMaxPatternWidth, before anything formats it.
bool IsImagePattern(const std::string& input) {
  int conversions = 0;
  for (size_t i = 0; i < input.size(); i++) {
    if (input[i] != '%') continue;
    if (++i < input.size() && input[i] == '%') continue;
    if (i < input.size() && input[i] == '0') i++;
    const size_t digits = i;
    while (i < input.size() && g_ascii_isdigit(input[i])) i++;
    // More than 2 digits is over the limit whatever they say (and could
    // overflow an int).
    if (i - digits > 2 ||
        (i > digits && std::stoi(input.substr(digits, i - digits)) >
                           kMaxPatternWidth))
      throw UsageError("image pattern '" + Shown(input) + "': field width " +
                       Shown(input.substr(digits, i - digits)) +
                       " is too large (at most " +
                       std::to_string(kMaxPatternWidth) + ")");
    if (i >= input.size() || std::strchr("diu", input[i]) == nullptr)
      return false;
    conversions++;
  }
  return conversions == 1;
}

InputKind KindOf(const std::string& input) {
  if (input.rfind("v4l2://", 0) == 0) return InputKind::kCamera;
  if (input.find("://") != std::string::npos) return InputKind::kUri;
  if (input.find('%') == std::string::npos) return InputKind::kFile;
  if (IsImagePattern(input)) return InputKind::kSequence;
  if (g_file_test(input.c_str(), G_FILE_TEST_IS_REGULAR))
    return InputKind::kFile;  // a file whose name happens to hold a '%'
  throw UsageError("INPUT '" + Shown(input) +
                   "' is neither a file nor an image pattern with one %d "
                   "conversion (e.g. frames/img_%05d.png)");
}

std::string ImagePath(const std::string& pattern, guint64 index) {
  gchar* path = g_strdup_printf(pattern.c_str(), static_cast<int>(index));
  std::string s = path;
  g_free(path);
  return s;
}

// Everything the callbacks share. The probe runs on the streaming thread and
// is the only writer of `out` and the counters until the main loop ends.
// The image-sequence source: aam-track decodes each file itself (OpenCV) and
// feeds an appsrc, so every buffer is one file, stamped with its index in
// GST_BUFFER_OFFSET. A file that cannot be decoded is remembered and gets a
// line of its own, in order, instead of vanishing or shifting the numbers of
// the files after it (multifilesrc ! pngdec does both).
struct Sequence {
  std::string pattern;
  guint64 next = 0;     // index of the next file to read
  guint64 decoded = 0;  // files pushed downstream
  int width = 0, height = 0;
  GstVideoFormat format = GST_VIDEO_FORMAT_UNKNOWN;
  std::mutex mutex;     // guards `skipped`: reader and writer threads
  std::map<guint64, std::string> skipped;  // index -> why
};

struct App {
  Options options;
  Sequence sequence;
  InputKind kind = InputKind::kFile;
  GstElement* pipeline = nullptr;
  GstElement* track = nullptr;
  GstElement* convert = nullptr;  // first element after the source
  GstElement* video_sink = nullptr;  // filesink of --video, or nullptr
  std::vector<GstElement*> video_branch;  // videoconvert ... filesink of --video
  GstElement* source = nullptr;   // the appsrc of an image sequence
  GMainLoop* loop = nullptr;
  int out_fd = -1;     // the fits; opened by Start() once the model loaded
  // Until the first frame is written the outputs live under temporary names
  // beside the real ones (see Start); "" when written directly or renamed.
  std::string out_temp, video_temp;
  std::atomic<bool> committed{false};
  std::string line;    // the line being built, then written whole
  int exit_code = kExitOk;
  int signal = 0;      // the first of SIGINT/TERM/HUP received, or 0
  bool aborted = false;  // a second signal: the loop quit without draining
  bool write_failed = false;
  // Frames written; read by the main thread only after EOS or for progress.
  std::atomic<guint64> frames{0};
  bool tty = false;
  std::chrono::steady_clock::time_point started, last_progress;
};

GstClockTime SequencePts(const App& app, guint64 index) {
  return gst_util_uint64_scale(
      index - static_cast<guint64>(app.options.start_number), GST_SECOND,
      kSequenceFps);
}

// Writes app.line, a whole line, with one write(2) (a loop only for a
// short write, as to a pipe): no stdio buffer can flush half a line, so the
// file holds complete lines whenever the process dies, SIGKILL included.
void CommitOutputs(App& app);

void FinishLine(App& app) {
  if (!app.committed) CommitOutputs(app);
  const char* data = app.line.data();
  size_t left = app.line.size();
  while (left > 0 && !app.write_failed) {
    const ssize_t n = write(app.out_fd, data, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      app.write_failed = true;
      break;
    }
    data += n;
    left -= static_cast<size_t>(n);
  }
  app.frames++;
}

// The lines of undecodable files numbered below `below`, in order.
void WriteSkipped(App& app, guint64 below) {
  std::map<guint64, std::string> due;
  {
    std::lock_guard<std::mutex> lock(app.sequence.mutex);
    auto& skipped = app.sequence.skipped;
    const auto end = skipped.lower_bound(below);
    due.insert(skipped.begin(), end);
    skipped.erase(skipped.begin(), end);
  }
  for (const auto& [index, why] : due) {
    app.line = "{\"frame\": " + std::to_string(index) + ", \"pts_ns\": " +
               std::to_string(SequencePts(app, index)) +
               ", \"objects\": [], \"error\": ";
    aam::gst::AppendJsonString(app.line, why);
    app.line += "}\n";
    FinishLine(app);
  }
}

// One JSON line for one buffer (its GstAamFitMeta, or none = no objects).
void WriteFrame(App& app, GstBuffer* buffer) {
  guint64 index = app.frames.load();
  if (app.kind == InputKind::kSequence) {
    index = GST_BUFFER_OFFSET(buffer);
    WriteSkipped(app, index);
  }
  std::string& line = app.line;
  line = "{\"frame\": " + std::to_string(index) + ", \"pts_ns\": ";
  line += GST_BUFFER_PTS_IS_VALID(buffer)
              ? std::to_string(GST_BUFFER_PTS(buffer))
              : std::string("null");
  // The objects as in the element's bus message: one serialiser for both.
  GstStructure* fits = gst_structure_new_empty(aam::gst::kMessageName);
  if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(buffer))
    aam::gst::SetObjects(fits, *meta);
  line += ", \"objects\": ";
  line += aam::gst::ObjectsJson(fits);
  line += "}\n";
  gst_structure_free(fits);
  FinishLine(app);
}

void ShowProgress(App& app, bool final) {
  if (!app.tty) return;
  const auto now = std::chrono::steady_clock::now();
  if (!final && std::chrono::duration<double>(now - app.last_progress).count() <
                    kProgressPeriodS)
    return;
  app.last_progress = now;
  const double elapsed =
      std::chrono::duration<double>(now - app.started).count();
  const guint64 n = app.frames.load();
  std::fprintf(stderr, "\raam-track: %" G_GUINT64_FORMAT " frames, %.1f fps   ",
               n, elapsed > 0 ? n / elapsed : 0.0);
  if (final) std::fputc('\n', stderr);
  std::fflush(stderr);
}

GstPadProbeReturn OnBuffer(GstPad* pad, GstPadProbeInfo* info,
                           gpointer user_data) {
  (void)pad;
  App& app = *static_cast<App*>(user_data);
  if (GstBuffer* buffer = GST_PAD_PROBE_INFO_BUFFER(info))
    WriteFrame(app, buffer);
  return GST_PAD_PROBE_OK;
}

gboolean OnProgressTick(gpointer user_data) {
  ShowProgress(*static_cast<App*>(user_data), false);
  return G_SOURCE_CONTINUE;
}

// SIGINT, SIGTERM and SIGHUP (a closed terminal, a service manager's stop)
// all end the run the same way.
struct SignalWatch {
  App* app;
  int signum;
};

gboolean OnSignal(gpointer user_data) {
  const SignalWatch& watch = *static_cast<SignalWatch*>(user_data);
  App& app = *watch.app;
  if (app.signal == 0) {
    app.signal = watch.signum;
    std::fprintf(stderr,
                 "\naam-track: %s, finishing (signal again to abort)\n",
                 strsignal(watch.signum));
    // EOS from the sources drains every queued frame through the probe and
    // lets the muxer finalise the video.
    gst_element_send_event(app.pipeline, gst_event_new_eos());
  } else {
    app.aborted = true;
    g_main_loop_quit(app.loop);
  }
  return G_SOURCE_CONTINUE;
}

bool IsFromTracker(GstMessage* message) {
  GstObject* src = GST_MESSAGE_SRC(message);
  if (!GST_IS_ELEMENT(src)) return false;
  GstElementFactory* f = gst_element_get_factory(GST_ELEMENT(src));
  return f != nullptr && std::strcmp(GST_OBJECT_NAME(f), "aamtrack") == 0;
}

gboolean OnBusMessage(GstBus* bus, GstMessage* message, gpointer user_data) {
  (void)bus;
  App& app = *static_cast<App*>(user_data);
  switch (GST_MESSAGE_TYPE(message)) {
    case GST_MESSAGE_EOS:
      g_main_loop_quit(app.loop);
      break;
    case GST_MESSAGE_ERROR: {
      GError* error = nullptr;
      gchar* debug = nullptr;
      gst_message_parse_error(message, &error, &debug);
      // A demuxer or decoder failing after frames came through is a truncated
      // or damaged input: what was read is kept and the run ends normally.
      // The video output failing (e.g. a muxer refusing a size change) is
      // not: the run did not do what was asked.
      const bool from_video =
          std::find(app.video_branch.begin(), app.video_branch.end(),
                    reinterpret_cast<GstElement*>(GST_MESSAGE_SRC(message))) != app.video_branch.end();
      const bool truncated = app.frames.load() > 0 && !IsFromTracker(message) && !from_video &&
                             error->domain == GST_STREAM_ERROR;
      std::fprintf(stderr, "aam-track: %s: %s\n",
                   truncated ? "input ended early" : "error", error->message);
      if (debug != nullptr) std::fprintf(stderr, "  (%s)\n", debug);
      if (!truncated) app.exit_code = kExitFailure;
      g_clear_error(&error);
      g_free(debug);
      g_main_loop_quit(app.loop);
      break;
    }
    case GST_MESSAGE_WARNING: {
      GError* error = nullptr;
      gst_message_parse_warning(message, &error, nullptr);
      std::fprintf(stderr, "aam-track: warning: %s\n", error->message);
      g_clear_error(&error);
      break;
    }
    default:
      break;
  }
  return TRUE;
}

// uridecodebin / decodebin: link the first video pad to the converter.
void OnPadAdded(GstElement* decoder, GstPad* pad, gpointer user_data) {
  (void)decoder;
  App& app = *static_cast<App*>(user_data);
  GstCaps* caps = gst_pad_get_current_caps(pad);
  if (caps == nullptr) caps = gst_pad_query_caps(pad, nullptr);
  const GstStructure* s = gst_caps_get_structure(caps, 0);
  const bool video =
      s != nullptr && g_str_has_prefix(gst_structure_get_name(s), "video/");
  gst_caps_unref(caps);
  if (!video) return;
  GstPad* sink = gst_element_get_static_pad(app.convert, "sink");
  if (!gst_pad_is_linked(sink)) gst_pad_link(pad, sink);
  gst_object_unref(sink);
}

// Decodes file `path` into a buffer of the sequence's current caps
// (changing them when the size or channel count changes); nullptr with
// `why` set when the file is not an image.
GstBuffer* DecodeImage(App& app, const std::string& path, std::string* why) {
  cv::Mat image;
  try {  // this runs in a GStreamer callback: no exception may leave it
    // The tools' reader: the size limit from the header, no FIFO opened.
    image = aam::ReadImage(path, cv::IMREAD_UNCHANGED);
  } catch (const std::exception& e) {
    *why = e.what();
    return nullptr;
  }
  if (image.depth() != CV_8U) {  // 16-bit PNG/TIFF, float EXR: to 0..255
    const double scale = image.depth() == CV_16U   ? 1.0 / 256.0
                         : image.depth() == CV_32F ? 255.0
                                                   : 1.0;
    try {
      image.convertTo(image, CV_8U, scale);
    } catch (const std::exception& e) {
      *why = "cannot convert '" + path + "' to 8 bits: " + e.what();
      return nullptr;
    }
  }
  GstVideoFormat format = GST_VIDEO_FORMAT_UNKNOWN;
  switch (image.channels()) {
    case 1: format = GST_VIDEO_FORMAT_GRAY8; break;
    case 3: format = GST_VIDEO_FORMAT_BGR; break;
    case 4: format = GST_VIDEO_FORMAT_BGRA; break;
    default:
      *why = "'" + path + "' has " + std::to_string(image.channels()) +
             " channels (1, 3 or 4 expected)";
      return nullptr;
  }
  Sequence& seq = app.sequence;
  GstVideoInfo info;
  gst_video_info_set_format(&info, format, static_cast<guint>(image.cols),
                            static_cast<guint>(image.rows));
  if (format != seq.format || image.cols != seq.width ||
      image.rows != seq.height) {
    GST_VIDEO_INFO_FPS_N(&info) = kSequenceFps;
    GST_VIDEO_INFO_FPS_D(&info) = 1;
    GstCaps* caps = gst_video_info_to_caps(&info);
    gst_app_src_set_caps(GST_APP_SRC(app.source), caps);  // serialised
    gst_caps_unref(caps);
    seq.format = format;
    seq.width = image.cols;
    seq.height = image.rows;
  }
  GstBuffer* buffer = gst_buffer_new_allocate(nullptr, info.size, nullptr);
  GstMapInfo map;
  if (buffer == nullptr || !gst_buffer_map(buffer, &map, GST_MAP_WRITE)) {
    if (buffer != nullptr) gst_buffer_unref(buffer);
    *why = "no memory for '" + path + "' (" + std::to_string(info.size) + " bytes)";
    return nullptr;
  }
  const size_t row = static_cast<size_t>(image.cols) * image.elemSize();
  for (int y = 0; y < image.rows; y++)
    std::memcpy(map.data + static_cast<size_t>(y) * GST_VIDEO_INFO_PLANE_STRIDE(&info, 0),
                image.ptr(y), row);
  gst_buffer_unmap(buffer, &map);
  return buffer;
}

// appsrc "need-data": the next decodable file, or end of stream at the
// first missing one.
void FeedNextImage(GstAppSrc* src, App& app) {
  Sequence& seq = app.sequence;
  for (;;) {
    const guint64 index = seq.next;
    const std::string path = ImagePath(seq.pattern, index);
    if (!g_file_test(path.c_str(), G_FILE_TEST_IS_REGULAR)) {
      gst_app_src_end_of_stream(src);
      return;
    }
    seq.next++;
    std::string why;
    GstBuffer* buffer = DecodeImage(app, path, &why);
    if (buffer == nullptr) {
      std::fprintf(stderr, "aam-track: warning: frame %" G_GUINT64_FORMAT
                   ": %s; no fit for it\n", index, why.c_str());
      std::lock_guard<std::mutex> lock(seq.mutex);
      seq.skipped[index] = why;
      continue;
    }
    seq.decoded++;
    GST_BUFFER_OFFSET(buffer) = index;
    GST_BUFFER_PTS(buffer) = SequencePts(app, index);
    GST_BUFFER_DURATION(buffer) = gst_util_uint64_scale(1, GST_SECOND, kSequenceFps);
    gst_app_src_push_buffer(src, buffer);  // takes the buffer
    return;
  }
}

void OnNeedData(GstAppSrc* src, guint length, gpointer user_data) {
  (void)length;
  try {  // a GStreamer callback: nothing may be thrown through it
    FeedNextImage(src, *static_cast<App*>(user_data));
  } catch (const std::exception& e) {
    // Reported on the bus like any element error: the run ends, exit 1.
    GError* error = g_error_new(GST_RESOURCE_ERROR, GST_RESOURCE_ERROR_READ,
                                "reading the image sequence: %s", e.what());
    gst_element_post_message(GST_ELEMENT(src),
                             gst_message_new_error(GST_OBJECT(src), error, nullptr));
    g_error_free(error);
  }
}

GstElement* Make(const char* factory) {
  GstElement* e = gst_element_factory_make(factory, nullptr);
  if (e == nullptr)
    throw aam::Error(std::string("GStreamer element '") + factory +
                     "' is not installed");
  return e;
}

// Adds the source part to the pipeline and links it to `app.convert`.
void BuildSource(App& app) {
  GstBin* bin = GST_BIN(app.pipeline);
  const std::string& input = app.options.input;
  switch (app.kind) {
    case InputKind::kCamera: {
      GstElement* src = Make("v4l2src");
      g_object_set(src, "device", input.c_str() + std::strlen("v4l2://"),
                   nullptr);
      gst_bin_add(bin, src);
      if (!gst_element_link(src, app.convert))
        throw aam::Error("cannot link v4l2src");
      return;
    }
    case InputKind::kFile:
    case InputKind::kUri: {
      GstElement* src = Make("uridecodebin");
      gchar* uri = nullptr;
      if (app.kind == InputKind::kFile) {
        GError* error = nullptr;
        uri = gst_filename_to_uri(input.c_str(), &error);
        if (uri == nullptr) {
          const std::string why = error->message;
          g_clear_error(&error);
          throw aam::Error("bad input '" + Shown(input) + "': " + why);
        }
      } else {
        uri = g_strdup(input.c_str());
      }
      g_object_set(src, "uri", uri, nullptr);
      g_free(uri);
      g_signal_connect(src, "pad-added", G_CALLBACK(OnPadAdded), &app);
      gst_bin_add(bin, src);
      return;
    }
    case InputKind::kSequence: {
      GstElement* src = Make("appsrc");
      app.source = src;
      app.sequence.pattern = input;
      app.sequence.next = static_cast<guint64>(app.options.start_number);
      g_object_set(src, "format", GST_FORMAT_TIME, "is-live", FALSE,
                   "max-buffers", static_cast<guint64>(2), nullptr);
      GstAppSrcCallbacks callbacks = {};
      callbacks.need_data = OnNeedData;
      gst_app_src_set_callbacks(GST_APP_SRC(src), &callbacks, &app, nullptr);
      gst_bin_add(bin, src);
      if (!gst_element_link(src, app.convert))
        throw aam::Error("cannot link appsrc ! videoconvert");
      return;
    }
  }
}

// The muxer of --video. Both kinds survive a cut (SIGKILL, full disk):
// Matroska demuxes up to any cut; the MP4 is written fragmented (moov
// first, then a moof + mdat per kVideoFragmentMs), so a cut file plays up
// to its last whole fragment, and EOS turns it into a plain MP4 with a full
// index (first-moov-then-finalise; the dash mode's last fragment loses
// frames to qtdemux). A plain MP4 would have its index written only at EOS
// ("no playable streams" without it).
GstElement* MakeMuxer(const std::string& path) {
  gchar* lower = g_ascii_strdown(path.c_str(), -1);
  const bool matroska = g_str_has_suffix(lower, ".mkv");
  g_free(lower);
  if (matroska) {
    // A cluster per fragment length, keyframe or not: a cut loses at most
    // the open one (by default a cluster waits for a keyframe, 10 s apart).
    GstElement* mux = Make("matroskamux");
    g_object_set(mux, "max-cluster-duration",
                 static_cast<gint64>(kVideoFragmentMs * GST_MSECOND), nullptr);
    return mux;
  }
  GstElement* mux = Make("mp4mux");
  g_object_set(mux, "fragment-duration", kVideoFragmentMs, nullptr);
  gst_util_set_object_arg(G_OBJECT(mux), "fragment-mode",
                          "first-moov-then-finalise");
  return mux;
}

void BuildPipeline(App& app) {
  app.pipeline = gst_pipeline_new("aam-track");
  GstBin* bin = GST_BIN(app.pipeline);
  // videoconvert is a passthrough for the formats aamtrack reads directly
  // and rescues the exotic ones (10-bit, packed YUV) decoders may produce.
  app.convert = Make("videoconvert");
  GstElement* track = Make("aamtrack");
  app.track = track;
  gst_util_set_object_arg(G_OBJECT(track), "init", app.options.init.c_str());
  g_object_set(track, "model", app.options.model.c_str(), "max-iterations",
               app.options.max_iterations, "post-messages", FALSE, nullptr);
  gst_bin_add_many(bin, app.convert, track, nullptr);
  if (!gst_element_link(app.convert, track))
    throw aam::Error("cannot link videoconvert ! aamtrack");

  if (app.options.video.empty()) {
    GstElement* sink = Make("fakesink");
    g_object_set(sink, "sync", FALSE, nullptr);
    gst_bin_add(bin, sink);
    if (!gst_element_link(track, sink))
      throw aam::Error("cannot link aamtrack ! fakesink");
  } else {
    // Converted to I420 before the overlay, not after: a grey input (GRAY8
    // through the tracker) would otherwise be drawn in grey, and the
    // overlay draws I420's chroma itself (in colour), which x264enc takes
    // as is.
    GstElement* convert = Make("videoconvert");
    GstElement* i420 = Make("capsfilter");
    GstCaps* i420_caps = gst_caps_from_string("video/x-raw,format=I420");
    g_object_set(i420, "caps", i420_caps, nullptr);
    gst_caps_unref(i420_caps);
    GstElement* overlay = Make("aamoverlay");
    GstElement* encoder = Make("x264enc");
    GstElement* mux = MakeMuxer(app.options.video);
    GstElement* sink = Make("filesink");
    app.video_sink = sink;
    gst_util_set_object_arg(G_OBJECT(encoder), "speed-preset", "veryfast");
    g_object_set(sink, "location", app.options.video.c_str(), "sync", FALSE,
                 nullptr);
    // Each buffer reaches the disk as the muxer pushes it: a fragment in
    // filesink's buffer would be lost to a SIGKILL.
    gst_util_set_object_arg(G_OBJECT(sink), "buffer-mode", "unbuffered");
    app.video_branch = {convert, i420, overlay, encoder, mux, sink};
    gst_bin_add_many(bin, convert, i420, overlay, encoder, mux, sink, nullptr);
    if (!gst_element_link_many(track, convert, i420, overlay, encoder, mux,
                               sink, nullptr))
      throw aam::Error("cannot link the video output (x264enc ! " +
                       std::string(GST_OBJECT_NAME(gst_element_get_factory(mux))) +
                       ")");
  }
  BuildSource(app);

  GstPad* pad = gst_element_get_static_pad(track, "src");
  gst_pad_add_probe(pad, GST_PAD_PROBE_TYPE_BUFFER, OnBuffer, &app, nullptr);
  gst_object_unref(pad);
}

// Why `path` is not a regular file ("not found", "is a directory", ...), or
// "" when it is one. stat only: a FIFO is never opened (that would block
// until someone writes to it).
std::string NotRegular(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0)
    return errno == ENOENT ? "not found" : std::strerror(errno);
  if (S_ISDIR(st.st_mode)) return "is a directory";
  if (!S_ISREG(st.st_mode)) return "is not a regular file";
  return "";
}

// Files that can be checked before GStreamer runs, with a message that says
// which one is wrong. Throws aam::Error.
void CheckInputs(const App& app) {
  const Options& o = app.options;
  if (const std::string why = NotRegular(o.model); !why.empty())
    throw aam::Error("model file '" + Shown(o.model) + "' " + why);
  if (app.kind == InputKind::kFile) {
    if (const std::string why = NotRegular(o.input); !why.empty())
      throw aam::Error("input file '" + Shown(o.input) + "' " + why);
  }
  if (app.kind == InputKind::kSequence) {
    const std::string name =
        ImagePath(o.input, static_cast<guint64>(o.start_number));
    if (const std::string why = NotRegular(name); !why.empty())
      throw aam::Error("first image '" + Shown(name) + "' of '" +
                       Shown(o.input) + "' " + why + " (see --start-number)");
  }
}

// True when `a` and `b` name one file: the same device and inode when both
// exist (hard links, symlinks, "./" all count), the same normalised absolute
// path when neither does.
bool SameFile(const std::string& a, const std::string& b) {
  struct stat sa, sb;
  const bool has_a = stat(a.c_str(), &sa) == 0;
  const bool has_b = stat(b.c_str(), &sb) == 0;
  if (has_a && has_b) return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
  if (has_a || has_b) return false;
  std::error_code ea, eb;
  const fs::path pa = fs::weakly_canonical(a, ea);
  const fs::path pb = fs::weakly_canonical(b, eb);
  return !ea && !eb && pa == pb;
}

// True when `path` is a name image `pattern` produces: the same directory
// and a file name of the pattern's literal text around a run of digits.
bool InSequence(const std::string& pattern, const std::string& path) {
  const fs::path p(pattern), q(path);
  const std::string name = p.filename().string();
  const size_t conversion = name.find('%');
  if (conversion == std::string::npos) return false;  // % in a directory name
  if (!SameFile(p.parent_path().empty() ? "." : p.parent_path().string(),
                q.parent_path().empty() ? "." : q.parent_path().string()))
    return false;
  // The literal text before and after the one conversion ("%%" is '%').
  std::string prefix, suffix;
  bool after = false;
  for (size_t i = 0; i < name.size(); i++) {
    if (name[i] == '%' && i + 1 < name.size() && name[i + 1] == '%') {
      (after ? suffix : prefix) += '%';
      i++;
    } else if (name[i] == '%' && !after) {
      while (i < name.size() && std::strchr("diu", name[i]) == nullptr) i++;
      after = true;
    } else {
      (after ? suffix : prefix) += name[i];
    }
  }
  const std::string file = q.filename().string();
  if (file.size() <= prefix.size() + suffix.size() ||
      file.compare(0, prefix.size(), prefix) != 0 ||
      file.compare(file.size() - suffix.size(), suffix.size(), suffix) != 0)
    return false;
  for (size_t i = prefix.size(); i < file.size() - suffix.size(); i++)
    if (!g_ascii_isdigit(file[i]) && !(i == prefix.size() && file[i] == '-'))
      return false;
  return true;
}

// No output may overwrite the model, the input or the other output (each
// would be truncated before it is read). Throws UsageError naming both.
void CheckOutputs(const App& app) {
  const Options& o = app.options;
  std::vector<std::pair<std::string, std::string>> outputs;
  if (o.out != "-") outputs.push_back({"--out", o.out});
  if (!o.video.empty()) outputs.push_back({"--video", o.video});
  for (const auto& [option, path] : outputs) {
    const std::string what = option + " '" + Shown(path) + "'";
    // An existing output must be a file (or a device such as /dev/null):
    // a directory cannot be written, and opening a FIFO blocks until a
    // reader comes (the JSON lines may go to a FIFO that has one; see
    // OpenLinesOutput).
    struct stat st;
    if (stat(path.c_str(), &st) == 0) {
      if (S_ISDIR(st.st_mode)) throw UsageError(what + " is a directory");
      if (S_ISSOCK(st.st_mode) || (S_ISFIFO(st.st_mode) && option == "--video"))
        throw UsageError(what + " is not a regular file");
      // A link (symbolic or hard) to an image of the sequence under another
      // name: compare with every file of the sequence that exists.
      if (app.kind == InputKind::kSequence && S_ISREG(st.st_mode)) {
        constexpr int kMaxFilesCompared = 1000000;
        for (int i = 0; i < kMaxFilesCompared; i++) {
          const std::string image = ImagePath(o.input, static_cast<guint64>(o.start_number) + i);
          struct stat si;
          if (stat(image.c_str(), &si) != 0) break;
          if (si.st_dev == st.st_dev && si.st_ino == st.st_ino)
            throw UsageError(what + " is the same file as '" + Shown(image) + "', an image of INPUT '" +
                             Shown(o.input) + "'");
        }
      }
    }
    if (SameFile(path, o.model))
      throw UsageError(what + " is the same file as --model '" +
                       Shown(o.model) + "'");
    if (app.kind == InputKind::kFile && SameFile(path, o.input))
      throw UsageError(what + " is the same file as INPUT '" + Shown(o.input) +
                       "'");
    if (app.kind == InputKind::kSequence && InSequence(o.input, path))
      throw UsageError(what + " is the same file as an image of INPUT '" +
                       Shown(o.input) + "'");
  }
  if (outputs.size() == 2 && SameFile(o.out, o.video))
    throw UsageError("--out '" + Shown(o.out) + "' and --video '" +
                     Shown(o.video) + "' are the same file");
}

// True when `path` is (or will be) a regular file, which can be written under
// a temporary name and renamed; a device such as /dev/null is written as is.
bool WritesAFile(const std::string& path) {
  struct stat st;
  return stat(path.c_str(), &st) != 0 || S_ISREG(st.st_mode);
}

// A name beside `path` (same directory, so rename(2) is atomic) that no
// other run uses.
std::string TemporaryName(const std::string& path) {
  const fs::path p(path);
  return (p.parent_path() / ("." + p.filename().string() + ".aam-track-" + std::to_string(getpid()))).string();
}

// The first frame is written: the start succeeded, so the outputs take
// their real names (replacing what was there). Writers keep writing to the
// same files through the rename.
void CommitOutputs(App& app) {
  if (app.committed.exchange(true)) return;
  if (!app.out_temp.empty() && rename(app.out_temp.c_str(), app.options.out.c_str()) != 0)
    app.write_failed = true;
  if (!app.video_temp.empty() && rename(app.video_temp.c_str(), app.options.video.c_str()) != 0)
    app.write_failed = true;
  app.out_temp.clear();
  app.video_temp.clear();
}

// A run that wrote no frame and failed leaves the existing outputs alone.
void DiscardOutputs(App& app) {
  if (app.committed.exchange(true)) return;
  if (!app.out_temp.empty()) unlink(app.out_temp.c_str());
  if (!app.video_temp.empty()) unlink(app.video_temp.c_str());
  app.out_temp.clear();
  app.video_temp.clear();
}

// After a failed state change: prints the element's error (e.g. a corrupt
// model) and returns false.
bool StartFailed(App& app) {
  GstBus* bus = gst_element_get_bus(app.pipeline);
  GstMessage* message = gst_bus_pop_filtered(bus, GST_MESSAGE_ERROR);
  if (message != nullptr) {
    GError* error = nullptr;
    gchar* debug = nullptr;
    gst_message_parse_error(message, &error, &debug);
    std::fprintf(stderr, "aam-track: error: %s\n", error->message);
    if (debug != nullptr) std::fprintf(stderr, "  (%s)\n", debug);
    g_clear_error(&error);
    g_free(debug);
    gst_message_unref(message);
  } else {
    std::fprintf(stderr, "aam-track: error: the pipeline failed to start\n");
  }
  gst_object_unref(bus);
  return false;
}

// Starts in the order that keeps a failed start harmless: the pipeline to
// READY with the video's filesink held in NULL (it creates its file on
// NULL->READY), aamtrack alone to PAUSED (its start() loads the model),
// then the fits file and the video are created, then PLAYING. They are
// created under temporary names beside the real ones and renamed when the
// first frame is written (CommitOutputs), so a start that fails later (a
// video that cannot be written, an input that does not decode) also leaves
// existing outputs as they were; from the first frame on they are written
// under their real names, so an interrupted run, SIGKILL included, leaves
// valid files there: whole lines, a fragmented video.
bool Start(App& app) {
  if (app.video_sink != nullptr)
    gst_element_set_locked_state(app.video_sink, TRUE);
  if (gst_element_set_state(app.pipeline, GST_STATE_READY) ==
          GST_STATE_CHANGE_FAILURE ||
      gst_element_set_state(app.track, GST_STATE_PAUSED) ==
          GST_STATE_CHANGE_FAILURE)
    return StartFailed(app);
  if (app.options.out == "-") {
    app.out_fd = STDOUT_FILENO;
  } else if (WritesAFile(app.options.out)) {
    app.out_temp = TemporaryName(app.options.out);
    app.out_fd = open(app.out_temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (app.out_fd < 0) {
      std::fprintf(stderr, "aam-track: error: cannot write '%s': %s\n",
                   Shown(app.options.out).c_str(), std::strerror(errno));
      app.out_temp.clear();
      return false;
    }
  } else {
    // O_NONBLOCK: a FIFO without a reader fails at once (ENXIO) instead of
    // blocking here, out of reach of the signal handlers; writes block again.
    app.out_fd = open(app.options.out.c_str(),
                      O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NONBLOCK, 0666);
    if (app.out_fd < 0) {
      std::fprintf(stderr, "aam-track: error: cannot write '%s': %s\n",
                   Shown(app.options.out).c_str(),
                   errno == ENXIO ? "a FIFO with no reader" : std::strerror(errno));
      return false;
    }
    fcntl(app.out_fd, F_SETFL, fcntl(app.out_fd, F_GETFL) & ~O_NONBLOCK);
  }
  if (app.video_sink != nullptr) {
    if (WritesAFile(app.options.video)) {
      app.video_temp = TemporaryName(app.options.video);
      g_object_set(app.video_sink, "location", app.video_temp.c_str(), nullptr);
    }
    gst_element_set_locked_state(app.video_sink, FALSE);
    if (gst_element_set_state(app.video_sink, GST_STATE_READY) ==
        GST_STATE_CHANGE_FAILURE)
      return StartFailed(app);
  }
  if (gst_element_set_state(app.pipeline, GST_STATE_PLAYING) ==
      GST_STATE_CHANGE_FAILURE)
    return StartFailed(app);
  return true;
}

int Run(App& app) {
  BuildPipeline(app);
  app.loop = g_main_loop_new(nullptr, FALSE);
  GstBus* bus = gst_element_get_bus(app.pipeline);
  gst_bus_add_watch(bus, OnBusMessage, &app);
  gst_object_unref(bus);
  SignalWatch watches[] = {{&app, SIGINT}, {&app, SIGTERM}, {&app, SIGHUP}};
  std::vector<guint> signal_sources;
  for (SignalWatch& w : watches)
    signal_sources.push_back(g_unix_signal_add(w.signum, OnSignal, &w));
  const guint tick = app.tty ? g_timeout_add(250, OnProgressTick, &app) : 0;

  app.started = app.last_progress = std::chrono::steady_clock::now();
  if (Start(app))
    g_main_loop_run(app.loop);
  else
    app.exit_code = kExitFailure;

  // NULL stops the streaming threads: no probe runs after this line.
  gst_element_set_state(app.pipeline, GST_STATE_NULL);
  // No frame written: a failed run leaves the existing outputs as they
  // were; a run that ended cleanly (a signal, an empty input) writes them.
  if (app.exit_code == kExitOk) CommitOutputs(app);
  else DiscardOutputs(app);
  // Undecodable files after the last frame (not after an abort or an
  // error: frames between may not have been written).
  if (app.exit_code == kExitOk && !app.aborted && app.out_fd >= 0)
    WriteSkipped(app, G_MAXUINT64);
  if (app.kind == InputKind::kSequence && app.sequence.decoded == 0 &&
      app.exit_code == kExitOk && app.signal == 0) {
    std::fprintf(stderr,
                 "aam-track: error: no file of '%s' could be decoded as an "
                 "image\n",
                 Shown(app.options.input).c_str());
    app.exit_code = kExitFailure;
  }
  ShowProgress(app, true);
  if (tick != 0) g_source_remove(tick);
  for (const guint id : signal_sources) g_source_remove(id);
  bus = gst_element_get_bus(app.pipeline);
  gst_bus_remove_watch(bus);
  gst_object_unref(bus);
  gst_object_unref(app.pipeline);
  g_main_loop_unref(app.loop);
  if (app.write_failed) {
    std::fprintf(stderr, "aam-track: error: writing '%s' failed\n",
                 Shown(app.options.out).c_str());
    return kExitFailure;
  }
  // An error stays an error; a run a signal ended says so, as sh would.
  if (app.exit_code == kExitOk && app.signal != 0)
    return kExitSignalBase + app.signal;
  return app.exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  // GStreamer first: the option ranges come from aamtrack's properties. The
  // elements are linked in: the tool runs the code it was built with,
  // whatever GST_PLUGIN_PATH holds.
  gst_init(nullptr, nullptr);
  GST_ELEMENT_REGISTER(aamtrack, nullptr);
  GST_ELEMENT_REGISTER(aamoverlay, nullptr);

  App app;
  try {
    app.options = ParseArgs(argc, argv);
    app.kind = KindOf(app.options.input);
    CheckInputs(app);
    CheckOutputs(app);
  } catch (const aam::Error& e) {  // a UsageError adds a --help hint
    return aam::tools::ReportError(kTool, e);
  }
  app.tty = isatty(fileno(stderr)) != 0;

  int code = kExitFailure;
  try {
    code = Run(app);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "aam-track: error: %s\n", e.what());
    code = kExitFailure;
  }
  if (app.out_fd >= 0 && app.out_fd != STDOUT_FILENO && close(app.out_fd) != 0)
    code = kExitFailure;
  return code;
}
