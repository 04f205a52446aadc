// Occlusion and lighting over many seeds: the tracker's defaults on
// aam-synth's disturbed cassette sequences (the kinds occlusion_test runs),
// each kind over a range of seeds, so that a change to the robust path is
// judged on many sequences of motion, clutter and noise rather than on the
// test's few. The default seeds, 9-24, are none of those the tests assert
// on (1-5), so they serve as a held-out set.
//
//   bench_occlusion_seeds [--seeds A-B] [--kinds shadow,highlight,black40,clutter40,hand40,...]
//                         [--min-visible F] [--step-halvings N]
//
// Per sequence: frames lost (no tracked object), wrong frames (tracked more
// than 2 px off the truth) and the mean error over the tracked frames of
// the disturbance window; per kind: the sequences with a lost or a wrong
// frame and the totals. Issue 14's bounds: the lighting sequences lose no
// frame (and stay within 0.5 px); at 40 % hidden no frame is wrong.
// The landmark visibility flags over every tracked frame, per kind: hidden
// landmarks flagged and visible ones flagged (issue 14: >= 90 % and
// <= 5 %), with FitResult::point_visible and with the cells' vote alone
// (FitResult::point_supported), and the visible landmarks at a pixel the
// 8-bit frame clips white (a highlight's core, where nothing of the object
// shows) with how many of those are flagged. The 20 % kinds are there for
// the flags.
// --min-visible sets FitOptions::min_visible_fraction (default 0.5), the
// presence test's share of visible samples, and --step-halvings
// FitOptions::step_halvings, to weigh them on these seeds.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "aam/error.h"
#include "aam/model_builder.h"
#include "aam/tracker.h"
#include "synthetic.h"

namespace {

struct Kind {
  std::string name;
  aam::synth::Occluder occluder;
  double fraction;
  aam::synth::Lighting lighting;
};

const std::vector<Kind>& AllKinds() {
  using aam::synth::Lighting;
  using aam::synth::Occluder;
  static const std::vector<Kind> kinds = {
      {"shadow", Occluder::kNone, 0.3, Lighting::kShadowEdge},
      {"highlight", Occluder::kNone, 0.3, Lighting::kHighlight},
      {"black40", Occluder::kBlack, 0.4, Lighting::kNone},
      {"clutter40", Occluder::kClutter, 0.4, Lighting::kNone},
      {"hand40", Occluder::kHand, 0.4, Lighting::kNone},
      {"black20", Occluder::kBlack, 0.2, Lighting::kNone},
      {"clutter20", Occluder::kClutter, 0.2, Lighting::kNone},
      {"hand20", Occluder::kHand, 0.2, Lighting::kNone},
  };
  return kinds;
}

// Mean point-to-point distance to the truth (px).
double MeanError(const aam::Shape& fit, const aam::Shape& truth) { return (fit - truth).colwise().norm().mean(); }

// Whether the 8-bit frame is clipped white (255) within a pixel of (x, y):
// a highlight's core, where the object's texture is not in the image.
bool ClippedAt(const cv::Mat& image, double x, double y) {
  const int xi = static_cast<int>(std::lround(x)), yi = static_cast<int>(std::lround(y));
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int u = std::clamp(xi + dx, 0, image.cols - 1), v = std::clamp(yi + dy, 0, image.rows - 1);
      if (image.at<uint8_t>(v, u) == 255) return true;
    }
  return false;
}

// Landmarks on tracked frames against the truth: hidden and visible ones,
// and how many of each point_visible flags (and point_supported alone);
// the visible ones at a clipped pixel, and how many of those are flagged.
struct FlagCounts {
  long hidden = 0, hidden_flagged = 0, hidden_unsupported = 0;
  long shown = 0, shown_flagged = 0, shown_unsupported = 0;
  long clipped = 0, clipped_flagged = 0;
  void Count(const aam::FitResult& fit, const aam::synth::SyntheticImage& frame) {
    const std::vector<uint8_t>& occluded = frame.occluded;
    for (size_t k = 0; k < occluded.size() && k < fit.point_visible.size(); ++k) {
      const bool flagged = fit.point_visible[k] == 0;
      const bool unsupported = k < fit.point_supported.size() && fit.point_supported[k] == 0;
      (occluded[k] ? hidden : shown) += 1;
      (occluded[k] ? hidden_flagged : shown_flagged) += flagged;
      (occluded[k] ? hidden_unsupported : shown_unsupported) += unsupported;
      if (!occluded[k] && ClippedAt(frame.image, frame.points(0, static_cast<Eigen::Index>(k)),
                                    frame.points(1, static_cast<Eigen::Index>(k)))) {
        ++clipped;
        clipped_flagged += flagged;
      }
    }
  }
  void Add(const FlagCounts& o) {
    hidden += o.hidden;
    hidden_flagged += o.hidden_flagged;
    hidden_unsupported += o.hidden_unsupported;
    shown += o.shown;
    shown_flagged += o.shown_flagged;
    shown_unsupported += o.shown_unsupported;
    clipped += o.clipped;
    clipped_flagged += o.clipped_flagged;
  }
};

