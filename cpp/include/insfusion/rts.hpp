// One backward step of the Rauch-Tung-Striebel smoother for the closed-loop error-state filter
// (docs/algorithm.md §10). The filter reset its error to zero at node j, so the error it predicts
// at j+1 is zero and the step uses only the error between the stored filter states:
//   e      = dx_{j+1} + dxs_{j+1}            (filter correction at j+1, then the smoothed one)
//   A      = P+_j Phi_j^T (P-_{j+1})^-1
//   dxs_j  = A e
//   Ps_j   = P+_j + A (Ps_{j+1} - P-_{j+1}) A^T
// Phi's rows below the navigation block are diagonal (Gauss-Markov states, first or second
// order), which the product Phi P+ uses.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "insfusion/kalman.hpp"

namespace insfusion {

template <int N>
struct SmoothedError {
  Eigen::Matrix<double, N, 1> dx;  // dxs: the correction to apply to the node's state (§7)
  Eigen::Matrix<double, N, N> P;   // Ps: its covariance
};

/// The smoothed error at node j from node j's P+, the transition Phi_j and prediction P-_{j+1}
/// into node j+1, the filter's correction dx_{j+1} there, and the smoothed error at j+1.
template <int N>
SmoothedError<N> rts_backward_step(const Eigen::Matrix<double, N, N>& P_plus, const Eigen::Matrix<double, N, N>& Phi,
                                   const Eigen::Matrix<double, N, N>& P_minus_next,
                                   const Eigen::Matrix<double, N, 1>& dx_next, const SmoothedError<N>& next) {
  using Mat = Eigen::Matrix<double, N, N>;
  // A^T = (P-)^-1 Phi P+, since P- is symmetric; Cholesky, or LDLT where P- is only semidefinite.
  const Mat PhiP = error_model_times(Phi, P_plus);
  const Eigen::LLT<Mat> llt(P_minus_next);
  const Mat At = llt.info() == Eigen::Success ? Mat(llt.solve(PhiP)) : Mat(P_minus_next.ldlt().solve(PhiP));
  SmoothedError<N> out;
  out.dx.noalias() = At.transpose() * (dx_next + next.dx);
  const Mat D = next.P - P_minus_next;
  Mat DA;
  DA.noalias() = D * At;
  out.P = P_plus;
  out.P.noalias() += At.transpose() * DA;
  out.P = 0.5 * (out.P + out.P.transpose()).eval();
  return out;
}

}  // namespace insfusion
