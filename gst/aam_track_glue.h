// The C++ side of the aamtrack element: its settings (the properties) and
// the state of one stream (model, tracker, input plan), kept out of the
// GObject part so gstaamtrack.cc reads like a plain GstVideoFilter.
// Internal to the plugin.
#pragma once

#include <gst/video/video.h>
#include <gstaammeta.h>

#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "aam/shape.h"
#include "aam/tracker.h"
#include "aam_fit_serialise.h"
#include "aam_frame_input.h"
#include "gstaamdraw.h"
#include "gstaamtrack.h"

namespace aam::gst {

// Property defaults. max-iterations = 3 is what the paper's tracking
// experiment uses per frame once a track exists.
inline constexpr int kDefaultMaxIterations = 3;
inline constexpr GstAamTrackInit kDefaultInit = GST_AAM_TRACK_INIT_AUTO;
inline constexpr int kDefaultMaxObjects = 1;
inline constexpr int kDefaultRedetectInterval = 0;
inline constexpr double kDefaultQuality = 1.0;
// As the library's TrackerOptions (tracker.h says why).
inline constexpr bool kDefaultTemporalFilter = true;
// As the library's TrackerOptions: the occlusion-robust norm costs under 2x
// L2 per frame (README "Occlusion and lighting").
inline constexpr bool kDefaultRobust = true;
inline constexpr bool kDefaultDraw = false;
inline constexpr bool kDefaultPostMessages = true;
// Whole-frame searches examine at most this many configurations per frame
// (25-45 ms on one core, by model), the rest in the following frames: a 1080p
// frame without the object costs a bounded time, not seconds.
inline constexpr int kDefaultMaxSearchConfigurations = 2000;
inline constexpr GstAamTrackSearch kDefaultSearch = GST_AAM_TRACK_SEARCH_AUTO;
inline constexpr double kDefaultSearchBudgetMs = 0;  // none
// search=async: the latency reported for the streaming thread's work
// (tracking alone: ~1-3 ms per object for the models we ship).
inline constexpr GstClockTime kAsyncLatency = 5 * GST_MSECOND;

// The properties that shape aam::TrackerOptions.
struct TrackSettings {
  int max_iterations = kDefaultMaxIterations;
  int max_objects = kDefaultMaxObjects;
  int redetect_interval = kDefaultRedetectInterval;
  double quality = kDefaultQuality;
  bool temporal_filter = kDefaultTemporalFilter;
  bool robust = kDefaultRobust;
  int max_search_configurations = kDefaultMaxSearchConfigurations;
  GstAamTrackInit init = kDefaultInit;  // -> TrackerOptions::new_objects
  GstAamTrackSearch search = kDefaultSearch;
  double search_budget_ms = kDefaultSearchBudgetMs;
  bool operator==(const TrackSettings&) const = default;
};

// Every property. The element copies them under its object lock once per
// frame, so a property changed while PLAYING applies from a frame boundary
// on and never mid-frame.
struct Settings {
  TrackSettings track;
  bool draw = kDefaultDraw;
  bool post_messages = kDefaultPostMessages;
  guint64 model_generation = 0;  // bumped by every set of "model"
};

// One aamtrack element's C++ state. `settings` is guarded by the element's
// GST_OBJECT_LOCK; everything else belongs to the streaming thread (and to
// start/stop, when streaming is off), except RequestReset(), which any
// thread may call. The stream (model, tracker, input plan) is created in
// Start() and SetInfo(), replaced by LoadModel() and dropped in Stop().
class TrackerGlue {
 public:
  // Guarded by GST_OBJECT_LOCK. The path is apart from `settings` so the
  // per-frame copy of the settings does not copy (allocate) it.
  Settings settings;
  std::string model_path;

  // Loads the model at `path` for a new stream. Throws aam::Error (no
  // model file, unreadable file); the glue holds no stream then.
  void Start(const std::string& path, const Settings& s);
  void Stop();

  // New caps: plans how frames of `info` reach the model and restarts the
  // tracks. Throws aam::Error when the format cannot be converted.
  void SetInfo(const GstVideoInfo& info);

