// Tests of where and for how long the Tracker searches for new objects
// (TrackerOptions.search, search_budget_ms): the asynchronous search on the
// Tracker's own thread (handover, no backlog, cancellation) and the
// synchronous time budget (prior boxes in turn, a whole-frame search that
// resumes), on the synthetic cassette.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <random>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "aam/tracker.h"
#include "synthetic.h"
#include "alloc_counter.h"
#include "test_util.h"

namespace aam {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// Loops that wait for a search are bounded by this time, not by a frame
// count: on a loaded machine (parallel tests, a build) a search takes
// longer and a budget covers fewer boxes per frame.
constexpr auto kPatience = std::chrono::seconds(60);

// The mean landmark error a found and tracked cassette is within.
constexpr double kTrackTolPx = 0.5;

using test::MeanError;

const std::vector<synth::SyntheticImage>& Sequence() {
  static std::vector<synth::SyntheticImage> frames;
  if (frames.empty()) {
    const synth::CassetteOptions so;
    for (int i = 0; i < 120; ++i) frames.push_back(synth::RenderCassetteFrame(so, i));
  }
  return frames;
}

// Frame i of the sequence pasted at `at` into a larger background (or the
// background alone when `with_object` is false), and its truth.
struct Scene {
  cv::Mat background;
  cv::Point at;
  void Render(int i, bool with_object, cv::Mat& frame, Shape* truth) const {
    background.copyTo(frame);
    // Forwards then backwards, so a long run has no jump.
    const size_t n = Sequence().size(), k = static_cast<size_t>(i) % (2 * n);
    const synth::SyntheticImage& s = Sequence()[k < n ? k : 2 * n - 1 - k];
    if (!with_object) return;
    s.image.copyTo(frame(cv::Rect(at, s.image.size())));
    if (truth) {
      *truth = s.points;
      truth->row(0).array() += at.x;
      truth->row(1).array() += at.y;
    }
  }
};

Scene MakeScene(cv::Size size, cv::Point at) {
  const synth::CassetteOptions so;
  Scene s;
  cv::resize(synth::RenderBackground(so, 7), s.background, size);
  s.at = at;
  return s;
}

// The search thread at the caller's priority: these tests are about what
// it does, and a loaded machine (other tests, a build) would starve a
// lower-priority thread.
TrackerOptions Async() {
  TrackerOptions o;
  o.search = SearchMode::kAsync;
  o.search_nice = 0;
  return o;
}

// A live stream at `interval` per frame: the object found by the search
// thread joins as a new track refined on a later frame, keeps its id, and
// is tracked as well as a synchronous tracker tracks it.
TEST(AsyncSearch, FindsTheObjectOnItsThreadAndHandsItOver) {
  const Scene scene = MakeScene({640, 480}, {300, 200});
  Tracker tracker(test::CassetteModel(), Async());
  cv::Mat frame;
  Shape truth;
  int found_at = -1, id = -1, skipped = 0, searched = 0;
  long long adopted_from = -1;
  double worst = 0;
  const auto begin = Clock::now();
  for (int i = 0; found_at < 0 ? Clock::now() - begin < kPatience : i < found_at + 40; ++i) {
    scene.Render(i, true, frame, &truth);
    const auto t0 = Clock::now();
    const std::vector<TrackedObject>& out = tracker.Process(frame);
    const FrameReport& report = tracker.last_frame();
    EXPECT_EQ(report.frame, i + 1);
    skipped += report.search == SearchActivity::kSkipped;
    searched += report.search == SearchActivity::kSearched;
    if (found_at < 0 && !out.empty()) {
      found_at = i;
      ASSERT_EQ(out.size(), 1u);
      EXPECT_EQ(out[0].state, TrackState::kInitialised);
      EXPECT_EQ(out[0].prior, -1);
      adopted_from = report.adopted_from;
      id = out[0].id;
    } else if (found_at >= 0) {
      ASSERT_EQ(out.size(), 1u) << "frame " << i;
      EXPECT_EQ(out[0].state, TrackState::kTracking) << "frame " << i;
      EXPECT_EQ(out[0].id, id) << "frame " << i;
      EXPECT_EQ(report.search, SearchActivity::kNone) << "frame " << i;
      EXPECT_EQ(report.adopted_from, -1);
    }
    if (!out.empty()) worst = std::max(worst, MeanError(out[0].fit.shape_in_image, truth));
    // Paced as a 100 frames/s live source.
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(10));
  }
  std::cout << "found at frame " << found_at << " (searched on frame " << adopted_from << "), " << searched
            << " frames handed to the search, " << skipped << " skipped while it was busy; worst error " << worst
            << " px\n";
  ASSERT_GE(found_at, 1) << "never found (or found synchronously on the first frame)";
  EXPECT_GE(adopted_from, 1);
  EXPECT_LE(adopted_from, found_at);  // frame numbers count from 1
  EXPECT_LE(worst, kTrackTolPx);
  EXPECT_GE(searched, 1);
}

