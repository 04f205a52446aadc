#include "aam/tracker.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "aam/error.h"
#include "background_search.h"
#include "kalman.h"
#include "procrustes.h"
#include "model_data.h"

namespace aam {

const char* TrackStateName(TrackState s) {
  switch (s) {
    case TrackState::kInitialised: return "initialised";
    case TrackState::kTracking: return "tracking";
    case TrackState::kLost: return "lost";
  }
  return "?";
}

const char* NewObjectsName(NewObjects n) {
  switch (n) {
    case NewObjects::kSearchFrame: return "search-frame";
    case NewObjects::kFromPriors: return "from-priors";
    case NewObjects::kAtCentre: return "at-centre";
  }
  return "?";
}

const char* SearchModeName(SearchMode m) {
  switch (m) {
    case SearchMode::kSync: return "sync";
    case SearchMode::kAsync: return "async";
  }
  return "?";
}

const char* SearchActivityName(SearchActivity a) {
  switch (a) {
    case SearchActivity::kNone: return "tracked";
    case SearchActivity::kSearched: return "searched";
    case SearchActivity::kTruncated: return "truncated";
    case SearchActivity::kSkipped: return "skipped";
  }
  return "?";
}

TrackerOptions::TrackerOptions() {
  fit.max_iterations = 3;
  fit.refine_iterations = 3;
  fit.refine_polish_iterations = 0;
  fit.norm = ErrorNorm::kRobust;
}

void TrackerOptions::Validate() const {
  fit.Validate();
  init.Validate();
  if (max_objects < 1 || max_objects > 64) throw Error("TrackerOptions.max_objects must be in [1, 64]");
  if (redetect_interval < 0) throw Error("TrackerOptions.redetect_interval must be >= 0");
  if (!(process_noise > 0 && std::isfinite(process_noise))) throw Error("TrackerOptions.process_noise must be > 0");
  if (!(keep_factor >= 1 && keep_factor <= 100)) throw Error("TrackerOptions.keep_factor must be in [1, 100]");
  if (new_objects != NewObjects::kSearchFrame && new_objects != NewObjects::kFromPriors &&
      new_objects != NewObjects::kAtCentre)
    throw Error("TrackerOptions.new_objects is not a NewObjects value");
  if (search != SearchMode::kSync && search != SearchMode::kAsync)
    throw Error("TrackerOptions.search is not a SearchMode value");
  if (!(search_budget_ms >= 0 && search_budget_ms <= 1e6))
    throw Error("TrackerOptions.search_budget_ms must be in [0, 1e6]");
  if (search_nice < 0 || search_nice > 19) throw Error("TrackerOptions.search_nice must be in [0, 19]");
}

namespace {

// The tracks' window (BuildFramePyramid): beyond a third of the object's
// size, this many pixels of the coarsest level on each side; a fit whose
// landmarks come within kWindowGuardPx pixels of the coarsest level of a
// cut edge is done again on the whole pyramid. The 5-tap filter reads 2
// pixels across a cut at each level, so level L's pixels within about 3
// of it differ from the whole pyramid's; bilinear sampling reads 1 more.
constexpr double kWindowReachPx = 8;
constexpr double kWindowGuardPx = 4;

Box Grow(const Box& b, double f) {
  return {b.x - 0.5 * (f - 1) * b.width, b.y - 0.5 * (f - 1) * b.height, b.width * f, b.height * f};
}

// The smallest box holding both.
Box Union(const Box& a, const Box& b) {
  const double x0 = std::min(a.x, b.x), y0 = std::min(a.y, b.y);
  const double x1 = std::max(a.x + a.width, b.x + b.width), y1 = std::max(a.y + a.height, b.y + b.height);
  return {x0, y0, x1 - x0, y1 - y0};
}

// The mean shape at the training objects' size, centred at the origin.
Box MeanShapeBox(const Model& model) {
  const Shape mean = model.ShapeInstance(0, Eigen::VectorXd::Zero(model.num_params(0)));
  const Box box = BoundingBox(mean * model.Summary().mean_size);
  return {-box.width / 2, -box.height / 2, box.width, box.height};
}

}  // namespace

using Clock = std::chrono::steady_clock;

namespace {
// The fit options of the search for new objects: under ErrorNorm::kRobust
// the search itself uses L2. Algorithm 1 fits many candidates, each dearer
// under the robust norm (its cells are scored at every evaluation), and a
// new object is acquired in the open; its track then fits robustly from
// the next frame.
// (Re-initialising a failing track around its last position keeps the
// tracks' norm: that is where an occluder is.)
FitOptions SearchFitOptions(const FitOptions& fit) {
  FitOptions f = fit;
  if (f.norm == ErrorNorm::kRobust) f.norm = ErrorNorm::kL2;
  return f;
}

// A kept track under partial occlusion: its hidden landmarks have no
// evidence of their own, so they must move as the visible ones do (the
// similarity of the visible landmarks from the last frame) within this
// fraction of the shape's RMS radius, on average. Further off, the model is
// inventing the hidden part (on aam-synth's cassette at 40 % hidden it
// jumped 5 px in a frame while the visible part stayed within 1.2 px):
// the track is reported lost rather than wrong. It catches a jump, not a
// slow slide (README, "Occlusion and lighting").
constexpr double kMaxHiddenDrift = 0.05;
// A jump is also judged against the track's fits of this many frames
// before the last: one that brings the hidden landmarks back to where one
// of those puts them (moved as its visible ones moved since) undoes an
// earlier slide, and is kept. Under aam-synth's highlight a fit can slide
// a corner 3-4 px over a few frames at no rise in cost, then snap back;
// judged against the slid fit alone, the return was reported lost, and the
// L2 search found the object only after the highlight (bench_occlusion_seeds
// over seeds 1-872: the highlight's lost frames 1355 -> 169, the 40 %
// kinds' wrong frames no more on any set; README "Occlusion and lighting").
constexpr int kDriftHistory = 10;
// ... and only when its cost is well within the threshold it was tested
// against (E <= this many FitResult::error_threshold: for a tracked fit the
// model's times keep_factor, for one found again around the track the
// model's own). Without it, on seeds 489-680 (a scratch trace not in the
// repo), the 8 of 65 jumps kept above 0.65 of it (0.67-1.40, clutter and
// black 40 %) were 0.11-2.30 px off, one of them wrong; the 57 below, at
// most 1.13 px.
constexpr double kUndoMaxCost = 0.65;

// A robust track (ErrorNorm::kRobust) whose visible fraction falls by more
// than this in one frame was fitted under last frame's visibility prior,
// which did not know the new occluder: its first iterations used the
// occluder's cells. The frame is fitted again from the same start with
// the first fit's own visibility as the prior (one step of alternating
// the fit and the occlusion mask). On aam-synth's cassette at 40 % hidden,
// seeds 1-24, the wrong frames fell from 9 to 6 (README "Occlusion and
// lighting"); builds with 0.15 and 0.25 here gave the same 40 % counts.
constexpr double kSuddenOcclusion = 0.2;

// Mean distance of the hidden landmarks of `cur` from where the similarity
// that best maps the visible ones of `prev` onto `cur` takes them; 0 when
// no landmark is hidden, or fewer than 3 are visible (nothing to judge by).
double HiddenDrift(const Shape& prev, const Shape& cur, const std::vector<uint8_t>& visible) {
  const Eigen::Index n = cur.cols();
  if (prev.cols() != n || static_cast<Eigen::Index>(visible.size()) != n) return 0;
  const Eigen::Index nv = std::count_if(visible.begin(), visible.end(), [](uint8_t v) { return v != 0; });
  Similarity t;
  if (nv < 3 || nv == n || !internal::AlignSimilarityOn(prev, cur, visible.data(), &t)) return 0;
  double drift = 0;
  for (Eigen::Index k = 0; k < n; ++k)
    if (!visible[static_cast<size_t>(k)]) drift += (Eigen::Vector2d(cur.col(k)) - t * Eigen::Vector2d(prev.col(k))).norm();
  return drift / static_cast<double>(n - nv);
}

}  // namespace

struct Tracker::Impl {
  struct Track {
    int id = 0;
    bool fresh = true;   // detected in this frame
    int prior = -1;      // the prior box it started from, in its first frame
    FitResult fit;
    internal::ConstantVelocityKalman kalman;
    // The shapes of its last kDriftHistory frames before the last one, a
    // ring (Drifted).
    std::array<Shape, kDriftHistory> history;
    int history_size = 0, history_head = 0;
    void Remember(const Shape& s) {
      if (history_size == 0)  // sized once: the later frames do not allocate
        for (Shape& h : history) h.resize(s.rows(), s.cols());
      history[static_cast<size_t>(history_head)] = s;
      history_head = (history_head + 1) % kDriftHistory;
      history_size = std::min(history_size + 1, kDriftHistory);
    }
  };

