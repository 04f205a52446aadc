// Live streams through aamtrack (issue "Live streams never fall behind"),
// three measurements, each against a baseline from the same run:
//
//   bench_live nothing --model M [--size WxH] [--frames N]
//     `videotestsrc is-live=true pattern=snow ! WxH at 30 fps ! aamtrack
//     search=S ! fakesink sync=true` for S = sync, async: wall time from
//     PLAYING to EOS and the streaming thread's time inside aamtrack per
//     frame (median, 99th percentile; pad probes on both sides), and the
//     frames' search activity. Nothing is in view, so every frame wants a
//     search.
//   bench_live acquire --model M --frames DIR [--empty N] [--runs R] [--fps F]
//     DIR's frames (JPEG/PNG, sorted by name) played live by an appsrc at F
//     frames/s after N empty (mid-grey) frames: the frames from the first
//     frame of DIR to the first object reported, per run (runs shift N by a
//     few frames so the face appears at another point of the search cycle).
//   bench_live roi --model M [--boxes N] [--budget MS] [--frames F]
//     init=roi with N upstream boxes on every 640x480 frame (added by a pad
//     probe, spread over the frame, nothing in them): the time per frame
//     inside aamtrack with search-budget=MS against the unbounded sync
//     search (search-budget=0) in the same run.
//   bench_live streams --model M --image IMG [--max N] [--seconds S]
//     k = 1, 2, 4, ... live 640x480 30 fps streams in one process, each
//     `appsrc is-live=true ! aamtrack ! fakesink` fed the face of IMG moving
//     (a shifted copy per frame) by one capture thread: per k, the lag from
//     capture to the end of aamtrack (median, 99th percentile), the frames
//     with the face tracked, CPU per stream and resident memory. A k holds
//     in real time when its 99th-percentile lag stays under two frame
//     intervals and every stream tracks its face in >= 95 % of frames.
#include <gst/app/gstappsrc.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <gstaammeta.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void Die(const std::string& why) {
  std::fprintf(stderr, "bench_live: %s\n", why.c_str());
  std::exit(2);
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::floor(p * static_cast<double>(v.size() - 1) + 0.5)));
  return v[i];
}

double CpuSeconds() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

long RssKiB() {
  std::ifstream f("/proc/self/status");
  std::string key;
  while (f >> key) {
    if (key == "VmRSS:") {
      long v = 0;
      f >> v;
      return v;
    }
    std::getline(f, key);
  }
  return 0;
}

std::string Machine() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "?";
}

// Runs `pipeline` to EOS or error; returns false on error (printed).
bool RunToEos(GstElement* pipeline, double* wall_s) {
  GstBus* bus = gst_element_get_bus(pipeline);
  const auto t0 = Clock::now();
  gst_element_set_state(pipeline, GST_STATE_PLAYING);
  GstMessage* m = gst_bus_timed_pop_filtered(bus, GST_CLOCK_TIME_NONE,
                                             static_cast<GstMessageType>(GST_MESSAGE_EOS | GST_MESSAGE_ERROR));
  *wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  bool ok = true;
  if (GST_MESSAGE_TYPE(m) == GST_MESSAGE_ERROR) {
    GError* e = nullptr;
    gst_message_parse_error(m, &e, nullptr);
    std::fprintf(stderr, "bench_live: pipeline error: %s\n", e->message);
    g_error_free(e);
    ok = false;
  }
  gst_message_unref(m);
  gst_object_unref(bus);
  gst_element_set_state(pipeline, GST_STATE_NULL);
  return ok;
}

GstElement* Launch(const std::string& description) {
  GError* e = nullptr;
  GstElement* p = gst_parse_launch(description.c_str(), &e);
  if (e != nullptr) Die("cannot build '" + description + "': " + e->message);
  return p;
}

