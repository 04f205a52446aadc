#include "update_predictor.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Dense>

#include "aam/error.h"
#include "level_evaluator.h"
#include "parallel.h"

namespace aam::internal {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// One displacement: the pose increment (a-1, b, tx, ty) and dc.
struct Displacement {
  double pose[4] = {0, 0, 0, 0};
  Eigen::VectorXd dc;
};

// Individual displacements of every parameter by every listed amount, both signs.
std::vector<Displacement> IndividualDisplacements(const LevelModel& lm, const Perturbations& pt) {
  const Eigen::Index np = lm.combined_eigenvalues.size();
  std::vector<Displacement> out;
  auto add_pose = [&](double a1, double b, double tx, double ty) {
    Displacement d;
    d.pose[0] = a1; d.pose[1] = b; d.pose[2] = tx; d.pose[3] = ty;
    d.dc = Eigen::VectorXd::Zero(np);
    out.push_back(d);
  };
  for (double t : pt.translation) for (double s : {-1.0, 1.0}) { add_pose(0, 0, s * t, 0); add_pose(0, 0, 0, s * t); }
  for (double sc : pt.scale) for (double s : {-1.0, 1.0}) add_pose(s * sc, 0, 0, 0);
  for (double r : pt.rotation) for (double s : {-1.0, 1.0}) add_pose(std::cos(s * r) - 1, std::sin(s * r), 0, 0);
  for (Eigen::Index j = 0; j < np; ++j) {
    const double sd = std::sqrt(std::max(0.0, lm.combined_eigenvalues(j)));
    for (double k : pt.params) for (double s : {-1.0, 1.0}) {
      Displacement d;
      d.dc = Eigen::VectorXd::Zero(np);
      d.dc(j) = s * k * sd;
      out.push_back(d);
    }
  }
  return out;
}

Displacement RandomDisplacement(const LevelModel& lm, const Perturbations& pt, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  auto maxof = [](const std::vector<double>& v) { double m = 0; for (double x : v) m = std::max(m, x); return m; };
  const double t = maxof(pt.translation), sc = maxof(pt.scale), r = maxof(pt.rotation), k = maxof(pt.params);
  Displacement d;
  double s = 1 + sc * u(rng), th = r * u(rng);
  d.pose[0] = s * std::cos(th) - 1;
  d.pose[1] = s * std::sin(th);
  d.pose[2] = t * u(rng);
  d.pose[3] = t * u(rng);
  const Eigen::Index np = lm.combined_eigenvalues.size();
  d.dc.resize(np);
  for (Eigen::Index j = 0; j < np; ++j) d.dc(j) = k * u(rng) * std::sqrt(std::max(0.0, lm.combined_eigenvalues(j)));
  return d;
}

// The texture residual with the sample's true parameters displaced by d:
// pose = true o D, c = c_true + dc (the fitter's update undoes exactly this).
void DisplacedResidual(LevelEvaluator& ev, const PredictorSample& s, int level, const Displacement& d,
                       double k, Eigen::VectorXd& c_buf) {
  const Similarity pose = s.image_from_model * PoseIncrement(d.pose, k);
  c_buf = s.params + k * d.dc;
  ev.Evaluate(s.pyramid->level(level), pose, c_buf);
}

// Principal-component regression keeps the components holding this
// fraction of the residual variance.
constexpr double kRegressionVariance = 0.999;
// Eigenvalues below this fraction of the largest are single-precision
// rounding noise of the Gram matrix (eps = 1.2e-7), not residual variance;
// inverting them would amplify that noise. On the IMM faces the 99.9 % cut
// falls at 1e-5 to 6e-5 of the largest, so this floor only guards
// near-degenerate training sets.
constexpr double kMinRelativeEigenvalue = 1e-6;

// Eq. (10) of the paper, dp = R dg, with R from principal-component
// regression of the displacements dP (4+p x N) on the residuals dG (m x N):
// with dG = U S V^T truncated to the k components holding
// kRegressionVariance of the variance, R = dP V_k S_k^-1 U_k^T.
//
// The principal components come from the smaller Gram matrix; both share
// the non-zero spectrum S^2:
//   m >= N: dG^T dG = V S^2 V^T (N x N),  R = (dP V_k S_k^-2 V_k^T) dG^T
//   m <  N: dG dG^T = U S^2 U^T (m x m),  R = (dP dG^T) U_k S_k^-2 U_k^T
// The coarse levels have fewer pixels than experiments (466 and 1878 against
// 2880 for the IMM faces), so there the m x m problem is much smaller.
// The eigensolver dominates the build (O(n^3), single-threaded). It runs in
// float, about 3x faster than double. That costs no accuracy that was there
// before: dG is float, so the Gram matrix already carries float rounding.
// On the IMM faces R differs from the double solve by about 1e-3 relative
// and the same k components are kept.
Eigen::MatrixXf PrincipalComponentRegression(const Eigen::MatrixXf& dG, const Eigen::MatrixXf& dP) {
  const bool pixel_side = dG.rows() < dG.cols();
  const Eigen::Index n = std::min(dG.rows(), dG.cols());
  // Lower triangle only: half the product, and all the eigensolver reads.
  Eigen::MatrixXf gram = Eigen::MatrixXf::Zero(n, n);
  if (pixel_side) gram.selfadjointView<Eigen::Lower>().rankUpdate(dG);
  else gram.selfadjointView<Eigen::Lower>().rankUpdate(dG.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXf> es(gram);
  const Eigen::VectorXd s2 = es.eigenvalues().cast<double>();  // ascending
  const double total = s2.cwiseMax(0.0).sum();
  const double floor = kMinRelativeEigenvalue * std::max(0.0, s2(n - 1));
  Eigen::Index keep = 0;
  double cum = 0;
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    if (!(s2(j) > floor)) break;
    cum += s2(j);
    ++keep;
    if (cum >= kRegressionVariance * total) break;
  }
  if (keep == 0) throw Error("regression predictor: residuals have no variance");
  const Eigen::MatrixXf W = es.eigenvectors().rightCols(keep);  // V_k or U_k
  const Eigen::VectorXf inv_s2 = es.eigenvalues().tail(keep).cwiseInverse();
  if (pixel_side) return ((dP * dG.transpose()) * W) * inv_s2.asDiagonal() * W.transpose();
  return (((dP * W) * inv_s2.asDiagonal()) * W.transpose()) * dG.transpose();
}

}  // namespace

