// aam-track: tracks an AAM through a video, an image sequence or a camera
// and writes one JSON line per frame. The pipeline is built in code around
// the aamtrack element (registered statically: no plugin path needed).
//
//   aam-track --model MODEL --out FITS.jsonl [--video OUT.mp4|OUT.mkv]
//             [OPTIONS] INPUT
//   aam-track --model MODEL --out-dir DIR [--jobs N] [--resume] INPUT...
// (batch mode: aam_track_batch.cc runs one child aam-track per input).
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
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>
#include <vector>

#include "aam/error.h"
#include "aam/model.h"
#include "aam/image_io.h"
#include "aam_fit_serialise.h"
#include "aam_track_batch.h"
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

constexpr int kMaxJobs = 1024;

constexpr char kUsage[] =
    "Usage: aam-track --model MODEL --out FITS.jsonl [--video OUT.mp4|.mkv]\n"
    "                 [OPTIONS] INPUT\n"
    "       aam-track --model MODEL --out-dir DIR [--video mp4|mkv] [--jobs N]\n"
    "                 [--resume] [--list FILE] [OPTIONS] [INPUT...]\n"
    "\n"
    "Tracks an Active Appearance Model through INPUT and writes one JSON line\n"
    "per frame, also for frames without objects:\n"
    "  {\"frame\": n, \"pts_ns\": t, \"objects\": [{\"id\": k, \"state\": s,\n"
    "   \"error\": e, \"visible_fraction\": f, \"points\": [[x, y], ...],\n"
    "   \"visible\": [1, 0, ...]}]}\n"
    "`visible_fraction` is the fraction of the object the fit saw and\n"
    "`visible` has one flag per point, 0 where --robust found it occluded\n"
    "(with --no-robust all 1, the fraction being the part inside the frame).\n"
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
    "  --model MODEL        model file written by aam-build, or a shipped model's\n"
    "                       short name (face; see models/README.md) (required)\n"
    "  --out FITS.jsonl     where the fits go (required for one INPUT; '-' =\n"
    "                       stdout)\n"
    "  --video OUT          also write the annotated video, H.264 in\n"
    "                       Matroska for OUT.mkv, else in fragmented MP4\n"
    "                       (one fragment a second); both play when cut\n"
    "  --start-number N     first index of an image pattern (default 0)\n"
    "  --                   every later argument is an INPUT\n";

constexpr char kUsageBatch[] =
    "\n"
    "Many inputs (batch mode: several INPUTs, --list or --out-dir):\n"
    "  --out-dir DIR        required: each input's fits go to DIR/NAME.json (and\n"
    "                       its video to DIR/NAME.mp4|.mkv with --video mp4|mkv),\n"
    "                       NAME being the input's file name without extension;\n"
    "                       for an image pattern D/P%05d.png it is D's name, plus\n"
    "                       \"_P\" when P (trimmed of _-. ) is not empty. Two\n"
    "                       inputs with one NAME are refused. DIR is created.\n"
    "  --list FILE          more inputs, one a line ('-' = stdin); blank lines\n"
    "                       and lines starting with # are ignored\n"
    "  --jobs N             inputs run at once, each in its own aam-track\n"
    "                       process (default 1; 0 = one per CPU)\n"
    "  --resume             skip the inputs whose complete output is in DIR\n"
    "Each input runs as in single mode, but its outputs are written under a\n"
    "temporary name (DIR/.NAME.json.aam-track-PID) and renamed only when the\n"
    "input ended cleanly: a file DIR/NAME.json is always complete, which is\n"
    "what --resume relies on. An input that fails or is interrupted keeps\n"
    "DIR's older output, if any; a rerun without --resume replaces outputs.\n"
    "stderr gets the children's messages prefixed with their input, a status\n"
    "line per input (OK or FAILED and why, frames, objects found and lost,\n"
    "seconds), a progress line and a summary. Exit status: 0 when every\n"
    "input is OK (or skipped as complete), 1 when any failed. A signal stops\n"
    "launching inputs and is passed on to the running ones, which finish\n"
    "cleanly (their outputs stay temporary, so they are redone by --resume);\n"
    "a second signal aborts them.\n";

