#include "aam/tracker.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "aam/error.h"
#include "kalman.h"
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

TrackerOptions::TrackerOptions() { fit.max_iterations = 3; }

void TrackerOptions::Validate() const {
  fit.Validate();
  init.Validate();
  if (max_objects < 1 || max_objects > 64) throw Error("TrackerOptions.max_objects must be in [1, 64]");
  if (redetect_interval < 0) throw Error("TrackerOptions.redetect_interval must be >= 0");
  if (!(process_noise > 0 && std::isfinite(process_noise))) throw Error("TrackerOptions.process_noise must be > 0");
  if (!(keep_factor >= 1 && keep_factor <= 100)) throw Error("TrackerOptions.keep_factor must be in [1, 100]");
}

namespace {

Box Grow(const Box& b, double f) {
  return {b.x - 0.5 * (f - 1) * b.width, b.y - 0.5 * (f - 1) * b.height, b.width * f, b.height * f};
}

}  // namespace

struct Tracker::Impl {
  struct Track {
    int id = 0;
    bool fresh = true;   // detected in this frame
    FitResult fit;
    internal::ConstantVelocityKalman kalman;
  };

  Impl(const Model& model, const TrackerOptions& o)
      : fitter(model, o.fit), initialiser(model, o.init, o.fit), keep_options(o.fit) {
    keep_options.quality_factor *= o.keep_factor;
  }

  ImagePyramid pyramid;
  Fitter fitter;
  Initialiser initialiser;
  FitOptions keep_options;  // fit options of tracks being propagated
  FitWorkspace workspace;
  FitState start;
  Eigen::VectorXd z, q, r;
  std::vector<Track> tracks;
  std::vector<TrackedObject> out;
  int next_id = 1;
  long long frame = 0;
  // The part of Psi the next whole-frame search covers (Detect() takes it
  // modulo the number of parts); wraps long before int overflow.
  int search_part = 0;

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
  void StartKalman(Track& t, const TrackerOptions& o) {
    const Model& m = fitter.model();
    const double scale = t.fit.state.image_from_model.scale();
    ToVector(t.fit.state, z);
    q.resize(z.size());
    r.resize(z.size());
    q.head<2>().setConstant(o.process_noise * 0.1);
    q.segment<2>(2).setConstant(o.process_noise * scale);
    r.head<2>().setConstant(0.01);
    r.segment<2>(2).setConstant(0.01 * scale);
    for (Eigen::Index i = 0; i < z.size() - 4; ++i) {
      q(4 + i) = o.process_noise * m.ParamSigma(0, static_cast<int>(i));
      r(4 + i) = 0.05 * m.ParamSigma(0, static_cast<int>(i));
    }
    t.kalman.Reset(z, q, r);
  }
};

Tracker::Tracker(const Model& model, const TrackerOptions& options)
    : model_(model), options_(options) {
  options_.Validate();
  impl_ = std::make_shared<Impl>(model_, options_);
}

void Tracker::set_options(const TrackerOptions& options) {
  options.Validate();
  options_ = options;
  auto fresh = std::make_shared<Impl>(model_, options_);
  fresh->tracks = std::move(impl_->tracks);
  fresh->next_id = impl_->next_id;
  fresh->frame = impl_->frame;
  fresh->search_part = impl_->search_part;
  impl_ = std::move(fresh);
}

void Tracker::Reset() {
  impl_->tracks.clear();
  impl_->out.clear();
  impl_->search_part = 0;
}

const std::vector<TrackedObject>& Tracker::Process(const cv::Mat& frame) {
  static const std::vector<Box> kNoPriors;
  return Process(frame, kNoPriors);
}

