// The covariance repair of docs/algorithm.md §8b (see covariance_health.hpp).
#include "insfusion/covariance_health.hpp"

#include <stdexcept>

#include <Eigen/Eigenvalues>

namespace insfusion {

namespace {
// Dynamic sizes up to kMaxStates, stored in place: one instantiation for every layout, no allocation
using BoundedMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxStates, kMaxStates>;
using BoundedVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxStates, 1>;
}  // namespace

bool repair_indefinite_covariance(Eigen::Ref<Eigen::MatrixXd> P) {
  const Eigen::Index n = P.rows();
  if (n != P.cols() || n > kMaxStates)
    throw std::invalid_argument("repair_indefinite_covariance: a square matrix of at most kMaxStates rows expected");
  bool repaired = false;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (P(i, i) < 0.0) {
      const double v = -P(i, i);
      P.row(i).setZero();
      P.col(i).setZero();
      P(i, i) = v;
      repaired = true;
    }
  }
  const BoundedVec d = P.diagonal().cwiseSqrt();
  const BoundedVec inv_d = (d.array() > 0.0).select(d.cwiseInverse(), BoundedVec::Zero(n));
  const BoundedMat C = inv_d.asDiagonal() * P * inv_d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<BoundedMat> eig(C);
  if (eig.eigenvalues().minCoeff() >= -kIndefiniteTolerance) return repaired;
  const BoundedMat C_fixed =
      eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).asDiagonal() * eig.eigenvectors().transpose();
  P = d.asDiagonal() * C_fixed * d.asDiagonal();
  P = 0.5 * (P + P.transpose()).eval();
  return true;
}

}  // namespace insfusion
