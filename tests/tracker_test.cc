// Tests of frame-to-frame tracking (libaam/include/aam/tracker.h) on the
// 300-frame synthetic cassette sequence (its Kalman filter: kalman_test.cc).
#include "aam/tracker.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <new>
#include <type_traits>

#include <malloc.h>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "aam/error.h"
#include "synthetic.h"
#include "test_util.h"

#include "alloc_counter.h"

using aam::test::g_allocations;
using aam::test::g_counting;

namespace aam {
namespace {

// Mean landmark error over the tracked sequence (3 iterations per frame).
constexpr double kTrackMeanTolPx = 0.5;
// No single frame may be worse than this while tracking (a lost object
// would be tens of pixels off).
constexpr double kTrackMaxTolPx = 3.0;
// After the object is fully back in view it is re-acquired within this
// many frames.
constexpr int kReacquireFrames = 3;
// A robust fit with a tenth of the object blanked lands this close.
constexpr double kOccludedConvergedTolPx = 0.5;

using test::MeanError;

// The sequence, rendered once per process (300 QCIF frames, ~8 MB).
const std::vector<synth::SyntheticImage>& Sequence(bool leaves_frame) {
  static std::vector<synth::SyntheticImage> frames[2];
  std::vector<synth::SyntheticImage>& f = frames[leaves_frame ? 1 : 0];
  if (f.empty()) {
    synth::CassetteOptions so;
    so.leaves_frame = leaves_frame;
    for (int i = 0; i < so.frames; ++i) f.push_back(synth::RenderCassetteFrame(so, i));
  }
  return f;
}

struct TrackStats {
  int frames = 0, lost_frames = 0, tracked = 0;
  double sum = 0, max = 0;
  double mean() const { return tracked ? sum / tracked : 1e9; }
};

// Tracks frames [begin, end) of the plain sequence, with `edit` applied to
// each frame first (nullptr: none).
TrackStats TrackSequence(const TrackerOptions& options, int begin = 0, int end = 300,
                         void (*edit)(cv::Mat&, const Shape&, int) = nullptr, TrackStats* window = nullptr,
                         int window_begin = 0, int window_end = 0) {
  const auto& seq = Sequence(false);
  Tracker tracker(test::CassetteModel(), options);
  TrackStats s;
  cv::Mat frame;
  for (int i = begin; i < end; ++i) {
    seq[static_cast<size_t>(i)].image.copyTo(frame);
    if (edit) edit(frame, seq[static_cast<size_t>(i)].points, i);
    const std::vector<TrackedObject>& out = tracker.Process(frame);
    ++s.frames;
    const TrackedObject* obj = nullptr;
    for (const TrackedObject& o : out)
      if (o.state != TrackState::kLost) obj = &o;
    if (!obj) {
      ++s.lost_frames;
      continue;
    }
    const double e = MeanError(obj->fit.shape_in_image, seq[static_cast<size_t>(i)].points);
    ++s.tracked;
    s.sum += e;
    s.max = std::max(s.max, e);
    if (window && i >= window_begin && i < window_end) {
      ++window->tracked;
      window->sum += e;
      window->max = std::max(window->max, e);
    }
  }
  if (window) window->frames = window_end - window_begin;
  return s;
}

TEST(Tracker, TracksTheWholeSequence) {
  const auto& seq = Sequence(false);
  Tracker tracker(test::CassetteModel());
  EXPECT_EQ(tracker.options().fit.max_iterations, 3);  // as the paper
  int id = -1, lost = 0, tracking = 0;
  double sum = 0, worst = 0;
  for (size_t i = 0; i < seq.size(); ++i) {
    const std::vector<TrackedObject>& out = tracker.Process(seq[i].image);
    ASSERT_EQ(out.size(), 1u) << "frame " << i;
    const TrackedObject& o = out[0];
    if (i == 0) {
      EXPECT_EQ(o.state, TrackState::kInitialised);
      id = o.id;
    } else {
      EXPECT_EQ(o.state, TrackState::kTracking) << "frame " << i;
      EXPECT_EQ(o.id, id) << "frame " << i;
      tracking += o.state == TrackState::kTracking;
    }
    lost += o.state == TrackState::kLost;
    EXPECT_TRUE(o.fit.passed_quality) << "frame " << i;
    const double e = MeanError(o.fit.shape_in_image, seq[i].points);
    sum += e;
    worst = std::max(worst, e);
    // At most 3 iterations at each level.
    for (int it : o.fit.iterations_per_level) EXPECT_LE(it, 3);
  }
  const double mean = sum / static_cast<double>(seq.size());
  std::cout << "tracked " << seq.size() << " frames: " << tracking << " kTracking, " << lost
            << " kLost; mean error " << mean << " px, max " << worst << " px\n";
  EXPECT_EQ(lost, 0);
  EXPECT_LE(mean, kTrackMeanTolPx);
  EXPECT_LE(worst, kTrackMaxTolPx);
  EXPECT_STREQ(TrackStateName(TrackState::kTracking), "tracking");
}

TEST(Tracker, WithoutTemporalFilterAlsoTracks) {
  TrackerOptions o;
  EXPECT_TRUE(o.temporal_filter);  // the default
  o.temporal_filter = false;
  const TrackStats s = TrackSequence(o);
  std::cout << "no temporal filter: " << s.tracked << "/" << s.frames << " frames tracked, mean error " << s.mean()
            << " px, max " << s.max << " px\n";
  EXPECT_EQ(s.lost_frames, 0);
  EXPECT_LE(s.mean(), kTrackMeanTolPx);
  EXPECT_LE(s.max, kTrackMaxTolPx);
}

// The temporal filter switched off at frame 10 and on again at frame 100
// (set_options, as the element does on a property change): the filter
// restarts from the next fit instead of predicting from frame 10, so the
// track is never lost nor re-initialised. (Measured before the restart:
// frame 100 failed its fit and was re-initialised, reported as a new
// initialisation; on other frame pairs the track was lost and came back
// under a new id.)
TEST(Tracker, TemporalFilterSwitchedOffAndOnKeepsTheTrack) {
  const auto& seq = Sequence(false);
  TrackerOptions o;
  Tracker tracker(test::CassetteModel(), o);
  int id = -1, not_tracking = 0;
  double worst = 0;
  for (int i = 0; i < 200; ++i) {
    if (i == 10 || i == 100) {
      o.temporal_filter = i == 100;
      tracker.set_options(o);
    }
    const std::vector<TrackedObject>& out = tracker.Process(seq[static_cast<size_t>(i)].image);
    ASSERT_EQ(out.size(), 1u) << "frame " << i;
    if (i == 0) {
      id = out[0].id;
      continue;
    }
    EXPECT_EQ(out[0].id, id) << "frame " << i;
    not_tracking += out[0].state != TrackState::kTracking;
    if (out[0].state == TrackState::kTracking)
      worst = std::max(worst, MeanError(out[0].fit.shape_in_image, seq[static_cast<size_t>(i)].points));
  }
  std::cout << "frames 1-199 not tracking: " << not_tracking << ", worst " << worst << " px\n";
  EXPECT_EQ(not_tracking, 0);
  EXPECT_LE(worst, kTrackMaxTolPx);
}

TEST(Tracker, HuberNormAlsoTracks) {
  TrackerOptions o;
  o.fit.norm = ErrorNorm::kHuber;
  const TrackStats s = TrackSequence(o);
  std::cout << "Huber norm: " << s.tracked << "/" << s.frames << " frames tracked, mean error " << s.mean()
            << " px, max " << s.max << " px\n";
  EXPECT_EQ(s.lost_frames, 0);
  EXPECT_LE(s.mean(), kTrackMeanTolPx);
  EXPECT_LE(s.max, kTrackMaxTolPx);
}

TEST(Tracker, ResetMakesTheNextFrameInitialise) {
  const auto& seq = Sequence(false);
  Tracker tracker(test::CassetteModel());
  int first_id = 0;
  for (int i = 0; i < 5; ++i) first_id = tracker.Process(seq[static_cast<size_t>(i)].image).at(0).id;
  tracker.Reset();
  const std::vector<TrackedObject>& out = tracker.Process(seq[5].image);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].state, TrackState::kInitialised);
  EXPECT_NE(out[0].id, first_id) << "a new track gets a new id";
  EXPECT_LE(MeanError(out[0].fit.shape_in_image, seq[5].points), kTrackMeanTolPx);
  const std::vector<TrackedObject>& next = tracker.Process(seq[6].image);
  ASSERT_EQ(next.size(), 1u);
  EXPECT_EQ(next[0].state, TrackState::kTracking);
}

