#include "texture.h"

#include <cmath>

namespace aam::internal {

float NormaliseTexture(float* g, int n) {
  if (n <= 0) return 0.f;
  // Vectorised reductions (Eigen sums in several lanes). The mean in double:
  // a flat texture then gives exactly zero deviations, not a float rounding
  // residue that the division by sd would blow up to +-1.
  Eigen::Map<Eigen::VectorXf> v(g, n);
  const float mean = static_cast<float>(v.cast<double>().sum() / n);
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
