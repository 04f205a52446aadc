// Frame-to-frame tracking (section 4 of the paper, with its future work).
#pragma once

#include <memory>
#include <vector>

#include "aam/fitter.h"
#include "aam/initialiser.h"

namespace aam {

enum class TrackState { kInitialised, kTracking, kLost };
const char* TrackStateName(TrackState s);

// How a Tracker starts the objects it does not track yet.
enum class NewObjects {
  // Algorithm 1 over the whole frame (bounded per frame by
  // init.max_configurations), or in the prior boxes when Process() gets any.
  kSearchFrame,
  // Only in the prior boxes given to Process(): none given, none started.
  kFromPriors,
  // From the mean shape at the training size at the frame centre, refined
  // by a search there (the object is placed there by the user); prior
  // boxes are ignored.
  kAtCentre,
};
const char* NewObjectsName(NewObjects n);

// Where the search for new objects runs.
enum class SearchMode {
  // In Process(): the output depends on the frames alone (unless
  // search_budget_ms bounds it by time).
  kSync,
  // On a thread the Tracker owns, over the latest frame handed to it (a
  // frame offered while it is busy is not searched: never a backlog).
  // Process() only tracks, and adopts what a finished search found on an
  // earlier frame after refining it on the current one. For live streams:
  // a frame costs the tracking alone.
  kAsync,
};
const char* SearchModeName(SearchMode m);

// What one Process() did besides tracking (Tracker::last_frame()).
enum class SearchActivity {
  kNone,       // no search wanted: the objects wanted are tracked
  kSearched,   // searched this frame (kAsync: handed to the search thread)
  kTruncated,  // kSync with a budget: searched, stopped by the budget (resumed next frame)
  kSkipped,    // a search was wanted but not run on this frame (kAsync: busy; kSync: no budget left)
};
const char* SearchActivityName(SearchActivity a);

struct FrameReport {
  SearchActivity search = SearchActivity::kNone;
  // kAsync: the frame (Process() calls since construction, from 1) on which
  // the objects initialised in this frame were found, or -1 if none was
  // adopted. Their TrackedObject::prior indexes that frame's priors.
  long long adopted_from = -1;
  long long frame = 0;  // this frame's number
};

struct TrackerOptions {
  TrackerOptions();
  // fit.max_iterations defaults to 3, as the paper, and fit.refine_iterations
  // to 3: the inverse-compositional project-out stage after each frame's fit
  // (talking face: 2.99 -> 2.55 px at 0.34 -> 0.52 ms per frame, README
  // "Speed"); fit.norm to ErrorNorm::kRobust, which keeps tracks under
  // partial occlusion and reports landmark visibility at under 2x the cost
  // of L2 (README "Occlusion and lighting"); fit.refine_polish_iterations
  // to 0: the polish moved the talking face's cross-validation by 2 %
  // (2.04 -> 2.00 px) but the occlusion sequences both ways, with wrong
  // frames where there were none (README "Fitting and tracking").
  FitOptions fit;
  InitOptions init;               // init.max_objects is not read: max_objects below is
  NewObjects new_objects = NewObjects::kSearchFrame;
  int max_objects = 1;
  int redetect_interval = 0;      // frames between full searches for new objects; 0 = only when lost
  // Hysteresis: a track is kept while its error stays within keep_factor
  // times the quality threshold a new detection must meet.
  double keep_factor = 1.5;
  // Each track's fit starts from a constant-velocity Kalman prediction of
  // its pose and parameters rather than from its last fit. The robust fit
  // classifies its cells at the coarsest level's start, and a start a
  // frame's motion off (about 1 px) scores a shadowed half, whose contrast
  // is low, as hidden; the prediction keeps the start close. Over the
  // occlusion validation seeds 9-24 (bench_occlusion_seeds) the shadow
  // edge lost 24 frames instead of 220, the highlight 0 instead of 191,
  // and the 40 % occluders reported 0 wrong frames instead of 3; the
  // talking face's cross-validation is unchanged (2.040 px,
  // tools/talking-cv.sh). README "Occlusion and lighting".
  bool temporal_filter = true;
  double process_noise = 0.05;    // Kalman: relative acceleration noise
  SearchMode search = SearchMode::kSync;
  // kSync: about the most time in milliseconds one Process() takes. The
  // objects tracked are always tracked; the search for new ones (prior
  // boxes in turn, the whole frame resuming where the last frame stopped,
  // re-initialising a failing track) uses what is left, and at least a
  // tenth of the budget (one prior box) so it always moves on. 0 = no bound
  // (the output is then reproducible run after run). Not read by kAsync.
  double search_budget_ms = 0;
  // kAsync: the search thread's nice value (Linux; 0 = as the caller).
  int search_nice = 10;
  void Validate() const;
};

struct TrackedObject {
  int id = 0;
  TrackState state = TrackState::kLost;
  FitResult fit;
  // In the frame an object starts from one of Process()'s prior boxes: that
  // box's index in `priors` (so a caller can link the track to the
  // detection that started it); -1 in every other case.
  int prior = -1;
};

// The one stateful type: carries fits from frame to frame. Move-only: its
// tracks belong to one stream (a moved-from Tracker may only be destroyed
// or assigned to).
// Thread safety: none; use one Tracker per stream. (kAsync's search thread
// is internal: it is joined by the destructor and by set_options().)
class Tracker {
 public:
  Tracker(const Model& model, const TrackerOptions& options = {});
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  // Processes one frame (CV_8UC1 or CV_8UC3, any stride) and returns the
  // objects: tracked ones first, then (if any) those lost in this frame.
  // The reference stays valid until the next Process(), set_options() or
  // Reset(). Allocation-free in steady tracking (once the frame size and
  // the objects are steady).
  const std::vector<TrackedObject>& Process(const cv::Mat& frame);
  // Same, with boxes from an upstream detector where new objects are
  // searched for (see NewObjects; kAtCentre ignores them, and so are boxes
  // without positive, finite size).
  const std::vector<TrackedObject>& Process(const cv::Mat& frame,
                                            const std::vector<Box>& priors);
  // What the last Process() did besides tracking.
  const FrameReport& last_frame() const;
  // Forgets all tracks: the next frame initialises from scratch. A running
  // kAsync search is cancelled and its result never adopted.
  void Reset();
  // New options; the tracks are kept. Throws aam::Error for invalid ones.
  void set_options(const TrackerOptions& options);
  const TrackerOptions& options() const;
  const Model& model() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace aam