// A Tracker owns its tracks: it cannot be copied, and a moved one carries
// on with the same tracks and ids while a new one starts afresh.
static_assert(!std::is_copy_constructible_v<Tracker> && !std::is_copy_assignable_v<Tracker>);
static_assert(std::is_nothrow_move_constructible_v<Tracker> && std::is_nothrow_move_assignable_v<Tracker>);

TEST(Tracker, AMovedTrackerKeepsItsTracks) {
  const auto& seq = Sequence(false);
  Tracker tracker(test::CassetteModel());
  int id = 0;
  for (int i = 0; i < 5; ++i) id = tracker.Process(seq[static_cast<size_t>(i)].image).at(0).id;
  Tracker moved(std::move(tracker));
  const std::vector<TrackedObject>& out = moved.Process(seq[5].image);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].state, TrackState::kTracking);
  EXPECT_EQ(out[0].id, id);
  EXPECT_LE(MeanError(out[0].fit.shape_in_image, seq[5].points), kTrackMeanTolPx);
  Tracker assigned(test::CassetteModel());
  assigned = std::move(moved);
  EXPECT_EQ(assigned.Process(seq[6].image).at(0).state, TrackState::kTracking);
}

// NewObjects::kFromPriors starts objects only in the prior boxes: none
// given, none started, although the object is in view; a box around it
// starts it.
TEST(Tracker, FromPriorsStartsObjectsOnlyInThePriorBoxes) {
  const auto& seq = Sequence(false);
  TrackerOptions o;
  o.new_objects = NewObjects::kFromPriors;
  Tracker tracker(test::CassetteModel(), o);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(tracker.Process(seq[static_cast<size_t>(i)].image).empty()) << i;
  EXPECT_TRUE(tracker.Process(seq[3].image, {Box{}}).empty()) << "an empty box starts nothing";
  EXPECT_TRUE(tracker.Process(seq[3].image, {Box{NAN, 0, 10, 10}, Box{0, 0, INFINITY, 10}}).empty())
      << "non-finite boxes are ignored, not an error";
  const Box t = BoundingBox(seq[4].points);
  // A box far from the object first: the object names the box (index 1)
  // that started it, so a caller can link it to its detection.
  const std::vector<TrackedObject>& out =
      tracker.Process(seq[4].image, {Box{0, 0, 12, 12},
                                     Box{t.x - 0.1 * t.width, t.y - 0.1 * t.height, 1.2 * t.width, 1.2 * t.height}});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].state, TrackState::kInitialised);
  EXPECT_EQ(out[0].prior, 1);
  EXPECT_LE(MeanError(out[0].fit.shape_in_image, seq[4].points), kTrackMeanTolPx);
  // Then it is tracked without priors, and only its first frame names one.
  const std::vector<TrackedObject>& next = tracker.Process(seq[5].image);
  ASSERT_EQ(next.size(), 1u);
  EXPECT_EQ(next[0].state, TrackState::kTracking);
  EXPECT_EQ(next[0].prior, -1);
}