struct Run {
  int lost = 0, wrong = 0, tracked_window = 0;
  // Tracks ended (a kLost object): by the presence test's visible
  // fraction, or by its error (or another test) with enough visible.
  int ended_visible = 0, ended_other = 0;
  double ended_visible_error = 0;  // summed: the ending fits' errors (px)
  double window_sum = 0;
  FlagCounts flags;
};

Run TrackSequence(const aam::Model& model, const Kind& kind, uint32_t seed, const aam::TrackerOptions& to) {
  aam::synth::CassetteOptions so;
  so.frames = 200;
  so.occluder = kind.occluder;
  so.occluded_fraction = kind.fraction;
  so.lighting = kind.lighting;
  so.seed = seed;
  aam::Tracker tracker(model, to);
  const aam::synth::FrameRange window = aam::synth::DisturbanceWindow(so);
  Run r;
  for (int i = 0; i < so.frames; ++i) {
    const aam::synth::SyntheticImage f = aam::synth::RenderCassetteFrame(so, i);
    const aam::TrackedObject* obj = nullptr;
    for (const aam::TrackedObject& o : tracker.Process(f.image)) {
      if (o.state != aam::TrackState::kLost) obj = &o;
      else if (o.fit.visible_fraction < to.fit.min_visible_fraction) {
        ++r.ended_visible;
        r.ended_visible_error += MeanError(o.fit.shape_in_image, f.points);
      } else {
        ++r.ended_other;
      }
    }
    if (!obj) {
      ++r.lost;
      continue;
    }
    const double e = MeanError(obj->fit.shape_in_image, f.points);
    r.wrong += e > 2.0;
    r.flags.Count(obj->fit, f);
    if (window.contains(i)) {
      ++r.tracked_window;
      r.window_sum += e;
    }
  }
  return r;
}

constexpr const char* kUsage =
    "usage: bench_occlusion_seeds [--seeds A-B] [--kinds K,K,...] [--min-visible F] [--step-halvings N]\n"
    "  --seeds A-B         the seeds of every kind (default 9-24; at most 1000 seeds)\n"
    "  --kinds K,K,...     shadow, highlight, black40, clutter40, hand40, black20, clutter20, hand20 (default: all)\n"
    "  --min-visible F     FitOptions::min_visible_fraction, in (0, 1] (default 0.5)\n"
    "  --step-halvings N   FitOptions::step_halvings, in [0, 30] (default 3)\n";

[[noreturn]] void Usage(const std::string& why) {
  std::fprintf(stderr, "bench_occlusion_seeds: %s\n%s", why.c_str(), kUsage);
  std::exit(2);
}

