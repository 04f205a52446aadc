#include "aam/initialiser.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>

#include "aam/error.h"
#include "model_data.h"
#include "parallel.h"

namespace aam {

void InitOptions::Validate() const {
  if (transient_iterations < 1 || transient_iterations > 100)
    throw Error("InitOptions.transient_iterations (m) must be in [1, 100]");
  if (final_iterations <= transient_iterations || final_iterations > 1000)
    throw Error("InitOptions.final_iterations (k) must be > transient_iterations (m) and <= 1000");
  if (candidates < 1 || candidates > 10000) throw Error("InitOptions.candidates (n) must be in [1, 10000]");
  if (!(min_scale > 0 && max_scale >= min_scale && max_scale < 100))
    throw Error("InitOptions: need 0 < min_scale <= max_scale < 100");
  if (!(max_rotation >= 0 && max_rotation <= 3.2)) throw Error("InitOptions.max_rotation must be in [0, pi]");
  if (param_modes < 0 || param_modes > 10) throw Error("InitOptions.param_modes must be in [0, 10]");
  if (max_objects < 1 || max_objects > 64) throw Error("InitOptions.max_objects must be in [1, 64]");
  if (!(max_overlap >= 0 && max_overlap <= 1)) throw Error("InitOptions.max_overlap must be in [0, 1]");
  if (threads < 0 || threads > 256) throw Error("InitOptions.threads must be in [0, 256]");
  if (max_configurations < 0) throw Error("InitOptions.max_configurations must be >= 0");
}

void SearchArea::Validate() const {
  if (part < 0) throw Error("SearchArea.part must be >= 0");
  if (first < 0) throw Error("SearchArea.first must be >= 0");
  if (max_objects < 0 || max_objects > 64) throw Error("SearchArea.max_objects must be in [0, 64]");
  if (region && !(region->width > 0 && region->height > 0 && std::isfinite(region->x) && std::isfinite(region->y) &&
                  std::isfinite(region->width) && std::isfinite(region->height)))
    throw Error("SearchArea.region must have positive, finite size");
}

namespace {

// Psi may hold at most this many configurations (48 bytes each): the
// cassette model over an 8K UHD frame needs about 1.1 million.
constexpr int kMaxConfigurations = 4'000'000;

// A search configuration theta of Algorithm 1.
struct Config {
  Similarity pose;
  int param_mode = -1;   // -1: c = 0; else mode index
  double param_sign = 0;
};

// The bounded candidate set {Omega} of Algorithm 1: holds at most n entries
// and keeps those of lowest E.
class CandidateSet {
 public:
  explicit CandidateSet(int n) : n_(static_cast<size_t>(n)) {}
  // Steps 5-11: add (theta, E) when E beats the worst entry or there is room.
  void Offer(int index, double e) {
    if (!std::isfinite(e)) return;
    if (entries_.size() == n_) {
      auto worst = std::max_element(entries_.begin(), entries_.end(),
                                    [](const auto& a, const auto& b) { return a.second < b.second; });
      if (e >= worst->second) return;
      entries_.erase(worst);
    }
    entries_.emplace_back(index, e);
  }
  const std::vector<std::pair<int, double>>& entries() const { return entries_; }

