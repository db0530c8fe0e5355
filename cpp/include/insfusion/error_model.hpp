// The phi-angle error model in NED (docs/algorithm.md §4; Shin 2005 ch. 3) for a state layout:
//   dr'  = -w_en x dr - v x dtheta + dv
//   dv'  = C_nb df + f_n x phi - (2 w_ie + w_en) x dv + v x (2 dw_ie + dw_en) + dg
//   phi' = -w_in x phi + dw_in - C_nb dw_ib
//   df = x_ba + diag(f_b) x_sa,  dw_ib = x_bg + diag(w_ib_b) x_sg  (scale terms with the scale blocks)
//   x'   = -x / T + w for every bias, scale and magnetometer block,  q = 2 sigma^2 / T
// and its discretization Phi = I + F dt (+ (F dt)^2 / 2), Qd = (Phi Q Phi^T + Q) / 2, Q = G Qc G^T dt.
#pragma once

#include <Eigen/Core>

#include "insfusion/earth.hpp"
#include "insfusion/layout.hpp"
#include "insfusion/mechanization.hpp"

namespace insfusion {

/// Inertial sensor noise model of the filter, SI.
struct ImuNoise {
  double imu_rate_hz = 100.0;
  double gyro_white_rad_s = 0.0;    // 1-sigma per sample at imu_rate_hz
  double accel_white_m_s2 = 0.0;
  double gyro_markov_sigma_rad_s = 0.0;
  double gyro_markov_time_s = 3600.0;
  double accel_markov_sigma_m_s2 = 0.0;
  double accel_markov_time_s = 3600.0;
  double gyro_scale_sigma = 0.0;    // scale-factor blocks (§0.1): Gauss-Markov 1-sigma, dimensionless
  double accel_scale_sigma = 0.0;
  double scale_time_s = 3600.0;
};

/// Gauss-Markov models of the magnetometer blocks (§0.1, §4), SI (tesla).
struct MagErrorModel {
  double bias_sigma_T = 10e-6;
  double bias_time_s = 1e7;
  Vec3 field_sigma_T = Vec3(137e-9, 89e-9, 141e-9);  // N, E, D: also the heading block's declination term
  double field_time_s = 3e4;
};

/// Continuous-time F and G at the current state, with the step's compensated specific force
/// f_b and body rate omega_ib_b (§4).
template <class L>
void error_model_jacobians(const NavState& nav, const Vec3& f_b, const Vec3& omega_ib_b, const ImuNoise& noise,
                           const MagErrorModel& mag, typename L::Mat& F, typename L::NoiseInput& G) {
  const double lat = nav.lat_rad, h = nav.height_m;
  const EarthAt earth(lat);
  const double M = earth.M_m, N = earth.N_m;
  const double rm = M + h, rn = N + h;
  const double tan_lat = earth.tan_lat(), cos_lat = earth.cos_lat, sin_lat = earth.sin_lat;
  const Vec3& v = nav.vel_n;
  const Mat3 C_nb = nav.q_nb.toRotationMatrix();
  const Vec3 w_ie = earth.omega_ie_n();
  const Vec3 w_en = earth.omega_en_n(h, v);
  const Vec3 f_n = C_nb * f_b;
  const double gamma = earth.normal_gravity_m_s2(h);

  // Perturbations of the frame rates and of the position angles (radii held constant).
  Mat3 D_theta;  // dtheta = D_theta dr
  D_theta << 0.0, 1.0 / rn, 0.0,
             -1.0 / rm, 0.0, 0.0,
             0.0, -tan_lat / rn, 0.0;
  Mat3 D_ie = Mat3::Zero();  // d omega_ie = D_ie dr
  D_ie(0, 0) = -wgs84::kOmegaE * sin_lat / rm;
  D_ie(2, 0) = -wgs84::kOmegaE * cos_lat / rm;
  Mat3 D_en_r = Mat3::Zero();  // d omega_en = D_en_r dr + D_en_v dv
  D_en_r(0, 2) = v.y() / (rn * rn);
  D_en_r(1, 2) = -v.x() / (rm * rm);
  D_en_r(2, 0) = -v.y() / (rm * rn * cos_lat * cos_lat);
  D_en_r(2, 2) = -v.y() * tan_lat / (rn * rn);
  const Mat3& D_en_v = D_theta;

  F.setZero();
  // Position error.
  F.template block<3, 3>(L::kPos, L::kPos) = -skew(w_en) - skew(v) * D_theta;
  F.template block<3, 3>(L::kPos, L::kVel) = Mat3::Identity();
  // Velocity error.
  F.template block<3, 3>(L::kVel, L::kPos) = skew(v) * (2.0 * D_ie + D_en_r);
  F(L::kVel + 2, L::kPos + 2) += 2.0 * gamma / (std::sqrt(M * N) + h);
  F.template block<3, 3>(L::kVel, L::kVel) = skew(v) * D_en_v - skew(2.0 * w_ie + w_en);
  F.template block<3, 3>(L::kVel, L::kAtt) = skew(f_n);
  F.template block<3, 3>(L::kVel, L::kAccelBias) = C_nb;
  // Attitude error.
  F.template block<3, 3>(L::kAtt, L::kPos) = D_ie + D_en_r;
  F.template block<3, 3>(L::kAtt, L::kVel) = D_en_v;
  F.template block<3, 3>(L::kAtt, L::kAtt) = -skew(w_ie + w_en);
  F.template block<3, 3>(L::kAtt, L::kGyroBias) = -C_nb;
  // Gauss-Markov blocks.
  F.template block<3, 3>(L::kGyroBias, L::kGyroBias) = -Mat3::Identity() / noise.gyro_markov_time_s;
  F.template block<3, 3>(L::kAccelBias, L::kAccelBias) = -Mat3::Identity() / noise.accel_markov_time_s;
  if constexpr (L::kHasMagBias) {
    constexpr int b = at<L::kMagBias>();
    F.template block<3, 3>(b, b) = -Mat3::Identity() / mag.bias_time_s;
  }
  if constexpr (L::kHasFieldError) {
    constexpr int b = at<L::kFieldError>();
    F.template block<3, 3>(b, b) = -Mat3::Identity() / mag.field_time_s;
  }
  if constexpr (L::kHasScaleFactors) {
    constexpr int sg = at<L::kGyroScale>(), sa = at<L::kAccelScale>();
    F.template block<3, 3>(L::kVel, sa) = C_nb * f_b.asDiagonal();
    F.template block<3, 3>(L::kAtt, sg) = -C_nb * omega_ib_b.asDiagonal();
    F.template block<3, 3>(sg, sg) = -Mat3::Identity() / noise.scale_time_s;
    F.template block<3, 3>(sa, sa) = -Mat3::Identity() / noise.scale_time_s;
  }

  G.setZero();
  G.template block<3, 3>(L::kVel, L::kNoiseAccel) = C_nb;
  G.template block<3, 3>(L::kAtt, L::kNoiseGyro) = -C_nb;
  for (int b = L::kGyroBias; b < L::kSize; b += 3) G.template block<3, 3>(b, L::noise_of(b)).setIdentity();
}

/// Noise densities Qc: white sigma per sample -> sigma^2 / fs; Gauss-Markov -> 2 sigma^2 / T.
template <class L>
typename L::NoiseVec noise_densities(const ImuNoise& n, const MagErrorModel& mag) {
  const auto markov = [](double sigma, double time_s) { return 2.0 * sigma * sigma / time_s; };
  typename L::NoiseVec q;
  q.template segment<3>(L::kNoiseGyro).setConstant(n.gyro_white_rad_s * n.gyro_white_rad_s / n.imu_rate_hz);
  q.template segment<3>(L::kNoiseAccel).setConstant(n.accel_white_m_s2 * n.accel_white_m_s2 / n.imu_rate_hz);
  q.template segment<3>(L::noise_of(L::kGyroBias))
      .setConstant(markov(n.gyro_markov_sigma_rad_s, n.gyro_markov_time_s));
  q.template segment<3>(L::noise_of(L::kAccelBias))
      .setConstant(markov(n.accel_markov_sigma_m_s2, n.accel_markov_time_s));
  if constexpr (L::kHasMagBias)
    q.template segment<3>(L::noise_of(at<L::kMagBias>())).setConstant(markov(mag.bias_sigma_T, mag.bias_time_s));
  if constexpr (L::kHasFieldError)
    for (int i = 0; i < 3; ++i) q(L::noise_of(at<L::kFieldError>()) + i) = markov(mag.field_sigma_T(i), mag.field_time_s);
  if constexpr (L::kHasScaleFactors) {
    q.template segment<3>(L::noise_of(at<L::kGyroScale>())).setConstant(markov(n.gyro_scale_sigma, n.scale_time_s));
    q.template segment<3>(L::noise_of(at<L::kAccelScale>())).setConstant(markov(n.accel_scale_sigma, n.scale_time_s));
  }
  return q;
}

/// Phi = I + F dt (+ (F dt)^2 / 2 when second_order).
template <typename Mat>
Mat transition_matrix(const Mat& F, double dt, bool second_order) {
  const Mat Fdt = F * dt;
  Mat Phi = Mat::Identity(F.rows(), F.cols()) + Fdt;
  if (second_order) Phi.noalias() += 0.5 * Fdt * Fdt;
  return Phi;
}

/// Q = G Qc G^T dt, the process noise accumulated over the step before discretization.
template <typename MatG, typename VecQ>
Eigen::Matrix<double, MatG::RowsAtCompileTime, MatG::RowsAtCompileTime> process_noise(const MatG& G, const VecQ& qc,
                                                                                      double dt) {
  Eigen::Matrix<double, MatG::RowsAtCompileTime, MatG::RowsAtCompileTime> Q;
  Q.noalias() = G * (qc * dt).asDiagonal() * G.transpose();
  return Q;
}

/// The same Q for a layout's G (error_model_jacobians), using its structure: every noise input
/// drives one 3-state block (accelerometer white noise the velocity through C_nb, gyro white
/// noise the attitude through -C_nb, each Gauss-Markov block its own through I), so Q is block
/// diagonal, Q_bb = G_b diag(qc_b dt) G_b^T: the dense product without its zero terms.
template <class L>
typename L::Mat block_process_noise(const typename L::NoiseInput& G, const typename L::NoiseVec& qc, double dt) {
  typename L::Mat Q = L::Mat::Zero();
  const auto block = [&](int b, int noise) {
    const Mat3 G_b = G.template block<3, 3>(b, noise);
    Q.template block<3, 3>(b, b).noalias() = G_b * (qc.template segment<3>(noise) * dt).asDiagonal() * G_b.transpose();
  };
  block(L::kVel, L::kNoiseAccel);
  block(L::kAtt, L::kNoiseGyro);
  for (int b = L::kGyroBias; b < L::kSize; b += 3) block(b, L::noise_of(b));
  return Q;
}

/// Trapezoidal discrete process noise Qd = (Phi Q Phi^T + Q) / 2 with Q = G Qc G^T dt.
template <typename Mat, typename MatG, typename VecQ>
Mat discrete_process_noise(const Mat& Phi, const MatG& G, const VecQ& qc, double dt) {
  const Mat Q = process_noise(G, qc, dt);
  Mat Qd;
  Qd.noalias() = Phi * Q * Phi.transpose();
  return 0.5 * (Qd + Q);
}

}  // namespace insfusion