// Objects found by a whole-frame search or at the centre name no prior.
TEST(Tracker, SearchedObjectsNameNoPrior) {
  const auto& seq = Sequence(false);
  for (NewObjects policy : {NewObjects::kSearchFrame, NewObjects::kAtCentre}) {
    TrackerOptions o;
    o.new_objects = policy;
    Tracker tracker(test::CassetteModel(), o);
    const std::vector<TrackedObject>& out = tracker.Process(seq[0].image);
    ASSERT_EQ(out.size(), 1u) << NewObjectsName(policy);
    EXPECT_EQ(out[0].state, TrackState::kInitialised);
    EXPECT_EQ(out[0].prior, -1) << NewObjectsName(policy);
  }
}

// NewObjects::kAtCentre starts from the mean shape at the frame centre: an
// object placed there is found, the same object in a corner is not (the
// whole-frame search would find both).
TEST(Tracker, AtCentreStartsOnlyAnObjectAtTheCentre) {
  const Model& model = test::CassetteModel();
  const synth::SyntheticImage img = synth::RenderCassetteFrame({}, 0);
  const Box t = BoundingBox(img.points);
  auto shifted = [&](double cx, double cy) {
    cv::Mat out;
    const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, cx - (t.x + 0.5 * t.width), 0, 1, cy - (t.y + 0.5 * t.height));
    cv::warpAffine(img.image, out, m, img.image.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    return out;
  };
  const cv::Mat centred = shifted(0.5 * img.image.cols, 0.5 * img.image.rows);
  const cv::Mat corner = shifted(0.5 * t.width + 4, 0.5 * t.height + 4);
  TrackerOptions o;
  o.new_objects = NewObjects::kAtCentre;
  {
    Tracker tracker(model, o);
    const std::vector<TrackedObject>& out = tracker.Process(centred);
    ASSERT_EQ(out.size(), 1u) << "the object at the centre is started";
    const Box b = BoundingBox(out[0].fit.shape_in_image);
    EXPECT_NEAR(b.x + 0.5 * b.width, 0.5 * img.image.cols, 1.0);
    EXPECT_NEAR(b.y + 0.5 * b.height, 0.5 * img.image.rows, 1.0);
  }
  {
    Tracker tracker(model, o);
    for (int i = 0; i < 3; ++i) EXPECT_TRUE(tracker.Process(corner).empty()) << "nothing at the centre";
  }
  Tracker searching(model);
  EXPECT_EQ(searching.Process(corner).size(), 1u) << "the whole-frame search finds the corner object";
}