// Time spent inside one element per buffer, from probes on its two pads
// (both run on the streaming thread, sink before src).
struct ElementTimer {
  std::vector<double> ms;
  Clock::time_point entered;
  std::vector<int> search_counts = std::vector<int>(4, 0);
  int objects = 0;
  void Attach(GstElement* element) {
    GstPad* sink = gst_element_get_static_pad(element, "sink");
    GstPad* src = gst_element_get_static_pad(element, "src");
    gst_pad_add_probe(sink, GST_PAD_PROBE_TYPE_BUFFER, &ElementTimer::In, this, nullptr);
    gst_pad_add_probe(src, GST_PAD_PROBE_TYPE_BUFFER, &ElementTimer::Out, this, nullptr);
    gst_object_unref(sink);
    gst_object_unref(src);
  }
  static GstPadProbeReturn In(GstPad*, GstPadProbeInfo*, gpointer self) {
    static_cast<ElementTimer*>(self)->entered = Clock::now();
    return GST_PAD_PROBE_OK;
  }
  static GstPadProbeReturn Out(GstPad*, GstPadProbeInfo* info, gpointer data) {
    auto* self = static_cast<ElementTimer*>(data);
    self->ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - self->entered).count());
    if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(GST_PAD_PROBE_INFO_BUFFER(info))) {
      self->search_counts[static_cast<size_t>(meta->search)]++;
      for (guint i = 0; i < meta->n_objects; i++) self->objects += meta->objects[i].state != GST_AAM_FIT_STATE_LOST;
    }
    return GST_PAD_PROBE_OK;
  }
};

struct Args {
  std::string mode, model, frames_dir, image;
  int width = 640, height = 480, frames = 300, empty = 75, runs = 10, max_streams = 64, boxes = 256;
  double fps = 25, seconds = 6, budget = 20;
};

Args Parse(int argc, char** argv) {
  if (argc < 2) Die("usage: bench_live nothing|acquire|streams --model M [options] (see the source's header)");
  Args a;
  a.mode = argv[1];
  for (int i = 2; i < argc; i++) {
    const std::string k = argv[i];
    if (i + 1 >= argc) Die(k + " needs a value");
    const std::string v = argv[++i];
    if (k == "--model") a.model = v;
    else if (k == "--frames" && a.mode == "acquire") a.frames_dir = v;
    else if (k == "--frames") a.frames = std::stoi(v);
    else if (k == "--image") a.image = v;
    else if (k == "--empty") a.empty = std::stoi(v);
    else if (k == "--runs") a.runs = std::stoi(v);
    else if (k == "--fps") a.fps = std::stod(v);
    else if (k == "--max") a.max_streams = std::stoi(v);
    else if (k == "--seconds") a.seconds = std::stod(v);
    else if (k == "--boxes") a.boxes = std::stoi(v);
    else if (k == "--budget") a.budget = std::stod(v);
    else if (k == "--size") {
      if (std::sscanf(v.c_str(), "%dx%d", &a.width, &a.height) != 2) Die("--size WxH");
    } else Die("unknown option " + k);
  }
  if (a.model.empty()) Die("--model is required");
  return a;
}

int Nothing(const Args& a) {
  std::printf("machine: %s, %u cores\n", Machine().c_str(), std::thread::hardware_concurrency());
  std::printf("live, nothing in view: %d frames of %dx%d at 30 frames/s (videotestsrc is-live=true pattern=snow), "
              "model %s\n",
              a.frames, a.width, a.height, a.model.c_str());
  std::printf("%-7s %8s %14s %14s %9s %9s %9s\n", "search", "wall s", "median ms/fr", "p99 ms/frame", "searched",
              "skipped", "objects");
  for (const char* search : {"sync", "async"}) {
    char description[1024];
    std::snprintf(description, sizeof description,
                  "videotestsrc is-live=true pattern=snow num-buffers=%d ! "
                  "video/x-raw,format=I420,width=%d,height=%d,framerate=30/1 ! "
                  "aamtrack name=t model=\"%s\" search=%s ! fakesink sync=true",
                  a.frames, a.width, a.height, a.model.c_str(), search);
    GstElement* p = Launch(description);
    GstElement* t = gst_bin_get_by_name(GST_BIN(p), "t");
    ElementTimer timer;
    timer.Attach(t);
    double wall = 0;
    if (!RunToEos(p, &wall)) return 1;
    std::printf("%-7s %8.2f %14.2f %14.2f %9d %9d %9d\n", search, wall, Percentile(timer.ms, 0.5),
                Percentile(timer.ms, 0.99), timer.search_counts[GST_AAM_FIT_SEARCH_SEARCHED],
                timer.search_counts[GST_AAM_FIT_SEARCH_SKIPPED], timer.objects);
    gst_object_unref(t);
    gst_object_unref(p);
  }
  return 0;
}