constexpr char kUsageEnd[] =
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
  std::string detector;  // "" or "facedetect" (--detector)
  // aamtrack properties set from options other than --init and
  // --max-iterations: (property, value for gst_util_set_object_arg).
  std::vector<std::pair<std::string, std::string>> properties;
  // The element settings given on the command line, as they were given
  // (option, value...): a batch passes them on to every child.
  std::vector<std::string> element_args;
  // Batch mode (several inputs, --list or --out-dir; see aam_track_batch.h).
  std::vector<std::string> inputs;  // INPUT arguments, then --list lines
  std::vector<std::string> lists;   // --list files, in order
  std::string out_dir;
  std::string video_kind;  // --video mp4|mkv with --out-dir
  int jobs = 1;
  bool resume = false;
  bool batch_child = false;  // internal: a child run by a batch
};

// At most kMaxShownBytes of `s`, for a message.
std::string Shown(const std::string& s) {
  if (s.size() <= kMaxShownBytes) return s;
  return s.substr(0, kMaxShownBytes) + "... (" + std::to_string(s.size()) +
         " bytes)";
}

// aamtrack's GParamSpec of `property`. Precondition: aamtrack is registered.
GParamSpec* TrackProperty(const char* property) {
  gpointer klass = g_type_class_ref(GST_TYPE_AAM_TRACK);
  GParamSpec* spec =
      g_object_class_find_property(G_OBJECT_CLASS(klass), property);
  g_type_class_unref(klass);  // the class is static: the spec stays valid
  g_assert(spec != nullptr);
  return spec;
}

// The value of an integer option that sets the aamtrack property `property`:
// the range is the property's own (its GParamSpec), so the tool and the
// element cannot disagree. Throws UsageError. Precondition: aamtrack is
// registered.
int ParsePropertyInt(const std::string& option, const std::string& text,
                     const char* property) {
  GParamSpec* spec = TrackProperty(property);
  g_assert(G_IS_PARAM_SPEC_INT(spec));
  const int lo = G_PARAM_SPEC_INT(spec)->minimum;
  const int hi = G_PARAM_SPEC_INT(spec)->maximum;
  // ParseInt quotes the text: keep a huge one out of the message.
  if (text.size() > kMaxShownBytes)
    throw UsageError(option + ": '" + Shown(text) + "' is not an integer");
  return aam::tools::ParseInt(option, text, lo, hi);
}

// Same for a double property.
double ParsePropertyDouble(const std::string& option, const std::string& text,
                           const char* property) {
  GParamSpec* spec = TrackProperty(property);
  g_assert(G_IS_PARAM_SPEC_DOUBLE(spec));
  if (text.size() > kMaxShownBytes)
    throw UsageError(option + ": '" + Shown(text) + "' is not a number");
  return aam::tools::ParseDouble(option, text, G_PARAM_SPEC_DOUBLE(spec)->minimum,
                                 G_PARAM_SPEC_DOUBLE(spec)->maximum);
}

// The nicks of aamtrack's "init" enum ("auto|roi|none").
std::string InitNicks() {
  GParamSpec* spec = TrackProperty("init");
  GEnumClass* e = G_PARAM_SPEC_ENUM(spec)->enum_class;
  std::string nicks;
  for (guint i = 0; i < e->n_values; i++) {
    if (i > 0) nicks += '|';
    nicks += e->values[i].value_nick;
  }
  return nicks;
}

