// aamtrack's search policy (search=sync|async|auto, search-budget): auto
// follows the upstream's liveness, the latency query, the meta's and the
// message's search field, and an asynchronous search cancelled cleanly by
// flushes, seeks and state changes (NULL included) while it runs; offline
// output reproducible byte for byte.
#include <gst/check/gstharness.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <gstaammeta.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gst_test_util.h"
#include "test_util.h"

namespace aam::gsttest {
namespace {

using Clock = std::chrono::steady_clock;
constexpr GstClockTime kFrameDuration = GST_SECOND / 30;
// The element's search thread runs at a lower priority (nice 10): on a
// loaded machine (parallel tests) it may take seconds, so the loops that
// wait for it are bounded by this time, not by a frame count.
constexpr auto kPatience = std::chrono::seconds(60);
constexpr int kWidth = 640, kHeight = 480;

// The cassette (sequence frame `i`) at (300, 200) in a 640x480 background,
// or the background alone.
cv::Mat SceneFrame(int i, bool with_object, Shape* truth = nullptr) {
  static cv::Mat background;
  if (background.empty()) {
    const synth::CassetteOptions so;
    cv::resize(synth::RenderBackground(so, 7), background, cv::Size(kWidth, kHeight));
  }
  cv::Mat frame = background.clone();
  if (!with_object) return frame;
  // Forwards then backwards through the 300 frames: no jump however long.
  const int k = i % 600;
  const synth::SyntheticImage& s = SequenceFrame(k < 300 ? k : 599 - k);
  const cv::Point at(300, 200);
  s.image.copyTo(frame(cv::Rect(at, s.image.size())));
  if (truth != nullptr) {
    *truth = s.points;
    truth->row(0).array() += at.x;
    truth->row(1).array() += at.y;
  }
  return frame;
}

GstBuffer* Stamped(const cv::Mat& grey, int index) {
  GstBuffer* b = MakeFrame(grey, GST_VIDEO_FORMAT_GRAY8);
  GST_BUFFER_PTS(b) = index * kFrameDuration;
  GST_BUFFER_DURATION(b) = kFrameDuration;
  return b;
}

class Search : public ::testing::Test {
 protected:
  void TearDown() override { Stop(); }
  void Start(bool live, const char* search = "auto", int width = kWidth,
             int height = kHeight) {
    h_ = TrackHarness(CassetteModelPath(),
                      CapsFor(GST_VIDEO_FORMAT_GRAY8, width, height), &bus_,
                      live);
    ASSERT_NE(h_, nullptr);
    gst_util_set_object_arg(G_OBJECT(h_->element), "search", search);
    // One search covers the whole frame (by default a 640x480 search of the
    // cassette model is split over a few frames).
    g_object_set(h_->element, "max-search-configurations", 0, nullptr);
  }
  void Stop() {
    if (h_ != nullptr) gst_harness_teardown(h_);
    h_ = nullptr;
    if (bus_ != nullptr) {
      gst_bus_set_flushing(bus_, TRUE);
      gst_object_unref(bus_);
    }
    bus_ = nullptr;
  }
  // Pushes a frame, pulls it and returns its meta's search field and the
  // number of objects not lost (and the first one's state).
  struct Frame {
    GstAamFitSearch search = GST_AAM_FIT_SEARCH_NONE;
    int objects = 0;
    GstAamFitState state = GST_AAM_FIT_STATE_LOST;
    guint id = 0;
    gint parent = -2;
    Shape points;
  };
  Frame Push(const cv::Mat& grey, int index, GstVideoRegionOfInterestMeta** roi_out = nullptr,
             std::vector<std::pair<Box, int>> rois = {}) {
    Frame f;
    GstBuffer* in = Stamped(grey, index);
    for (const auto& [box, id] : rois) {
      GstVideoRegionOfInterestMeta* r = gst_buffer_add_video_region_of_interest_meta(
          in, "face", static_cast<guint>(box.x), static_cast<guint>(box.y),
          static_cast<guint>(box.width), static_cast<guint>(box.height));
      r->id = id;
    }
    (void)roi_out;
    EXPECT_EQ(gst_harness_push(h_, in), GST_FLOW_OK) << PopError(bus_).value_or("");
    GstBuffer* out = gst_harness_pull(h_);
    EXPECT_NE(out, nullptr);
    if (out == nullptr) return f;
    const GstAamFitMeta* meta = gst_buffer_get_aam_fit_meta(out);
    EXPECT_NE(meta, nullptr);
    if (meta != nullptr) {
      f.search = gst_aam_fit_meta_get_search(meta);
      for (guint i = 0; i < meta->n_objects; i++) {
        const GstAamFitObject& o = meta->objects[i];
        if (o.state == GST_AAM_FIT_STATE_LOST) continue;
        if (f.objects++ == 0) {
          f.state = o.state;
          f.id = o.id;
          f.points = PointsOf(o);
          const GstVideoRegionOfInterestMeta* roi =
              gst_buffer_get_video_region_of_interest_meta_id(out, static_cast<gint>(o.id));
          if (roi != nullptr) f.parent = roi->parent_id;
        }
      }
    }
    gst_buffer_unref(out);
    return f;
  }
  // The "search" field of every aamtrack message on the bus, in order.
  std::vector<std::string> MessageSearchFields() {
    std::vector<std::string> fields;
    for (GstMessage* m : PopElementMessages(bus_, "aamtrack")) {
      const gchar* s = gst_structure_get_string(gst_message_get_structure(m), "search");
      fields.push_back(s != nullptr ? s : "(none)");
      gst_message_unref(m);
    }
    return fields;
  }

