// aam-annotate's proposals on the real data (skipped when ../shared/data is
// absent): on the talking face the interim model of five annotated frames
// proposes better than flow from them; on an IMM face the shipped face
// model, as seed, proposes every landmark of an unseen person.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/image_io.h"
#include "aam/model.h"
#include "proposer.h"
#include "test_util.h"

namespace aam::annotate {
namespace {

namespace fs = std::filesystem;

std::string Talking(const char* sub, int i, const char* ext) {
  char name[64];
  std::snprintf(name, sizeof name, "%s/franck_%05d.%s", sub, i, ext);
  return (fs::path(test::DataDir()) / "talking_face" / name).string();
}

TEST(AnnotateRealData, InterimModelBeatsFlowOnTheTalkingFace) {
  AAM_REQUIRE_DATA("talking_face");
  std::vector<Annotated> annotated;
  for (int i = 0; i <= 80; i += 20) annotated.push_back({Talking("images", i, "jpg"), ReadPts(Talking("points", i, "pts")).points});
  Proposer proposer;
  proposer.Update(annotated);
  ASSERT_TRUE(proposer.interim_model().has_value());
  double model_sum = 0, flow_sum = 0;
  int n = 0;
  for (int i = 10; i < 100; i += 20) {  // halfway between annotated frames: 10 frames from each
    const Shape truth = ReadPts(Talking("points", i, "pts")).points;
    const Proposal m = proposer.ProposeFrom(Talking("images", i, "jpg"), ProposalSource::kInterimModel);
    const Proposal f = proposer.ProposeFrom(Talking("images", i, "jpg"), ProposalSource::kFlow);
    ASSERT_EQ(m.shape.cols(), 68) << "frame " << i;
    ASSERT_EQ(f.shape.cols(), 68) << "frame " << i;
    const double em = (m.shape - truth).colwise().norm().mean(), ef = (f.shape - truth).colwise().norm().mean();
    std::printf("frame %d: interim model %.2f px, flow %.2f px\n", i, em, ef);
    model_sum += em;
    flow_sum += ef;
    ++n;
  }
  std::printf("mean: interim model %.2f px, flow %.2f px\n", model_sum / n, flow_sum / n);
  constexpr double kModelTolPx = 2.0;
  EXPECT_LT(model_sum, flow_sum);
  EXPECT_LT(model_sum / n, kModelTolPx);
}

TEST(AnnotateRealData, SeedModelProposesAnUnseenImmFace) {
  AAM_REQUIRE_DATA("imm_face_db");
  const fs::path dir = fs::path(test::DataDir()) / "imm_face_db";
  const std::string image = (dir / "25-1m.jpg").string();
  const cv::Mat m = ReadImage(image);
  const Shape truth = ReadAsf((dir / "25-1m.asf").string(), m.cols, m.rows).points;
  Proposer proposer(Model::Load(ResolveModelPath("face")));
  proposer.Update({});
  const Proposal p = proposer.Propose(image);
  ASSERT_EQ(p.source, ProposalSource::kSeedModel);
  ASSERT_EQ(p.shape.cols(), 58);
  // Error relative to the inter-ocular distance (eye centres: points 13-20, 21-28).
  const double iod = (truth.middleCols(13, 8).rowwise().mean() - truth.middleCols(21, 8).rowwise().mean()).norm();
  const double e = (p.shape - truth).colwise().norm().mean() / iod;
  std::printf("seed proposal on 25-1m: %.3f of the inter-ocular distance\n", e);
  constexpr double kTol = 0.10;  // the shipped model's "found" bound (models/README.md)
  EXPECT_LT(e, kTol);
}

}  // namespace
}  // namespace aam::annotate