  Impl(const Model& model, const TrackerOptions& o)
      : model(model), options(o), fitter(model, o.fit), initialiser(model, o.init, SearchFitOptions(o.fit)), recovery(model, o.init, o.fit),
        keep_options(o.fit), adopt_options(o.fit), centre_box(MeanShapeBox(model)) {
    keep_options.quality_factor *= o.keep_factor;
    adopt_options.max_iterations = o.init.final_iterations;
  }

  Model model;
  TrackerOptions options;
  ImagePyramid pyramid;
  Fitter fitter;
  Initialiser initialiser;  // new objects (SearchFitOptions)
  Initialiser recovery;     // a failing track, around its last position, with the tracks' own fit options
  FitOptions keep_options;  // fit options of tracks being propagated
  // kAsync: refining a found object on a later frame, and recovering a
  // failing track on this thread (Algorithm 1's k iterations, every level).
  FitOptions adopt_options;
  Box centre_box;           // NewObjects::kAtCentre, relative to the frame centre
  FitWorkspace workspace;
  FitState start;
  Shape last_shape;  // a track's landmarks before this frame's fit (HiddenDrift)
  // Whether a fit's hidden landmarks drift from the motion of its visible
  // ones since last_shape by more than kMaxHiddenDrift of its radius,
  // unless it undoes a slide: its cost within kUndoMaxCost of the threshold
  // and its hidden landmarks within that bound of one of the track's
  // earlier shapes (Track::history). The cells' vote (point_supported),
  // not the output flags: with those the check let 4 wrong frames through
  // on clutter 40 % seed 2.
  bool Drifted(const Track& t, const FitResult& fit) const {
    const double limit = kMaxHiddenDrift * internal::RmsRadius(fit.shape_in_image);
    if (HiddenDrift(last_shape, fit.shape_in_image, fit.point_supported) <= limit) return false;
    if (!(fit.error <= kUndoMaxCost * fit.error_threshold)) return true;
    for (int k = 0; k < t.history_size; ++k)
      if (HiddenDrift(t.history[static_cast<size_t>(k)], fit.shape_in_image, fit.point_supported) <= limit) return false;
    return true;
  }
  Eigen::VectorXd z, q, r;
  std::vector<Track> tracks;     // [0, active) tracked, then those lost this frame
  std::vector<Track> added;      // found in this frame
  std::vector<Box> existing;     // boxes of the tracked objects (searches only)
  std::vector<TrackedObject> out;
  int next_id = 1;
  long long frame = 0;
  // The part of Psi the next whole-frame search covers (Detect() takes it
  // modulo the number of parts); wraps long before int overflow.
  int search_part = 0;
  FrameReport report;