TEST(Tracker, ReportsTheObjectLeavingAndReacquiresIt) {
  const auto& seq = Sequence(true);
  Tracker tracker(test::CassetteModel());
  const int w = synth::kQcifWidth, h = synth::kQcifHeight;
  auto fully_visible = [&](const Shape& p) {
    return p.cols() > 0 && p.row(0).minCoeff() >= 0 && p.row(1).minCoeff() >= 0 && p.row(0).maxCoeff() <= w - 1 &&
           p.row(1).maxCoeff() <= h - 1;
  };
  int first_absent = -1, last_absent = -1, lost_reported_at = -1, reacquired_at = -1, back_at = -1;
  int reported_while_absent = 0, lost_reports = 0;
  int id_before = -1, id_after = -1;
  double worst_visible_error = 0;
  for (size_t i = 0; i < seq.size(); ++i) {
    const Shape& truth = seq[i].points;
    const bool absent = truth.cols() == 0;
    if (absent && first_absent < 0) first_absent = static_cast<int>(i);
    if (absent) last_absent = static_cast<int>(i);
    if (!absent && first_absent >= 0 && back_at < 0 && fully_visible(truth)) back_at = static_cast<int>(i);
    const std::vector<TrackedObject>& out = tracker.Process(seq[i].image);
    for (const TrackedObject& o : out) {
      if (o.state == TrackState::kLost) {
        ++lost_reports;
        if (lost_reported_at < 0) lost_reported_at = static_cast<int>(i);
        continue;
      }
      if (absent) {
        ++reported_while_absent;
        std::cout << "  frame " << i << ": object reported while absent (" << TrackStateName(o.state) << ")\n";
        continue;
      }
      if (first_absent < 0) id_before = o.id;
      if (first_absent >= 0 && reacquired_at < 0) {
        reacquired_at = static_cast<int>(i);
        EXPECT_EQ(o.state, TrackState::kInitialised) << "frame " << i;
        id_after = o.id;
      }
      if (fully_visible(truth)) worst_visible_error = std::max(worst_visible_error, MeanError(o.fit.shape_in_image, truth));
    }
  }
  std::cout << "absent frames " << first_absent << ".." << last_absent << "; track lost reported at frame "
            << lost_reported_at << " (" << lost_reports << " kLost reports); object fully back at frame " << back_at
            << ", re-acquired at frame " << reacquired_at << " (id " << id_before << " -> " << id_after
            << "); worst error on fully visible tracked frames " << worst_visible_error << " px\n";
  ASSERT_GE(first_absent, 0);
  EXPECT_EQ(reported_while_absent, 0);
  // The loss is reported once, no later than the first absent frame.
  EXPECT_GE(lost_reported_at, 0);
  EXPECT_LE(lost_reported_at, first_absent);
  EXPECT_EQ(lost_reports, 1);
  ASSERT_GE(back_at, 0);
  ASSERT_GE(reacquired_at, 0) << "never re-acquired";
  EXPECT_GT(reacquired_at, last_absent);
  EXPECT_LE(reacquired_at, back_at + kReacquireFrames);
  EXPECT_LE(worst_visible_error, kTrackMaxTolPx);
}

