// Tests of the constant-velocity Kalman filter (libaam/src/kalman.h).
#include "kalman.h"

#include <cmath>
#include <iostream>
#include <random>

#include <gtest/gtest.h>

#include "alloc_counter.h"

using aam::test::g_allocations;
using aam::test::g_counting;

namespace aam {
namespace {

// After this many frames of noise-free constant-velocity input the
// prediction is exact to kKalmanTol (relative to the per-frame velocity).
constexpr int kKalmanSettleFrames = 20;
constexpr double kKalmanTol = 1e-6;
// The covariance recursion reaches its fixed point to rounding after a few
// hundred frames; the gains then match the closed form to this.
constexpr double kSteadyGainTol = 1e-9;

TEST(ConstantVelocityKalman, PredictsConstantVelocityInputExactly) {
  const Eigen::Vector3d x0(10, -5, 0.5), v(2.5, 0.75, -0.01);
  const Eigen::Vector3d q(0.5, 0.1, 0.005), r(0.1, 0.1, 0.001);
  internal::ConstantVelocityKalman kf;
  EXPECT_FALSE(kf.initialised());
  kf.Reset(x0, q, r);
  EXPECT_TRUE(kf.initialised());
  double last_error = 0;
  for (int k = 1; k <= 60; ++k) {
    const Eigen::VectorXd predicted = kf.Predict();
    const Eigen::Vector3d truth = x0 + k * v;
    const Eigen::Vector3d rel = (predicted - truth).cwiseQuotient(v.cwiseAbs());
    if (k >= kKalmanSettleFrames) {
      EXPECT_LT(rel.cwiseAbs().maxCoeff(), kKalmanTol) << "frame " << k;
    }
    if (k == kKalmanSettleFrames) last_error = rel.cwiseAbs().maxCoeff();
    kf.Update(truth);
  }
  std::cout << "Kalman: relative prediction error after " << kKalmanSettleFrames << " frames " << last_error
            << "\n";
  EXPECT_LT((kf.velocity() - v).cwiseQuotient(v.cwiseAbs()).cwiseAbs().maxCoeff(), kKalmanTol);
  // The first prediction after a reset has no velocity yet.
  kf.Reset(x0, q, r);
  EXPECT_EQ(kf.Predict(), Eigen::VectorXd(x0));
  // A constant input is a zero velocity: predicted exactly at once.
  internal::ConstantVelocityKalman still;
  still.Reset(x0, q, r);
  for (int k = 0; k < 5; ++k) {
    EXPECT_LT((still.Predict() - x0).cwiseAbs().maxCoeff(), 1e-12);
    still.Update(x0);
  }
}

TEST(ConstantVelocityKalman, SmoothsNoisyMeasurements) {
  // With measurement noise the filtered value is closer to the truth than
  // the measurements themselves.
  const Eigen::VectorXd x0 = Eigen::VectorXd::Constant(1, 0.0), v = Eigen::VectorXd::Constant(1, 1.0);
  const Eigen::VectorXd q = Eigen::VectorXd::Constant(1, 0.01), r = Eigen::VectorXd::Constant(1, 1.0);
  internal::ConstantVelocityKalman kf;
  kf.Reset(x0, q, r);
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0, 1.0);
  double sq_meas = 0, sq_filt = 0;
  int n = 0;
  for (int k = 1; k <= 400; ++k) {
    kf.Predict();
    const double truth = k * v(0), z = truth + noise(rng);
    kf.Update(Eigen::VectorXd::Constant(1, z));
    if (k > 50) {
      sq_meas += (z - truth) * (z - truth);
      sq_filt += (kf.value()(0) - truth) * (kf.value()(0) - truth);
      ++n;
    }
  }
  std::cout << "Kalman on noisy input: RMS measurement error " << std::sqrt(sq_meas / n)
            << ", RMS filtered error " << std::sqrt(sq_filt / n) << "\n";
  EXPECT_LT(sq_filt, 0.5 * sq_meas);
}

// The steady state of this model (white acceleration of sd q, measurement
// sd r, one frame per step) is the alpha-beta filter of Kalata's tracking
// index lambda = q / r (Bar-Shalom, Li & Kirubarajan, eq. 6.5.3-19/20):
//   alpha = -(l^2 + 8 l - (l + 4) sqrt(l^2 + 8 l)) / 8,
//   beta  =  (l^2 + 4 l - l sqrt(l^2 + 8 l)) / 4.
// An innovation d moves the value by alpha d and the velocity by beta d.
TEST(ConstantVelocityKalman, SteadyStateGainsAreTheAlphaBetaFilterOfTheTrackingIndex) {
  for (const double lambda : {0.01, 0.3, 1.0, 7.5}) {
    SCOPED_TRACE("lambda " + std::to_string(lambda));
    const double r = 2.0, q = lambda * r;
    const double root = std::sqrt(lambda * lambda + 8 * lambda);
    const double alpha = -(lambda * lambda + 8 * lambda - (lambda + 4) * root) / 8;
    const double beta = (lambda * lambda + 4 * lambda - lambda * root) / 4;
    internal::ConstantVelocityKalman kf;
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(1);
    kf.Reset(zero, Eigen::VectorXd::Constant(1, q), Eigen::VectorXd::Constant(1, r));
    for (int k = 0; k < 2000; ++k) {
      kf.Predict();
      kf.Update(zero);
    }
    // The state is exactly zero; one innovation of 1 reveals the gains.
    const double predicted = kf.Predict()(0), velocity = kf.velocity()(0);
    kf.Update(Eigen::VectorXd::Constant(1, predicted + 1.0));
    EXPECT_NEAR(kf.value()(0) - predicted, alpha, kSteadyGainTol);
    EXPECT_NEAR(kf.velocity()(0) - velocity, beta, kSteadyGainTol);
  }
}

TEST(ConstantVelocityKalman, DimensionsAreIndependentFilters) {
  // One 2-d filter gives bit for bit what two 1-d filters with the same
  // noise give on the same inputs.
  const Eigen::Vector2d x0(3, -40), q(0.2, 3.0), r(1.5, 0.05);
  internal::ConstantVelocityKalman both, first, second;
  both.Reset(x0, q, r);
  first.Reset(x0.head<1>(), q.head<1>(), r.head<1>());
  second.Reset(x0.tail<1>(), q.tail<1>(), r.tail<1>());
  std::mt19937 rng(11);
  std::normal_distribution<double> z(0, 10);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector2d p = both.Predict();
    EXPECT_EQ(p(0), first.Predict()(0)) << "frame " << k;
    EXPECT_EQ(p(1), second.Predict()(0)) << "frame " << k;
    const Eigen::Vector2d m(z(rng), z(rng));
    both.Update(m);
    first.Update(m.head<1>());
    second.Update(m.tail<1>());
    EXPECT_EQ(both.velocity()(0), first.velocity()(0));
    EXPECT_EQ(both.velocity()(1), second.velocity()(0));
  }
}

