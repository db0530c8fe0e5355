// The covariance interval (docs/algorithm.md §8c): what the navigator defers between two
// covariance propagations, and the propagation over the whole interval T = t - t_P:
//   F, G (§4) at the current state with omega_ib_b = S_dtheta / T, f_b = S_dvel / T,
//   Phi = I + F T + (F T)^2 / 2,  Q = G Qc G^T T + S_var_att I (attitude) + S_var_vel I (velocity),
//   P = Phi P Phi^T + (Phi Q Phi^T + Q) / 2.
// The magnetometer samples of the interval are summed in NED, S_mn += C_nb (m_b - bm_hat), and
// fused as one mean sample m_b = C_nb^T S_mn / n + bm_hat with noise white / sqrt(n).
#pragma once

#include <cmath>

#include "insfusion/error_model.hpp"
#include "insfusion/kalman.hpp"
#include "insfusion/measurements.hpp"

namespace insfusion {

struct DeferredSums {
  double t_P_s = 0.0;                 // the time P refers to
  Vec3 dtheta_b = Vec3::Zero();       // compensated increments since t_P (rad, m/s)
  Vec3 dvel_b = Vec3::Zero();
  double var_att = 0.0;               // increment variances since t_P (§8)
  double var_vel = 0.0;
  Vec3 mag_n_T = Vec3::Zero();        // C_nb (m_b - bm_hat) of the samples since the last mean
  Vec3 model_n_T = Vec3::Zero();
  int mag_count = 0;

  void add_step(const Vec3& dtheta_b_rad, const Vec3& dvel_b_m_s, double var_att_rad2, double var_vel_m2_s2) {
    dtheta_b += dtheta_b_rad;
    dvel_b += dvel_b_m_s;
    var_att += var_att_rad2;
    var_vel += var_vel_m2_s2;
  }

  void add_mag(const Quat& q_nb, const Vec3& mag_bias_T, const MagSample& s) {
    mag_n_T += q_nb * (s.field_b_T - mag_bias_T);
    model_n_T += s.model_n_T;
    ++mag_count;
  }

  /// The mean of the samples added since the last call, at time t_s, expressed in the body frame
  /// of q_nb with the hard iron mag_bias_T put back; the sums restart.
  MagSample take_mag_mean(double t_s, const Quat& q_nb, const Vec3& mag_bias_T) {
    MagSample mean;
    mean.t_s = t_s;
    mean.field_b_T = q_nb.conjugate() * (mag_n_T / mag_count) + mag_bias_T;
    mean.model_n_T = model_n_T / mag_count;
    mean.white_scale = 1.0 / std::sqrt(double(mag_count));
    mag_n_T.setZero();
    model_n_T.setZero();
    mag_count = 0;
    return mean;
  }
};

/// P over the interval from sums.t_P_s to t_s, then t_P = t_s and the increment sums restart
/// (nothing when the interval is no longer than tol). F and G are left holding its matrices.
template <class L>
void propagate_over_interval(typename L::Mat& P, typename L::Mat& F, typename L::NoiseInput& G,
                             const typename L::NoiseVec& qc, const NavState& nav, const ImuNoise& noise,
                             const MagErrorModel& mag_errors, DeferredSums& sums, double t_s, double tol) {
  const double T = t_s - sums.t_P_s;
  if (!(T > tol)) return;
  error_model_jacobians<L>(nav, sums.dvel_b / T, sums.dtheta_b / T, noise, mag_errors, F, G);
  typename L::Mat Q = block_process_noise<L>(G, qc, T);
  Q.diagonal().template segment<3>(L::kAtt).array() += sums.var_att;
  Q.diagonal().template segment<3>(L::kVel).array() += sums.var_vel;
  kalman_predict_trapezoidal<L::kSize, kBaseStates, L::kDynamicsTrail>(
      P, second_order_transition<L::kSize, kBaseStates, L::kDynamicsTrail>(F, T), Q);
  sums.t_P_s = t_s;
  sums.dtheta_b.setZero();
  sums.dvel_b.setZero();
  sums.var_att = sums.var_vel = 0.0;
}

}  // namespace insfusion