Perturbations DefaultPerturbations(int level) {
  Perturbations p;
  // Translations of 5-10 % of the object's width (about 2.5 RMS radii) and
  // more at coarse levels, whose capture range the initialisation relies on.
  const double f = 1.0 + level;
  p.translation = {0.12 * f, 0.25 * f};
  p.scale = {0.05, 0.1};
  p.rotation = {5 * kDeg, 10 * kDeg};
  p.params = {0.25, 0.5};
  p.random_per_sample = 8;
  return p;
}

Eigen::MatrixXf BuildRegressionPredictor(const ModelData& model, int level,
                                         const std::vector<PredictorSample>& samples,
                                         const Perturbations& pt, uint32_t seed, int threads) {
  const LevelModel& lm = model.levels.at(level);
  const Eigen::Index np = lm.combined_eigenvalues.size();
  const Eigen::Index m = lm.texture_mean.size();
  const std::vector<Displacement> individual = IndividualDisplacements(lm, pt);
  // Large training sets: each sample gets a different random subset of the
  // experiments, so the regression stays within kMaxExperiments columns.
  constexpr int kMaxExperiments = 3000;
  const int full = static_cast<int>(individual.size()) + pt.random_per_sample;
  const int per_sample = std::max(1, std::min(full, kMaxExperiments / std::max<int>(1, static_cast<int>(samples.size()))));
  const int n_rows = per_sample * static_cast<int>(samples.size());
  if (n_rows < 2) throw Error("regression predictor: no perturbation experiments");
  Eigen::MatrixXf G(m, n_rows);     // residuals dg, one column per experiment
  Eigen::MatrixXf P(4 + np, n_rows);  // displacements dp
  std::vector<LevelEvaluator> evs(static_cast<size_t>(ResolveThreads(threads)));
  for (auto& ev : evs) ev.Reset(model, level);
  ParallelFor(static_cast<int>(samples.size()), static_cast<int>(evs.size()), [&](int i, int w) {
    std::mt19937 rng(seed * 2654435761u + static_cast<uint32_t>(i) * 97u + static_cast<uint32_t>(level));
    Eigen::VectorXd c_buf(np);
    std::vector<int> order(static_cast<size_t>(full));
    for (int e = 0; e < full; ++e) order[static_cast<size_t>(e)] = e;
    if (per_sample < full) std::shuffle(order.begin(), order.end(), rng);
    for (int e = 0; e < per_sample; ++e) {
      const int which = order[static_cast<size_t>(e)];
      Displacement d = which < static_cast<int>(individual.size()) ? individual[static_cast<size_t>(which)]
                                                                   : RandomDisplacement(lm, pt, rng);
      DisplacedResidual(evs[static_cast<size_t>(w)], samples[static_cast<size_t>(i)], level, d, 1.0, c_buf);
      const int col = i * per_sample + e;
      G.col(col) = evs[static_cast<size_t>(w)].residual();
      P.col(col).head<4>() = Eigen::Map<const Eigen::Vector4d>(d.pose).cast<float>();
      P.col(col).tail(np) = d.dc.cast<float>();
    }
  });
  return PrincipalComponentRegression(G, P);
}

