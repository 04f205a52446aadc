// aam-annotate's proposals and suggestions on synthetic frames with exact
// landmarks: flow follows a known shift (in one jump and chained through
// frames), the interim model beats flow where flow has to jump far, and
// suggest never returns an annotated frame and ranks a known bad fit first.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "aam/annotation_io.h"
#include "proposer.h"
#include "synthetic.h"
#include "test_util.h"

namespace aam::annotate {
namespace {

namespace fs = std::filesystem;

using test::MeanError;

std::string FramePath(const std::string& dir, int i) {
  char name[64];
  std::snprintf(name, sizeof name, "frame_%05d.png", i);
  return (fs::path(dir) / name).string();
}

// A smooth random texture (blurred noise): LK has something to follow at
// every landmark, and nothing repeats.
cv::Mat Texture(int width, int height, uint32_t seed) {
  cv::Mat noise(height, width, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.0);
  cv::normalize(smooth, smooth, 0, 255, cv::NORM_MINMAX);
  return smooth;
}

// The texture moved by (dx, dy) pixels (sub-pixel, bilinear).
cv::Mat Shifted(const cv::Mat& image, double dx, double dy) {
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, dx, 0, 1, dy);
  cv::Mat out;
  cv::warpAffine(image, out, m, image.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  return out;
}

Shape GridShape() {
  Shape s(2, 12);
  for (int i = 0; i < 12; ++i) s.col(i) = Eigen::Vector2d(70 + 25 * (i % 4), 60 + 30 * (i / 4));
  return s;
}

TEST(AnnotateProposer, FlowFollowsAKnownShift) {
  const std::string dir = test::TempDir();
  const cv::Mat base = Texture(240, 200, 7);
  const Shape shape = GridShape();
  constexpr double kDx = 3.5, kDy = -2.25;
  ASSERT_TRUE(cv::imwrite(FramePath(dir, 0), base));
  ASSERT_TRUE(cv::imwrite(FramePath(dir, 1), Shifted(base, kDx, kDy)));
  Proposer proposer;
  proposer.Update({{FramePath(dir, 0), shape}});
  const Proposal p = proposer.Propose(FramePath(dir, 1));
  ASSERT_EQ(p.source, ProposalSource::kFlow);
  ASSERT_EQ(p.shape.cols(), shape.cols());
  Shape moved = shape;
  moved.row(0).array() += kDx;
  moved.row(1).array() += kDy;
  constexpr double kTolPx = 0.15;
  EXPECT_LT(MeanError(p.shape, moved), kTolPx);
  EXPECT_LT((p.shape - moved).colwise().norm().maxCoeff(), 2 * kTolPx);
  // Before the shift it was 4.2 px off: the flow, not the start, is right.
  EXPECT_GT(MeanError(shape, moved), 4.0);
}

TEST(AnnotateProposer, FlowIsChainedThroughTheFramesBetween) {
  // 12 frames, 3 px more each: frame 11 is 33 px from frame 0, and the
  // frames between are on disk, so the flow goes one frame at a time.
  const std::string dir = test::TempDir();
  const cv::Mat base = Texture(320, 240, 11);
  const Shape shape = GridShape();
  constexpr int kLast = 11;
  constexpr double kStep = 3.0;
  for (int i = 0; i <= kLast; ++i) ASSERT_TRUE(cv::imwrite(FramePath(dir, i), Shifted(base, kStep * i, 0.5 * i)));
  Proposer proposer;
  proposer.Update({{FramePath(dir, 0), shape}});
  const Proposal p = proposer.ProposeFrom(FramePath(dir, kLast), ProposalSource::kFlow);
  ASSERT_EQ(p.shape.cols(), shape.cols());
  Shape moved = shape;
  moved.row(0).array() += kStep * kLast;
  moved.row(1).array() += 0.5 * kLast;
  constexpr double kTolPx = 0.3;  // 11 steps of sub-pixel flow
  EXPECT_LT(MeanError(p.shape, moved), kTolPx);

  // Annotated on both sides: the two chains are blended by nearness, and
  // the frame itself, once annotated, is never its own source.
  Shape last = moved;
  proposer.Update({{FramePath(dir, 0), shape}, {FramePath(dir, kLast), last}});
  Shape mid = shape;
  mid.row(0).array() += kStep * 4;
  mid.row(1).array() += 0.5 * 4;
  const Proposal q = proposer.ProposeFrom(FramePath(dir, 4), ProposalSource::kFlow);
  ASSERT_EQ(q.shape.cols(), shape.cols());
  EXPECT_LT(MeanError(q.shape, mid), kTolPx);
}

// The cassette sequence with its exact landmarks, frames written as PNG.
struct CassetteFrames {
  std::string dir;
  std::vector<Shape> truth;  // by frame
};

CassetteFrames WriteCassette(const std::vector<int>& frames, int corrupt = -1) {
  CassetteFrames c;
  c.dir = test::TempDir();
  synth::CassetteOptions options;
  c.truth.resize(*std::max_element(frames.begin(), frames.end()) + 1);
  for (int i : frames) {
    synth::SyntheticImage f = synth::RenderCassetteFrame(options, i);
    if (i == corrupt) {
      // The object's inside replaced by noise: no model of the cassette fits it.
      const Box b = BoundingBox(f.points);
      const cv::Rect r(static_cast<int>(b.x), static_cast<int>(b.y), static_cast<int>(b.width),
                       static_cast<int>(b.height));
      cv::Mat roi = f.image(r & cv::Rect(0, 0, f.image.cols, f.image.rows));
      cv::RNG rng(3);
      rng.fill(roi, cv::RNG::UNIFORM, 0, 256);
    }
    EXPECT_TRUE(cv::imwrite(FramePath(c.dir, i), f.image));
    c.truth[i] = f.points;
  }
  return c;
}

// The cassette frames `annotated` plus `others` on disk, and a proposer
// updated with the annotated ones at their truth.
struct AnnotatedCassette {
  CassetteFrames frames;
  Proposer proposer;
};

std::unique_ptr<AnnotatedCassette> Annotate(const std::vector<int>& annotated_frames, const std::vector<int>& others) {
  auto a = std::make_unique<AnnotatedCassette>();
  std::vector<int> all = annotated_frames;
  all.insert(all.end(), others.begin(), others.end());
  a->frames = WriteCassette(all);
  std::vector<Annotated> annotated;
  for (int i : annotated_frames) annotated.push_back({FramePath(a->frames.dir, i), a->frames.truth[i]});
  a->proposer.Update(annotated);
  return a;
}

TEST(AnnotateProposer, InterimModelBeatsFlowFarFromTheAnnotatedFrames) {
  // Annotated every 30th frame; the frames between are not on disk, so flow
  // has to jump 10-15 frames of a moving, rotating, out-of-plane-turning
  // object over clutter. The interim model of the annotated frames, fitted
  // from the flow proposal, finds the object.
  const std::vector<int> targets = {12, 45, 75, 103};
  const std::unique_ptr<AnnotatedCassette> a = Annotate({0, 30, 60, 90, 120}, targets);
  const CassetteFrames& c = a->frames;
  Proposer& proposer = a->proposer;
  ASSERT_TRUE(proposer.interim_model().has_value());
  double model_sum = 0, flow_sum = 0;
  for (int i : targets) {
    const Proposal m = proposer.ProposeFrom(FramePath(c.dir, i), ProposalSource::kInterimModel);
    const Proposal f = proposer.ProposeFrom(FramePath(c.dir, i), ProposalSource::kFlow);
    const Proposal chosen = proposer.Propose(FramePath(c.dir, i));
    ASSERT_EQ(m.shape.cols(), synth::kCassettePoints) << "frame " << i;
    // Flow that lost the object proposes nothing; count it as its start.
    const double flow_error = f.shape.cols() ? MeanError(f.shape, c.truth[i]) : 1e9;
    const double model_error = MeanError(m.shape, c.truth[i]);
    std::printf("frame %d: interim model %.2f px, flow %.2f px, chosen %s %.2f px\n", i, model_error,
                flow_error, ProposalSourceName(chosen.source), MeanError(chosen.shape, c.truth[i]));
    model_sum += model_error;
    flow_sum += std::min(flow_error, 1e3);
    EXPECT_EQ(chosen.source, ProposalSource::kInterimModel) << "frame " << i;
  }
  constexpr double kModelTolPx = 1.0;
  EXPECT_LT(model_sum / targets.size(), kModelTolPx);
  EXPECT_LT(model_sum, 0.5 * flow_sum);
}

// A model of three images passes its own quality test on new frames (its
// threshold allows a held-out image's texture error), but on the talking
// face it places the points worse than flow until four images are
// annotated: with three, a frame next to an annotated one keeps the flow's
// points.
TEST(AnnotateProposer, AnInterimModelOfThreeImagesLeavesTrustedFlowPointsAlone) {
  const int target = 62;
  const std::unique_ptr<AnnotatedCassette> a = Annotate({0, 60, 120}, {61, target});
  const CassetteFrames& c = a->frames;
  Proposer& proposer = a->proposer;
  ASSERT_TRUE(proposer.interim_model().has_value());
  const Proposal chosen = proposer.Propose(FramePath(c.dir, target));
  const Proposal flow = proposer.ProposeFrom(FramePath(c.dir, target), ProposalSource::kFlow);
  ASSERT_EQ(flow.shape.cols(), synth::kCassettePoints);
  EXPECT_EQ(chosen.source, ProposalSource::kFlow);
  EXPECT_LT(MeanError(chosen.shape, flow.shape), 1e-9);
}

TEST(AnnotateProposer, SuggestSkipsAnnotatedFramesAndRanksABadFitFirst) {
  const std::vector<int> annotated_frames = {0, 30, 60, 90, 120};
  std::vector<int> candidates;
  for (int i = 5; i < 125; i += 10) candidates.push_back(i);
  constexpr int kBad = 45;
  std::vector<int> all = annotated_frames;
  all.insert(all.end(), candidates.begin(), candidates.end());
  const CassetteFrames c = WriteCassette(all, kBad);
  std::vector<Annotated> annotated;
  for (int i : annotated_frames) annotated.push_back({FramePath(c.dir, i), c.truth[i]});
  Proposer proposer;
  proposer.Update(annotated);
  std::vector<std::string> frames;
  for (int i : all) frames.push_back(FramePath(c.dir, i));
  const std::vector<std::string> picked = proposer.Suggest(frames, static_cast<int>(frames.size()));
  ASSERT_EQ(picked.size(), candidates.size());  // every candidate, no annotated frame
  for (int i : annotated_frames)
    EXPECT_EQ(std::count(picked.begin(), picked.end(), FramePath(c.dir, i)), 0) << "annotated frame " << i;
  EXPECT_EQ(picked[0], FramePath(c.dir, kBad));
  // The same frame named through another path is still the annotated one.
  const std::string other_name = (fs::path(c.dir) / "." / fs::path(FramePath(c.dir, 0)).filename()).string();
  const std::vector<std::string> again = proposer.Suggest({other_name, FramePath(c.dir, 5)}, 2);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0], FramePath(c.dir, 5));
  EXPECT_TRUE(proposer.Suggest({FramePath(c.dir, 0), FramePath(c.dir, 30)}, 3).empty());
}