  GstHarness* h_ = nullptr;
  GstBus* bus_ = nullptr;
};

// Not live (a file): search=auto is sync, the first frame is searched and
// finds the object in itself.
TEST_F(Search, AutoIsSyncForAnUpstreamThatIsNotLive) {
  Start(false);
  Shape truth;
  const cv::Mat frame = SceneFrame(0, true, &truth);
  const Frame f = Push(frame, 0);
  EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
  ASSERT_EQ(f.objects, 1);
  EXPECT_EQ(f.state, GST_AAM_FIT_STATE_INITIALISED);
  EXPECT_LT(MeanDistance(f.points, truth), 1.0);
  const Frame g = Push(SceneFrame(1, true), 1);
  EXPECT_EQ(g.search, GST_AAM_FIT_SEARCH_NONE);
  EXPECT_EQ(g.state, GST_AAM_FIT_STATE_TRACKING);
  EXPECT_EQ(MessageSearchFields(), (std::vector<std::string>{"searched", "tracked"}));
}

// Live (a camera): search=auto is async. The first frame only hands the
// search over; frames pushed while it runs are skipped (not queued) and
// return at once; the object joins a later frame, then is tracked. The
// message says the same as the meta, frame by frame.
TEST_F(Search, AutoIsAsyncForALiveUpstreamAndTheObjectJoinsLater) {
  Start(true);
  int found_at = -1, skipped = 0;
  guint id = 0;
  std::vector<std::string> expected;
  double worst_push = 0;
  const auto begin = Clock::now();
  for (int i = 0; found_at < 0 ? Clock::now() - begin < kPatience : i < found_at + 40; i++) {
    const auto t0 = Clock::now();
    Shape truth;
    const Frame f = Push(SceneFrame(i, true, &truth), i);
    worst_push = std::max(worst_push, std::chrono::duration<double>(Clock::now() - t0).count());
    expected.push_back(f.search == GST_AAM_FIT_SEARCH_NONE       ? "tracked"
                       : f.search == GST_AAM_FIT_SEARCH_SEARCHED ? "searched"
                       : f.search == GST_AAM_FIT_SEARCH_SKIPPED  ? "skipped"
                                                                 : "truncated");
    if (i == 0) {
      EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
      EXPECT_EQ(f.objects, 0) << "found synchronously";
    }
    skipped += f.search == GST_AAM_FIT_SEARCH_SKIPPED;
    if (found_at < 0 && f.objects > 0) {
      found_at = i;
      id = f.id;
      EXPECT_EQ(f.state, GST_AAM_FIT_STATE_INITIALISED);
    } else if (found_at >= 0) {
      ASSERT_EQ(f.objects, 1) << "frame " << i;
      EXPECT_EQ(f.id, id) << "frame " << i;
      EXPECT_EQ(f.state, GST_AAM_FIT_STATE_TRACKING);
      EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_NONE);
      EXPECT_LT(MeanDistance(f.points, truth), 1.0) << "frame " << i;
    }
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(10));
  }
  std::cout << "live: found at frame " << found_at << ", " << skipped
            << " frames skipped while searching; slowest frame " << worst_push * 1e3 << " ms\n";
  ASSERT_GT(found_at, 0);
  EXPECT_GT(skipped, 0);
  EXPECT_EQ(MessageSearchFields(), expected);
}