 private:
  size_t n_;
  std::vector<std::pair<int, double>> entries_;
};

// Step 1: populate Psi as sparsely as the predictor's convergence range allows.
std::vector<Config> Populate(const Model& model, int width, int height, const InitOptions& o,
                             const std::optional<Box>& region) {
  const internal::ModelData& d = internal::DataOf(model);
  const int level = model.num_levels() - 1;
  const internal::LevelModel& lm = d.levels[static_cast<size_t>(level)];
  const Shape mean = model.ShapeInstance(0, Eigen::VectorXd());
  const Box mb = BoundingBox(mean);  // model units, centred at the centroid 0
  // Scales (pixels per model unit), geometric with the convergence ratio.
  const double s_train = d.mean_size;  // the mean shape has RMS radius 1
  const double ratio = 1.0 + std::max(0.05, 1.5 * lm.convergence_scale);
  double s_lo = o.min_scale * s_train, s_hi = o.max_scale * s_train;
  if (region) {
    const double s_box = 0.5 * (region->width / mb.width + region->height / mb.height);
    // A region of a denormal or astronomic size has no scale to search at.
    if (!(s_box > 0 && std::isfinite(s_box * ratio) && s_box / ratio > 0)) return {};
    s_lo = s_box / ratio;
    s_hi = s_box * ratio;
  }
  // The model validator bounds mean_size and the options bound the scale
  // range, so the count is finite; the check keeps a cast of inf or NaN
  // (undefined behaviour) out even so.
  const double steps = std::log(s_hi / s_lo) / std::log(ratio);
  if (!(steps >= 0 && steps < 1e4))
    throw Error("Initialiser: the scale range [" + std::to_string(s_lo) + ", " + std::to_string(s_hi) +
                "] pixels per model unit cannot be searched");
  std::vector<double> scales;
  const int ns = std::max(1, static_cast<int>(std::ceil(steps - 1e-9)) + 1);
  for (int i = 0; i < ns; ++i)
    scales.push_back(ns == 1 ? std::sqrt(s_lo * s_hi) : s_lo * std::pow(s_hi / s_lo, static_cast<double>(i) / (ns - 1)));
  // Rotations, spaced by the rotation convergence range.
  std::vector<double> rotations = {0.0};
  const double rstep = std::max(0.05, 1.5 * lm.convergence_rotation);
  for (double r = rstep; r <= o.max_rotation + 1e-9; r += rstep) {
    rotations.push_back(r);
    rotations.push_back(-r);
  }
  // Parameter values: c = 0 and +-sigma of the first modes.
  std::vector<std::pair<int, double>> params = {{-1, 0.0}};
  for (int j = 0; j < std::min(o.param_modes, model.num_params(0)); ++j) {
    params.push_back({j, 1.0});
    params.push_back({j, -1.0});
  }
  struct Grid {
    double x0, x1, y0, y1;
    int nx, ny;
  };
  auto grid_at = [&](double s) {
    // A square grid of spacing sqrt(2) r leaves no point further than r from
    // a grid point, r being the translation convergence range in pixels.
    const double r = std::max(1.0, lm.convergence_translation * s);
    const double step = std::sqrt(2.0) * r;
    // Centre positions: where the object lies inside the image (or region).
    Grid g;
    if (region) {
      g.x0 = region->x + 0.25 * region->width;
      g.x1 = region->x + 0.75 * region->width;
      g.y0 = region->y + 0.25 * region->height;
      g.y1 = region->y + 0.75 * region->height;
    } else {
      g.x0 = -mb.x * s;
      g.x1 = width - (mb.x + mb.width) * s;
      g.y0 = -mb.y * s;
      g.y1 = height - (mb.y + mb.height) * s;
      if (g.x1 < g.x0) g.x0 = g.x1 = 0.5 * width;
      if (g.y1 < g.y0) g.y0 = g.y1 = 0.5 * height;
    }
    const double nx = std::ceil((g.x1 - g.x0) / step) + 1, ny = std::ceil((g.y1 - g.y0) / step) + 1;
    g.nx = !(nx >= 1) ? 1 : nx > kMaxConfigurations ? kMaxConfigurations + 1 : static_cast<int>(nx);
    g.ny = !(ny >= 1) ? 1 : ny > kMaxConfigurations ? kMaxConfigurations + 1 : static_cast<int>(ny);
    return g;
  };
  // Counted before anything is allocated: a model whose convergence ranges
  // are tiny for the image (or crafted so) is an error, not gigabytes.
  double total = 0;
  for (double s : scales) {
    const Grid g = grid_at(s);
    total += static_cast<double>(g.nx) * g.ny * static_cast<double>(rotations.size() * params.size());
  }
  if (total > kMaxConfigurations)
    throw Error("Initialiser: the search over " + std::to_string(width) + "x" + std::to_string(height) +
                " would examine " + std::to_string(static_cast<long long>(std::min(total, 9e18))) +
                " configurations, above the limit of " + std::to_string(kMaxConfigurations) +
                ": the model's convergence ranges are too small for this image");
  std::vector<Config> out;
  out.reserve(static_cast<size_t>(total));
  for (double s : scales) {
    const Grid g = grid_at(s);
    const int nx = g.nx, ny = g.ny;
    const double x0 = g.x0, x1 = g.x1, y0 = g.y0, y1 = g.y1;
    for (int iy = 0; iy < ny; ++iy) {
      for (int ix = 0; ix < nx; ++ix) {
        const double cx = nx == 1 ? 0.5 * (x0 + x1) : x0 + (x1 - x0) * ix / (nx - 1);
        const double cy = ny == 1 ? 0.5 * (y0 + y1) : y0 + (y1 - y0) * iy / (ny - 1);
        for (double rot : rotations) {
          for (const auto& [mode, sign] : params) {
            Config c;
            c.pose = Similarity::FromScaleRotation(s, rot, cx, cy);
            c.param_mode = mode;
            c.param_sign = sign;
            out.push_back(c);
          }
        }
      }
    }
  }
  return out;
}

}  // namespace

namespace internal {

// Idle workspaces. A Detect() takes as many as it has threads and gives
// them back when it returns (or throws); concurrent calls take different
// ones. At most kMaxIdle are kept (or one search's, if it had more threads).
struct WorkspacePool {
  static constexpr size_t kMaxIdle = 16;
  std::mutex mutex;
  std::vector<FitWorkspace> idle;
};

}  // namespace internal

namespace {

class BorrowedWorkspaces {
 public:
  BorrowedWorkspaces(internal::WorkspacePool& pool, size_t n) : pool_(pool) {
    {
      std::lock_guard<std::mutex> lock(pool_.mutex);
      while (!pool_.idle.empty() && list_.size() < n) {
        list_.push_back(std::move(pool_.idle.back()));
        pool_.idle.pop_back();
      }
    }
    while (list_.size() < n) list_.emplace_back();
  }
  ~BorrowedWorkspaces() {
    std::lock_guard<std::mutex> lock(pool_.mutex);
    // At least one search's worth, however many threads it had.
    const size_t keep = std::max(internal::WorkspacePool::kMaxIdle, list_.size());
    try {
      for (FitWorkspace& w : list_)
        if (pool_.idle.size() < keep) pool_.idle.push_back(std::move(w));
    } catch (...) {  // no memory to grow the pool: the rest are freed instead
    }
  }
  BorrowedWorkspaces(const BorrowedWorkspaces&) = delete;
  BorrowedWorkspaces& operator=(const BorrowedWorkspaces&) = delete;
  FitWorkspace& operator[](size_t i) { return list_[i]; }