// Paints the top-left part of the object's bounding box (the label corner)
// black, covering `area_fraction` of the box.
void OccludeBlock(cv::Mat& frame, const Shape& truth, double area_fraction) {
  const Box b = BoundingBox(truth);
  const double side = std::sqrt(area_fraction);
  cv::rectangle(frame,
                cv::Rect(static_cast<int>(std::lround(b.x)), static_cast<int>(std::lround(b.y)),
                         static_cast<int>(std::lround(side * b.width)), static_cast<int>(std::lround(side * b.height))),
                cv::Scalar(0), cv::FILLED);
}

// Frames 100..150 with a quarter of the object blanked.
void Occlude(cv::Mat& frame, const Shape& truth, int index) {
  if (index >= 100 && index <= 150 && truth.cols() > 0) OccludeBlock(frame, truth, 0.25);
}

struct NormErrors {
  double l2 = 0, huber = 0;
  int passed_l2 = 0, passed_huber = 0, n = 0;
};

// Single fits on every 5th frame of 100..150 with `area_fraction` of the
// object blanked, from the true pose displaced by (2, -1.5) px with c = 0
// (or from the exact truth), under both norms.
NormErrors OccludedFits(double area_fraction, bool from_truth) {
  const Model& model = test::CassetteModel();
  const auto& seq = Sequence(false);
  FitOptions l2, huber;
  huber.norm = ErrorNorm::kHuber;
  const Fitter fitter(model);
  FitWorkspace ws;
  FitResult r;
  ImagePyramid pyramid;
  NormErrors e;
  cv::Mat frame;
  for (int i = 100; i <= 150; i += 5) {
    const Shape& truth = seq[static_cast<size_t>(i)].points;
    seq[static_cast<size_t>(i)].image.copyTo(frame);
    OccludeBlock(frame, truth, area_fraction);
    pyramid.Build(frame, model.num_levels(), model.channels());
    FitState start = StartFromShape(model, truth);
    if (!from_truth) {
      start.image_from_model.tx += 2;
      start.image_from_model.ty -= 1.5;
      start.params.setZero();
    }
    fitter.Fit(pyramid, start, l2, ws, &r);
    e.l2 += MeanError(r.shape_in_image, truth);
    e.passed_l2 += r.passed_quality;
    fitter.Fit(pyramid, start, huber, ws, &r);
    e.huber += MeanError(r.shape_in_image, truth);
    e.passed_huber += r.passed_quality;
    ++e.n;
  }
  e.l2 /= e.n;
  e.huber /= e.n;
  return e;
}