  // kSync with a time budget: this frame's deadline; where the next
  // whole-frame search resumes in Psi and the next prior box; the measured
  // cost of searching one prior box (a running mean).
  Clock::time_point deadline = Clock::time_point::max();
  int search_cursor = 0;
  size_t prior_cursor = 0;
  double box_cost_s = 0;
  bool budgeted() const { return options.search == SearchMode::kSync && options.search_budget_ms > 0; }
  bool OutOfTime(double reserve_s = 0) const {
    return budgeted() && Clock::now() + std::chrono::duration<double>(reserve_s) >= deadline;
  }

  // kAsync: the search thread (started by the first search), what it found
  // (scratch), the regions of a request and, per region, the index of the
  // prior it is (-1: not a prior) for the running request and the next, and
  // the frame of the last request. `frame_in` is the frame Process() got.
  std::unique_ptr<internal::BackgroundSearch> background;
  internal::BackgroundSearch::Result adopted;
  std::vector<Box> submit_regions;
  std::vector<int> submit_index, next_submit_index;
  long long last_submit = -1;
  const cv::Mat* frame_in = nullptr;

  // Kalman state: (a, b, tx, ty, c...).
  void ToVector(const FitState& s, Eigen::VectorXd& v) const {
    v.resize(4 + s.params.size());
    v(0) = s.image_from_model.a;
    v(1) = s.image_from_model.b;
    v(2) = s.image_from_model.tx;
    v(3) = s.image_from_model.ty;
    v.tail(s.params.size()) = s.params;
  }
  void FromVector(const Eigen::VectorXd& v, FitState& s) const {
    s.image_from_model = Similarity{v(0), v(1), v(2), v(3)};
    s.params.resize(v.size() - 4);
    s.params = v.tail(v.size() - 4);
  }
  // A prediction (ToVector's layout) is finite and within a factor 2 of
  // the last fit's scale.
  static bool PlausiblePrediction(const Eigen::VectorXd& p, const Track& t) {
    if (!(p.size() >= 4 && p.allFinite())) return false;
    const double ratio = Similarity{p(0), p(1), p(2), p(3)}.scale() / t.fit.state.image_from_model.scale();
    return ratio > 0.5 && ratio < 2.0;
  }
  void StartKalman(Track& t) {
    const double scale = t.fit.state.image_from_model.scale();
    ToVector(t.fit.state, z);
    q.resize(z.size());
    r.resize(z.size());
    q.head<2>().setConstant(options.process_noise * 0.1);
    q.segment<2>(2).setConstant(options.process_noise * scale);
    r.head<2>().setConstant(0.01);
    r.segment<2>(2).setConstant(0.01 * scale);
    for (Eigen::Index i = 0; i < z.size() - 4; ++i) {
      q(4 + i) = options.process_noise * model.ParamSigma(0, static_cast<int>(i));
      r(4 + i) = 0.05 * model.ParamSigma(0, static_cast<int>(i));
    }
    t.kalman.Reset(z, q, r);
  }