// One help line per element option, with the range and default read from
// aamtrack's GParamSpecs.
std::string ElementOptionsHelp() {
  auto int_range = [](const char* property) {
    GParamSpec* spec = TrackProperty(property);
    const GParamSpecInt* i = G_PARAM_SPEC_INT(spec);
    const std::string hi = i->maximum == G_MAXINT ? std::string("any") : std::to_string(i->maximum);
    return "default " + std::to_string(i->default_value) + ", " + std::to_string(i->minimum) + ".." + hi;
  };
  auto bool_default = [](const char* property) {
    return std::string(G_PARAM_SPEC_BOOLEAN(TrackProperty(property))->default_value ? "on" : "off");
  };
  const GParamSpecDouble* q = G_PARAM_SPEC_DOUBLE(TrackProperty("quality"));
  GParamSpecEnum* init = G_PARAM_SPEC_ENUM(TrackProperty("init"));
  const GEnumValue* init_default = g_enum_get_value(init->enum_class, init->default_value);
  char quality[160];
  std::snprintf(quality, sizeof quality, "default %g, %g..%g", q->default_value, q->minimum, q->maximum);
  std::string h;
  h += "  --max-iterations N   search iterations per level and frame (" + int_range("max-iterations") + ")\n";
  h += "  --init " + InitNicks() + "  how new objects are found (default " +
       init_default->value_nick + "): auto searches the\n"
       "                       frame (Algorithm 1); none starts from the mean shape at\n"
       "                       the frame centre; roi searches only inside detector\n"
       "                       boxes, so it needs --detector\n";
  h += "  --detector facedetect  run OpenCV's face detector (gstreamer1.0-opencv,\n"
       "                       cascade from opencv-data) before aamtrack; its \"face\"\n"
       "                       boxes are what --init roi searches\n";
  h += "  --max-objects N      most objects tracked at once (" + int_range("max-objects") + ")\n";
  h += "  --redetect-interval N  with --max-objects > 1: frames between searches for\n"
       "                       more objects; 0 = only when nothing is tracked (" + int_range("redetect-interval") + ")\n";
  h += "  --quality F          factor on the model's fit-error threshold above which\n"
       "                       an object is lost; < 1 stricter (" + std::string(quality) + ")\n";
  h += "  --robust, --no-robust  occlusion-robust fitting, or least squares:\n"
       "                       outlying mesh cells are left out of the fit and\n"
       "                       the landmarks under them, or whose closest samples\n"
       "                       fit badly, get 0 in \"visible\"\n"
       "                       (default " + bool_default("robust") + ")\n";
  h += "  --temporal-filter, --no-temporal-filter  start each fit from a\n"
       "                       constant-velocity Kalman prediction of the pose and\n"
       "                       shape, or from the last fit (default " + bool_default("temporal-filter") + ")\n";
  h += "  --max-search-configurations N  most whole-frame search configurations per\n"
       "                       frame; 0 = no limit (" + int_range("max-search-configurations") + ")\n";
  h += "  --search sync|async|auto  where the search for new objects runs (default\n"
       "                       auto: async for a live input such as a camera, else\n"
       "                       sync, whose output depends on the input alone)\n";
  const GParamSpecDouble* b = G_PARAM_SPEC_DOUBLE(TrackProperty("search-budget"));
  char budget[160];
  std::snprintf(budget, sizeof budget, "default %g = none, %g..%g", b->default_value, b->minimum, b->maximum);
  h += "  --search-budget MS   sync: about the most time one frame takes, the search\n"
       "                       resuming in the next frames (" + std::string(budget) + ")\n";
  return h;
}

void PrintUsage() {
  std::fputs(kUsage, stdout);
  std::fputs("\nTracker options (aamtrack's properties; ranges and defaults are the\n"
             "element's):\n", stdout);
  std::fputs(ElementOptionsHelp().c_str(), stdout);
  std::fputs(kUsageBatch, stdout);
  std::fputs(kUsageEnd, stdout);
}