TEST(ConstantVelocityKalman, ResetForgetsTheHistory) {
  // A filter reset after a long, fast run behaves exactly like a new one:
  // value, velocity and covariance are all restored.
  const Eigen::Vector2d x0(1, 2), q(0.3, 0.3), r(0.5, 0.5);
  internal::ConstantVelocityKalman used, fresh;
  used.Reset(Eigen::Vector2d(-100, 100), q, r);
  for (int k = 1; k <= 30; ++k) {
    used.Predict();
    used.Update(Eigen::Vector2d(-100 + 7.0 * k, 100 - 3.0 * k));
  }
  ASSERT_GT(used.velocity().cwiseAbs().minCoeff(), 1.0) << "the run must leave a velocity behind";
  used.Reset(x0, q, r);
  fresh.Reset(x0, q, r);
  EXPECT_EQ(used.value(), fresh.value());
  EXPECT_EQ(used.velocity(), Eigen::VectorXd(Eigen::Vector2d::Zero()));
  for (int k = 1; k <= 10; ++k) {
    const Eigen::Vector2d m(1 + 0.5 * k, 2 - 0.25 * k);
    EXPECT_EQ(used.Predict(), fresh.Predict()) << "frame " << k;
    used.Update(m);
    fresh.Update(m);
    EXPECT_EQ(used.value(), fresh.value()) << "frame " << k;
    EXPECT_EQ(used.velocity(), fresh.velocity()) << "frame " << k;
  }
}

TEST(ConstantVelocityKalman, PredictAndUpdateDoNotAllocate) {
  if (!aam::test::AllocationCountingWorks())
    GTEST_SKIP() << "allocation counting is unavailable under the sanitizers";
  const Eigen::VectorXd x0 = Eigen::VectorXd::Constant(8, 1.0);
  internal::ConstantVelocityKalman kf;
  kf.Reset(x0, Eigen::VectorXd::Constant(8, 0.1), Eigen::VectorXd::Constant(8, 0.1));
  g_allocations = 0;
  g_counting = true;
  for (int k = 0; k < 10; ++k) {
    kf.Predict();
    kf.Update(x0);
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}

}  // namespace
}  // namespace aam
