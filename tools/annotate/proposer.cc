#include "proposer.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <limits>
#include <mutex>
#include <utility>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "aam/error.h"
#include "aam/fitter.h"
#include "aam/image_io.h"
#include "aam/initialiser.h"
#include "aam/model_builder.h"

namespace aam::annotate {

namespace fs = std::filesystem;

const char* ProposalSourceName(ProposalSource s) {
  switch (s) {
    case ProposalSource::kFlow: return "flow";
    case ProposalSource::kInterimModel: return "interim-model";
    case ProposalSource::kSeedModel: return "seed-model";
    case ProposalSource::kMeanShape: return "mean-shape";
  }
  return "unknown";
}

namespace {

// Lucas-Kanade settings: a 21x21 window over 4 pyramid levels (each level
// halves the motion, so a jump from a frame further away is still caught);
// a point whose backward flow lands farther than kMaxForwardBackwardPx from
// where it started is not trusted (Kalal et al.'s forward-backward error).
const cv::Size kFlowWindow(21, 21);
constexpr int kFlowLevels = 4;
constexpr double kMaxForwardBackwardPx = 1.0;
// The flow is taken as failed when fewer than this fraction of the points
// pass the forward-backward check (e.g. a different person's photo).
constexpr double kMinTrustedFraction = 0.5;
// An interim model of fewer annotated images proposes only the points the
// flow lost (or, on stills, leaves the answer to the seed model): on the
// talking face's frames 0-99 its fits of 2 and 3 frames pass their quality
// test but place the points worse than flow (2.99 and 2.87 px against 2.34
// and 2.09), from 4 on better (1.38 against 1.68; bench_annotation_effort
// --part proposals).
constexpr int kMinTrustedInterimImages = 4;
// Suggest fits at most this many candidates (spread evenly over them), so a
// suggestion over a long video costs seconds.
constexpr size_t kMaxSuggestFits = 60;
// Flow is chained through at most this many frames of a video (each one is
// decoded); farther, one jump from the nearest annotated frame.
constexpr long kMaxChain = 150;

// An image's place in a video: the number its file stem ends with, and the
// rest of its path (frames of one video share it).
struct FramePlace {
  std::string sequence;
  long number = -1;
  std::string prefix, extension;  // the path is prefix + number (digits wide) + extension
  int digits = 0;
};

FramePlace PlaceOf(const std::string& image) {
  const fs::path p(image);
  const std::string stem = p.stem().string();
  size_t digits = stem.size();
  while (digits > 0 && std::isdigit(static_cast<unsigned char>(stem[digits - 1]))) --digits;
  FramePlace place;
  if (digits == stem.size() || stem.size() - digits > 9) return place;
  place.sequence = (p.parent_path() / stem.substr(0, digits)).string() + "|" + p.extension().string();
  place.number = std::stol(stem.substr(digits));
  place.prefix = (p.parent_path() / stem.substr(0, digits)).string();
  place.extension = p.extension().string();
  place.digits = static_cast<int>(stem.size() - digits);
  return place;
}

// The path of frame `number` of the video `place` belongs to.
std::string FramePath(const FramePlace& place, long number) {
  std::string n = std::to_string(number);
  if (static_cast<int>(n.size()) < place.digits) n.insert(0, place.digits - n.size(), '0');
  return place.prefix + n + place.extension;
}

cv::Mat Grey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

// A small, contrast-normalised thumbnail: which annotated still looks most
// like a new one when the files carry no frame numbers.
cv::Mat Thumbnail(const cv::Mat& grey) {
  cv::Mat small, f;
  cv::resize(grey, small, cv::Size(32, 32), 0, 0, cv::INTER_AREA);
  small.convertTo(f, CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(f, mean, sd);
  f = (f - mean[0]) / std::max(1.0, sd[0]);
  return f;
}

std::vector<cv::Point2f> ToPoints(const Shape& s) {
  std::vector<cv::Point2f> pts(s.cols());
  for (Eigen::Index i = 0; i < s.cols(); ++i)
    pts[i] = cv::Point2f(static_cast<float>(s(0, i)), static_cast<float>(s(1, i)));
  return pts;
}

struct FlowResult {
  Shape shape;
  std::vector<bool> trusted;    // per point: passed the forward-backward check
  double trusted_fraction = 0;  // the fraction of points that did
};

// Pyramidal LK from `from` (landmarks `from_shape`) to `to`. Points that
// fail the forward-backward check are placed by the similarity the trusted
// points moved by.
FlowResult Flow(const cv::Mat& from, const Shape& from_shape, const cv::Mat& to) {
  const std::vector<cv::Point2f> p0 = ToPoints(from_shape);
  std::vector<cv::Point2f> p1 = p0, back = p0;
  std::vector<unsigned char> st1, st2;
  std::vector<float> err;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  cv::calcOpticalFlowPyrLK(from, to, p0, p1, st1, err, kFlowWindow, kFlowLevels, term);
  cv::calcOpticalFlowPyrLK(to, from, p1, back, st2, err, kFlowWindow, kFlowLevels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  const int n = static_cast<int>(p0.size());
  std::vector<bool> trusted(n);
  int good = 0;
  for (int i = 0; i < n; ++i) {
    const bool finite = std::isfinite(p1[i].x) && std::isfinite(p1[i].y);
    trusted[i] = st1[i] && st2[i] && finite && cv::norm(back[i] - p0[i]) <= kMaxForwardBackwardPx;
    good += trusted[i];
  }
  FlowResult r;
  r.trusted = trusted;
  r.trusted_fraction = n > 0 ? static_cast<double>(good) / n : 0;
  r.shape.resize(2, n);
  Similarity moved;  // identity
  if (good >= 2) {
    Shape a(2, good), b(2, good);
    for (int i = 0, k = 0; i < n; ++i) {
      if (!trusted[i]) continue;
      a.col(k) = from_shape.col(i);
      b.col(k++) = Eigen::Vector2d(p1[i].x, p1[i].y);
    }
    moved = AlignSimilarity(a, b);
  }
  for (int i = 0; i < n; ++i)
    r.shape.col(i) = trusted[i] ? Eigen::Vector2d(p1[i].x, p1[i].y) : moved * Eigen::Vector2d(from_shape.col(i));
  return r;
}

// Flow through the video's frames from annotated frame `from_number`
// (landmarks `from_shape`) to `to_number` (its image `to_grey`), one frame
// at a time: each step is small, so LK stays accurate where one long jump
// loses the points. A point untrusted at any step stays untrusted. Nullopt
// when a frame in between is missing or a step loses most points.
std::optional<FlowResult> ChainFlow(const FramePlace& place, long from_number, const Shape& from_shape,
                                    long to_number, const cv::Mat& to_grey) {
  std::error_code ec;
  const std::string first = FramePath(place, from_number);
  if (!fs::is_regular_file(first, ec)) return std::nullopt;
  cv::Mat previous = Grey(aam::ReadImage(first));
  FlowResult chain;
  chain.shape = from_shape;
  chain.trusted.assign(from_shape.cols(), true);
  const long step = to_number > from_number ? 1 : -1;
  for (long n = from_number + step;; n += step) {
    cv::Mat current;
    if (n == to_number) {
      current = to_grey;
    } else {
      const std::string path = FramePath(place, n);
      if (!fs::is_regular_file(path, ec)) return std::nullopt;
      current = Grey(aam::ReadImage(path));
      if (current.size() != to_grey.size()) return std::nullopt;
    }
    const FlowResult f = Flow(previous, chain.shape, current);
    if (f.trusted_fraction < kMinTrustedFraction) return std::nullopt;
    chain.shape = f.shape;
    for (size_t i = 0; i < chain.trusted.size(); ++i) chain.trusted[i] = chain.trusted[i] && f.trusted[i];
    previous = current;
    if (n == to_number) break;
  }
  chain.trusted_fraction = chain.trusted.empty()
                               ? 0
                               : std::count(chain.trusted.begin(), chain.trusted.end(), true) /
                                     static_cast<double>(chain.trusted.size());
  return chain;
}

// The two chains from the annotated frames either side, weighted by how
// near each is (a chain drifts with its length); a point trusted by one
// chain only is taken from it.
FlowResult Blend(const FlowResult& before, long before_gap, const FlowResult& after, long after_gap) {
  const double w_before = static_cast<double>(after_gap) / static_cast<double>(before_gap + after_gap);
  FlowResult r;
  const Eigen::Index n = before.shape.cols();
  r.shape.resize(2, n);
  r.trusted.resize(n);
  int good = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool b = before.trusted[i], a = after.trusted[i];
    if (b && !a)
      r.shape.col(i) = before.shape.col(i);
    else if (a && !b)
      r.shape.col(i) = after.shape.col(i);
    else
      r.shape.col(i) = w_before * before.shape.col(i) + (1 - w_before) * after.shape.col(i);
    r.trusted[i] = a || b;
    good += r.trusted[i];
  }
  r.trusted_fraction = n > 0 ? static_cast<double>(good) / n : 0;
  return r;
}

bool Inside(const Shape& s, const cv::Mat& image) {
  for (Eigen::Index i = 0; i < s.cols(); ++i)
    if (!(s(0, i) >= 0 && s(1, i) >= 0 && s(0, i) <= image.cols - 1 && s(1, i) <= image.rows - 1))
      return false;
  return s.cols() > 0;
}

// How far apart two shapes are once a similarity is taken out, relative to
// the size of `b`: Suggest's "farthest from the annotated ones".
double ShapeDistance(const Shape& a, const Shape& b) {
  const Similarity b_from_a = AlignSimilarity(a, b);
  const Shape aligned = b_from_a * a;
  const Box box = BoundingBox(b);
  const double size = std::max(1.0, std::hypot(box.width, box.height));
  return (aligned - b).colwise().norm().mean() / size;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string Canonical(const std::string& path) {
  std::error_code ec;
  const fs::path p = fs::weakly_canonical(fs::path(path), ec);
  return ec ? path : p.string();
}

// A model fit of an image: Fitter from a start shape, or Algorithm 1 over
// the whole image (or a region) when no start is given or the start fails.
struct ModelFit {
  bool found = false;
  Shape shape;
  double error = 0;
  double ratio = std::numeric_limits<double>::infinity();  // error / threshold
  bool passed = false;
};

ModelFit FitModel(const Model& model, const FitOptions& fit_options, const cv::Mat& image,
                  const Shape* start, const std::optional<Box>& region, bool search_if_failed) {
  ImagePyramid pyramid;
  pyramid.Build(image, model.num_levels(), model.channels());
  const Fitter fitter(model, fit_options);
  FitWorkspace workspace;
  ModelFit best;
  auto consider = [&](const FitResult& r) {
    const double ratio = r.error_threshold > 0 ? r.error / r.error_threshold : r.error;
    if (!std::isfinite(ratio) || r.shape_in_image.cols() != model.num_points()) return;
    const bool better = !best.found || (r.passed_quality && !best.passed) ||
                        (r.passed_quality == best.passed && ratio < best.ratio);
    if (!better) return;
    best.found = true;
    best.shape = r.shape_in_image;
    best.error = r.error;
    best.ratio = ratio;
    best.passed = r.passed_quality;
  };
  if (start != nullptr) {
    FitResult r;
    fitter.Fit(pyramid, StartFromShape(model, *start), workspace, &r);
    consider(r);
  }
  if (start == nullptr || (search_if_failed && !best.passed)) {
    const Initialiser initialiser(model, InitOptions(), fit_options);
    SearchArea area;
    area.region = region;
    for (const FitResult& found : initialiser.Detect(pyramid, area)) {
      FitResult r;
      fitter.Fit(pyramid, found.state, workspace, &r);  // Algorithm 1 ends short of convergence
      consider(r);
    }
  }
  return best;
}

// The seed model is person-independent: its project-out stage (the
// README's face settings) places unseen faces better than the combined
// model alone.
FitOptions SeedFitOptions() {
  FitOptions o;
  o.refine_iterations = 20;
  o.refine_shape_prior = 100;
  return o;
}

}  // namespace

struct InterimState {
  std::vector<Annotated> annotated;
  std::vector<FramePlace> places;
  std::vector<std::string> canonical;
  std::optional<Model> model;
};

struct Proposer::Impl {
  std::optional<Model> seed;
  mutable std::mutex mutex;
  std::shared_ptr<const InterimState> state = std::make_shared<InterimState>();

  std::shared_ptr<const InterimState> Snapshot() const {
    std::lock_guard<std::mutex> lock(mutex);
    return state;
  }
};

Proposer::Proposer(std::optional<Model> seed) : impl_(std::make_unique<Impl>()) {
  impl_->seed = std::move(seed);
}

Proposer::~Proposer() = default;

void Proposer::Update(const std::vector<Annotated>& annotated) {
  auto next = std::make_shared<InterimState>();
  next->annotated = annotated;
  for (const Annotated& a : annotated) {
    next->places.push_back(PlaceOf(a.image));
    next->canonical.push_back(Canonical(a.image));
  }
  if (annotated.size() >= 2) {
    TrainingSet training;
    for (const Annotated& a : annotated)
      training.samples.push_back({a.image, aam::ReadImage(a.image), a.shape});
    // The builder's defaults (what `aam-build DIR` does); fewer levels when
    // the object is too small for two.
    // A person- or object-specific model of a few images keeps nearly all
    // their variation (the settings `aam-eval talking` used before the
    // builder chose its shape modes from the data; README "Annotation
    // effort": the two now track alike).
    BuildOptions options;
    options.shape_variance = 0.99;
    options.combined_variance = 0.99;
    options.texture_variance = 0.98;
    options.max_combined_modes = 0;  // no cap: nearly all of it
    try {
      next->model = BuildModel(training, options);
    } catch (const Error&) {
      options.levels = 1;
      try {
        next->model = BuildModel(training, options);
      } catch (const Error&) {
        // Degenerate shapes (e.g. two identical annotations): no interim
        // model until the set has variation; flow and the seed still propose.
      }
    }
  }
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->state = std::move(next);
}

namespace {

// What every source of a proposal for one image starts from.
struct ProposalContext {
  cv::Mat image, grey;
  int nearest = -1;              // the nearest annotated image, or -1
  cv::Mat nearest_grey;
  std::optional<FlowResult> flow;  // trusted flow from it
};

ProposalContext MakeContext(const InterimState& state, const std::string& image_path) {
  ProposalContext c;
  c.image = aam::ReadImage(image_path);
  c.grey = Grey(c.image);
  const std::vector<Annotated>& annotated = state.annotated;
  // The nearest annotated image: by frame number within the same video,
  // else the one whose thumbnail looks most alike.
  const FramePlace place = PlaceOf(image_path);
  const std::string canonical = Canonical(image_path);
  long best_gap = std::numeric_limits<long>::max();
  int before = -1, after = -1;  // the nearest annotated frames either side
  for (size_t i = 0; i < annotated.size(); ++i) {
    if (state.canonical[i] == canonical) continue;
    if (place.number < 0 || state.places[i].sequence != place.sequence) continue;
    const long number = state.places[i].number;
    const long gap = std::labs(number - place.number);
    if (gap < best_gap) {
      best_gap = gap;
      c.nearest = static_cast<int>(i);
    }
    if (number < place.number && (before < 0 || number > state.places[before].number)) before = static_cast<int>(i);
    if (number > place.number && (after < 0 || number < state.places[after].number)) after = static_cast<int>(i);
  }
  if (c.nearest < 0 && !annotated.empty()) {
    const cv::Mat thumb = Thumbnail(c.grey);
    double best = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < annotated.size(); ++i) {
      if (state.canonical[i] == canonical) continue;
      const cv::Mat other = Grey(aam::ReadImage(annotated[i].image));
      if (other.size() != c.grey.size()) continue;
      const double d = cv::norm(thumb, Thumbnail(other), cv::NORM_L2SQR);
      if (d < best) {
        best = d;
        c.nearest = static_cast<int>(i);
        c.nearest_grey = other;
      }
    }
  }
  if (c.nearest < 0) return c;
  if (c.nearest_grey.empty()) c.nearest_grey = Grey(aam::ReadImage(annotated[c.nearest].image));
  if (c.nearest_grey.size() != c.grey.size()) return c;

  // Within a video: chained through the frames between, from both sides.
  std::optional<FlowResult> from_before, from_after;
  const long before_gap = before >= 0 ? place.number - state.places[before].number : 0;
  const long after_gap = after >= 0 ? state.places[after].number - place.number : 0;
  if (before >= 0 && before_gap <= kMaxChain)
    from_before = ChainFlow(place, state.places[before].number, annotated[before].shape, place.number, c.grey);
  if (after >= 0 && after_gap <= kMaxChain)
    from_after = ChainFlow(place, state.places[after].number, annotated[after].shape, place.number, c.grey);
  std::optional<FlowResult> f;
  if (from_before && from_after)
    f = Blend(*from_before, before_gap, *from_after, after_gap);
  else if (from_before)
    f = std::move(from_before);
  else if (from_after)
    f = std::move(from_after);
  else  // one jump from the nearest (stills, or frames missing in between)
    f = Flow(c.nearest_grey, annotated[c.nearest].shape, c.grey);
  if (f->trusted_fraction >= kMinTrustedFraction && Inside(f->shape, c.image)) c.flow = std::move(f);
  return c;
}

// The interim model, fitted from the flow proposal (or found by a search
// when there is none or it fails there). A fit of a model of four or more
// images that passes the model's quality test is taken as it is: it places
// the points better than flow (bench_annotation_effort, "proposals"). Any
// other only fills in the points the flow lost.
std::optional<Proposal> InterimProposal(const InterimState& state, const ProposalContext& c,
                                       const std::optional<Proposal>& seed) {
  if (!state.model) return std::nullopt;
  // It starts from the flow proposal, else from the seed model's (stills),
  // else a search over the whole image. (No search when a fit from a start
  // fails: the start is kept then, and a search of a 720x576 frame costs
  // seconds.)
  const Shape* start = c.flow ? &c.flow->shape : (seed && seed->shape.cols() > 0 ? &seed->shape : nullptr);
  const ModelFit fit = FitModel(*state.model, FitOptions(), c.image, start, std::nullopt, start == nullptr);
  const bool trusted = fit.passed && state.model->Summary().num_samples >= kMinTrustedInterimImages;
  if (!fit.found || (!trusted && !c.flow) || !Inside(fit.shape, c.image)) return std::nullopt;
  Proposal p;
  p.shape = fit.shape;
  p.source = ProposalSource::kInterimModel;
  p.fit_error = fit.error;
  if (!trusted) {
    int from_model = 0;
    for (Eigen::Index i = 0; i < p.shape.cols(); ++i) {
      if (c.flow->trusted[i])
        p.shape.col(i) = c.flow->shape.col(i);
      else
        ++from_model;
    }
    if (from_model == 0) p.source = ProposalSource::kFlow;
  }
  return p;
}

std::optional<Proposal> FlowProposal(const ProposalContext& c) {
  if (!c.flow) return std::nullopt;
  Proposal p;
  p.shape = c.flow->shape;
  p.source = ProposalSource::kFlow;
  return p;
}

std::optional<Proposal> SeedProposal(const std::optional<Model>& seed, const ProposalContext& c) {
  if (!seed) return std::nullopt;
  const ModelFit fit = FitModel(*seed, SeedFitOptions(), c.image, nullptr, std::nullopt, true);
  if (!fit.found) return std::nullopt;
  Proposal p;
  p.shape = fit.shape;
  p.source = ProposalSource::kSeedModel;
  p.fit_error = fit.error;
  return p;
}

// Nothing better: the mean of the annotated shapes where they were.
Proposal MeanShapeProposal(const InterimState& state) {
  Proposal p;
  p.source = ProposalSource::kMeanShape;
  if (!state.annotated.empty()) {
    Shape mean = Shape::Zero(2, state.annotated[0].shape.cols());
    for (const Annotated& a : state.annotated) mean += a.shape;
    p.shape = mean / static_cast<double>(state.annotated.size());
  }
  return p;
}

}  // namespace

Proposal Proposer::Propose(const std::string& image_path) const {
  const std::shared_ptr<const InterimState> state = impl_->Snapshot();
  const ProposalContext c = MakeContext(*state, image_path);
  // Without flow (stills) the seed model's proposal is the interim model's
  // start, and the answer when the interim model does not pass there.
  std::optional<Proposal> seed;
  if (!c.flow) seed = SeedProposal(impl_->seed, c);
  if (std::optional<Proposal> p = InterimProposal(*state, c, seed)) return *p;
  if (std::optional<Proposal> p = FlowProposal(c)) return *p;
  if (seed) return *seed;
  return MeanShapeProposal(*state);
}

Proposal Proposer::ProposeFrom(const std::string& image_path, ProposalSource source) const {
  const std::shared_ptr<const InterimState> state = impl_->Snapshot();
  if (source == ProposalSource::kMeanShape) {
    aam::ReadImage(image_path);  // the same contract: an unreadable image throws
    return MeanShapeProposal(*state);
  }
  const ProposalContext c = MakeContext(*state, image_path);
  std::optional<Proposal> p;
  if (source == ProposalSource::kInterimModel)
    p = InterimProposal(*state, c, c.flow ? std::nullopt : SeedProposal(impl_->seed, c));
  if (source == ProposalSource::kFlow) p = FlowProposal(c);
  if (source == ProposalSource::kSeedModel) p = SeedProposal(impl_->seed, c);
  if (p) return *p;
  Proposal none;
  none.source = source;
  return none;
}

std::optional<Model> Proposer::interim_model() const { return impl_->Snapshot()->model; }

std::vector<std::string> Proposer::Suggest(const std::vector<std::string>& frames, int count) const {
  const std::shared_ptr<const InterimState> state = impl_->Snapshot();
  std::vector<std::string> candidates;
  {
    std::vector<std::string> seen = state->canonical;
    for (const std::string& f : frames) {
      const std::string c = Canonical(f);
      if (std::find(seen.begin(), seen.end(), c) != seen.end()) continue;  // annotated or listed twice
      seen.push_back(c);
      candidates.push_back(f);
    }
  }
  std::vector<std::string> picked;
  if (count <= 0 || candidates.empty()) return picked;
  count = std::min<int>(count, static_cast<int>(candidates.size()));
  const std::vector<Annotated>& annotated = state->annotated;

  const Model* model = state->model ? &*state->model : (impl_->seed ? &*impl_->seed : nullptr);
  if (model != nullptr && model->num_points() > 0 &&
      (annotated.empty() || annotated[0].shape.cols() == model->num_points())) {
    // Fit the current model to (a spread of) the candidates: those it fits
    // worst, relative to its quality threshold, and those whose fitted shapes
    // are farthest from every annotated shape come first.
    std::vector<size_t> tried;
    const size_t step = std::max<size_t>(1, (candidates.size() + kMaxSuggestFits - 1) / kMaxSuggestFits);
    for (size_t i = 0; i < candidates.size(); i += step) tried.push_back(i);
    const FitOptions fit_options = state->model ? FitOptions() : SeedFitOptions();
    std::vector<double> ratio(tried.size()), distance(tried.size(), 0);
    std::vector<Shape> fitted(tried.size());
    for (size_t k = 0; k < tried.size(); ++k) {
      const std::string& path = candidates[tried[k]];
      const cv::Mat image = aam::ReadImage(path);
      // Start from the annotated shape of the nearest frame of the same video.
      const FramePlace place = PlaceOf(path);
      const Shape* start = nullptr;
      long best_gap = std::numeric_limits<long>::max();
      for (size_t i = 0; i < annotated.size(); ++i) {
        if (place.number < 0 || state->places[i].sequence != place.sequence) continue;
        const long gap = std::labs(state->places[i].number - place.number);
        if (gap < best_gap) {
          best_gap = gap;
          start = &annotated[i].shape;
        }
      }
      const ModelFit fit = FitModel(*model, fit_options, image, start, std::nullopt, start == nullptr);
      // A model that finds nothing there fits that frame worst of all.
      ratio[k] = fit.found ? fit.ratio : std::numeric_limits<double>::max();
      if (!fit.passed) ratio[k] = std::max(ratio[k], 1e6);
      fitted[k] = fit.shape;
    }
    // Greedy: after each pick its fitted shape counts as annotated, so the
    // next pick is not a near copy of it.
    std::vector<Shape> reference;
    for (const Annotated& a : annotated) reference.push_back(a.shape);
    std::vector<bool> taken(tried.size(), false);
    const double ratio_scale = std::max(1e-12, Median(ratio));
    while (static_cast<int>(picked.size()) < count) {
      for (size_t k = 0; k < tried.size(); ++k) {
        distance[k] = std::numeric_limits<double>::infinity();
        if (fitted[k].cols() == 0) continue;
        for (const Shape& r : reference) distance[k] = std::min(distance[k], ShapeDistance(fitted[k], r));
        if (reference.empty()) distance[k] = 0;
      }
      std::vector<double> finite;
      for (size_t k = 0; k < tried.size(); ++k)
        if (std::isfinite(distance[k])) finite.push_back(distance[k]);
      const double distance_scale = std::max(1e-12, Median(finite));
      int best = -1;
      double best_score = -1;
      for (size_t k = 0; k < tried.size(); ++k) {
        if (taken[k]) continue;
        const double d = std::isfinite(distance[k]) ? distance[k] / distance_scale : 0;
        const double score = std::min(ratio[k] / ratio_scale, 1e6) + d;
        if (score > best_score) {
          best_score = score;
          best = static_cast<int>(k);
        }
      }
      if (best < 0) break;
      taken[best] = true;
      picked.push_back(candidates[tried[best]]);
      if (fitted[best].cols() > 0) reference.push_back(fitted[best]);
    }
    // Fewer fitted candidates than asked for: the rest by spread below.
    if (static_cast<int>(picked.size()) == count) return picked;
  }

  // No model (or not enough fitted): farthest first, by frame number within a
  // video, so the annotated frames spread over it.
  std::vector<FramePlace> known = state->places;
  for (const std::string& p : picked) known.push_back(PlaceOf(p));
  while (static_cast<int>(picked.size()) < count) {
    int best = -1;
    double best_gap = -1;
    for (size_t k = 0; k < candidates.size(); ++k) {
      if (std::find(picked.begin(), picked.end(), candidates[k]) != picked.end()) continue;
      const FramePlace place = PlaceOf(candidates[k]);
      double gap = std::numeric_limits<double>::max() / 2;  // nothing to compare with: far
      if (place.number >= 0) {
        for (const FramePlace& p : known)
          if (p.sequence == place.sequence)
            gap = std::min(gap, static_cast<double>(std::labs(p.number - place.number)));
      }
      if (gap > best_gap) {
        best_gap = gap;
        best = static_cast<int>(k);
      }
    }
    if (best < 0) break;
    picked.push_back(candidates[best]);
    known.push_back(PlaceOf(candidates[best]));
  }
  return picked;
}

}  // namespace aam::annotate