// What was measured (cassette model, black block over the label corner):
// with a 25 % block neither norm keeps the track through frames 100-150
// (both fail the presence test on every occluded frame, L2 and Huber alike,
// and the object is re-detected after the occlusion ends). Single fits from
// a 2.5 px displaced start end 11.2 px (L2) and 6.0 px (Huber) off: Huber is
// better but neither converges; started at the exact truth they drift to
// 2.3 px (L2) and 4.7 px (Huber). With a 10 % block Huber converges
// (0.28 px) where L2 does not (1.7 px).
TEST(Tracker, RobustNormCopesBetterWithOcclusion) {
  TrackerOptions l2, huber, robust;  // robust: the default
  l2.fit.norm = ErrorNorm::kL2;
  huber.fit.norm = ErrorNorm::kHuber;
  EXPECT_EQ(robust.fit.norm, ErrorNorm::kRobust);
  TrackStats win_l2, win_huber, win_robust;
  const TrackStats all_l2 = TrackSequence(l2, 0, 200, Occlude, &win_l2, 100, 151);
  const TrackStats all_huber = TrackSequence(huber, 0, 200, Occlude, &win_huber, 100, 151);
  const TrackStats all_robust = TrackSequence(robust, 0, 200, Occlude, &win_robust, 100, 151);
  std::cout << "tracking with 25 % of the object blanked in frames 100-150: L2 tracked " << win_l2.tracked << "/"
            << win_l2.frames << " occluded frames, Huber " << win_huber.tracked << "/" << win_huber.frames
            << ", robust " << win_robust.tracked << "/" << win_robust.frames << " (mean " << win_robust.mean()
            << " px); frames 0-199 without a track: L2 " << all_l2.lost_frames << ", Huber " << all_huber.lost_frames
            << ", robust " << all_robust.lost_frames << "; error on tracked frames: L2 mean " << all_l2.mean()
            << " px, Huber " << all_huber.mean() << " px, robust " << all_robust.mean() << " px\n";
  EXPECT_GE(win_robust.tracked, win_l2.tracked);
  EXPECT_GE(win_robust.tracked, win_huber.tracked);
  EXPECT_LE(all_robust.max, kTrackMaxTolPx);
  // Whatever the norm, frames reported as tracked are right (a wrong fit
  // must fail the presence test rather than be reported).
  EXPECT_LE(all_l2.max, kTrackMaxTolPx);
  EXPECT_LE(all_huber.max, kTrackMaxTolPx);
  // And both pick the object up again once the occlusion has gone.
  EXPECT_LE(all_l2.lost_frames, 51 + kReacquireFrames);
  EXPECT_LE(all_huber.lost_frames, 51 + kReacquireFrames);

  const NormErrors quarter = OccludedFits(0.25, false);
  const NormErrors quarter_truth = OccludedFits(0.25, true);
  const NormErrors tenth = OccludedFits(0.10, false);
  std::cout << "single fits on " << quarter.n << " occluded frames, mean landmark error (passed quality):\n"
            << "  25 % blanked, displaced start: L2 " << quarter.l2 << " px (" << quarter.passed_l2 << "), Huber "
            << quarter.huber << " px (" << quarter.passed_huber << ")\n"
            << "  25 % blanked, start at the truth: L2 " << quarter_truth.l2 << " px (" << quarter_truth.passed_l2
            << "), Huber " << quarter_truth.huber << " px (" << quarter_truth.passed_huber << ")\n"
            << "  10 % blanked, displaced start: L2 " << tenth.l2 << " px (" << tenth.passed_l2 << "), Huber "
            << tenth.huber << " px (" << tenth.passed_huber << ")\n";
  EXPECT_LT(quarter.huber, quarter.l2);
  EXPECT_LT(tenth.huber, tenth.l2);
  EXPECT_LE(tenth.huber, kOccludedConvergedTolPx);
}