// Parses the command line; throws UsageError. --help prints the usage and
// exits. Precondition: aamtrack is registered (for the ranges).
Options ParseArgs(int argc, char** argv) {
  Options o;
  bool options_end = false;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    // An element setting: checked here, passed on as given to batch children.
    auto element = [&](const std::string& value) {
      o.element_args.push_back(args.arg());
      o.element_args.push_back(value);
    };
    if (options_end || !args.IsOption()) {
      o.inputs.push_back(args.arg());
    } else if (args.Is("--")) {
      options_end = true;
    } else if (args.Is("-h") || args.Is("--help")) {
      PrintUsage();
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
      element(text);
    } else if (args.Is("--max-iterations")) {
      const std::string text = args.Value();
      o.max_iterations = ParsePropertyInt(args.arg(), text, "max-iterations");
      element(text);
    } else if (args.Is("--max-objects") || args.Is("--redetect-interval") ||
               args.Is("--max-search-configurations")) {
      const std::string text = args.Value();
      const int v = ParsePropertyInt(args.arg(), text, args.arg().c_str() + 2);
      o.properties.push_back({args.arg().substr(2), std::to_string(v)});
      element(text);
    } else if (args.Is("--quality")) {
      const std::string text = args.Value();
      const double v = ParsePropertyDouble(args.arg(), text, "quality");
      gchar buf[G_ASCII_DTOSTR_BUF_SIZE];
      o.properties.push_back({"quality", g_ascii_dtostr(buf, sizeof buf, v)});
      element(text);
    } else if (args.Is("--search-budget")) {
      const std::string text = args.Value();
      const double v = ParsePropertyDouble(args.arg(), text, "search-budget");
      gchar buf[G_ASCII_DTOSTR_BUF_SIZE];
      o.properties.push_back({"search-budget", g_ascii_dtostr(buf, sizeof buf, v)});
      element(text);
    } else if (args.Is("--search")) {
      const std::string text = args.Value();
      GEnumClass* e = G_PARAM_SPEC_ENUM(TrackProperty("search"))->enum_class;
      if (g_enum_get_value_by_nick(e, text.c_str()) == nullptr)
        throw UsageError("--search must be sync, async or auto, not '" + Shown(text) + "'");
      o.properties.push_back({"search", text});
      element(text);
    } else if (args.Is("--robust") || args.Is("--temporal-filter")) {
      o.properties.push_back({args.arg().substr(2), "true"});
      o.element_args.push_back(args.arg());
    } else if (args.Is("--no-robust") || args.Is("--no-temporal-filter")) {
      o.properties.push_back({args.arg().substr(5), "false"});
      o.element_args.push_back(args.arg());
    } else if (args.Is("--init")) {
      o.init = args.Value();
      GEnumClass* e = G_PARAM_SPEC_ENUM(TrackProperty("init"))->enum_class;
      if (g_enum_get_value_by_nick(e, o.init.c_str()) == nullptr)
        throw UsageError("--init must be " + InitNicks() + ", not '" + Shown(o.init) + "'");
      element(o.init);
    } else if (args.Is("--detector")) {
      o.detector = args.Value();
      if (o.detector != "facedetect")
        throw UsageError("--detector must be facedetect, not '" + Shown(o.detector) + "'");
      element(o.detector);
    } else if (args.Is("--list")) {
      o.lists.push_back(args.Value());
    } else if (args.Is("--out-dir")) {
      o.out_dir = args.Value();
      if (o.out_dir.empty()) throw UsageError("--out-dir needs a directory, not ''");
    } else if (args.Is("--jobs")) {
      const std::string text = args.Value();
      if (text.size() > kMaxShownBytes)
        throw UsageError(args.arg() + ": '" + Shown(text) + "' is not an integer");
      o.jobs = aam::tools::ParseInt(args.arg(), text, 0, kMaxJobs);
    } else if (args.Is("--resume")) {
      o.resume = true;
    } else if (args.Is("--batch-child")) {
      o.batch_child = true;
    } else {
      throw UsageError("unknown option " + Shown(args.arg()));
    }
  }
  if (o.model.empty()) throw UsageError("--model is required");
  // A short name ("face") is a shipped or $AAM_MODEL_PATH model.
  o.model = aam::ResolveModelPath(o.model);
  if (o.init == "roi" && o.detector.empty())
    throw UsageError("--init roi searches only inside the boxes of an upstream detector, and "
                     "INPUT carries none: add --detector facedetect (or use --init auto)");
  const bool batch = !o.out_dir.empty() || !o.lists.empty() || o.inputs.size() > 1;
  if (!batch) {
    if (o.resume) throw UsageError("--resume needs --out-dir DIR");
    if (o.jobs != 1) throw UsageError("--jobs needs --out-dir DIR");
    if (o.out.empty()) throw UsageError("--out is required");
    if (o.inputs.empty()) throw UsageError("INPUT is required");
    o.input = o.inputs[0];
    return o;
  }
  if (o.batch_child) throw UsageError("--batch-child takes one INPUT and --out");
  if (o.out_dir.empty())
    throw UsageError("several inputs (or --list) need --out-dir DIR: one output per input");
  if (!o.out.empty())
    throw UsageError("--out names one output: with --out-dir the outputs are "
                     "DIR/<input name>.json");
  if (!o.video.empty()) {
    if (o.video != "mp4" && o.video != "mkv")
      throw UsageError("with --out-dir, --video is the kind of video to write beside each "
                       "JSON file, mp4 or mkv, not '" + Shown(o.video) + "'");
    o.video_kind = o.video;
    o.video.clear();
  }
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
  // Objects initialised (found by a search) and lost, over all frames.
  guint64 found = 0, lost = 0;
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
  // A batch child keeps its temporary names to the end (see FinishBatchChild).
  if (!app.committed && !app.options.batch_child) CommitOutputs(app);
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
  if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(buffer)) {
    aam::gst::SetObjects(fits, *meta);
    for (guint i = 0; i < meta->n_objects; i++) {
      if (meta->objects[i].state == GST_AAM_FIT_STATE_INITIALISED) app.found++;
      if (meta->objects[i].state == GST_AAM_FIT_STATE_LOST) app.lost++;
    }
  }
  if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(buffer)) {
    line += ", \"search\": \"";
    line += aam::gst::FitSearchName(meta->search);
    line += '"';
  }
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

