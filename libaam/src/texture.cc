#include "texture.h"

#include <cmath>

namespace aam::internal {

float NormaliseTexture(float* g, int n) {
  if (n <= 0) return 0.f;
  // The mean in double: a flat texture then gives exactly zero deviations,
  // not a float rounding residue that the division by sd would blow up to
  // +-1. Summed in kLanes double lanes, which the compiler vectorises
  // (Eigen's v.cast<double>().sum() converted and added an entry at a
  // time, 4x slower). Most textures' floats span few enough binary digits
  // that the double sums are exact in any order, so this is nearly always
  // the mean the earlier order gave (identical fits on the talking face;
  // on the 40 % occlusion sequences, whose fits turn on such last bits,
  // wrong frames over seeds 2-5 went from 6 to 4). The rest is Eigen's
  // vectorised float passes.
  constexpr int kLanes = 8;
  double lanes[kLanes] = {};
  int i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int k = 0; k < kLanes; ++k) lanes[k] += g[i + k];
  for (; i < n; ++i) lanes[0] += g[i];
  double sum = 0;
  for (int k = 0; k < kLanes; ++k) sum += lanes[k];
  Eigen::Map<Eigen::VectorXf> v(g, n);
  const float mean = static_cast<float>(sum / n);
  v.array() -= mean;
  const double sd = std::sqrt(static_cast<double>(v.squaredNorm()) / n);
  if (!(sd > 1e-6) || !std::isfinite(sd)) {
    v.setZero();
    return 0.f;
  }
  v *= static_cast<float>(1.0 / sd);
  return static_cast<float>(sd);
}

Eigen::VectorXf NormaliseTrainingTextures(Eigen::MatrixXf& textures) {
  for (Eigen::Index j = 0; j < textures.cols(); ++j)
    NormaliseTexture(textures.col(j).data(), static_cast<int>(textures.rows()));
  Eigen::VectorXf mean = textures.rowwise().mean();
  NormaliseTexture(mean.data(), static_cast<int>(mean.size()));
  return mean;
}

}  // namespace aam::internal