  // The frame's pyramid: BuildFramePyramid() makes it of a window around
  // the tracks when every object wanted is tracked (no search can want the
  // rest of the frame unless a fit fails); WholePyramid() makes it whole
  // first if it is not (a search, a fit near the window's edge).
  void BuildFramePyramid(const cv::Mat& image, const std::vector<Box>& priors);
  ImagePyramid& WholePyramid() {
    if (!pyramid.whole()) pyramid.Build(*frame_in, model.num_levels(), model.channels());
    return pyramid;
  }
  // Whether a fit on a window's pyramid ended clear of the window's cut
  // edges (where the filter read across the cut). Only the final shape is
  // tested: a coarse level's or a trial's state that came nearer is not
  // (the margin is meant to keep them inside).
  bool ClearOfWindowEdge(const FitResult& fit) const;
  int PropagateTracks();
  void SearchNewObjects(int active, const std::vector<Box>& priors);
  void AdoptFound(int active);
  void SubmitSearch(int active, const std::vector<Box>* regions);
  const std::vector<TrackedObject>& Emit(int active);
};

void Tracker::Impl::BuildFramePyramid(const cv::Mat& image, const std::vector<Box>& priors) {
  // A window only when no search is wanted this frame: kSync (kAsync may
  // adopt what its thread found anywhere), all objects tracked, no prior
  // boxes, no re-detection due (as SearchNewObjects decides it).
  const long long next = frame + 1;  // this Process()'s frame number
  const bool due = options.redetect_interval > 0 && next % options.redetect_interval == 0;
  const bool windowed = options.search == SearchMode::kSync && !tracks.empty() &&
                        static_cast<int>(tracks.size()) >= options.max_objects && priors.empty() && !due;
  if (!windowed) {
    pyramid.Build(image, model.num_levels(), model.channels());
    return;
  }
  // Around each track's last shape: a third of its size, and the filter's
  // reach across the cut at the coarsest level, on each side. (The Kalman
  // prediction's shift is not added: a third of the size covers a frame's
  // motion, and a fit that ends near a cut is done again on the whole
  // pyramid. Widened by the predicted shift, the windows moved the
  // occlusion seeds 9-24 both ways, by float rounding alone.)
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const Track& t : tracks) {
    const Box b = BoundingBox(t.fit.shape_in_image);
    const double margin = std::max(b.width, b.height) / 3 + kWindowReachPx * std::ldexp(1.0, model.num_levels() - 1);
    x0 = std::min(x0, b.x - margin);
    y0 = std::min(y0, b.y - margin);
    x1 = std::max(x1, b.x + b.width + margin);
    y1 = std::max(y1, b.y + b.height + margin);
  }
  const double cx0 = std::clamp(x0, 0.0, static_cast<double>(image.cols)), cy0 = std::clamp(y0, 0.0, static_cast<double>(image.rows));
  const double cx1 = std::clamp(x1, 0.0, static_cast<double>(image.cols)), cy1 = std::clamp(y1, 0.0, static_cast<double>(image.rows));
  if (!(cx1 - cx0 >= 1 && cy1 - cy0 >= 1)) {
    pyramid.Build(image, model.num_levels(), model.channels());
    return;
  }
  const cv::Rect window(static_cast<int>(std::floor(cx0)), static_cast<int>(std::floor(cy0)),
                        static_cast<int>(std::ceil(cx1) - std::floor(cx0)), static_cast<int>(std::ceil(cy1) - std::floor(cy0)));
  pyramid.BuildWindow(image, model.num_levels(), model.channels(), window);
}