// "-" where there is nothing to average.
std::string Mean(double sum, int n, const char* format) {
  if (n == 0) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), format, sum / n);
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  int first = 9, last = 24;
  std::vector<const Kind*> kinds;
  aam::TrackerOptions to;  // the tracker's defaults (robust norm)
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::printf("bench_occlusion_seeds: the tracker's defaults on disturbed cassette sequences, many seeds\n%s", kUsage);
      return 0;
    }
    if (a != "--seeds" && a != "--kinds" && a != "--step-halvings" && a != "--min-visible") Usage("unknown option " + a);
    if (i + 1 >= argc) Usage("option " + a + " needs a value");
    const std::string v = argv[++i];
    if (a == "--seeds") {
      char dash = 0;
      std::istringstream in(v);
      if (!(in >> first >> dash >> last) || dash != '-' || !in.eof() || first < 1 || last < first ||
          last - first >= 1000 || last > 1000000)
        Usage("--seeds wants A-B with 1 <= A <= B <= 1000000, at most 1000 seeds (got '" + v + "')");
    } else if (a == "--kinds") {
      std::istringstream in(v);
      std::string k;
      while (std::getline(in, k, ',')) {
        auto it = std::find_if(AllKinds().begin(), AllKinds().end(), [&](const Kind& x) { return x.name == k; });
        if (it == AllKinds().end()) Usage("unknown kind '" + k + "'");
        if (std::find(kinds.begin(), kinds.end(), &*it) != kinds.end()) Usage("kind '" + k + "' given twice");
        kinds.push_back(&*it);
      }
      if (kinds.empty()) Usage("--kinds is empty");
    } else if (a == "--step-halvings") {
      char* end = nullptr;
      const long h = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != 0 || h < 0 || h > 30) Usage("--step-halvings wants an integer in [0, 30] (got '" + v + "')");
      to.fit.step_halvings = static_cast<int>(h);
    } else if (a == "--min-visible") {
      char* end = nullptr;
      const double f = std::strtod(v.c_str(), &end);
      if (v.empty() || *end != 0 || !(f > 0 && f <= 1)) Usage("--min-visible wants a number in (0, 1] (got '" + v + "')");
      to.fit.min_visible_fraction = f;
    }
  }
  if (kinds.empty())
    for (const Kind& k : AllKinds()) kinds.push_back(&k);
  try {
    const auto t0 = std::chrono::steady_clock::now();
    const aam::Model model = aam::BuildModel(aam::synth::CassetteTrainingSet({}), aam::BuildOptions{});
    // Every (kind, seed) on its own; two workers share them.
    struct Job {
      const Kind* kind;
      uint32_t seed;
      Run run;
    };
    std::vector<Job> jobs;
    for (const Kind* k : kinds)
      for (int s = first; s <= last; ++s) jobs.push_back({k, static_cast<uint32_t>(s), {}});
    const unsigned workers = std::max(1u, std::min(2u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    std::vector<std::exception_ptr> errors(workers);
    for (unsigned w = 0; w < workers; ++w)
      pool.emplace_back([&, w] {
        try {
          for (size_t j = w; j < jobs.size(); j += workers)
            jobs[j].run = TrackSequence(model, *jobs[j].kind, jobs[j].seed, to);
        } catch (...) {
          errors[w] = std::current_exception();
        }
      });
    for (std::thread& t : pool) t.join();
    for (const std::exception_ptr& e : errors)
      if (e) std::rethrow_exception(e);
    std::printf("seeds %d-%d, the tracker's defaults (min_visible_fraction %.2f, step_halvings %d), 200 frames each "
                "(disturbance window 70-129)\n",
                first, last, to.fit.min_visible_fraction, to.fit.step_halvings);
    std::printf("%-10s %5s %12s %14s %12s %14s %18s %s\n", "kind", "seqs", "seqs w/ lost", "frames lost", "seqs w/ wrong",
                "frames wrong", "window mean (px)", "  tracks ended: visible fraction (their fits' mean error) / other");
    std::vector<FlagCounts> flags(kinds.size());  // per kind, printed below
    for (size_t ki = 0; ki < kinds.size(); ++ki) {
      const Kind* k = kinds[ki];
      int seqs = 0, with_lost = 0, lost = 0, with_wrong = 0, wrong = 0, tracked = 0, ended_visible = 0, ended_other = 0;
      double sum = 0, ended_error = 0;
      for (const Job& j : jobs) {
        if (j.kind != k) continue;
        ++seqs;
        with_lost += j.run.lost > 0;
        lost += j.run.lost;
        with_wrong += j.run.wrong > 0;
        wrong += j.run.wrong;
        tracked += j.run.tracked_window;
        sum += j.run.window_sum;
        ended_visible += j.run.ended_visible;
        ended_error += j.run.ended_visible_error;
        ended_other += j.run.ended_other;
        flags[ki].Add(j.run.flags);
      }
      std::printf("%-10s %5d %12d %14d %12d %14d %18s   %d (%s px) / %d\n", k->name.c_str(), seqs, with_lost, lost,
                  with_wrong, wrong, Mean(sum, tracked, "%.3f").c_str(), ended_visible,
                  Mean(ended_error, ended_visible, "%.2f").c_str(), ended_other);
    }
    std::printf("landmark flags over the tracked frames (point_visible; in brackets the cells' vote alone, "
                "point_supported; the visible ones at a clipped white pixel, and how many of those are flagged):\n"
                "%-10s %28s %28s %24s\n", "kind", "hidden flagged", "visible flagged", "at clipped: flagged");
    for (size_t ki = 0; ki < kinds.size(); ++ki) {
      const FlagCounts& c = flags[ki];
      auto pct = [](long a, long b) { return Mean(100.0 * static_cast<double>(a), static_cast<int>(b), "%.1f %%"); };
      char hidden[64], shown[64], clipped[64];
      std::snprintf(hidden, sizeof(hidden), "%ld/%ld %s (%s)", c.hidden_flagged, c.hidden,
                    pct(c.hidden_flagged, c.hidden).c_str(), pct(c.hidden_unsupported, c.hidden).c_str());
      std::snprintf(shown, sizeof(shown), "%ld/%ld %s (%s)", c.shown_flagged, c.shown,
                    pct(c.shown_flagged, c.shown).c_str(), pct(c.shown_unsupported, c.shown).c_str());
      std::snprintf(clipped, sizeof(clipped), "%ld/%ld", c.clipped_flagged, c.clipped);
      std::printf("%-10s %28s %28s %24s\n", kinds[ki]->name.c_str(), hidden, shown, clipped);
    }
    std::printf("per sequence (kind seed: lost, wrong, window mean px):\n");
    for (const Job& j : jobs)
      std::printf("  %s %u: %d, %d, %s\n", j.kind->name.c_str(), j.seed, j.run.lost, j.run.wrong,
                  Mean(j.run.window_sum, j.run.tracked_window, "%.3f").c_str());
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("time: %.1f s (%u threads)\n", secs, workers);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_occlusion_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
