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

struct TrackerOptions {
  TrackerOptions();
  FitOptions fit;                 // fit.max_iterations defaults to 3, as the paper
  InitOptions init;               // init.max_objects is not read: max_objects below is
  NewObjects new_objects = NewObjects::kSearchFrame;
  int max_objects = 1;
  int redetect_interval = 0;      // frames between full searches for new objects; 0 = only when lost
  // Hysteresis: a track is kept while its error stays within keep_factor
  // times the quality threshold a new detection must meet.
  double keep_factor = 1.5;
  bool temporal_filter = false;   // constant-velocity Kalman prediction
  double process_noise = 0.05;    // Kalman: relative acceleration noise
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
// Thread safety: none; use one Tracker per stream.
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
  // Forgets all tracks: the next frame initialises from scratch.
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