 private:
  internal::WorkspacePool& pool_;
  std::vector<FitWorkspace> list_;
};

}  // namespace

Initialiser::Initialiser(const Model& model, const InitOptions& options, const FitOptions& fit_options)
    : fitter_(model, fit_options), options_(options), pool_(std::make_shared<internal::WorkspacePool>()) {
  options_.Validate();
}

int Initialiser::NumConfigurations(int width, int height, const InitOptions& o, const SearchArea& area) const {
  o.Validate();
  area.Validate();
  return static_cast<int>(Populate(fitter_.model(), width, height, o, area.region).size());
}

namespace {

int PartsOf(size_t configurations, int max_configurations) {
  if (max_configurations <= 0 || configurations <= static_cast<size_t>(max_configurations)) return 1;
  return static_cast<int>((configurations + static_cast<size_t>(max_configurations) - 1) /
                          static_cast<size_t>(max_configurations));
}

}  // namespace

int Initialiser::NumParts(int width, int height, const InitOptions& o) const {
  o.Validate();
  return PartsOf(Populate(fitter_.model(), width, height, o, std::nullopt).size(), o.max_configurations);
}

std::vector<FitResult> Initialiser::Detect(const ImagePyramid& pyramid, const SearchArea& area) const {
  return Detect(pyramid, options_, area);
}

std::vector<FitResult> Initialiser::Detect(const ImagePyramid& pyramid, const InitOptions& o,
                                           const SearchArea& area, SearchReport* report) const {
  o.Validate();
  area.Validate();
  const int max_objects = area.max_objects > 0 ? area.max_objects : o.max_objects;
  const Model& model = fitter_.model();
  if (!pyramid.whole()) throw Error("Initialiser: the pyramid must be of the whole image (ImagePyramid::Build)");
  if (pyramid.levels() < model.num_levels())
    throw Error("Initialiser: the pyramid has fewer levels than the model");
  const int level = model.num_levels() - 1;
  std::vector<Config> theta = Populate(model, pyramid.width(), pyramid.height(), o, area.region);
  const bool bounded = area.deadline != std::chrono::steady_clock::time_point::max();
  if (bounded && !theta.empty()) {
    // Resumable: from `first` on, wrapping, as far as the deadline allows.
    std::rotate(theta.begin(), theta.begin() + static_cast<long>(static_cast<size_t>(area.first) % theta.size()),
                theta.end());
  } else if (const int parts = area.region ? 1 : PartsOf(theta.size(), o.max_configurations); parts > 1) {
    // A prior region is searched whole: the bound is for whole frames.
    // Consecutive parts: a band of positions at one scale, or a few.
    const size_t p = static_cast<size_t>(area.part % parts);
    const size_t begin = theta.size() * p / static_cast<size_t>(parts);
    const size_t end = theta.size() * (p + 1) / static_cast<size_t>(parts);
    theta = std::vector<Config>(theta.begin() + static_cast<long>(begin), theta.begin() + static_cast<long>(end));
  }
  const int p0 = model.num_params(0);
  auto start_of = [&](const Config& c) {
    FitState st{c.pose, Eigen::VectorXd::Zero(p0)};
    if (c.param_mode >= 0) st.params(c.param_mode) = c.param_sign * model.ParamSigma(0, c.param_mode);
    return st;
  };
  FitOptions transient = fitter_.options();
  transient.coarsest_level = level;
  transient.finest_level = level;
  transient.max_iterations = o.transient_iterations;
  const int threads = internal::ResolveThreads(o.threads);
  const int n = o.candidates * max_objects;

  // Steps 2-12: m transient iterations per configuration; the bounded set
  // keeps the n best. Each worker keeps its own set; merged below.
  std::vector<CandidateSet> sets(static_cast<size_t>(threads), CandidateSet(n));
  internal::WorkspacePool own;  // a moved-from initialiser has no pool
  BorrowedWorkspaces wss(pool_ ? *pool_ : own, static_cast<size_t>(threads));
  std::vector<FitResult> results(static_cast<size_t>(threads));
  std::vector<FitState> states(theta.size());
  auto cancelled = [&] { return area.cancel != nullptr && area.cancel->load(std::memory_order_relaxed); };
  // Configurations are started in index order, so those examined before a
  // stop are a prefix: [0, examined).
  std::atomic<int> examined{0};
  std::atomic<bool> stopped{false};
  internal::ParallelFor(static_cast<int>(theta.size()), threads, [&](int i, int w) {
    if (stopped.load(std::memory_order_relaxed)) return;
    // A bounded search examines at least its first configuration, so a
    // search resumed frame after frame always moves on (however slow the
    // build, or late the deadline).
    if (cancelled() || (bounded && i > 0 && std::chrono::steady_clock::now() >= area.deadline)) {
      stopped = true;
      return;
    }
    examined.fetch_add(1, std::memory_order_relaxed);
    FitResult& r = results[static_cast<size_t>(w)];
    fitter_.Fit(pyramid, start_of(theta[static_cast<size_t>(i)]), transient, wss[static_cast<size_t>(w)], &r);
    states[static_cast<size_t>(i)] = r.state;
    sets[static_cast<size_t>(w)].Offer(i, r.termination == Termination::kOutsideImage ? INFINITY : r.error);
  });
  if (report != nullptr) {
    report->configurations = static_cast<int>(theta.size());
    report->examined = examined.load();
    report->cancelled = cancelled();
  }
  if (cancelled()) return {};
  CandidateSet omega(n);
  for (const CandidateSet& s : sets)
    for (const auto& [i, e] : s.entries()) omega.Offer(i, e);

  // Steps 13-16: k iterations on each survivor.
  FitOptions final_opts = transient;
  final_opts.max_iterations = o.final_iterations;
  const auto& entries = omega.entries();
  std::vector<FitResult> refined(entries.size());
  internal::ParallelFor(static_cast<int>(entries.size()), threads, [&](int j, int w) {
    fitter_.Fit(pyramid, states[static_cast<size_t>(entries[static_cast<size_t>(j)].first)], final_opts,
                wss[static_cast<size_t>(w)], &refined[static_cast<size_t>(j)]);
  });
  if (cancelled()) {
    if (report != nullptr) report->cancelled = true;
    return {};
  }
  std::vector<size_t> order(refined.size());
  for (size_t j = 0; j < order.size(); ++j) order[j] = j;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return refined[a].error < refined[b].error; });

  // Step 17, extended to several objects: the best, then the best that do
  // not overlap an earlier pick. Steps 18-20: refine each over the levels.
  FitOptions full = fitter_.options();
  full.max_iterations = o.final_iterations;
  std::vector<FitResult> found;
  std::vector<Box> taken;
  for (size_t j : order) {
    if (static_cast<int>(found.size()) >= max_objects || cancelled()) break;
    const Box b = BoundingBox(refined[j].shape_in_image);
    bool overlaps = false;
    for (const Box& t : taken) overlaps = overlaps || Iou(b, t) > o.max_overlap;
    if (overlaps) continue;
    FitResult r;
    fitter_.Fit(pyramid, refined[j].state, full, wss[0], &r);
    taken.push_back(b);
    if (!r.passed_quality) {
      // A single object: Algorithm 1 returns its initial configuration; the
      // caller learns from passed_quality that nothing passed.
      if (max_objects == 1) break;
      continue;
    }
    found.push_back(r);
  }
  return found;
}

}  // namespace aam
