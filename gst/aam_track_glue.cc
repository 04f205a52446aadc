#include "aam_track_glue.h"

#include <glib/gstdio.h>
#include <sys/stat.h>

#include <array>
#include <cerrno>
#include <utility>

#include "aam/error.h"
#include "aam/model.h"
#include "aam_fit_serialise.h"

namespace aam::gst {
namespace {

GstAamFitSearch FitSearch(SearchActivity a) {
  switch (a) {
    case SearchActivity::kNone: return GST_AAM_FIT_SEARCH_NONE;
    case SearchActivity::kSearched: return GST_AAM_FIT_SEARCH_SEARCHED;
    case SearchActivity::kTruncated: return GST_AAM_FIT_SEARCH_TRUNCATED;
    case SearchActivity::kSkipped: return GST_AAM_FIT_SEARCH_SKIPPED;
  }
  return GST_AAM_FIT_SEARCH_NONE;
}

TrackerOptions MakeOptions(const TrackSettings& t, bool async) {
  TrackerOptions options;
  options.search = async ? SearchMode::kAsync : SearchMode::kSync;
  options.search_budget_ms = t.search_budget_ms;
  // The search thread may use every core: it runs at a lower priority
  // than the streaming threads (TrackerOptions::search_nice).
  if (async) options.init.threads = 0;
  options.fit.max_iterations = t.max_iterations;
  options.fit.quality_factor = t.quality;
  // robust=true: occlusion-robust fitting (outlying cells dropped, the
  // landmarks under them, or whose closest samples fit badly, flagged in
  // FitResult::point_visible).
  options.fit.norm = t.robust ? ErrorNorm::kRobust : ErrorNorm::kL2;
  options.max_objects = t.max_objects;
  options.redetect_interval = t.redetect_interval;
  options.temporal_filter = t.temporal_filter;
  options.init.max_configurations = t.max_search_configurations;
  switch (t.init) {
    case GST_AAM_TRACK_INIT_AUTO: options.new_objects = NewObjects::kSearchFrame; break;
    case GST_AAM_TRACK_INIT_ROI: options.new_objects = NewObjects::kFromPriors; break;
    case GST_AAM_TRACK_INIT_NONE: options.new_objects = NewObjects::kAtCentre; break;
  }
  options.Validate();
  return options;
}

}  // namespace

void TrackerGlue::Start(const std::string& path, const Settings& s) {
  Stop();
  LoadModel(path, s);
}

void TrackerGlue::Stop() {
  stream_.reset();
  input_ = FrameInput();
  reset_pending_ = true;
}

void TrackerGlue::SetInfo(const GstVideoInfo& info) {
  // A model is loaded in start(), before any caps; without one (start
  // failed) there is nothing to plan for.
  if (stream_) input_ = FrameInput::Plan(info, model().channels());
  info_ = info;
  PrepareInPlace(info, coverage_);
  // New caps, new stream geometry: the old tracks mean nothing here.
  reset_pending_ = true;
}

void TrackerGlue::LoadModel(const std::string& name, const Settings& s) {
  if (name.empty()) throw Error("no model file set");
  // A short name ("face") is a shipped or $AAM_MODEL_PATH model.
  const std::string path = ResolveModelPath(name);
  // stat before open: a directory would read as garbage and a FIFO would
  // block this (streaming) thread until someone writes to it.
  GStatBuf st;
  if (g_stat(path.c_str(), &st) != 0)
    throw Error("model file '" + path + "': " + g_strerror(errno));
  if (S_ISDIR(st.st_mode)) throw Error("model file '" + path + "' is a directory");
  if (!S_ISREG(st.st_mode))
    throw Error("model file '" + path + "' is not a regular file");
  // Elements (and pipelines) of one process with the same file share it.
  Model model = Model::LoadShared(path);
  auto next = std::make_unique<Stream>(model, MakeOptions(s.track, Async(s.track)));

  std::vector<guint32> indices;
  indices.reserve(3 * model.triangles().size());
  for (const std::array<int, 3>& t : model.triangles())
    for (int v : t) indices.push_back(static_cast<guint32>(v));
  next->triangles.reset(
      g_bytes_new(indices.data(), indices.size() * sizeof(guint32)));

  next->model_generation = s.model_generation;
  next->applied = s.track;
  next->applied_async = Async(s.track);
  next->labels.roi_type = g_quark_from_string(model.name().c_str());

  FrameInput input;
  if (info_) input = FrameInput::Plan(*info_, model.channels());

  stream_ = std::move(next);
  input_ = std::move(input);
  reset_pending_ = true;
}

const std::vector<Box>& TrackerGlue::CollectPriors(GstBuffer* buffer) {
  priors_.clear();
  prior_ids_.clear();
  gpointer state = nullptr;
  GstMeta* m;
  while ((m = gst_buffer_iterate_meta_filtered(
              buffer, &state, GST_VIDEO_REGION_OF_INTEREST_META_API_TYPE))) {
    auto roi = reinterpret_cast<GstVideoRegionOfInterestMeta*>(m);
    if (IsOwnRoi(roi)) continue;
    priors_.push_back({static_cast<double>(roi->x), static_cast<double>(roi->y),
                       static_cast<double>(roi->w), static_cast<double>(roi->h)});
    prior_ids_.push_back(roi->id);
  }
  return priors_;
}

void TrackerGlue::UpdateParents(Stream& stream,
                                const std::vector<TrackedObject>& objects) {
  std::vector<TrackParent>& next = stream.next_parents;
  next.clear();
  for (const TrackedObject& o : objects) {
    int parent = stream.labels.ParentOf(static_cast<guint>(o.id));
    if (o.prior >= 0 && static_cast<size_t>(o.prior) < prior_ids_.size())
      parent = prior_ids_[static_cast<size_t>(o.prior)];
    next.push_back({o.id, parent});
  }
  std::swap(next, stream.labels.parents);
}

GstAamFitMeta* TrackerGlue::Track(GstBuffer* buffer, GstVideoFrame* frame,
                                  const Settings& s) {
  Stream& stream = *stream_;
  const bool async = Async(s.track);
  if (!(s.track == stream.applied) || async != stream.applied_async) {
    stream.tracker.set_options(MakeOptions(s.track, async));
    stream.applied = s.track;
    stream.applied_async = async;
  }
  if (reset_pending_.exchange(false)) stream.tracker.Reset();

  MappedFrame scratch;
  const cv::Mat image = input_.Image(frame, scratch);
  const std::vector<TrackedObject>& objects =
      s.track.init == GST_AAM_TRACK_INIT_ROI
          ? stream.tracker.Process(image, CollectPriors(buffer))
          : stream.tracker.Process(image);
  const FrameReport& report = stream.tracker.last_frame();
  // Objects a search thread found name the priors of the frame it searched.
  if (report.adopted_from >= 0) std::swap(prior_ids_, searched_prior_ids_);
  UpdateParents(stream, objects);
  if (report.adopted_from >= 0) std::swap(prior_ids_, searched_prior_ids_);
  if (async && report.search == SearchActivity::kSearched)
    searched_prior_ids_.assign(prior_ids_.begin(), prior_ids_.end());

  RemoveFitMetas(buffer);
  GstAamFitMeta* meta = AttachFits(buffer, GST_VIDEO_INFO_WIDTH(&*info_),
                                   GST_VIDEO_INFO_HEIGHT(&*info_),
                                   stream.triangles.get(), objects,
                                   stream.labels, points_);
  meta->search = FitSearch(report.search);
  return meta;
}

GstClockTime TrackerGlue::Latency(const TrackSettings& s) const {
  if (Async(s)) return kAsyncLatency;
  if (s.search_budget_ms > 0)
    return static_cast<GstClockTime>(s.search_budget_ms * GST_MSECOND);
  return 0;
}

void TrackerGlue::Draw(const GstAamFitMeta& meta, GstVideoFrame* frame) {
  DrawFitsInPlace(meta, edges_.For(meta), DrawStyle{}, frame, coverage_);
}

}  // namespace aam::gst