const std::vector<TrackedObject>& Tracker::Process(const cv::Mat& frame, const std::vector<Box>& priors) {
  Impl& s = *impl_;
  const TrackerOptions& o = options_;
  s.pyramid.Build(frame, model_.num_levels(), model_.channels());
  ++s.frame;
  size_t n_out = 0;
  auto emit = [&](const Impl::Track& t, TrackState state) {
    if (s.out.size() <= n_out) s.out.resize(n_out + 1);
    TrackedObject& obj = s.out[n_out++];
    obj.id = t.id;
    obj.state = state;
    obj.fit = t.fit;
  };

  // Propagate each track: last fit (or the Kalman prediction) as the start.
  size_t lost_begin = s.tracks.size();
  for (size_t i = 0; i < s.tracks.size();) {
    Impl::Track& t = s.tracks[i];
    t.fresh = false;
    if (o.temporal_filter && t.kalman.initialised()) s.FromVector(t.kalman.Predict(), s.start);
    else s.start = t.fit.state;
    s.fitter.Fit(s.pyramid, s.start, s.keep_options, s.workspace, &t.fit);
    if (!t.fit.passed_quality) {
      // Re-initialise around the last position first (Algorithm 1 with the
      // last box as the prior).
      InitOptions local = o.init;
      local.max_objects = 1;
      local.region = Grow(BoundingBox(s.start.image_from_model * model_.ShapeInstance(0, s.start.params)), 1.2);
      std::vector<FitResult> found = s.initialiser.Detect(s.pyramid, local);
      if (!found.empty()) {
        t.fit = found[0];
        t.fresh = true;
        if (o.temporal_filter) s.StartKalman(t, o);
      }
    } else if (o.temporal_filter) {
      if (t.kalman.initialised()) {
        s.ToVector(t.fit.state, s.z);
        t.kalman.Update(s.z);
      } else {
        s.StartKalman(t, o);
      }
    }
    if (!t.fit.passed_quality) {
      // Lost: move to the end, reported once below, then dropped.
      std::rotate(s.tracks.begin() + static_cast<long>(i), s.tracks.begin() + static_cast<long>(i) + 1, s.tracks.end());
      --lost_begin;
      if (i >= lost_begin) break;
      continue;
    }
    ++i;
  }

  // Look for new objects: when below max_objects and either nothing is
  // tracked, or the re-detection interval is due, or a prior box is given.
  const int active = static_cast<int>(lost_begin);
  const bool due = o.redetect_interval > 0 && s.frame % o.redetect_interval == 0;
  std::vector<Impl::Track> added;
  if (active < o.max_objects && (active == 0 || due || !priors.empty())) {
    std::vector<Box> existing;
    for (int i = 0; i < active; ++i) existing.push_back(BoundingBox(s.tracks[static_cast<size_t>(i)].fit.shape_in_image));
    std::vector<FitResult> found;
    if (!priors.empty()) {
      for (const Box& prior : priors) {
        if (!(prior.width > 0 && prior.height > 0)) continue;
        bool known = false;
        for (const Box& e : existing) known = known || Iou(e, prior) > 0.3;
        if (known) continue;
        InitOptions local = o.init;
        local.max_objects = 1;
        local.region = prior;
        for (FitResult& f : s.initialiser.Detect(s.pyramid, local)) found.push_back(std::move(f));
      }
    } else {
      InitOptions whole = o.init;
      whole.region.reset();
      whole.max_objects = o.max_objects;
      whole.part = s.search_part;
      found = s.initialiser.Detect(s.pyramid, whole);
      // The next search covers the next part (large frames, see
      // max_configurations), also when this one only found objects already
      // tracked; a new track (below) starts the next search from part 0.
      s.search_part = (s.search_part + 1) % (1 << 30);
    }
    for (FitResult& f : found) {
      if (active + static_cast<int>(added.size()) >= o.max_objects) break;
      const Box b = BoundingBox(f.shape_in_image);
      bool overlaps = false;
      for (const Box& e : existing) overlaps = overlaps || Iou(e, b) > o.init.max_overlap;
      if (overlaps) continue;
      existing.push_back(b);
      Impl::Track t;
      t.id = s.next_id++;
      t.fit = std::move(f);
      if (o.temporal_filter) s.StartKalman(t, o);
      added.push_back(std::move(t));
    }
  }
  for (int i = 0; i < active; ++i) {
    const Impl::Track& t = s.tracks[static_cast<size_t>(i)];
    emit(t, t.fresh ? TrackState::kInitialised : TrackState::kTracking);
  }
  for (const Impl::Track& t : added) emit(t, TrackState::kInitialised);
  for (size_t i = static_cast<size_t>(active); i < s.tracks.size(); ++i) emit(s.tracks[i], TrackState::kLost);
  s.tracks.resize(static_cast<size_t>(active));
  if (!added.empty()) s.search_part = 0;
  for (Impl::Track& t : added) s.tracks.push_back(std::move(t));
  s.out.resize(n_out);
  return s.out;
}

}  // namespace aam
