// Kalman predict and Joseph-form update for an n-state filter (docs/algorithm.md §4, §6):
//   predict   P = Phi P Phi^T + Qd (dense, or through the phi-model's structure: kalman_predict_trapezoidal)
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

/// P's upper triangle from its lower.
template <int N>
void mirror_lower(Eigen::Matrix<double, N, N>& P) {
  P.template triangularView<Eigen::StrictlyUpper>() = P.transpose();
}

/// The phi-model's structure (F, and Phi = I + F dt (+ (F dt)^2 / 2), of any layout): its
/// navigation rows (0-8) are dense, every row below (biases, scale factors, magnetometer blocks:
/// Gauss-Markov) is diagonal. Lead, Trail: the navigation rows are zero outside their first Lead
/// and last Trail columns (a layout's F: the 15 base states, and the scale blocks at the end; the
/// magnetometer blocks do not enter the dynamics); the defaults assume nothing.
constexpr int kNav = 9;  // the phi-model's navigation rows: position, velocity, attitude errors

/// Whether Lead, Trail can describe the phi-model's structure for n = N: the navigation rows' own
/// columns among the first Lead, the two ranges of columns not overlapping.
template <int N, int Lead, int Trail>
constexpr bool is_phi_structure() {
  return Lead >= kNav && Trail >= 0 && Lead + Trail <= N;
}

/// f(j, k) for the columns k where the navigation rows may be nonzero, [0, Lead) then
/// [N - Trail, N), j counting them from 0. (The inner loops of times_column and times_transpose
/// spell the same ranges out: through this, with sums started from zero, a run took 2 % more
/// instructions, counted.)
template <int N, int Lead, int Trail, typename Fn>
void for_each_dynamics_column(Fn&& f) {
  static_assert(is_phi_structure<N, Lead, Trail>(), "Lead, Trail: not the phi-model's structure");
  for (int k = 0; k < Lead; ++k) f(k, k);
  for (int k = N - Trail; k < N; ++k) f(k - (N - Trail) + Lead, k);
}

/// M's navigation rows over their nonzero columns, padded to 10 rows (five SSE2 pairs), and the
/// navigation rows of M X column by column: for these shapes Eigen's general product spends more
/// on packing its operands than on the products (a prediction took a tenth longer with it,
/// micro-benchmarked).
template <int N, int Lead, int Trail>
struct NavigationRows {
  static constexpr int kPadded = 10;
  Eigen::Matrix<double, kPadded, Lead + Trail> cols;

  explicit NavigationRows(const Eigen::Matrix<double, N, N>& M) {
    cols.row(kNav).setZero();
    for_each_dynamics_column<N, Lead, Trail>(
        [&](int j, int k) { cols.col(j).template head<kNav>() = M.col(k).template head<kNav>(); });
  }

  /// The navigation rows of column c of M X.
  Eigen::Matrix<double, kNav, 1> times_column(const Eigen::Matrix<double, N, N>& X, int c) const {
    Eigen::Matrix<double, kPadded, 1> col = cols.col(0) * X(0, c);
    for (int k = 1; k < Lead; ++k) col.noalias() += cols.col(k) * X(k, c);
    for (int k = 0; k < Trail; ++k) col.noalias() += cols.col(Lead + k) * X(N - Trail + k, c);
    return col.template head<kNav>();
  }
};

/// M X for an M with the phi-model's structure.
template <int N, int Lead = N, int Trail = 0>
Eigen::Matrix<double, N, N> error_model_times(const Eigen::Matrix<double, N, N>& M,
                                              const Eigen::Matrix<double, N, N>& X) {
  const NavigationRows<N, Lead, Trail> nav(M);
  Eigen::Matrix<double, N, N> MX;
  for (int c = 0; c < N; ++c) MX.col(c).template head<kNav>() = nav.times_column(X, c);
  MX.template bottomRows<N - kNav>() = M.diagonal().template tail<N - kNav>().asDiagonal() * X.template bottomRows<N - kNav>();
  return MX;
}

/// X M^T for an M with the phi-model's structure, from whole columns of X: column i is
/// sum_k M(i,k) X.col(k) over navigation row i's nonzero columns, M(i,i) X.col(i) below them.
template <int N, int Lead = N, int Trail = 0>
Eigen::Matrix<double, N, N> times_transpose(const Eigen::Matrix<double, N, N>& X, const Eigen::Matrix<double, N, N>& M) {
  static_assert(is_phi_structure<N, Lead, Trail>(), "Lead, Trail: not the phi-model's structure");
  Eigen::Matrix<double, N, N> XMt;
  for (int i = 0; i < kNav; ++i) {
    Eigen::Matrix<double, N, 1> col = M(i, 0) * X.col(0);
    for (int k = 1; k < Lead; ++k) col.noalias() += M(i, k) * X.col(k);
    for (int k = N - Trail; k < N; ++k) col.noalias() += M(i, k) * X.col(k);
    XMt.col(i) = col;
  }
  for (int i = kNav; i < N; ++i) XMt.col(i) = M(i, i) * X.col(i);
  return XMt;
}