  // True when `s` names another model than the loaded one.
  bool ModelChanged(const Settings& s) const {
    return !stream_ || stream_->model_generation != s.model_generation;
  }
  // Replaces the model by the one at `path`, or the one a short name such
  // as "face" stands for (aam::ResolveModelPath), (and the input plan, for its
  // channels), tracks restarting. Throws aam::Error (no such file, a
  // directory or other non-regular file, which is never opened, so a FIFO
  // cannot block the streaming thread; an unreadable model); the stream is
  // unchanged then.
  void LoadModel(const std::string& path, const Settings& s);
  // After a LoadModel() that failed mid-stream: the loaded model stands for
  // `s`'s generation, so ModelChanged() stays false (no retry every frame)
  // until "model" is set again. Returns false when there is no stream to
  // keep.
  bool KeepModel(const Settings& s) {
    if (!stream_) return false;
    stream_->model_generation = s.model_generation;
    return true;
  }

  // The next frame starts new tracks (flush, seek, new stream, DISCONT).
  void RequestReset() { reset_pending_ = true; }

  // Whether upstream is live (search=auto means async then). Streaming
  // thread (set_info).
  void SetLive(bool live) { live_ = live; }
  // The search mode `s` stands for on this stream.
  bool Async(const TrackSettings& s) const {
    return s.search == GST_AAM_TRACK_SEARCH_ASYNC ||
           (s.search == GST_AAM_TRACK_SEARCH_AUTO && live_);
  }
  // The latency the element adds for settings `s`: search-budget for a
  // budgeted sync search, kAsyncLatency for async, else 0 (an unbounded
  // sync search holds a frame as long as it takes: for offline use).
  GstClockTime Latency(const TrackSettings& s) const;

  // Tracks the objects in `frame` (mapped from `buffer` as the negotiated
  // info), replaces our metas on `buffer` by this frame's and returns its
  // GstAamFitMeta (owned by the buffer). Throws aam::Error / OpenCV errors.
  // Preconditions: Start() and SetInfo() succeeded; `buffer` is writable.
  GstAamFitMeta* Track(GstBuffer* buffer, GstVideoFrame* frame,
                       const Settings& s);

  // Draws `meta` into `frame` (mapped for writing).
  void Draw(const GstAamFitMeta& meta, GstVideoFrame* frame);

  // The loaded model, for log messages. Precondition: Start() succeeded.
  const Model& model() const { return stream_->tracker.model(); }
  // The class name and track parents of the last Track(), for its message.
  // Precondition: Start() succeeded.
  const FitLabels& labels() const { return stream_->labels; }

 private:
  struct BytesUnref {
    void operator()(GBytes* b) const { g_bytes_unref(b); }
  };
  struct Stream {
    Stream(const Model& model, const TrackerOptions& options)
        : tracker(model, options) {}
    Tracker tracker;
    TrackSettings applied;  // what `tracker` was configured with
    bool applied_async = false;
    guint64 model_generation = 0;
    // The triangulation, shared by every meta of the stream.
    std::unique_ptr<GBytes, BytesUnref> triangles;
    // The model's class name (roi-type) and, per current track, the
    // upstream box that started it.
    FitLabels labels;
    std::vector<TrackParent> next_parents;  // scratch of UpdateParents
  };

  // The upstream detections of this frame (init=roi): every ROI meta that
  // is not our own, as priors for NewObjects::kFromPriors, and their ids
  // (prior_ids_, index for index).
  const std::vector<Box>& CollectPriors(GstBuffer* buffer);
  // The parents of this frame's objects: a track started from prior k gets
  // that ROI's id, a track keeps its parent while it lives, others have -1.
  void UpdateParents(Stream& stream, const std::vector<TrackedObject>& objects);

  std::unique_ptr<Stream> stream_;
  std::optional<GstVideoInfo> info_;  // the negotiated caps
  FrameInput input_;
  std::atomic<bool> reset_pending_{true};
  std::atomic<bool> live_{false};
  MeshEdgeCache edges_;
  cv::Mat coverage_;  // DrawFitsInPlace()'s scratch, sized in SetInfo()

  // Per-frame scratch, kept to avoid reallocations.
  std::vector<float> points_;
  std::vector<Box> priors_;
  std::vector<int> prior_ids_;
  // search=async: the ids of the priors of the frame handed to the search
  // (an object it finds names one of them, a few frames later).
  std::vector<int> searched_prior_ids_;
};

}  // namespace aam::gst