std::string NotRegular(const std::string& path);
std::string NotRegularPath(const char* path) { return NotRegular(path); }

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

// Debian's opencv-data: the cascade --detector facedetect uses.
constexpr char kFaceCascade[] =
    "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml";

// facedetect (gst-plugins-bad's OpenCV plugin) drawing nothing. Its nose,
// mouth and eye cascades are not in opencv-data: it finds faces only.
GstElement* MakeFaceDetector() {
  if (NotRegularPath(kFaceCascade) != "")
    throw aam::Error(std::string("--detector facedetect: the face cascade '") + kFaceCascade + "' " +
                     NotRegularPath(kFaceCascade) + " (Debian package opencv-data)");
  // Its defaults name cascades opencv-data lacks: keep OpenCV's complaints
  // about them off stderr while the element is made and set up.
  const auto level = cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  GstElement* detector = gst_element_factory_make("facedetect", nullptr);
  if (detector != nullptr)
    g_object_set(detector, "display", FALSE, "profile", kFaceCascade, nullptr);
  cv::utils::logging::setLogLevel(level);
  if (detector == nullptr)
    throw aam::Error("--detector facedetect: GStreamer element 'facedetect' is not installed "
                     "(Debian package gstreamer1.0-opencv)");
  return detector;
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
  for (const auto& [property, value] : app.options.properties)
    gst_util_set_object_arg(G_OBJECT(track), property.c_str(), value.c_str());
  gst_bin_add_many(bin, app.convert, track, nullptr);
  if (app.options.detector.empty()) {
    if (!gst_element_link(app.convert, track))
      throw aam::Error("cannot link videoconvert ! aamtrack");
  } else {
    // facedetect wants RGB: convert ! facedetect ! convert ! aamtrack. Its
    // "face" ROI metas are the boxes init=roi searches.
    GstElement* detector = MakeFaceDetector();
    GstElement* back = Make("videoconvert");
    gst_bin_add_many(bin, detector, back, nullptr);
    if (!gst_element_link_many(app.convert, detector, back, track, nullptr))
      throw aam::Error("cannot link videoconvert ! facedetect ! videoconvert ! aamtrack");
  }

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
  // A batch child decides at the very end (FinishBatchChild).
  if (!app.options.batch_child) {
    if (app.exit_code == kExitOk) CommitOutputs(app);
    else DiscardOutputs(app);
  }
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

// The output name (no extension) of a batch input: see kUsageBatch.
std::string OutputName(const std::string& input) {
  const fs::path path(input);
  std::string name;
  InputKind kind = InputKind::kFile;
  try {
    kind = KindOf(input);
  } catch (const UsageError&) {
    // Named as a file; its child says what is wrong with it.
  }
  if (kind == InputKind::kSequence) {
    // D/P%05dS.ext -> "D_PS" (or "D" when PS, trimmed, is empty).
    const std::string stem = path.stem().string();
    std::string literal;
    for (size_t i = 0; i < stem.size(); i++) {
      if (stem[i] != '%') {
        literal += stem[i];
      } else if (i + 1 < stem.size() && stem[i + 1] == '%') {
        literal += '%';
        i++;
      } else {
        while (i < stem.size() && std::strchr("diu", stem[i]) == nullptr) i++;
      }
    }
    const size_t a = literal.find_first_not_of("_-. ");
    const size_t b = literal.find_last_not_of("_-. ");
    literal = a == std::string::npos ? "" : literal.substr(a, b - a + 1);
    std::error_code ec;
    const fs::path dir = fs::weakly_canonical(
        path.parent_path().empty() ? fs::path(".") : path.parent_path(), ec);
    name = ec ? std::string() : dir.filename().string();
    if (name.empty() || name == "/") name = literal;
    else if (!literal.empty()) name += "_" + literal;
  } else if (kind == InputKind::kCamera || kind == InputKind::kUri) {
    std::string rest = input.substr(input.find("://") + 3);
    rest = rest.substr(0, rest.find_first_of("?#"));
    while (!rest.empty() && rest.back() == '/') rest.pop_back();
    name = fs::path(rest).stem().string();
  } else {
    name = path.stem().string();
  }
  if (name.empty() || name == "." || name == "..") name = "input";
  return name;
}

aam::track::BatchJob BatchOf(const Options& o) {
  aam::track::BatchJob job;
  // The running executable itself, even if its file was replaced since.
  job.self = "/proc/self/exe";
  job.model = o.model;
  job.child_args = o.element_args;
  job.inputs = o.inputs;
  job.lists = o.lists;
  job.out_dir = o.out_dir;
  job.video_kind = o.video_kind;
  job.jobs = o.jobs;
  job.resume = o.resume;
  job.output_name = OutputName;
  return job;
}

// fsync(2) of the file at `path`; false on failure.
bool SyncPath(const std::string& path) {
  const int fd = open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = fsync(fd) == 0;
  close(fd);
  return ok;
}

// A batch child's end: only a run that ended cleanly (status 0: the whole
// input, no signal, no error) gives its outputs their real names, the video
// first and the fits last, each on disk (fsync) before its rename, so a
// DIR/NAME.json is always a complete output. Anything else removes them and
// leaves what DIR held. Then the status for the parent, one line on stdout.
int FinishBatchChild(App& app, int code) {
  if (code == kExitOk) {
    const bool synced = app.out_fd >= 0 && fsync(app.out_fd) == 0 &&
                        (app.video_temp.empty() || SyncPath(app.video_temp));
    if (!synced) {
      std::fprintf(stderr, "aam-track: error: writing '%s' failed: %s\n",
                   Shown(app.options.out).c_str(), std::strerror(errno));
      code = kExitFailure;
    } else if (!app.video_temp.empty() &&
               rename(app.video_temp.c_str(), app.options.video.c_str()) != 0) {
      std::fprintf(stderr, "aam-track: error: cannot rename '%s' to '%s': %s\n",
                   Shown(app.video_temp).c_str(), Shown(app.options.video).c_str(),
                   std::strerror(errno));
      code = kExitFailure;
    } else {
      app.video_temp.clear();
      if (!app.out_temp.empty() && rename(app.out_temp.c_str(), app.options.out.c_str()) != 0) {
        std::fprintf(stderr, "aam-track: error: cannot rename '%s' to '%s': %s\n",
                     Shown(app.out_temp).c_str(), Shown(app.options.out).c_str(),
                     std::strerror(errno));
        code = kExitFailure;
      } else {
        app.out_temp.clear();
      }
    }
  }
  app.committed = false;  // DiscardOutputs removes what is still temporary
  DiscardOutputs(app);
  std::printf("aam-track-status frames=%" G_GUINT64_FORMAT " found=%" G_GUINT64_FORMAT
              " lost=%" G_GUINT64_FORMAT "\n",
              app.frames.load(), app.found, app.lost);
  std::fflush(stdout);
  return code;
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
    if (app.options.input.empty()) return aam::track::RunBatch(BatchOf(app.options));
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
  if (app.options.batch_child) code = FinishBatchChild(app, code);
  if (app.out_fd >= 0 && app.out_fd != STDOUT_FILENO && close(app.out_fd) != 0)
    code = kExitFailure;
  return code;
}