// A frame far larger than the object with the whole-frame search bounded:
// each frame searches the next part of Psi, so the object is acquired
// within NumParts frames and then tracked.
TEST(Tracker, BoundedSearchCoversALargeFrameOverSeveralFrames) {
  const synth::CassetteOptions so;
  const auto& seq = Sequence(false);
  const cv::Point at(1000, 520);
  cv::Mat background;
  cv::resize(synth::RenderBackground(so, 7), background, cv::Size(1280, 720));
  TrackerOptions options;
  options.init.max_configurations = 4000;
  Tracker tracker(test::CassetteModel(), options);
  const int parts = Initialiser(test::CassetteModel()).NumParts(1280, 720, options.init);
  ASSERT_GT(parts, 2);
  int acquired_at = -1;
  double last_error = 1e9;
  cv::Mat frame;
  for (int i = 0; i < parts + 5; ++i) {
    background.copyTo(frame);
    seq[static_cast<size_t>(i)].image.copyTo(frame(cv::Rect(at, seq[0].image.size())));
    Shape truth = seq[static_cast<size_t>(i)].points;
    truth.row(0).array() += at.x;
    truth.row(1).array() += at.y;
    const std::vector<TrackedObject>& out = tracker.Process(frame);
    if (out.empty() || out[0].state == TrackState::kLost) {
      EXPECT_LT(acquired_at, 0) << "lost again at frame " << i;
      continue;
    }
    if (acquired_at < 0) acquired_at = i;
    last_error = MeanError(out[0].fit.shape_in_image, truth);
  }
  std::cout << parts << " parts at 1280x720; acquired at frame " << acquired_at << ", last error " << last_error
            << " px\n";
  ASSERT_GE(acquired_at, 0);
  EXPECT_LT(acquired_at, parts);
  EXPECT_GT(acquired_at, 0);  // the object is not in the first part
  EXPECT_LE(last_error, kTrackMeanTolPx);
}

// Two objects in a large frame, one near the top (an early part of Psi)
// and one near the bottom, with re-detection every frame: the search keeps
// moving on to later parts while the first object is tracked, so the second
// is found too.
TEST(Tracker, BoundedSearchFindsASecondObjectInALaterPart) {
  const synth::CassetteOptions so;
  const auto& seq = Sequence(false);
  const cv::Point at[2] = {cv::Point(20, 10), cv::Point(1000, 520)};
  cv::Mat background;
  cv::resize(synth::RenderBackground(so, 7), background, cv::Size(1280, 720));
  TrackerOptions options;
  options.init.max_configurations = 4000;
  options.max_objects = 2;
  options.redetect_interval = 1;
  Tracker tracker(test::CassetteModel(), options);
  const int parts = Initialiser(test::CassetteModel()).NumParts(1280, 720, options.init);
  cv::Mat frame;
  int both_at = -1;
  for (int i = 0; i < 3 * parts && both_at < 0; ++i) {
    background.copyTo(frame);
    for (const cv::Point& p : at) seq[static_cast<size_t>(i)].image.copyTo(frame(cv::Rect(p, seq[0].image.size())));
    int tracked = 0;
    for (const TrackedObject& o : tracker.Process(frame)) tracked += o.state != TrackState::kLost;
    if (tracked == 2) both_at = i;
  }
  std::cout << parts << " parts; both objects tracked from frame " << both_at << "\n";
  ASSERT_GE(both_at, 0) << "the second object was never found";
  EXPECT_LT(both_at, 2 * parts);
}