bool Tracker::Impl::ClearOfWindowEdge(const FitResult& fit) const {
  const Box b = BoundingBox(fit.shape_in_image);
  if (!(std::isfinite(b.x) && std::isfinite(b.y) && std::isfinite(b.width) && std::isfinite(b.height))) return false;
  const double guard = kWindowGuardPx * std::ldexp(1.0, model.num_levels() - 1);
  const cv::Point o = pyramid.origin();
  const double wx1 = o.x + pyramid.width(), wy1 = o.y + pyramid.height();
  const cv::Size image = pyramid.image_size();
  // A side on the image's own border is no cut: the whole pyramid ends there too.
  const bool left = o.x == 0 || b.x - o.x >= guard, top = o.y == 0 || b.y - o.y >= guard;
  const bool right = wx1 >= image.width || wx1 - (b.x + b.width) >= guard;
  const bool bottom = wy1 >= image.height || wy1 - (b.y + b.height) >= guard;
  return left && top && right && bottom;
}

// Phase 1: each track from the Kalman prediction (from its last fit with
// temporal_filter off, or when the prediction is implausible), with the
// paper's few iterations; a failed fit is re-initialised around its last
// position and the prediction (Algorithm 1 with their box as the prior).
// Tracks still failing move behind the others. Returns the number still
// tracked.
int Tracker::Impl::PropagateTracks() {
  size_t lost_begin = tracks.size();
  for (size_t i = 0; i < tracks.size();) {
    Track& t = tracks[i];
    t.fresh = false;
    const Eigen::VectorXd* predicted =
        options.temporal_filter && t.kalman.initialised() ? &t.kalman.Predict() : nullptr;
    if (predicted && PlausiblePrediction(*predicted, t)) {
      FromVector(*predicted, start);
      start.visible = t.fit.state.visible;  // the robust fit's prior (fitter.h)
    } else {
      // No prediction, or an implausible one: from the last fit, and the
      // filter restarts from this frame's fit.
      if (predicted) t.kalman = internal::ConstantVelocityKalman{};
      start = t.fit.state;
    }
    last_shape = t.fit.shape_in_image;
    auto reject_drift = [&] {
      if (t.fit.passed_quality && Drifted(t, t.fit)) t.fit.passed_quality = false;
    };
    const double seen_before = t.fit.visible_fraction;
    fitter.Fit(pyramid, start, keep_options, workspace, &t.fit);
    if (!pyramid.whole() && (!t.fit.passed_quality || !ClearOfWindowEdge(t.fit)))
      fitter.Fit(WholePyramid(), start, keep_options, workspace, &t.fit);  // as if there were no window
    if (t.fit.passed_quality && keep_options.norm == ErrorNorm::kRobust &&
        seen_before - t.fit.visible_fraction > kSuddenOcclusion && !t.fit.state.visible.empty()) {
      start.visible = t.fit.state.visible;
      fitter.Fit(WholePyramid(), start, keep_options, workspace, &t.fit);
    }
    reject_drift();
    if (!t.fit.passed_quality && options.search == SearchMode::kAsync) {
      // No search on this thread: one longer fit from the same start.
      fitter.Fit(WholePyramid(), start, adopt_options, workspace, &t.fit);
      reject_drift();
      if (t.fit.passed_quality && options.temporal_filter) StartKalman(t);
    } else if (!t.fit.passed_quality) {
      // Re-initialised around its last position, unless the budget is spent.
      if (!OutOfTime()) {
        SearchArea around;  // whole, as a prior box
        around.max_objects = 1;
        // Around the last fit and the prediction both: the prediction may be
        // what failed.
        const Box from_start = BoundingBox(start.image_from_model * model.ShapeInstance(0, start.params));
        around.region = Grow(last_shape.cols() > 0 ? Union(BoundingBox(last_shape), from_start) : from_start, 1.2);
        std::vector<FitResult> found = recovery.Detect(WholePyramid(), recovery.options(), around);
        // The fit found must not drift from the last one either: at 40 %
        // hidden, the search's fit can settle with the hidden side slid
        // 2.5 px (seed 37 of the black band, frame 103).
        if (!found.empty() && Drifted(t, found[0])) found.clear();
        if (!found.empty()) {
          t.fit = found[0];
          t.fresh = true;
          if (options.temporal_filter) StartKalman(t);
        }
      }
    } else if (options.temporal_filter) {
      if (t.kalman.initialised()) {
        ToVector(t.fit.state, z);
        t.kalman.Update(z);
      } else {
        StartKalman(t);
      }
    }
    if (!t.fit.passed_quality) {
      // Lost: move to the end, reported once by Emit, then dropped.
      std::rotate(tracks.begin() + static_cast<long>(i), tracks.begin() + static_cast<long>(i) + 1, tracks.end());
      --lost_begin;
      if (i >= lost_begin) break;
      continue;
    }
    t.Remember(last_shape);
    ++i;
  }
  return static_cast<int>(lost_begin);
}

