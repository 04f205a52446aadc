#include "pca.h"

#include <Eigen/Eigenvalues>

#include "aam/error.h"

namespace aam::internal {

Pca ComputePca(const Eigen::MatrixXd& data, double variance_fraction, int max_modes, double min_eigenvalue) {
  const Eigen::Index d = data.rows(), N = data.cols();
  if (N < 2) throw Error("PCA: need at least two observations");
  if (!(variance_fraction > 0 && variance_fraction <= 1))
    throw Error("PCA: variance fraction must be in (0, 1]");
  Pca pca;
  pca.mean = data.rowwise().mean();
  Eigen::MatrixXd centred = data.colwise() - pca.mean;
  Eigen::VectorXd eigenvalues;
  Eigen::MatrixXd eigenvectors;
  if (N < d) {
    // Eigenvectors of X X^T / N from those of the Gram matrix X^T X / N.
    Eigen::MatrixXd gram = (centred.transpose() * centred) / static_cast<double>(N);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(gram);
    eigenvalues = es.eigenvalues().reverse();
    Eigen::MatrixXd v = es.eigenvectors().rowwise().reverse();
    eigenvectors = centred * v;
    for (Eigen::Index j = 0; j < eigenvectors.cols(); ++j) {
      double norm = eigenvectors.col(j).norm();
      if (norm > 0) eigenvectors.col(j) /= norm;
    }
  } else {
    Eigen::MatrixXd cov = (centred * centred.transpose()) / static_cast<double>(N);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(cov);
    eigenvalues = es.eigenvalues().reverse();
    eigenvectors = es.eigenvectors().rowwise().reverse();
  }
  eigenvalues = eigenvalues.cwiseMax(0.0);
  pca.total_variance = eigenvalues.sum();
  const double floor = std::max(1e-12 * std::max(pca.total_variance, 1e-300), min_eigenvalue);
  Eigen::Index keep = 0;
  double cum = 0;
  while (keep < eigenvalues.size() && eigenvalues(keep) > floor) {
    cum += eigenvalues(keep);
    ++keep;
    if (max_modes > 0 && keep >= max_modes) break;
    if (cum >= variance_fraction * pca.total_variance * (1 - 1e-12)) break;
  }
  pca.eigenvalues = eigenvalues.head(keep);
  pca.modes = eigenvectors.leftCols(keep);
  // Deterministic sign: largest-magnitude component positive.
  for (Eigen::Index j = 0; j < keep; ++j) {
    Eigen::Index arg;
    pca.modes.col(j).cwiseAbs().maxCoeff(&arg);
    if (pca.modes(arg, j) < 0) pca.modes.col(j) *= -1;
  }
  return pca;
}

}  // namespace aam::internal
