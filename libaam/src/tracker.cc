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

const char* NewObjectsName(NewObjects n) {
  switch (n) {
    case NewObjects::kSearchFrame: return "search-frame";
    case NewObjects::kFromPriors: return "from-priors";
    case NewObjects::kAtCentre: return "at-centre";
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
  if (new_objects != NewObjects::kSearchFrame && new_objects != NewObjects::kFromPriors &&
      new_objects != NewObjects::kAtCentre)
    throw Error("TrackerOptions.new_objects is not a NewObjects value");
}

namespace {

Box Grow(const Box& b, double f) {
  return {b.x - 0.5 * (f - 1) * b.width, b.y - 0.5 * (f - 1) * b.height, b.width * f, b.height * f};
}

// The mean shape at the training objects' size, centred at the origin.
Box MeanShapeBox(const Model& model) {
  const Shape mean = model.ShapeInstance(0, Eigen::VectorXd::Zero(model.num_params(0)));
  const Box box = BoundingBox(mean * model.Summary().mean_size);
  return {-box.width / 2, -box.height / 2, box.width, box.height};
}

}  // namespace

struct Tracker::Impl {
  struct Track {
    int id = 0;
    bool fresh = true;   // detected in this frame
    int prior = -1;      // the prior box it started from, in its first frame
    FitResult fit;
    internal::ConstantVelocityKalman kalman;
  };

  Impl(const Model& model, const TrackerOptions& o)
      : model(model), options(o), fitter(model, o.fit), initialiser(model, o.init, o.fit), keep_options(o.fit),
        centre_box(MeanShapeBox(model)) {
    keep_options.quality_factor *= o.keep_factor;
  }

  Model model;
  TrackerOptions options;
  ImagePyramid pyramid;
  Fitter fitter;
  Initialiser initialiser;
  FitOptions keep_options;  // fit options of tracks being propagated
  Box centre_box;           // NewObjects::kAtCentre, relative to the frame centre
  FitWorkspace workspace;
  FitState start;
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

  int PropagateTracks();
  void SearchNewObjects(int active, const std::vector<Box>& priors);
  const std::vector<TrackedObject>& Emit(int active);
};

// Phase 1: each track from its last fit (or the Kalman prediction), with the
// paper's few iterations; a failed fit is re-initialised around its last
// position (Algorithm 1 with the last box as the prior). Tracks still failing
// move behind the others. Returns the number still tracked.
int Tracker::Impl::PropagateTracks() {
  size_t lost_begin = tracks.size();
  for (size_t i = 0; i < tracks.size();) {
    Track& t = tracks[i];
    t.fresh = false;
    if (options.temporal_filter && t.kalman.initialised()) FromVector(t.kalman.Predict(), start);
    else start = t.fit.state;
    fitter.Fit(pyramid, start, keep_options, workspace, &t.fit);
    if (!t.fit.passed_quality) {
      SearchArea around;
      around.max_objects = 1;
      around.region = Grow(BoundingBox(start.image_from_model * model.ShapeInstance(0, start.params)), 1.2);
      std::vector<FitResult> found = initialiser.Detect(pyramid, around);
      if (!found.empty()) {
        t.fit = found[0];
        t.fresh = true;
        if (options.temporal_filter) StartKalman(t);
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
    ++i;
  }
  return static_cast<int>(lost_begin);
}

// Phase 2: new objects, when below max_objects, by the NewObjects policy:
// in the prior boxes, at the frame centre, or over the whole frame (when
// nothing is tracked or the re-detection interval is due). Fills `added`.
void Tracker::Impl::SearchNewObjects(int active, const std::vector<Box>& priors) {
  added.clear();
  if (active >= options.max_objects) return;
  const bool due = options.redetect_interval > 0 && frame % options.redetect_interval == 0;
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
      centre[0].x += pyramid.width() / 2.0;
      centre[0].y += pyramid.height() / 2.0;
      regions = &centre;
      break;
  }
  existing.clear();
  for (int i = 0; i < active; ++i) existing.push_back(BoundingBox(tracks[static_cast<size_t>(i)].fit.shape_in_image));
  std::vector<FitResult> found;
  std::vector<int> found_prior;  // per found: its prior's index, or -1
  if (regions != nullptr) {
    for (size_t k = 0; k < regions->size(); ++k) {
      const Box& region = (*regions)[k];
      if (!(region.width > 0 && region.height > 0 && std::isfinite(region.x) && std::isfinite(region.y) &&
            std::isfinite(region.width) && std::isfinite(region.height)))
        continue;
      bool known = false;
      for (const Box& e : existing) known = known || Iou(e, region) > 0.3;
      if (known) continue;
      SearchArea area;
      area.region = region;
      area.max_objects = 1;
      for (FitResult& f : initialiser.Detect(pyramid, area)) {
        found.push_back(std::move(f));
        found_prior.push_back(regions == &priors ? static_cast<int>(k) : -1);
      }
    }
  } else {
    SearchArea whole;
    whole.max_objects = options.max_objects;
    whole.part = search_part;
    found = initialiser.Detect(pyramid, whole);
    // The next search covers the next part (large frames, see
    // max_configurations), also when this one only found objects already
    // tracked; a new track starts the next search from part 0 (Emit).
    search_part = (search_part + 1) % (1 << 30);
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
  if (!added.empty()) search_part = 0;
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
  s.pyramid.Build(frame, s.model.num_levels(), s.model.channels());
  ++s.frame;
  const int active = s.PropagateTracks();
  s.SearchNewObjects(active, priors);
  return s.Emit(active);
}

}  // namespace aam
