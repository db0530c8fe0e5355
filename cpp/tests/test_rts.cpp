// The smoother's backward step (rts.hpp, docs/algorithm.md §10) on a linear-Gaussian problem
// run as the closed-loop filter does (correction fed back, error reset), against the batch
// least-squares solution of the same problem in information form, built independently.
#include <doctest/doctest.h>

#include <vector>

#include <Eigen/Dense>

#include "insfusion/rts.hpp"

using namespace insfusion;

namespace {

constexpr int N = 12;  // 9 dense rows, then 3 Gauss-Markov-like rows (diagonal), as §4's Phi
constexpr int M = 2;
using Mat = Eigen::Matrix<double, N, N>;
using Vec = Eigen::Matrix<double, N, 1>;

struct Problem {
  Vec m0;
  Mat P0, Q;
  std::vector<Mat> Phi;                       // Phi[k]: k -> k+1
  Eigen::Matrix<double, M, N> H;
  Eigen::Matrix<double, M, M> R;
  std::vector<bool> measured;                 // a measurement at node k
  std::vector<Eigen::Matrix<double, M, 1>> z;
};

Problem make_problem(int steps) {
  std::srand(11);
  Problem p;
  const Mat A = Mat::Random();
  p.P0 = A * A.transpose() + 0.5 * Mat::Identity();
  p.m0 = Vec::Random();
  const Mat B = 0.1 * Mat::Random();
  p.Q = B * B.transpose() + 0.01 * Mat::Identity();
  p.H = Eigen::Matrix<double, M, N>::Random();
  p.R = Eigen::Vector2d(0.3, 0.7).asDiagonal();
  for (int k = 0; k < steps; ++k) {
    Mat Phi = Mat::Identity();
    Phi.topRows<9>() += 0.05 * Mat::Random().topRows<9>();
    Phi.bottomRightCorner<3, 3>().diagonal() = Eigen::Vector3d(0.99, 0.98, 0.97);
    p.Phi.push_back(Phi);
  }
  for (int k = 0; k <= steps; ++k) {
    p.measured.push_back(k % 3 == 1);
    p.z.push_back(Eigen::Matrix<double, M, 1>::Random());
  }
  return p;
}

}  // namespace

TEST_CASE("the closed-loop RTS backward pass equals batch least squares (information form)") {
  const int K = 30;
  const Problem p = make_problem(K);
  // Forward: the filter keeps the nominal m, resets the error after each feedback m += dx.
  struct Node {
    Vec m;
    Mat P_plus, P_minus_next;
    Vec dx_next = Vec::Zero();
  };
  std::vector<Node> nodes(K + 1);
  Vec m = p.m0;
  Mat P = p.P0;
  for (int k = 0; k <= K; ++k) {
    if (k > 0) {
      m = p.Phi[k - 1] * m;
      P = p.Phi[k - 1] * P * p.Phi[k - 1].transpose() + p.Q;
      nodes[k - 1].P_minus_next = P;
    }
    if (p.measured[k]) {
      const Eigen::Matrix<double, M, M> S = p.H * P * p.H.transpose() + p.R;
      const Eigen::Matrix<double, N, M> Kg = P * p.H.transpose() * S.inverse();
      const Vec dx = Kg * (p.z[k] - p.H * m);
      m += dx;
      const Mat IKH = Mat::Identity() - Kg * p.H;
      P = IKH * P * IKH.transpose() + Kg * p.R * Kg.transpose();
      if (k > 0) nodes[k - 1].dx_next = dx;
    }
    nodes[k].m = m;
    nodes[k].P_plus = P;
  }
  std::vector<SmoothedError<N>> smoothed(K + 1);
  smoothed[K] = {Vec::Zero(), nodes[K].P_plus};
  for (int k = K - 1; k >= 0; --k)
    smoothed[k] = rts_backward_step<N>(nodes[k].P_plus, p.Phi[k], nodes[k].P_minus_next, nodes[k].dx_next,
                                       smoothed[k + 1]);

  // Batch: minimise |x0 - m0|^2_P0^-1 + sum |x_{k+1} - Phi_k x_k|^2_Q^-1 + sum |z_k - H x_k|^2_R^-1.
  const int n = N * (K + 1);
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
  const Mat P0i = p.P0.inverse(), Qi = p.Q.inverse();
  const Eigen::Matrix<double, M, M> Ri = p.R.inverse();
  info.block<N, N>(0, 0) += P0i;
  b.segment<N>(0) += P0i * p.m0;
  for (int k = 0; k < K; ++k) {
    // residual x_{k+1} - Phi x_k = [-Phi I] [x_k; x_{k+1}]
    Eigen::Matrix<double, N, 2 * N> J;
    J << -p.Phi[k], Mat::Identity();
    info.block<2 * N, 2 * N>(N * k, N * k) += J.transpose() * Qi * J;
  }
  for (int k = 0; k <= K; ++k)
    if (p.measured[k]) {
      info.block<N, N>(N * k, N * k) += p.H.transpose() * Ri * p.H;
      b.segment<N>(N * k) += p.H.transpose() * Ri * p.z[k];
    }
  const Eigen::LLT<Eigen::MatrixXd> llt(info);
  const Eigen::VectorXd x_ls = llt.solve(b);
  const Eigen::MatrixXd cov_ls = llt.solve(Eigen::MatrixXd::Identity(n, n));

  double worst_x = 0.0, worst_P = 0.0;
  for (int k = 0; k <= K; ++k) {
    const Vec xs = nodes[k].m + smoothed[k].dx;  // the node's state corrected by the smoothed error
    const Vec xl = x_ls.segment<N>(N * k);
    worst_x = std::max(worst_x, (xs - xl).norm() / xl.norm());
    const Mat Pl = cov_ls.block<N, N>(N * k, N * k);
    worst_P = std::max(worst_P, (smoothed[k].P - Pl).norm() / Pl.norm());
  }
  CHECK(worst_x < 1e-9);
  CHECK(worst_P < 1e-9);
  // and the smoother did something: the filter's own estimate at node 0 differs from it
  CHECK((nodes[0].m - x_ls.segment<N>(0)).norm() > 1e-3);
}