// Adds `boxes` ROI metas of type "face" to every buffer reaching the pad
// (a grid over a 640x480 frame).
GstPadProbeReturn AddBoxes(GstPad*, GstPadProbeInfo* info, gpointer data) {
  const int boxes = *static_cast<const int*>(data);
  GstBuffer* b = gst_buffer_make_writable(GST_PAD_PROBE_INFO_BUFFER(info));
  GST_PAD_PROBE_INFO_DATA(info) = b;
  for (int k = 0; k < boxes; k++) {
    const guint x = static_cast<guint>((k * 37) % 540), y = static_cast<guint>((k * 53) % 380);
    gst_buffer_add_video_region_of_interest_meta(b, "face", x, y, 100, 100)->id = k;
  }
  return GST_PAD_PROBE_OK;
}

int Roi(const Args& a) {
  std::printf("machine: %s, %u cores\n", Machine().c_str(), std::thread::hardware_concurrency());
  std::printf("init=roi, %d boxes on each of %d frames of 640x480 (videotestsrc pattern=snow), model %s, search=sync\n",
              a.boxes, a.frames, a.model.c_str());
  std::printf("%-14s %14s %14s %14s %10s %10s\n", "search-budget", "median ms/fr", "p99 ms/frame", "max ms/frame",
              "searched", "truncated");
  for (double budget : {0.0, a.budget}) {
    char description[1024];
    std::snprintf(description, sizeof description,
                  "videotestsrc pattern=snow num-buffers=%d ! video/x-raw,format=I420,width=640,height=480,"
                  "framerate=30/1 ! aamtrack name=t model=\"%s\" init=roi search=sync search-budget=%g ! "
                  "fakesink sync=false",
                  budget == 0 ? std::min(a.frames, 10) : a.frames, a.model.c_str(), budget);
    GstElement* p = Launch(description);
    GstElement* t = gst_bin_get_by_name(GST_BIN(p), "t");
    GstPad* sink = gst_element_get_static_pad(t, "sink");
    gst_pad_add_probe(sink, GST_PAD_PROBE_TYPE_BUFFER, AddBoxes, const_cast<int*>(&a.boxes), nullptr);
    gst_object_unref(sink);
    ElementTimer timer;  // after AddBoxes: its probe runs second
    timer.Attach(t);
    double wall = 0;
    if (!RunToEos(p, &wall)) return 1;
    char label[32];
    std::snprintf(label, sizeof label, budget == 0 ? "0 (unbounded)" : "%g ms", budget);
    std::printf("%-14s %14.2f %14.2f %14.2f %10d %10d\n", label, Percentile(timer.ms, 0.5),
                Percentile(timer.ms, 0.99), Percentile(timer.ms, 1), timer.search_counts[GST_AAM_FIT_SEARCH_SEARCHED],
                timer.search_counts[GST_AAM_FIT_SEARCH_TRUNCATED]);
    gst_object_unref(t);
    gst_object_unref(p);
  }
  return 0;
}