// The latency query: upstream's plus ours (async: the tracking allowance;
// sync with a budget: the budget; sync without one: nothing).
TEST_F(Search, LatencyQueryAddsTheElementsLatency) {
  Start(true, "async");
  gst_harness_set_upstream_latency(h_, 10 * GST_MSECOND);
  // Caps first: the element learns the upstream's liveness from them.
  Push(SceneFrame(0, false), 0);
  EXPECT_EQ(gst_harness_query_latency(h_), 15 * GST_MSECOND);
  gst_util_set_object_arg(G_OBJECT(h_->element), "search", "sync");
  EXPECT_EQ(gst_harness_query_latency(h_), 10 * GST_MSECOND);
  g_object_set(h_->element, "search-budget", 25.0, nullptr);
  EXPECT_EQ(gst_harness_query_latency(h_), 35 * GST_MSECOND);
  gst_util_set_object_arg(G_OBJECT(h_->element), "search", "auto");
  EXPECT_EQ(gst_harness_query_latency(h_), 15 * GST_MSECOND) << "auto on a live upstream is async";
}

// Flushes (a flushing seek) and a new segment while the search runs on a
// frame with the object: its result is never used. The first object after
// one comes from a search handed over after it; without one, from the
// search of the first frame.
TEST_F(Search, FlushAndSegmentCancelTheRunningSearch) {
  // Searches handed over after the first frame until an object joins; -1:
  // none joined.
  auto searches_before_found = [&](int disruption) {
    Start(true, "async");
    const cv::Mat frame = SceneFrame(0, true);
    Frame f = Push(frame, 0);
    EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
    if (disruption == 1) {
      EXPECT_TRUE(gst_harness_push_event(h_, gst_event_new_flush_start()));
      EXPECT_TRUE(gst_harness_push_event(h_, gst_event_new_flush_stop(TRUE)));
    }
    if (disruption >= 1) {
      GstSegment segment;
      gst_segment_init(&segment, GST_FORMAT_TIME);
      EXPECT_TRUE(gst_harness_push_event(h_, gst_event_new_segment(&segment)));
    }
    int searches = 0, result = -1;
    const auto begin = Clock::now();
    for (int i = 1; result < 0 && Clock::now() - begin < kPatience; i++) {
      const auto t0 = Clock::now();
      f = Push(frame, i);
      if (f.objects > 0) result = searches;
      searches += f.search == GST_AAM_FIT_SEARCH_SEARCHED;
      std::this_thread::sleep_until(t0 + std::chrono::milliseconds(5));
    }
    Stop();
    return result;
  };
  EXPECT_GE(searches_before_found(1), 1) << "a flush did not cancel the search";
  EXPECT_GE(searches_before_found(2), 1) << "a new segment did not cancel the search";
  EXPECT_EQ(searches_before_found(0), 0) << "undisturbed, the first search finds the object";
}

// A state change to NULL (or READY) in the middle of a long search stops it
// at once; the element then starts again cleanly.
TEST_F(Search, StateChangesInTheMiddleOfASearchStopIt) {
  const int w = 1280, h = 720;
  cv::Mat big;
  cv::resize(SceneFrame(0, false), big, cv::Size(w, h));
  // How long the whole search of this frame takes, synchronously.
  Start(false, "sync", w, h);
  auto t0 = Clock::now();
  Push(big, 0);
  const double full = std::chrono::duration<double>(Clock::now() - t0).count();
  Stop();

  double to_null = 0, to_ready = 0;
  for (int trial = 0; trial < 2; trial++) {
    Start(true, "async", w, h);
    Frame f = Push(big, 0);
    EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    t0 = Clock::now();
    if (trial == 0) {
      EXPECT_EQ(gst_element_set_state(h_->element, GST_STATE_READY), GST_STATE_CHANGE_SUCCESS);
      to_ready = std::chrono::duration<double>(Clock::now() - t0).count();
      // Back to PLAYING: streaming resumes, a new search starts.
      EXPECT_EQ(gst_element_set_state(h_->element, GST_STATE_PLAYING), GST_STATE_CHANGE_SUCCESS);
      gst_harness_set_src_caps_str(h_, CapsFor(GST_VIDEO_FORMAT_GRAY8, w, h).c_str());
      f = Push(big, 1);
      EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
      t0 = Clock::now();
    }
    EXPECT_EQ(gst_element_set_state(h_->element, GST_STATE_NULL), GST_STATE_CHANGE_SUCCESS);
    to_null = std::max(to_null, std::chrono::duration<double>(Clock::now() - t0).count());
    Stop();
  }
  std::cout << "whole search of 1280x720: " << full * 1e3 << " ms; to READY mid-search " << to_ready * 1e3
            << " ms, to NULL " << to_null * 1e3 << " ms\n";
  EXPECT_LT(to_ready, full / 5);
  EXPECT_LT(to_null, full / 5);
}