// Phase 2: new objects, when below max_objects, by the NewObjects policy:
// in the prior boxes, at the frame centre, or over the whole frame (when
// nothing is tracked or the re-detection interval is due). Fills `added`;
// kAsync adopts what the search thread found and hands it this frame.
void Tracker::Impl::SearchNewObjects(int active, const std::vector<Box>& priors) {
  added.clear();
  report.search = SearchActivity::kNone;
  report.adopted_from = -1;
  existing.clear();
  for (int i = 0; i < active; ++i) existing.push_back(BoundingBox(tracks[static_cast<size_t>(i)].fit.shape_in_image));
  const bool async = options.search == SearchMode::kAsync;
  if (async) {
    AdoptFound(active);
    // A running search may want this frame to bring what it found up to date.
    if (background) background->Offer(*frame_in, frame);
  }
  if (active + static_cast<int>(added.size()) >= options.max_objects) return;
  const bool due = options.redetect_interval > 0 &&
                   (async ? frame - last_submit >= options.redetect_interval : frame % options.redetect_interval == 0);
  std::vector<Box> centre;
  const std::vector<Box>* regions = nullptr;  // null: the whole frame
  switch (options.new_objects) {
    case NewObjects::kSearchFrame:
      if (!priors.empty()) regions = &priors;
      else if (active != 0 && !due) return;
      break;
    case NewObjects::kFromPriors:
      if (priors.empty()) return;
      regions = &priors;
      break;
    case NewObjects::kAtCentre:
      centre.push_back(centre_box);
      centre[0].x += WholePyramid().width() / 2.0;
      centre[0].y += WholePyramid().height() / 2.0;
      regions = &centre;
      break;
  }
  // Regions worth searching: a box of positive, finite size that is not an
  // object tracked already.
  auto worth = [&](const Box& region) {
    if (!(region.width > 0 && region.height > 0 && std::isfinite(region.x) && std::isfinite(region.y) &&
          std::isfinite(region.width) && std::isfinite(region.height)))
      return false;
    for (const Box& e : existing)
      if (Iou(e, region) > 0.3) return false;
    return true;
  };
  if (async) {
    if (regions != nullptr) {
      submit_regions.clear();
      next_submit_index.clear();
      for (size_t k = 0; k < regions->size(); ++k)
        if (worth((*regions)[k])) {
          submit_regions.push_back((*regions)[k]);
          next_submit_index.push_back(regions == &priors ? static_cast<int>(k) : -1);
        }
      if (submit_regions.empty()) return;
    }
    SubmitSearch(active, regions != nullptr ? &submit_regions : nullptr);
    return;
  }
  report.search = SearchActivity::kSearched;
  if (budgeted()) {
    // The search always gets a tenth of the budget, even when tracking (or
    // a slow machine) spent all of it: it keeps moving on.
    const auto slice = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double, std::milli>(0.1 * options.search_budget_ms));
    deadline = std::max(deadline, Clock::now() + slice);
  }
  std::vector<FitResult> found;
  std::vector<int> found_prior;  // per found: its prior's index, or -1
  if (regions != nullptr) {
    // With a budget the boxes take turns: each frame starts where the last
    // one stopped.
    const size_t n = regions->size();
    const size_t first = budgeted() ? prior_cursor % n : 0;
    size_t done = 0;
    bool searched_one = false;
    for (; done < n; ++done) {
      const size_t k = (first + done) % n;
      const Box& region = (*regions)[k];
      if (!worth(region)) continue;
      // At least one box per frame, whatever the cost estimate says.
      if (searched_one && OutOfTime(box_cost_s)) break;
      searched_one = true;
      const Clock::time_point t0 = Clock::now();
      // A box is the budget's unit: searched whole (a region search is
      // bounded), or not at all.
      SearchArea area;
      area.region = region;
      area.max_objects = 1;
      for (FitResult& f : initialiser.Detect(WholePyramid(), initialiser.options(), area)) {
        found.push_back(std::move(f));
        found_prior.push_back(regions == &priors ? static_cast<int>(k) : -1);
      }
      const double cost = std::chrono::duration<double>(Clock::now() - t0).count();
      box_cost_s = box_cost_s == 0 ? cost : 0.8 * box_cost_s + 0.2 * cost;
    }
    if (budgeted()) {
      prior_cursor = (first + done) % n;
      if (done < n) report.search = done == 0 ? SearchActivity::kSkipped : SearchActivity::kTruncated;
    }
  } else {
    SearchArea whole;
    whole.max_objects = options.max_objects;
    if (budgeted()) {
      // Resumes in Psi where the last frame's search stopped.
      whole.deadline = deadline;
      whole.first = search_cursor;
      SearchReport searched;
      found = initialiser.Detect(WholePyramid(), initialiser.options(), whole, &searched);
      if (searched.configurations > 0)
        search_cursor = static_cast<int>((static_cast<long long>(search_cursor) + searched.examined) %
                                         searched.configurations);
      if (searched.examined < searched.configurations)
        report.search = searched.examined == 0 ? SearchActivity::kSkipped : SearchActivity::kTruncated;
    } else {
      whole.part = search_part;
      found = initialiser.Detect(WholePyramid(), whole);
      // The next search covers the next part (large frames, see
      // max_configurations), also when this one only found objects already
      // tracked; a new track starts the next search from part 0 (Emit).
      search_part = (search_part + 1) % (1 << 30);
    }
  }
  for (size_t k = 0; k < found.size(); ++k) {
    FitResult& f = found[k];
    if (active + static_cast<int>(added.size()) >= options.max_objects) break;
    const Box b = BoundingBox(f.shape_in_image);
    bool overlaps = false;
    for (const Box& e : existing) overlaps = overlaps || Iou(e, b) > options.init.max_overlap;
    if (overlaps) continue;
    existing.push_back(b);
    Track t;
    t.id = next_id++;
    t.prior = k < found_prior.size() ? found_prior[k] : -1;
    t.fit = std::move(f);
    if (options.temporal_filter) StartKalman(t);
    added.push_back(std::move(t));
  }
}