TEST(AnnotateProposer, SuggestWithoutAModelSpreadsOverTheVideo) {
  const std::string dir = test::TempDir();
  const cv::Mat base = Texture(64, 64, 5);
  for (int i = 0; i <= 20; ++i) ASSERT_TRUE(cv::imwrite(FramePath(dir, i), base));
  Proposer proposer;
  proposer.Update({{FramePath(dir, 0), GridShape() * 0.3}});
  std::vector<std::string> frames;
  for (int i = 0; i <= 20; ++i) frames.push_back(FramePath(dir, i));
  const std::vector<std::string> picked = proposer.Suggest(frames, 3);
  // Farthest first from frame 0: 20, then 10 (between 0 and 20), then 5 or 15.
  ASSERT_EQ(picked.size(), 3u);
  EXPECT_EQ(picked[0], FramePath(dir, 20));
  EXPECT_EQ(picked[1], FramePath(dir, 10));
  EXPECT_TRUE(picked[2] == FramePath(dir, 5) || picked[2] == FramePath(dir, 15)) << picked[2];
}

TEST(AnnotateProposer, UnreadableImageThrowsNamingIt) {
  const std::string dir = test::TempDir();
  const std::string bad = (fs::path(dir) / "frame_00003.png").string();
  { std::FILE* f = std::fopen(bad.c_str(), "w"); std::fputs("not a png", f); std::fclose(f); }
  Proposer proposer;
  EXPECT_NE(test::ErrorOf([&] { proposer.Propose(bad); }).find("frame_00003.png"), std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { proposer.Propose(dir + "/missing.png"); }).find("missing.png"), std::string::npos);
  // Nothing annotated and no seed: nothing to propose, said by an empty shape.
  const cv::Mat image = Texture(32, 32, 1);
  const std::string ok = (fs::path(dir) / "frame_00004.png").string();
  ASSERT_TRUE(cv::imwrite(ok, image));
  const Proposal p = proposer.Propose(ok);
  EXPECT_EQ(p.shape.cols(), 0);
  EXPECT_EQ(p.source, ProposalSource::kMeanShape);
}

}  // namespace
}  // namespace aam::annotate