/// Phi = I + F dt + (F dt)^2 / 2 for the phi-model F of any layout (Lead, Trail: as above). The
/// square's navigation rows are nonzero in F's nonzero columns only, its rows below on the
/// diagonal only; the same as transition_matrix(F, dt, true) up to rounding.
template <int N, int Lead = N, int Trail = 0>
Eigen::Matrix<double, N, N> second_order_transition(const Eigen::Matrix<double, N, N>& F, double dt) {
  const Eigen::Matrix<double, N, N> Fdt = F * dt;
  const NavigationRows<N, Lead, Trail> nav(Fdt);
  Eigen::Matrix<double, N, N> Phi = Fdt;
  for_each_dynamics_column<N, Lead, Trail>(
      [&](int, int c) { Phi.col(c).template head<kNav>() += 0.5 * nav.times_column(Fdt, c); });
  Phi.diagonal().template tail<N - kNav>() += 0.5 * Fdt.diagonal().template tail<N - kNav>().cwiseAbs2();
  Phi.diagonal().array() += 1.0;
  return Phi;
}

/// The prediction with the trapezoidal Qd = (Phi Q Phi^T + Q)/2 folded in, for a symmetric P and
/// a Phi with the phi-model's structure (I + F dt, second_order_transition; Lead, Trail: as
/// above): Phi P Phi^T + Qd = Phi A Phi^T + Q/2 with A = P + Q/2, one triple product instead of
/// two: B = A Phi^T (times_transpose), then Phi B but for its top-right 9 x (N - 9) block (the
/// navigation rows of the first nine columns, and Phi's diagonal times B's rows below them). Phi A
/// Phi^T is symmetric as A is, so its lower triangle is mirrored over the block left out.
template <int N, int Lead = N, int Trail = 0>
void kalman_predict_trapezoidal(Eigen::Matrix<double, N, N>& P, const Eigen::Matrix<double, N, N>& Phi,
                                const Eigen::Matrix<double, N, N>& Q) {
  P.noalias() += 0.5 * Q;
  const Eigen::Matrix<double, N, N> B = times_transpose<N, Lead, Trail>(P, Phi);
  const NavigationRows<N, Lead, Trail> nav(Phi);
  for (int c = 0; c < kNav; ++c) P.col(c).template head<kNav>() = nav.times_column(B, c);
  P.template bottomRows<N - kNav>() = Phi.diagonal().template tail<N - kNav>().asDiagonal() * B.template bottomRows<N - kNav>();
  P.noalias() += 0.5 * Q;
  mirror_lower(P);
}

/// The first-order prediction, Phi = I + F dt, through kalman_predict_trapezoidal (Lead, Trail:
/// as above).
template <int N, int Lead = N, int Trail = 0>
void kalman_predict_first_order(Eigen::Matrix<double, N, N>& P, const Eigen::Matrix<double, N, N>& F, double dt,
                                const Eigen::Matrix<double, N, N>& Q) {
  Eigen::Matrix<double, N, N> Phi = F * dt;
  Phi.diagonal().array() += 1.0;
  kalman_predict_trapezoidal<N, Lead, Trail>(P, Phi, Q);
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
  for (int r = 0; r < M; ++r)
    for (int k = 0; k < sup.n; ++k) PHt.col(r).noalias() += m.H(r, sup.cols[k]) * P.col(sup.cols[k]);
  MatM S = MatM::Zero();
  for (int k = 0; k < sup.n; ++k) S.noalias() += m.H.col(sup.cols[k]) * PHt.row(sup.cols[k]);
  S.diagonal() += m.r;
  InnovationStats<M> st;
  st.s_diag = S.diagonal();
  st.nis = m.z.dot(S.ldlt().solve(m.z));
  return st;
}

/// Sequential scalar Joseph updates of x and a symmetric P by the rows of the block; gain_mask (0
/// or 1 per state, nullptr: all 1) holds the gain of some states at zero (§5, §5a). Each row is
/// one symmetric rank-2 update P += K v^T + v K^T (the header's expansion of the Joseph form,
/// exact for any K, masked or not), made column by column on the whole of P with fixed-size
/// columns: each entry gets the same two products as its mirror image, so P stays exactly
/// symmetric; the lower triangle is mirrored once after the last row all the same (a build with
/// fused multiply-adds may round the two images differently). a = P h^T is summed over h's
/// nonzero columns.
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
      a.noalias() += h_j * P.col(j);
      hx += h_j * x(j);
    }
    double s = m.r(i);
    for (int k = 0; k < sup.n; ++k) s += m.H(i, sup.cols[k]) * a(sup.cols[k]);
    Vec K = a / s;
    if (gain_mask) K.array() *= gain_mask->array();
    x += K * (m.z(i) - hx);
    const Vec v = (0.5 * s) * K - a;
    for (int c = 0; c < N; ++c) P.col(c) += K(c) * v + v(c) * K;
  }
  mirror_lower(P);
}

}  // namespace insfusion