// Frames handed to an appsrc in real time by a capture thread; each
// buffer is stamped with its capture running time.
struct LiveFeed {
  GstElement* src = nullptr;
  GstClockTime base = 0;
  GstClock* clock = nullptr;
  GstClockTime Now() const { return gst_clock_get_time(clock) - base; }
  void Push(const cv::Mat& grey, guint64 index, GstClockTime duration) {
    // I420 with neutral chroma (what a camera's luma would be).
    const gsize y = static_cast<gsize>(grey.cols) * static_cast<gsize>(grey.rows);
    GstBuffer* b = gst_buffer_new_allocate(nullptr, y + y / 2, nullptr);
    GstMapInfo map;
    gst_buffer_map(b, &map, GST_MAP_WRITE);
    for (int r = 0; r < grey.rows; r++) std::memcpy(map.data + static_cast<size_t>(r) * grey.cols, grey.ptr(r), grey.cols);
    std::memset(map.data + y, 128, y / 2);
    gst_buffer_unmap(b, &map);
    GST_BUFFER_PTS(b) = Now();
    GST_BUFFER_DURATION(b) = duration;
    GST_BUFFER_OFFSET(b) = index;
    gst_app_src_push_buffer(GST_APP_SRC(src), b);
  }
};

GstElement* LivePipeline(const std::string& model, int w, int h, int fps_n, int fps_d, LiveFeed* feed,
                         GstElement** track) {
  char description[1024];
  std::snprintf(description, sizeof description,
                "appsrc name=src is-live=true format=time do-timestamp=false max-buffers=8 "
                "caps=video/x-raw,format=I420,width=%d,height=%d,framerate=%d/%d ! "
                "aamtrack name=t model=\"%s\" ! fakesink sync=false async=false",
                w, h, fps_n, fps_d, model.c_str());
  GstElement* p = Launch(description);
  feed->src = gst_bin_get_by_name(GST_BIN(p), "src");
  *track = gst_bin_get_by_name(GST_BIN(p), "t");
  return p;
}

void StartLive(GstElement* p, LiveFeed* feed) {
  gst_element_set_state(p, GST_STATE_PLAYING);
  gst_element_get_state(p, nullptr, nullptr, 5 * GST_SECOND);
  feed->clock = gst_pipeline_get_clock(GST_PIPELINE(p));
  feed->base = gst_element_get_base_time(p);
}

void StopLive(GstElement* p, LiveFeed* feed) {
  gst_element_set_state(p, GST_STATE_NULL);
  gst_object_unref(feed->clock);
  gst_object_unref(feed->src);
}

// The first frame (by buffer offset) with an object, via a src-pad probe.
struct FirstObject {
  std::atomic<long long> offset{-1};
  static GstPadProbeReturn Probe(GstPad*, GstPadProbeInfo* info, gpointer data) {
    auto* self = static_cast<FirstObject*>(data);
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(b))
      for (guint i = 0; i < meta->n_objects; i++)
        if (meta->objects[i].state != GST_AAM_FIT_STATE_LOST && self->offset < 0)
          self->offset = static_cast<long long>(GST_BUFFER_OFFSET(b));
    return GST_PAD_PROBE_OK;
  }
};

int Acquire(const Args& a) {
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(a.frames_dir)) {
    const std::string ext = e.path().extension().string();
    if (ext == ".jpg" || ext == ".png") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) Die("no .jpg/.png frames in " + a.frames_dir);
  std::vector<cv::Mat> frames;
  for (const std::string& f : files) frames.push_back(cv::imread(f, cv::IMREAD_GRAYSCALE));
  const int w = frames[0].cols & ~1, h = frames[0].rows & ~1;
  for (cv::Mat& f : frames) f = f(cv::Rect(0, 0, w, h)).clone();
  const cv::Mat empty(h, w, CV_8UC1, cv::Scalar(128));
  const GstClockTime duration = static_cast<GstClockTime>(GST_SECOND / a.fps);
  std::printf("machine: %s, %u cores\n", Machine().c_str(), std::thread::hardware_concurrency());
  std::printf("acquisition: %zu frames of %dx%d played live at %.0f frames/s after ~%d empty frames, model %s\n",
              frames.size(), w, h, a.fps, a.empty, a.model.c_str());
  std::vector<double> delays;
  for (int run = 0; run < a.runs; run++) {
    const int n_empty = a.empty + 3 * run;
    LiveFeed feed;
    GstElement* track = nullptr;
    GstElement* p = LivePipeline(a.model, w, h, static_cast<int>(std::lround(a.fps * 1000)), 1000, &feed, &track);
    FirstObject first;
    GstPad* src = gst_element_get_static_pad(track, "src");
    gst_pad_add_probe(src, GST_PAD_PROBE_TYPE_BUFFER, &FirstObject::Probe, &first, nullptr);
    gst_object_unref(src);
    StartLive(p, &feed);
    const auto t0 = Clock::now();
    const int total = n_empty + static_cast<int>(frames.size());
    for (int i = 0; i < total && first.offset < 0; i++) {
      std::this_thread::sleep_until(t0 + std::chrono::nanoseconds(static_cast<long long>(i * duration)));
      feed.Push(i < n_empty ? empty : frames[static_cast<size_t>(i - n_empty)], static_cast<guint64>(i), duration);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const long long at = first.offset;
    StopLive(p, &feed);
    gst_object_unref(track);
    gst_object_unref(p);
    const long long delay = at < 0 ? -1 : at - n_empty;
    std::printf("run %2d: %d empty frames, face first reported on frame %lld = %lld frames after it appeared\n", run,
                n_empty, at, delay);
    if (delay >= 0) delays.push_back(static_cast<double>(delay));
  }
  std::printf("frames from appearing to found over %d runs (%zu found): min %.0f, median %.0f, max %.0f\n", a.runs,
              delays.size(), Percentile(delays, 0), Percentile(delays, 0.5), Percentile(delays, 1));
  return delays.size() == static_cast<size_t>(a.runs) ? 0 : 1;
}