Eigen::MatrixXf BuildJacobianPredictor(const ModelData& model, int level,
                                       const std::vector<PredictorSample>& samples,
                                       const Perturbations& pt, int threads) {
  const LevelModel& lm = model.levels.at(level);
  const Eigen::Index np = lm.combined_eigenvalues.size();
  const Eigen::Index m = lm.texture_mean.size();
  const int nparams = static_cast<int>(4 + np);
  // Step sizes per parameter: the smaller listed displacements.
  auto first = [](const std::vector<double>& v, double dflt) { return v.empty() ? dflt : v.front(); };
  const double steps[2] = {0.5, 1.0};  // fractions of the displacement
  const int nthreads = ResolveThreads(threads);
  std::vector<Eigen::MatrixXd> partial(static_cast<size_t>(nthreads), Eigen::MatrixXd::Zero(m, nparams));
  std::vector<LevelEvaluator> evs(static_cast<size_t>(nthreads));
  for (auto& ev : evs) ev.Reset(model, level);
  ParallelFor(static_cast<int>(samples.size()), nthreads, [&](int i, int w) {
    LevelEvaluator& ev = evs[static_cast<size_t>(w)];
    Eigen::VectorXd c_buf(np);
    Eigen::VectorXf plus(m);
    for (int j = 0; j < nparams; ++j) {
      for (double f : steps) {
        Displacement d;
        d.dc = Eigen::VectorXd::Zero(np);
        double h;
        if (j == 0) h = d.pose[0] = f * first(pt.scale, 0.05);
        else if (j == 1) h = d.pose[1] = f * std::sin(first(pt.rotation, 0.1));
        else if (j < 4) h = d.pose[j] = f * first(pt.translation, 0.1);
        else h = d.dc(j - 4) = f * first(pt.params, 0.25) * std::sqrt(std::max(0.0, lm.combined_eigenvalues(j - 4)));
        if (!(h > 0)) continue;
        DisplacedResidual(ev, samples[static_cast<size_t>(i)], level, d, 1.0, c_buf);
        plus = ev.residual();
        DisplacedResidual(ev, samples[static_cast<size_t>(i)], level, d, -1.0, c_buf);
        partial[static_cast<size_t>(w)].col(j) += ((plus - ev.residual()) / static_cast<float>(2 * h)).cast<double>();
      }
    }
  });
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, nparams);
  for (const auto& p : partial) J += p;
  J /= static_cast<double>(samples.size() * 2);
  Eigen::MatrixXd JtJ = J.transpose() * J;
  JtJ.diagonal().array() += 1e-9 * JtJ.diagonal().maxCoeff();
  Eigen::MatrixXd R = JtJ.ldlt().solve(J.transpose());
  return R.cast<float>();
}

}  // namespace aam::internal