// No heap allocation per frame once tracking is steady, pyramid included
// (ImagePyramid has its own 5-tap pyrDown: OpenCV 4.6's cv::pyrDown
// allocates a row buffer per parallel stripe on every call).
TEST(Tracker, SteadyStateTrackingDoesNotAllocate) {
  if (!aam::test::AllocationCountingWorks())
    GTEST_SKIP() << "allocation counting is unavailable under the sanitizers";
  const auto& seq = Sequence(false);
  const Model& model = test::CassetteModel();
  // L2 and the occlusion-robust norm (the default), both with the default
  // Kalman prediction of the start.
  for (ErrorNorm norm : {ErrorNorm::kL2, ErrorNorm::kRobust}) {
    SCOPED_TRACE(norm == ErrorNorm::kL2 ? "L2" : "robust");
    TrackerOptions to;
    to.fit.norm = norm;
    Tracker tracker(model, to);
    for (int i = 0; i < 10; ++i) tracker.Process(seq[static_cast<size_t>(i)].image);  // warm-up
    ImagePyramid pyramid;
    pyramid.Build(seq[0].image, model.num_levels(), model.channels());
    long total = 0, worst = 0, in_pyramid = 0;
    for (int i = 10; i <= 20; ++i) {
      g_allocations = 0;
      g_counting = true;
      const std::vector<TrackedObject>& out = tracker.Process(seq[static_cast<size_t>(i)].image);
      g_counting = false;
      ASSERT_EQ(out.size(), 1u);
      ASSERT_EQ(out[0].state, TrackState::kTracking) << "frame " << i;
      const long in_process = g_allocations.load();
      // The same frame's pyramid alone, in a warm pyramid of the same size.
      g_allocations = 0;
      g_counting = true;
      pyramid.Build(seq[static_cast<size_t>(i)].image, model.num_levels(), model.channels());
      g_counting = false;
      in_pyramid += g_allocations.load();
      total += in_process;
      worst = std::max(worst, in_process);
    }
    std::cout << "heap allocations in Process() over frames 10-20: " << total << " (at most " << worst
              << " per frame); in ImagePyramid::Build alone on the same frames: " << in_pyramid << "\n";
    EXPECT_EQ(total, 0) << "Process() allocates in steady state";
    EXPECT_EQ(total, in_pyramid) << "allocations beyond those of ImagePyramid::Build";
    EXPECT_EQ(in_pyramid, 0) << "ImagePyramid::Build allocates on a steady frame size";
  }
  // The counter does count: a fresh tracker's first frame allocates.
  g_allocations = 0;
  g_counting = true;
  {
    Tracker fresh(model);
    fresh.Process(seq[0].image);
  }
  g_counting = false;
  EXPECT_GT(g_allocations.load(), 0);
}

// The same under a highlight (aam-synth's cassette, seed 1, the default
// robust norm): the cells of its halo take their planes
// (level_evaluator.cc, HaloCells) and the second light, and still nothing
// is allocated on a frame tracked after a tracked frame. (A frame right
// after a re-initialisation may allocate: the search's L2 fit carries no
// visibility, and the first robust fit after it sizes the track's.)
TEST(Tracker, TrackingUnderAHighlightDoesNotAllocate) {
  if (!aam::test::AllocationCountingWorks())
    GTEST_SKIP() << "allocation counting is unavailable under the sanitizers";
  synth::CassetteOptions so;
  so.frames = 200;
  so.lighting = synth::Lighting::kHighlight;
  const synth::FrameRange window = synth::DisturbanceWindow(so);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < window.end; ++i) frames.push_back(synth::RenderCassetteFrame(so, i).image);
  Tracker tracker(test::CassetteModel());
  bool tracked_before = false;
  long total = 0;
  int counted = 0;
  for (int i = 0; i < window.end; ++i) {
    const bool count = i >= window.begin && tracked_before;
    g_allocations = 0;
    g_counting = count;
    const std::vector<TrackedObject>& out = tracker.Process(frames[static_cast<size_t>(i)]);
    g_counting = false;
    const bool tracked = out.size() == 1 && out[0].state == TrackState::kTracking;
    if (count && tracked) {
      total += g_allocations.load();
      ++counted;
    }
    tracked_before = tracked;
  }
  std::cout << "heap allocations in Process() over " << counted << " frames of the highlight tracked after a tracked frame: " << total << "\n";
  EXPECT_GE(counted, 40);
  EXPECT_EQ(total, 0);
}

TEST(TrackerOptions, InvalidOptionsAreRejected) {
  const Model& model = test::CassetteModel();
  TrackerOptions o;
  o.max_objects = 0;
  EXPECT_THROW(o.Validate(), Error);
  EXPECT_THROW((void)Tracker(model, o), Error);
  o = TrackerOptions{};
  o.redetect_interval = -1;
  EXPECT_THROW(o.Validate(), Error);
  o = TrackerOptions{};
  o.process_noise = 0;
  EXPECT_THROW(o.Validate(), Error);
  o = TrackerOptions{};
  o.fit.max_iterations = -1;
  EXPECT_THROW(o.Validate(), Error);
  o = TrackerOptions{};
  o.init.final_iterations = o.init.transient_iterations;
  EXPECT_THROW(o.Validate(), Error);
  Tracker t(model);
  EXPECT_THROW(t.set_options(o), Error);
  EXPECT_NO_THROW(TrackerOptions{}.Validate());
}

}  // namespace
}  // namespace aam
