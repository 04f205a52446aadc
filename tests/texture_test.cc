// Tests of the photometric normalisation (libaam/src/texture.h).
#include "texture.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace aam::internal {
namespace {

// Float textures of ~1000 samples: the moments of the result are exact to
// a few float ulps accumulated in double.
constexpr double kMomentTol = 1e-5;
// a*g + b must give the same normalised texture to this (float arithmetic
// on grey levels up to ~5000).
constexpr double kInvarianceTol = 1e-5;

std::vector<float> RandomTexture(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> grey(0, 255);
  std::vector<float> g(static_cast<size_t>(n));
  for (float& v : g) v = grey(rng);
  return g;
}

double Mean(const std::vector<float>& g) {
  double s = 0;
  for (float v : g) s += v;
  return s / static_cast<double>(g.size());
}

double Variance(const std::vector<float>& g) {
  const double m = Mean(g);
  double s = 0;
  for (float v : g) s += (v - m) * (v - m);
  return s / static_cast<double>(g.size());
}

TEST(NormaliseTexture, GivesZeroMeanAndUnitVarianceAndReturnsTheSd) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    std::vector<float> g = RandomTexture(1000 + 37 * static_cast<int>(seed), seed);
    const double sd_before = std::sqrt(Variance(g));
    const float sd = NormaliseTexture(g.data(), static_cast<int>(g.size()));
    EXPECT_NEAR(sd, sd_before, 1e-4 * sd_before) << "seed " << seed;
    EXPECT_NEAR(Mean(g), 0.0, kMomentTol) << "seed " << seed;
    EXPECT_NEAR(Variance(g), 1.0, kMomentTol) << "seed " << seed;
  }
}

TEST(NormaliseTexture, IsInvariantToPositiveGainAndOffset) {
  const std::vector<float> original = RandomTexture(2000, 4);
  std::vector<float> reference = original;
  NormaliseTexture(reference.data(), static_cast<int>(reference.size()));
  const std::pair<float, float> gain_offset[] = {{1.0f, 0.0f}, {0.5f, 30.0f}, {2.0f, -100.0f},
                                                 {0.01f, 5.0f}, {17.0f, 1000.0f}, {1.3f, -0.7f}};
  for (const auto& [a, b] : gain_offset) {
    std::vector<float> g = original;
    for (float& v : g) v = a * v + b;
    NormaliseTexture(g.data(), static_cast<int>(g.size()));
    double worst = 0;
    for (size_t i = 0; i < g.size(); ++i) worst = std::max(worst, std::abs(static_cast<double>(g[i] - reference[i])));
    EXPECT_LT(worst, kInvarianceTol) << "a = " << a << ", b = " << b;
  }
  // A negative gain flips the texture (it is not an invariance).
  std::vector<float> flipped = original;
  for (float& v : flipped) v = -v;
  NormaliseTexture(flipped.data(), static_cast<int>(flipped.size()));
  for (size_t i = 0; i < flipped.size(); i += 97) EXPECT_NEAR(flipped[i], -reference[i], kInvarianceTol);
}

TEST(NormaliseTexture, ConstantTextureBecomesZerosWithoutNaN) {
  // Values whose float sums are inexact too (17.37, 200.3) and sizes of
  // the models' levels.
  for (float value : {0.0f, 1.0f, 128.0f, 1e6f, 17.37f, 200.3f, 0.1f}) {
    for (int n : {500, 466, 3315, 7549}) {
    std::vector<float> g(static_cast<size_t>(n), value);
    const float sd = NormaliseTexture(g.data(), static_cast<int>(g.size()));
    EXPECT_EQ(sd, 0.0f) << "value " << value << ", n " << n;
    for (float v : g) {
      ASSERT_FALSE(std::isnan(v)) << "value " << value;
      ASSERT_EQ(v, 0.0f) << "value " << value << ", n " << n;
    }
    }
  }
  // A texture with a non-finite sample is treated as unusable, not spread.
  std::vector<float> g = RandomTexture(100, 5);
  g[3] = std::numeric_limits<float>::infinity();
  NormaliseTexture(g.data(), static_cast<int>(g.size()));
  for (float v : g) ASSERT_TRUE(std::isfinite(v));
  // Empty input is a no-op.
  EXPECT_EQ(NormaliseTexture(nullptr, 0), 0.0f);
}

TEST(NormaliseTrainingTextures, NormalisesEveryColumnAndTheirMean) {
  Eigen::MatrixXf textures(300, 4);
  for (int j = 0; j < 4; ++j) {
    std::vector<float> g = RandomTexture(300, 10 + static_cast<uint32_t>(j));
    for (int i = 0; i < 300; ++i) textures(i, j) = (1 + j) * g[static_cast<size_t>(i)] + 10.0f * j;
  }
  const Eigen::MatrixXf before = textures;
  const Eigen::VectorXf mean = NormaliseTrainingTextures(textures);
  for (int j = 0; j < 4; ++j) {
    const Eigen::VectorXf c = textures.col(j);
    EXPECT_NEAR(c.mean(), 0.0, kMomentTol) << "column " << j;
    EXPECT_NEAR(c.squaredNorm() / c.size(), 1.0, kMomentTol) << "column " << j;
    // Each column is its own input normalised.
    std::vector<float> g(before.col(j).data(), before.col(j).data() + before.rows());
    NormaliseTexture(g.data(), static_cast<int>(g.size()));
    for (int i = 0; i < 300; i += 17) EXPECT_NEAR(c(i), g[static_cast<size_t>(i)], kInvarianceTol);
  }
  // The returned mean is the normalised average of the normalised columns.
  Eigen::VectorXf avg = textures.rowwise().mean();
  NormaliseTexture(avg.data(), static_cast<int>(avg.size()));
  EXPECT_LT((mean - avg).cwiseAbs().maxCoeff(), kInvarianceTol);
  EXPECT_NEAR(mean.mean(), 0.0, kMomentTol);
  EXPECT_NEAR(mean.squaredNorm() / mean.size(), 1.0, kMomentTol);
}

}  // namespace
}  // namespace aam::internal
