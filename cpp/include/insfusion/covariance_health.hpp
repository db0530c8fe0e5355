// Numerical health of the covariance (docs/algorithm.md §8b). Every step keeps P symmetric
// (§4, §6); rounding can still leave it slightly indefinite after many updates. P is judged on
// its correlation matrix C = D^-1/2 P D^-1/2 (D = diag P), which is free of the states' units
// (metres beside rad/s): P is healthy when diag P >= 0 and the smallest eigenvalue of C is at
// least -kIndefiniteTolerance. A repair sets C's negative eigenvalues to zero,
//   C = V diag(max(lambda, 0)) V^T,  P = D^1/2 C D^1/2,
// and a negative variance to its magnitude with its correlations dropped.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "insfusion/layout.hpp"

namespace insfusion {

constexpr double kIndefiniteTolerance = 1e-9;

/// The repair of a P (at most kMaxStates square) that has no Cholesky factor: its negative
/// variances, then its correlation matrix's eigenvalues below -kIndefiniteTolerance; returns
/// whether it changed P. Rare, so it is compiled once for every size (covariance_health.cpp, on
/// matrices of bounded size: no allocation) rather than once per state layout.
bool repair_indefinite_covariance(Eigen::Ref<Eigen::MatrixXd> P);

/// Repairs P in place when it is not healthy; returns whether it did. P must be finite.
template <int N>
bool repair_covariance(Eigen::Matrix<double, N, N>& P) {
  static_assert(N <= kMaxStates, "repair_indefinite_covariance works on at most kMaxStates states");
  if (Eigen::LLT<Eigen::Matrix<double, N, N>>(P).info() == Eigen::Success) return false;  // the common case
  return repair_indefinite_covariance(P);
}

}  // namespace insfusion