// kAsync: the objects the search thread found on an earlier frame, refined
// on this one (they moved since), join as new tracks unless they are
// tracked already or do not fit any more.
void Tracker::Impl::AdoptFound(int active) {
  if (!background || !background->Take(adopted)) return;
  for (size_t k = 0; k < adopted.found.size(); ++k) {
    if (active + static_cast<int>(added.size()) >= options.max_objects) break;
    Track t;
    fitter.Fit(WholePyramid(), adopted.found[k].state, adopt_options, workspace, &t.fit);
    if (!t.fit.passed_quality) continue;
    const Box b = BoundingBox(t.fit.shape_in_image);
    bool overlaps = false;
    for (const Box& e : existing) overlaps = overlaps || Iou(e, b) > options.init.max_overlap;
    if (overlaps) continue;
    existing.push_back(b);
    t.id = next_id++;
    const int region = adopted.region[k];
    t.prior = region >= 0 && static_cast<size_t>(region) < submit_index.size() ? submit_index[static_cast<size_t>(region)] : -1;
    if (options.temporal_filter) StartKalman(t);
    added.push_back(std::move(t));
    report.adopted_from = adopted.frame;
  }
}

// kAsync: hands this frame to the search thread, unless it is busy.
void Tracker::Impl::SubmitSearch(int active, const std::vector<Box>* regions) {
  if (!background)
    background = std::make_unique<internal::BackgroundSearch>(model, options.init, SearchFitOptions(options.fit),
                                                              options.search_nice);
  const int wanted = options.max_objects - active - static_cast<int>(added.size());
  if (!background->idle()) {
    report.search = SearchActivity::kSkipped;
    return;
  }
  // The search works on the frame as it was given: the pyramid's level 0 is
  // that frame as float, so the thread gets the caller's frame (kept by
  // Process()).
  if (!background->Submit(*frame_in, regions, search_part, regions != nullptr ? 1 : wanted, frame)) {
    report.search = SearchActivity::kSkipped;
    return;
  }
  // Maps the regions of the result to the priors of this frame.
  std::swap(submit_index, next_submit_index);
  if (regions == nullptr) submit_index.clear();
  last_submit = frame;
  if (regions == nullptr) search_part = (search_part + 1) % (1 << 30);
  report.search = SearchActivity::kSearched;
}