// init=roi, async: the object found names the upstream box (of the frame
// that was searched) that started it, as parent_id.
TEST_F(Search, AsyncRoiTracksNameTheBoxOfTheSearchedFrame) {
  Start(true, "async");
  gst_util_set_object_arg(G_OBJECT(h_->element), "init", "roi");
  Shape truth;
  const cv::Mat frame = SceneFrame(0, true, &truth);
  const Box t = BoundingBox(truth);
  const Box around{t.x - 0.1 * t.width, t.y - 0.1 * t.height, 1.2 * t.width, 1.2 * t.height};
  Frame f = Push(frame, 0, nullptr, {{Box{0, 0, 40, 40}, 3}, {around, 42}});
  EXPECT_EQ(f.search, GST_AAM_FIT_SEARCH_SEARCHED);
  int found_at = -1;
  const auto begin = Clock::now();
  for (int i = 1; found_at < 0 && Clock::now() - begin < kPatience; i++) {
    // Later frames carry other boxes (ids 8, 9): the object still names 42.
    f = Push(frame, i, nullptr, {{Box{500, 10, 40, 40}, 8}, {Box{10, 400, 40, 40}, 9}});
    if (f.objects > 0) found_at = i;
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
  }
  ASSERT_GT(found_at, 0);
  EXPECT_EQ(f.parent, 42);
  f = Push(frame, found_at + 1);
  EXPECT_EQ(f.state, GST_AAM_FIT_STATE_TRACKING);
  EXPECT_EQ(f.parent, 42) << "a track keeps its parent";
}

// Offline (sync, the default for files) the output is reproducible: three
// aam-track runs over the synthetic sequence, one of them pinned to a single
// CPU, write the same JSON byte for byte; each line says what the frame got.
TEST(SearchOffline, SyncOutputIsReproducibleByteForByte) {
  const std::string dir = aam::test::TempDir();
  for (int i = 0; i < 40; i++) {
    cv::Mat frame = SceneFrame(i, i >= 5);
    ASSERT_TRUE(cv::imwrite(dir + "/frame_" + std::to_string(1000 + i).substr(1) + ".png", frame));
  }
  const std::string track = AamTrackPath();
  ASSERT_FALSE(track.empty());
  std::string outputs[3];
  for (int run = 0; run < 3; run++) {
    const std::string out = dir + "/fits" + std::to_string(run) + ".jsonl";
    const std::string command = std::string(run == 2 ? "taskset -c 0 " : "") + Quote(track) + " --model " +
                                Quote(CassetteModelPath()) + " --max-search-configurations 0 --out " + Quote(out) + " " +
                                Quote(dir + "/frame_%03d.png") + " >/dev/null 2>&1";
    ASSERT_EQ(RunCommand(command), 0) << command;
    outputs[run] = ReadText(out);
  }
  ASSERT_FALSE(outputs[0].empty());
  EXPECT_EQ(outputs[0], outputs[1]);
  EXPECT_EQ(outputs[0], outputs[2]) << "pinned to one CPU the output differs";
  const std::vector<Json> lines = ReadJsonLines(dir + "/fits0.jsonl");
  ASSERT_EQ(lines.size(), 40u);
  int searched = 0, tracked = 0;
  for (const Json& line : lines) {
    const std::string search = line.at("search").str();
    searched += search == "searched";
    tracked += search == "tracked";
  }
  EXPECT_EQ(searched, 6) << "the 5 empty frames and the one that found the object";
  EXPECT_EQ(tracked, 34);
}

}  // namespace
}  // namespace aam::gsttest