// Lag from capture (the PTS, in running time) to the end of aamtrack, per
// stream.
struct StreamProbe {
  LiveFeed* feed = nullptr;
  std::mutex mu;
  std::vector<double> lag_ms;
  int frames = 0, tracked = 0;
  bool measuring = false;
  static GstPadProbeReturn Probe(GstPad*, GstPadProbeInfo* info, gpointer data) {
    auto* self = static_cast<StreamProbe*>(data);
    GstBuffer* b = GST_PAD_PROBE_INFO_BUFFER(info);
    const double lag = static_cast<double>(self->feed->Now() - GST_BUFFER_PTS(b)) / 1e6;
    bool face = false;
    if (const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(b))
      for (guint i = 0; i < meta->n_objects; i++) face = face || meta->objects[i].state != GST_AAM_FIT_STATE_LOST;
    std::lock_guard<std::mutex> lock(self->mu);
    if (!self->measuring) return GST_PAD_PROBE_OK;
    self->lag_ms.push_back(lag);
    self->frames++;
    self->tracked += face;
    return GST_PAD_PROBE_OK;
  }
};

int Streams(const Args& a) {
  cv::Mat face = cv::imread(a.image, cv::IMREAD_GRAYSCALE);
  if (face.empty()) Die("cannot read " + a.image);
  const int w = 640, h = 480;
  cv::resize(face, face, cv::Size(w, h));
  // The face moves: +-12 px horizontally, +-6 px vertically, period 2 s.
  std::vector<cv::Mat> moving;
  for (int i = 0; i < 60; i++) {
    const double t = 2 * M_PI * i / 60.0;
    const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 12 * std::sin(t), 0, 1, 6 * std::sin(2 * t));
    cv::Mat f;
    cv::warpAffine(face, f, shift, face.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    moving.push_back(f);
  }
  const GstClockTime duration = GST_SECOND / 30;
  std::printf("machine: %s, %u cores\n", Machine().c_str(), std::thread::hardware_concurrency());
  std::printf("many streams: k live 640x480 30 frames/s streams in one process, each appsrc ! aamtrack model=%s ! "
              "fakesink, a moving face (%s); %.0f s measured per k after 3 s of start-up\n",
              a.model.c_str(), a.image.c_str(), a.seconds);
  std::printf("%4s %12s %12s %10s %14s %10s %13s %8s\n", "k", "lag med ms", "lag p99 ms", "tracked %",
              "CPU ms/frame", "RSS MiB", "MiB per extra", "holds");
  const long rss_before = RssKiB();
  long rss_one = 0;
  int best = 0;
  for (int k = 1; k <= a.max_streams; k = k < 4 ? k * 2 : k + 4) {
    std::vector<LiveFeed> feeds(static_cast<size_t>(k));
    std::vector<GstElement*> pipelines, tracks;
    std::vector<std::unique_ptr<StreamProbe>> probes;
    for (int s = 0; s < k; s++) {
      GstElement* track = nullptr;
      pipelines.push_back(LivePipeline(a.model, w, h, 30, 1, &feeds[static_cast<size_t>(s)], &track));
      tracks.push_back(track);
      probes.push_back(std::make_unique<StreamProbe>());
      probes.back()->feed = &feeds[static_cast<size_t>(s)];
      GstPad* src = gst_element_get_static_pad(track, "src");
      gst_pad_add_probe(src, GST_PAD_PROBE_TYPE_BUFFER, &StreamProbe::Probe, probes.back().get(), nullptr);
      gst_object_unref(src);
    }
    for (int s = 0; s < k; s++) StartLive(pipelines[static_cast<size_t>(s)], &feeds[static_cast<size_t>(s)]);
    const auto t0 = Clock::now();
    const int warm = 90, total = warm + static_cast<int>(a.seconds * 30);
    double cpu0 = 0;
    Clock::time_point m0;
    for (int i = 0; i < total; i++) {
      std::this_thread::sleep_until(t0 + std::chrono::nanoseconds(static_cast<long long>(i * duration)));
      if (i == warm) {
        for (auto& p : probes) {
          std::lock_guard<std::mutex> lock(p->mu);
          p->measuring = true;
        }
        cpu0 = CpuSeconds();
        m0 = Clock::now();
      }
      for (int s = 0; s < k; s++)
        feeds[static_cast<size_t>(s)].Push(moving[static_cast<size_t>((i + 7 * s) % 60)], static_cast<guint64>(i),
                                           duration);
    }
    const double wall = std::chrono::duration<double>(Clock::now() - m0).count();
    const double cpu = CpuSeconds() - cpu0;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    std::vector<double> lags;
    double worst_tracked = 1;
    int frames = 0;
    for (auto& p : probes) {
      std::lock_guard<std::mutex> lock(p->mu);
      p->measuring = false;
      lags.insert(lags.end(), p->lag_ms.begin(), p->lag_ms.end());
      frames += p->frames;
      worst_tracked = std::min(worst_tracked, p->frames ? static_cast<double>(p->tracked) / p->frames : 0.0);
    }
    const long rss = RssKiB();
    if (k == 1) rss_one = rss;
    const double p99 = Percentile(lags, 0.99);
    const int expected = static_cast<int>(a.seconds * 30) * k;
    const bool holds = p99 < 2000.0 / 30 && worst_tracked >= 0.95 && frames >= expected * 95 / 100;
    std::printf("%4d %12.1f %12.1f %10.1f %14.2f %10.1f %13.2f %8s\n", k, Percentile(lags, 0.5), p99,
                100 * worst_tracked, frames ? 1e3 * cpu / frames : NAN, rss / 1024.0,
                k > 1 ? (rss - rss_one) / 1024.0 / (k - 1) : NAN, holds ? "yes" : "no");
    (void)wall;
    for (size_t s = 0; s < pipelines.size(); s++) {
      StopLive(pipelines[s], &feeds[s]);
      gst_object_unref(tracks[s]);
      gst_object_unref(pipelines[s]);
    }
    if (!holds) break;
    best = k;
  }
  std::printf("streams held in real time: %d (RSS before the first pipeline %.1f MiB, with one stream %.1f MiB)\n",
              best, rss_before / 1024.0, rss_one / 1024.0);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // each line as it is measured
  gst_init(&argc, &argv);
  const Args a = Parse(argc, argv);
  if (a.mode == "nothing") return Nothing(a);
  if (a.mode == "acquire") {
    if (a.frames_dir.empty()) Die("acquire needs --frames DIR");
    return Acquire(a);
  }
  if (a.mode == "roi") return Roi(a);
  if (a.mode == "streams") {
    if (a.image.empty()) Die("streams needs --image IMG");
    return Streams(a);
  }
  Die("unknown mode '" + a.mode + "'");
}
