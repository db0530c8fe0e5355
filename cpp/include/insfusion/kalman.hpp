// Kalman predict and Joseph-form update for an n-state filter (docs/algorithm.md §4, §6):
//   predict   P = Phi P Phi^T + Qd (dense, or through the phi-model's structure: error_model_times)
//   update    S = H P H^T + R, nis = z^T S^-1 z, then sequential scalar rows (R diagonal):
//             K = P h^T / (h P h^T + r)  (optionally times a 0/1 mask: some rows held at zero),
//             x += K (z_i - h x),  P = (I - K h) P (I - K h)^T + K r K^T  (exact for any K),
//             expanded with a = P h^T, s = h P h^T + r into the symmetric rank-2 update
//             P = P - K a^T - a K^T + s K K^T = P + K v^T + v K^T,  v = (s/2) K - a
#pragma once

#include <array>

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace insfusion {

template <int M, int N>
struct MeasurementBlock {
  Eigen::Matrix<double, M, 1> z;                 // innovation: computed minus measured
  Eigen::Matrix<double, M, N> H;
  Eigen::Matrix<double, M, 1> r;                 // diagonal of R
};

/// Statistics of a block before it is applied.
template <int M>
struct InnovationStats {
  Eigen::Matrix<double, M, 1> s_diag;  // diagonal of S
  double nis = 0.0;
};

template <int N>
void symmetrize(Eigen::Matrix<double, N, N>& P) {
  P = 0.5 * (P + P.transpose()).eval();
}

/// P = Phi P Phi^T + Qd, kept symmetric.
template <int N>
void kalman_predict(Eigen::Matrix<double, N, N>& P, const Eigen::Matrix<double, N, N>& Phi,
                    const Eigen::Matrix<double, N, N>& Qd) {
  Eigen::Matrix<double, N, N> PhiP;
  PhiP.noalias() = Phi * P;
  P.noalias() = PhiP * Phi.transpose();
  P += Qd;
  symmetrize(P);
}

/// F X for the phi-model F of any layout: its navigation rows (0-8) are dense, every row below
/// (biases, scale factors, magnetometer blocks: Gauss-Markov) is diagonal. Phi = I + F dt
/// (+ (F dt)^2 / 2) has the same structure, so Phi X is error_model_times(Phi, X) too.
/// Lead, Trail: the navigation rows are zero outside their first Lead and last Trail columns
/// (a layout's F: the 15 base states, and the scale blocks at the end; the magnetometer blocks
/// do not enter the dynamics); the defaults assume nothing.
/// The navigation rows are formed column by column from F's nonzero columns, padded to 10 rows
/// (five SSE2 pairs): for these shapes Eigen's general product spends more on packing its
/// operands than on the products (a prediction took a tenth longer with it, micro-benchmarked).
template <int N, int Lead = N, int Trail = 0>
Eigen::Matrix<double, N, N> error_model_times(const Eigen::Matrix<double, N, N>& F,
                                              const Eigen::Matrix<double, N, N>& X) {
  constexpr int kNav = 9, kPadded = 10;
  Eigen::Matrix<double, kPadded, Lead + Trail> F_nav;  // the navigation rows' nonzero columns
  F_nav.template topLeftCorner<kNav, Lead>() = F.template topLeftCorner<kNav, Lead>();
  if constexpr (Trail > 0) F_nav.template topRightCorner<kNav, Trail>() = F.template topRightCorner<kNav, Trail>();
  F_nav.row(kNav).setZero();
  Eigen::Matrix<double, N, N> FX;
  for (int c = 0; c < N; ++c) {
    Eigen::Matrix<double, kPadded, 1> col = F_nav.col(0) * X(0, c);
    for (int k = 1; k < Lead; ++k) col.noalias() += F_nav.col(k) * X(k, c);
    for (int k = 0; k < Trail; ++k) col.noalias() += F_nav.col(Lead + k) * X(N - Trail + k, c);
    FX.col(c).template head<kNav>() = col.template head<kNav>();
  }
  FX.template bottomRows<N - kNav>() = F.diagonal().template tail<N - kNav>().asDiagonal() * X.template bottomRows<N - kNav>();
  return FX;
}

/// First-order prediction with the trapezoidal Qd folded in, using the sparsity of F:
///   Phi = I + F dt,  Phi (P + Q/2) Phi^T + Q/2 = A + Q/2 + D + D^T,
///   A = P + Q/2,  D = dt F A + (dt^2 / 2) F A F^T  (F A F^T = F (F A)^T),
/// the same as kalman_predict(P, Phi, Qd) up to rounding; D + D^T is symmetric by construction,
/// Q only to rounding, so the lower triangle is mirrored. Lead, Trail: as in error_model_times.
template <int N, int Lead = N, int Trail = 0>
void kalman_predict_first_order(Eigen::Matrix<double, N, N>& P, const Eigen::Matrix<double, N, N>& F, double dt,
                                const Eigen::Matrix<double, N, N>& Q) {
  P.noalias() += 0.5 * Q;
  const Eigen::Matrix<double, N, N> FA = error_model_times<N, Lead, Trail>(F, P);
  Eigen::Matrix<double, N, N> D = dt * FA;
  D.noalias() += (0.5 * dt * dt) * error_model_times<N, Lead, Trail>(F, FA.transpose());
  P.noalias() += 0.5 * Q;
  P += D + D.transpose();
  P.template triangularView<Eigen::StrictlyUpper>() = P.transpose();
}

/// Phi = I + F dt + (F dt)^2 / 2 for the phi-model F of any layout, the square through
/// error_model_times (Lead, Trail: as there); the same as transition_matrix(F, dt, true) up to rounding.
template <int N, int Lead = N, int Trail = 0>
Eigen::Matrix<double, N, N> second_order_transition(const Eigen::Matrix<double, N, N>& F, double dt) {
  const Eigen::Matrix<double, N, N> Fdt = F * dt;
  Eigen::Matrix<double, N, N> Phi = error_model_times<N, Lead, Trail>(Fdt, Fdt);
  Phi *= 0.5;
  Phi += Fdt;
  Phi.diagonal().array() += 1.0;
  return Phi;
}

/// The prediction with the trapezoidal Qd = (Phi Q Phi^T + Q)/2 folded in, for a Phi with F's
/// structure (I + F dt, second_order_transition): Phi P Phi^T + Qd = Phi A Phi^T + Q/2 with
/// A = P + Q/2, one triple product instead of two, both products through error_model_times
/// (Lead, Trail: as there) as Phi A Phi^T = (Phi (Phi A)^T)^T, A symmetric.
template <int N, int Lead = N, int Trail = 0>
void kalman_predict_trapezoidal(Eigen::Matrix<double, N, N>& P, const Eigen::Matrix<double, N, N>& Phi,
                                const Eigen::Matrix<double, N, N>& Q) {
  P.noalias() += 0.5 * Q;
  const Eigen::Matrix<double, N, N> PhiA_t = error_model_times<N, Lead, Trail>(Phi, P).transpose();
  P = error_model_times<N, Lead, Trail>(Phi, PhiA_t);
  P.noalias() += 0.5 * Q;
  symmetrize(P);
}

/// The columns where a block's H is not zero, in increasing order (a magnetometer block touches
/// 9 of 21, or 3 of 15; GNSS position 3 or 6).
template <int N>
struct ColumnSupport {
  std::array<int, N> cols;
  int n = 0;
};

template <int M, int N>
ColumnSupport<N> nonzero_columns(const Eigen::Matrix<double, M, N>& H) {
  ColumnSupport<N> sup;
  for (int j = 0; j < N; ++j)
    if (!(H.col(j).array() == 0.0).all()) sup.cols[sup.n++] = j;
  return sup;
}

/// Innovation covariance diagonal and normalized innovation squared of a block, through the
/// columns j where H is not zero:  P H^T = sum_j P_:j H_:j^T,  S = sum_j H_:j (P H^T)_j: + R.
template <int M, int N>
InnovationStats<M> innovation_stats(const Eigen::Matrix<double, N, N>& P, const MeasurementBlock<M, N>& m) {
  using MatM = Eigen::Matrix<double, M, M>;
  const ColumnSupport<N> sup = nonzero_columns(m.H);
  Eigen::Matrix<double, N, M> PHt = Eigen::Matrix<double, N, M>::Zero();
  for (int k = 0; k < sup.n; ++k) PHt.noalias() += P.col(sup.cols[k]) * m.H.col(sup.cols[k]).transpose();
  MatM S = MatM::Zero();
  for (int k = 0; k < sup.n; ++k) S.noalias() += m.H.col(sup.cols[k]) * PHt.row(sup.cols[k]);
  S.diagonal() += m.r;
  InnovationStats<M> st;
  st.s_diag = S.diagonal();
  st.nis = m.z.dot(S.ldlt().solve(m.z));
  return st;
}

/// Sequential scalar Joseph updates of x and P by the rows of the block; gain_mask (0 or 1 per
/// state, nullptr: all 1) holds the gain of some states at zero (§5, §5a). Each row is one
/// symmetric rank-2 update of P's lower triangle (the header's expansion of the Joseph form, exact
/// for any K, masked or not); the upper triangle is mirrored once after the last row. a = P h^T
/// is summed over h's nonzero entries from the lower triangle: column j below the diagonal, row
/// j left of it.
template <int M, int N>
void kalman_update(Eigen::Matrix<double, N, 1>& x, Eigen::Matrix<double, N, N>& P, const MeasurementBlock<M, N>& m,
                   const Eigen::Matrix<double, N, 1>* gain_mask = nullptr) {
  using Vec = Eigen::Matrix<double, N, 1>;
  const ColumnSupport<N> sup = nonzero_columns(m.H);
  for (int i = 0; i < M; ++i) {
    Vec a = Vec::Zero();
    double hx = 0.0;
    for (int k = 0; k < sup.n; ++k) {
      const int j = sup.cols[k];
      const double h_j = m.H(i, j);
      if (h_j == 0.0) continue;
      a.tail(N - j).noalias() += h_j * P.col(j).tail(N - j);
      a.head(j).noalias() += h_j * P.row(j).head(j).transpose();
      hx += h_j * x(j);
    }
    double s = m.r(i);
    for (int k = 0; k < sup.n; ++k) s += m.H(i, sup.cols[k]) * a(sup.cols[k]);
    Vec K = a / s;
    if (gain_mask) K.array() *= gain_mask->array();
    x += K * (m.z(i) - hx);
    P.template selfadjointView<Eigen::Lower>().rankUpdate(K, (0.5 * s) * K - a);
  }
  P.template triangularView<Eigen::StrictlyUpper>() = P.transpose();
}

}  // namespace insfusion
