// Principal component analysis (Appendix A of the paper).
#pragma once

#include <Eigen/Core>

namespace aam::internal {

struct Pca {
  Eigen::VectorXd mean;          // d
  Eigen::MatrixXd modes;         // d x t, orthonormal columns (Phi)
  Eigen::VectorXd eigenvalues;   // t, decreasing
  double total_variance = 0;     // trace of the covariance
};

// PCA of the columns of `data` (d x N observations), covariance with 1/N as
// Eq. (13). Modes are kept, largest first, until their cumulative share of the
// variance reaches `variance_fraction` (at most max_modes when > 0; modes with
// zero variance, or with an eigenvalue below min_eigenvalue, are never kept).
// Uses the N x N Gram matrix when N < d.
// Throws aam::Error for N < 2 or a fraction outside (0, 1].
Pca ComputePca(const Eigen::MatrixXd& data, double variance_fraction, int max_modes = 0,
               double min_eigenvalue = 0);

}  // namespace aam::internal
