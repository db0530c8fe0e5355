// Numerical health of the covariance (docs/algorithm.md §8b). Every step keeps P symmetric
// (§4, §6); rounding can still leave it slightly indefinite after many updates. P is judged on
// its correlation matrix C = D^-1/2 P D^-1/2 (D = diag P), which is free of the states' units
// (metres beside rad/s): P is healthy when diag P >= 0 and the smallest eigenvalue of C is at
// least -kIndefiniteTolerance. A repair sets C's negative eigenvalues to zero,
//   C = V diag(max(lambda, 0)) V^T,  P = D^1/2 C D^1/2,
// and a negative variance to its magnitude with its correlations dropped.
#pragma once

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace insfusion {

constexpr double kIndefiniteTolerance = 1e-9;

/// Repairs P in place when it is not healthy; returns whether it did. P must be finite.
template <int N>
bool repair_covariance(Eigen::Matrix<double, N, N>& P) {
  using Mat = Eigen::Matrix<double, N, N>;
  using Vec = Eigen::Matrix<double, N, 1>;
  if (Eigen::LLT<Mat>(P).info() == Eigen::Success) return false;  // positive definite: the common case
  bool repaired = false;
  for (int i = 0; i < N; ++i) {
    if (P(i, i) < 0.0) {
      const double v = -P(i, i);
      P.row(i).setZero();
      P.col(i).setZero();
      P(i, i) = v;
      repaired = true;
    }
  }
  Vec d = P.diagonal().cwiseSqrt();
  const Vec inv_d = (d.array() > 0.0).select(d.cwiseInverse(), Vec::Zero());
  const Mat C = inv_d.asDiagonal() * P * inv_d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Mat> eig(C);
  if (eig.eigenvalues().minCoeff() >= -kIndefiniteTolerance) return repaired;
  const Mat C_fixed = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).asDiagonal() * eig.eigenvectors().transpose();
  P = d.asDiagonal() * C_fixed * d.asDiagonal();
  P = 0.5 * (P + P.transpose()).eval();
  return true;
}

}  // namespace insfusion