// Phase 3: the frame's objects (tracked, new, then lost) into `out`; the
// lost tracks are dropped and the new ones join.
const std::vector<TrackedObject>& Tracker::Impl::Emit(int active) {
  size_t n_out = 0;
  auto emit = [&](const Track& t, TrackState state) {
    if (out.size() <= n_out) out.resize(n_out + 1);
    TrackedObject& obj = out[n_out++];
    obj.id = t.id;
    obj.state = state;
    obj.fit = t.fit;
    obj.prior = state == TrackState::kInitialised ? t.prior : -1;
  };
  for (int i = 0; i < active; ++i) {
    const Track& t = tracks[static_cast<size_t>(i)];
    emit(t, t.fresh ? TrackState::kInitialised : TrackState::kTracking);
  }
  for (const Track& t : added) emit(t, TrackState::kInitialised);
  for (size_t i = static_cast<size_t>(active); i < tracks.size(); ++i) emit(tracks[i], TrackState::kLost);
  tracks.resize(static_cast<size_t>(active));
  if (!added.empty()) search_part = search_cursor = 0;
  for (Track& t : added) {
    t.prior = -1;  // only its first frame names the box it started from
    tracks.push_back(std::move(t));
  }
  added.clear();
  out.resize(n_out);
  return out;
}

Tracker::Tracker(const Model& model, const TrackerOptions& options) {
  options.Validate();
  impl_ = std::make_unique<Impl>(model, options);
}

Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

const TrackerOptions& Tracker::options() const { return impl_->options; }
const Model& Tracker::model() const { return impl_->model; }

void Tracker::set_options(const TrackerOptions& options) {
  options.Validate();
  auto fresh = std::make_unique<Impl>(impl_->model, options);
  fresh->tracks = std::move(impl_->tracks);
  // A filter is only updated while it is on: switched off, and on again
  // later, it would predict from where it stopped. Restarted instead from
  // the track's next fit.
  if (!options.temporal_filter || !impl_->options.temporal_filter)
    for (Impl::Track& t : fresh->tracks) t.kalman = internal::ConstantVelocityKalman{};
  fresh->next_id = impl_->next_id;
  fresh->frame = impl_->frame;
  fresh->search_part = impl_->search_part;
  fresh->search_cursor = impl_->search_cursor;
  fresh->prior_cursor = impl_->prior_cursor;
  fresh->report = impl_->report;
  impl_ = std::move(fresh);  // joins the old search thread, if any
}

const FrameReport& Tracker::last_frame() const { return impl_->report; }

void Tracker::Reset() {
  impl_->tracks.clear();
  impl_->out.clear();
  impl_->search_part = impl_->search_cursor = 0;
  impl_->prior_cursor = 0;
  impl_->last_submit = -1;
  if (impl_->background) impl_->background->Cancel();
}

const std::vector<TrackedObject>& Tracker::Process(const cv::Mat& frame) {
  static const std::vector<Box> kNoPriors;
  return Process(frame, kNoPriors);
}

const std::vector<TrackedObject>& Tracker::Process(const cv::Mat& frame, const std::vector<Box>& priors) {
  Impl& s = *impl_;
  if (s.budgeted())
    s.deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double, std::milli>(s.options.search_budget_ms));
  s.frame_in = &frame;
  s.BuildFramePyramid(frame, priors);
  ++s.frame;
  s.report.frame = s.frame;
  const int active = s.PropagateTracks();
  s.SearchNewObjects(active, priors);
  return s.Emit(active);
}

}  // namespace aam