// Once its object is adopted, an asynchronous tracker's frame is as
// allocation-free as a synchronous one's (the search thread idle).
TEST(AsyncSearch, SteadyTrackingDoesNotAllocate) {
  if (!test::AllocationCountingWorks()) GTEST_SKIP() << "allocation counting is unavailable under the sanitizers";
  const Scene scene = MakeScene({640, 480}, {300, 200});
  Tracker tracker(test::CassetteModel(), Async());
  cv::Mat frame;
  int i = 0;
  bool found = false;
  for (const auto begin = Clock::now(); !found && Clock::now() - begin < kPatience; ++i) {
    scene.Render(i, true, frame, nullptr);
    found = !tracker.Process(frame).empty();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(found);
  for (int k = 0; k < 5; ++k) {
    scene.Render(++i, true, frame, nullptr);
    tracker.Process(frame);  // warm-up
  }
  long total = 0;
  for (int k = 0; k < 10; ++k) {
    scene.Render(++i, true, frame, nullptr);
    test::g_allocations = 0;
    test::g_counting = true;
    const std::vector<TrackedObject>& out = tracker.Process(frame);
    test::g_counting = false;
    ASSERT_EQ(out.size(), 1u);
    ASSERT_EQ(out[0].state, TrackState::kTracking);
    total += test::g_allocations.load();
  }
  EXPECT_EQ(total, 0) << "allocations in steady asynchronous tracking";
}

// Never a backlog: while the thread searches, frames are skipped, not
// queued; frames handed over never outnumber searches finished plus one.
TEST(AsyncSearch, FramesOfferedWhileBusyAreSkippedNotQueued) {
  const Scene scene = MakeScene({640, 480}, {0, 0});
  Tracker tracker(test::CassetteModel(), Async());
  cv::Mat frame;
  int searched = 0, skipped = 0;
  const auto begin = Clock::now();
  double worst_frame = 0;
  for (int i = 0; i < 200; ++i) {
    scene.Render(i, false, frame, nullptr);
    const auto t0 = Clock::now();
    EXPECT_TRUE(tracker.Process(frame).empty());
    worst_frame = std::max(worst_frame, Seconds(Clock::now() - t0));
    searched += tracker.last_frame().search == SearchActivity::kSearched;
    skipped += tracker.last_frame().search == SearchActivity::kSkipped;
  }
  const double total = Seconds(Clock::now() - begin);
  // The same search, synchronously, for scale.
  TrackerOptions sync;
  Tracker reference(test::CassetteModel(), sync);
  scene.Render(0, false, frame, nullptr);
  const auto t0 = Clock::now();
  reference.Process(frame);
  const double one_search = Seconds(Clock::now() - t0);
  std::cout << "200 empty frames unpaced in " << total * 1e3 << " ms (worst frame " << worst_frame * 1e3
            << " ms): " << searched << " handed to the search, " << skipped << " skipped; one synchronous search "
            << one_search * 1e3 << " ms\n";
  EXPECT_EQ(searched + skipped, 200);
  EXPECT_GT(skipped, 0);
  // Each frame handed over waits for the one before to finish.
  EXPECT_LE(searched, 1 + static_cast<int>(total / (0.25 * one_search)));
  EXPECT_LT(total, 200 * one_search / 4) << "the frames waited for the search";
}

// Reset() (flush, seek, new stream) while a search runs: its result is
// never adopted. The first object adopted after a Reset comes from a search
// handed over after it, while without the Reset it comes from the first.
TEST(AsyncSearch, ResetCancelsTheRunningSearch) {
  const Scene scene = MakeScene({640, 480}, {300, 200});
  cv::Mat frame;
  // The searches handed over after the first frame until an object is
  // adopted (-1: none adopted).
  auto searches_before_adoption = [&](bool reset) {
    Tracker tracker(test::CassetteModel(), Async());
    scene.Render(0, true, frame, nullptr);
    tracker.Process(frame);
    EXPECT_EQ(tracker.last_frame().search, SearchActivity::kSearched);
    if (reset) tracker.Reset();
    int searches = 0;
    for (const auto begin = Clock::now(); Clock::now() - begin < kPatience;) {
      const auto t0 = Clock::now();
      scene.Render(0, true, frame, nullptr);  // the object stands still
      const bool adopted = !tracker.Process(frame).empty();
      if (adopted) return searches;
      searches += tracker.last_frame().search == SearchActivity::kSearched;
      std::this_thread::sleep_until(t0 + std::chrono::milliseconds(5));
    }
    return -1;
  };
  for (int trial = 0; trial < 3; ++trial)
    EXPECT_GE(searches_before_adoption(true), 1) << "trial " << trial << ": the search cancelled by Reset() was adopted";
  EXPECT_EQ(searches_before_adoption(false), 0) << "without a Reset the first frame's search hands its object over";
}

// Destroying a Tracker (a state change to NULL) or changing its options in
// the middle of a long search stops the search at once instead of waiting
// for it.
TEST(AsyncSearch, DestructionAndNewOptionsStopARunningSearch) {
  const Scene scene = MakeScene({1280, 720}, {0, 0});
  cv::Mat frame;
  scene.Render(0, false, frame, nullptr);
  TrackerOptions options = Async();
  options.init.max_configurations = 0;  // all of Psi in one search: long
  Tracker sync_reference(test::CassetteModel(), TrackerOptions{});
  TrackerOptions sync_options;
  sync_options.init.max_configurations = 0;
  sync_reference.set_options(sync_options);
  auto t0 = Clock::now();
  sync_reference.Process(frame);
  const double full_search = Seconds(Clock::now() - t0);
  double destroy = 0, reconfigure = 0;
  {
    auto tracker = std::make_unique<Tracker>(test::CassetteModel(), options);
    tracker->Process(frame);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    t0 = Clock::now();
    tracker->set_options(options);
    reconfigure = Seconds(Clock::now() - t0);
    tracker->Process(frame);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    t0 = Clock::now();
    tracker.reset();
    destroy = Seconds(Clock::now() - t0);
  }
  std::cout << "full search of a 1280x720 frame " << full_search * 1e3 << " ms; set_options mid-search "
            << reconfigure * 1e3 << " ms, destruction mid-search " << destroy * 1e3 << " ms\n";
  EXPECT_LT(reconfigure, full_search / 5);
  EXPECT_LT(destroy, full_search / 5);
}

// With priors, the object the thread found names the box (of the frame it
// was searched on) that started it.
TEST(AsyncSearch, AnAdoptedObjectNamesItsPrior) {
  const Scene scene = MakeScene({640, 480}, {300, 200});
  TrackerOptions options = Async();
  options.new_objects = NewObjects::kFromPriors;
  Tracker tracker(test::CassetteModel(), options);
  cv::Mat frame;
  Shape truth;
  scene.Render(0, true, frame, &truth);
  const Box t = BoundingBox(truth);
  const std::vector<Box> priors = {Box{0, 0, 30, 30}, Box{1, 1, 0, 0},
                                   Box{t.x - 0.1 * t.width, t.y - 0.1 * t.height, 1.2 * t.width, 1.2 * t.height}};
  int prior = -2;
  const auto begin = Clock::now();
  for (int i = 0; prior == -2 && Clock::now() - begin < kPatience; ++i) {
    // The object stands still: only frame 0 has priors, so a search that
    // outlasts a move (a sanitizer build) would have nothing to retry with.
    scene.Render(0, true, frame, &truth);
    for (const TrackedObject& o : tracker.Process(frame, i == 0 ? priors : std::vector<Box>{}))
      if (o.state == TrackState::kInitialised) prior = o.prior;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(prior, 2);
}

// The budget bounds a frame with 256 prior boxes: the boxes take turns over
// the frames, so the one box that holds the object is searched in time.
TEST(SearchBudget, PriorBoxesTakeTurnsWithinTheBudget) {
  const Scene scene = MakeScene({1280, 720}, {900, 500});
  cv::Mat frame;
  Shape truth;
  scene.Render(0, true, frame, &truth);
  const Box t = BoundingBox(truth);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(0, 1000), y(0, 300);
  std::vector<Box> priors;
  for (int k = 0; k < 256; ++k) priors.push_back({x(rng), y(rng), t.width * 1.2, t.height * 1.2});
  priors[200] = {t.x - 0.1 * t.width, t.y - 0.1 * t.height, 1.2 * t.width, 1.2 * t.height};
  TrackerOptions options;
  options.new_objects = NewObjects::kFromPriors;
  options.search_budget_ms = 20;
  Tracker tracker(test::CassetteModel(), options);
  std::vector<double> times;
  int found_at = -1, truncated = 0;
  const auto begin = Clock::now();
  for (int i = 0; found_at < 0 && Clock::now() - begin < kPatience; ++i) {
    const auto t0 = Clock::now();
    const std::vector<TrackedObject>& out = tracker.Process(frame, priors);
    times.push_back(Seconds(Clock::now() - t0) * 1e3);
    truncated += tracker.last_frame().search == SearchActivity::kTruncated;
    for (const TrackedObject& o : out)
      if (o.state == TrackState::kInitialised) {
        found_at = i;
        EXPECT_EQ(o.prior, 200);
        EXPECT_LE(MeanError(o.fit.shape_in_image, truth), kTrackTolPx);
      }
  }
  std::sort(times.begin(), times.end());
  // All 256 boxes in one frame, unbounded, for scale.
  options.search_budget_ms = 0;
  Tracker unbounded(test::CassetteModel(), options);
  const auto t0 = Clock::now();
  unbounded.Process(frame, priors);
  const double all_boxes = Seconds(Clock::now() - t0) * 1e3;
  std::cout << "256 boxes: " << all_boxes << " ms unbounded; with a 20 ms budget found after " << found_at + 1
            << " frames (" << truncated << " truncated), frame time median " << times[times.size() / 2]
            << " ms, max " << times.back() << " ms\n";
  ASSERT_GE(found_at, 1) << "never found, or all boxes fitted in the budget (nothing to test)";
  EXPECT_GE(truncated, 1);
  EXPECT_LT(times[times.size() / 2], all_boxes / 2);
}

// A budget smaller than one box's search still moves on: at least one box
// per frame, so the box with the object comes round.
TEST(SearchBudget, ATinyBudgetStillSearchesABoxPerFrame) {
  const Scene scene = MakeScene({640, 480}, {300, 200});
  cv::Mat frame;
  Shape truth;
  scene.Render(0, true, frame, &truth);
  const Box t = BoundingBox(truth);
  std::vector<Box> priors(40, Box{10, 10, t.width * 1.2, t.height * 1.2});
  for (size_t k = 0; k < priors.size(); ++k) priors[k].x = 10 + 2.0 * static_cast<double>(k);
  priors[30] = {t.x - 0.1 * t.width, t.y - 0.1 * t.height, 1.2 * t.width, 1.2 * t.height};
  TrackerOptions options;
  options.new_objects = NewObjects::kFromPriors;
  options.search_budget_ms = 0.01;
  Tracker tracker(test::CassetteModel(), options);
  int found_at = -1;
  for (int i = 0; i < 45 && found_at < 0; ++i)
    for (const TrackedObject& o : tracker.Process(frame, priors))
      if (o.state == TrackState::kInitialised) found_at = i;
  EXPECT_GE(found_at, 0) << "the search never reached the box with the object";
}

// A whole-frame search within a budget resumes where the last frame's
// stopped, so an object anywhere is found within about |Psi| / (what fits
// in a budget) frames; nothing is reported that is not there.
TEST(SearchBudget, AWholeFrameSearchResumesAcrossFrames) {
  // 640x480 with the object in the bottom-right corner (late in Psi): a
  // whole search takes several budgets even in a fast build, and not too
  // many in a sanitizer build.
  const Scene scene = MakeScene({640, 480}, {440, 320});
  TrackerOptions options;
  options.init.max_configurations = 0;
  options.search_budget_ms = 15;
  Tracker tracker(test::CassetteModel(), options);
  cv::Mat frame;
  Shape truth;
  int found_at = -1, truncated = 0, skipped = 0;
  double error = 1e9;
  const auto begin = Clock::now();
  for (int i = 0; found_at < 0 && Clock::now() - begin < kPatience; ++i) {
    scene.Render(i, true, frame, &truth);
    const std::vector<TrackedObject>& out = tracker.Process(frame);
    truncated += tracker.last_frame().search == SearchActivity::kTruncated;
    skipped += tracker.last_frame().search == SearchActivity::kSkipped;
    if (!out.empty() && out[0].state != TrackState::kLost) {
      found_at = i;
      error = MeanError(out[0].fit.shape_in_image, truth);
    }
  }
  std::cout << "640x480, 15 ms budget: found after " << found_at + 1 << " frames (" << truncated
            << " truncated), error " << error << " px\n";
  ASSERT_GE(found_at, 1);
  // Every frame before it searched part of Psi (or, on a slow build, had
  // no time left to start one configuration).
  EXPECT_GE(truncated + skipped, found_at);
  EXPECT_GT(truncated, 0);
  EXPECT_LE(error, kTrackTolPx);
}

// Without a budget the synchronous tracker is reproducible: two runs, and a
// run with a 2-thread search, give the same fits to the last bit.
TEST(SearchBudget, UnboundedSyncIsReproducible) {
  const Scene scene = MakeScene({640, 480}, {300, 200});
  auto run = [&](int threads) {
    TrackerOptions o;
    o.init.threads = threads;
    Tracker tracker(test::CassetteModel(), o);
    std::vector<double> values;
    cv::Mat frame;
    for (int i = 0; i < 15; ++i) {
      scene.Render(i, i >= 3, frame, nullptr);
      for (const TrackedObject& obj : tracker.Process(frame)) {
        values.push_back(obj.id);
        values.push_back(obj.fit.error);
        for (Eigen::Index k = 0; k < obj.fit.shape_in_image.size(); ++k) values.push_back(obj.fit.shape_in_image.data()[k]);
      }
      EXPECT_NE(tracker.last_frame().search, SearchActivity::kTruncated);
      EXPECT_NE(tracker.last_frame().search, SearchActivity::kSkipped);
    }
    return values;
  };
  const std::vector<double> a = run(1), b = run(1), c = run(2);
  ASSERT_GT(a.size(), 50u);
  EXPECT_EQ(a, b);
  EXPECT_EQ(a, c);
}

TEST(SearchPolicy, InvalidOptionsAreRejected) {
  const Model& model = test::CassetteModel();
  TrackerOptions o;
  o.search_budget_ms = -1;
  EXPECT_THROW(Tracker(model, o), Error);
  o.search_budget_ms = NAN;
  EXPECT_THROW(Tracker(model, o), Error);
  o = TrackerOptions();
  o.search = static_cast<SearchMode>(7);
  EXPECT_THROW(Tracker(model, o), Error);
  o = TrackerOptions();
  o.search_nice = 20;
  EXPECT_THROW(Tracker(model, o), Error);
  EXPECT_STREQ(SearchActivityName(SearchActivity::kSkipped), "skipped");
  EXPECT_STREQ(SearchModeName(SearchMode::kAsync), "async");
}

}  // namespace
}  // namespace aam
