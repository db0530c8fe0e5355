// Measurement models for a state layout, innovation = computed minus measured (docs/algorithm.md §5):
//   GNSS position  z = r_ins + C_nb l_b - r_gnss              H = [I, 0, [(C_nb l_b) x], 0, ...]
//   GNSS velocity  z = v_ins + C_nb (w_nb_b x l_b) - v_gnss    H_v = I,
//                  H_phi = [(C_nb (w_nb_b x l_b)) x] - C_nb [l_b x] C_nb^T [w_in x],
//                  H_bg = -C_nb [l_b x],  H_sg = -C_nb [l_b x] diag(w_ib_b)
//   magnetometer   z = C_nb^T m_n_hat - m_used                 H_phi = -C_nb^T [m_n_hat x],
//                  (m_used = m_b - bm_hat, m_n_hat = model + en_hat)  H_mb = -I, H_fe = -C_nb^T
//   mag heading    z = azimuth(C_nb m_used) - azimuth(m_n_hat) H = J [m_n_hat x], J C_nb, J on phi, mb, fe
//                  with J = [-m_E, m_N, 0] / (m_N^2 + m_E^2), R = sigma^2 / (m_N^2 + m_E^2) (+ declination)
//   mag magnitude  z = |m_n_hat| - |m_used| (+ curvature)      H_mb = -m_used^T / |m_used|,
//                                                              H_fe = -m_n_hat^T / |m_n_hat|, R = sigma^2 (+ curvature)
#pragma once

#include <cmath>
#include <utility>

#include "insfusion/error_model.hpp"
#include "insfusion/kalman.hpp"

namespace insfusion {

/// A GNSS fix: antenna position, optional NED velocity (finite when present), 1-sigma.
struct GnssFix {
  double t_s = 0.0;
  double lat_rad = 0.0, lon_rad = 0.0, height_m = 0.0;
  Vec3 vel_n = Vec3::Constant(NAN);
  Vec3 std_ned_m = Vec3::Ones();
  Vec3 std_vel_m_s = Vec3::Ones();
  bool has_velocity() const { return vel_n.allFinite(); }
};

/// A magnetometer sample and the model field at its time and place.
struct MagSample {
  double t_s = 0.0;
  Vec3 field_b_T = Vec3::Zero();
  Vec3 model_n_T = Vec3::Zero();
  double white_scale = 1.0;   // its white noise in units of mag.white_T (a mean of n samples: 1/sqrt(n), §8c)
};

template <class L>
MeasurementBlock<3, L::kSize> gnss_position_block(const NavState& nav, const Vec3& lever_b, const GnssFix& fix) {
  const EarthAt earth(nav.lat_rad);
  const double rm = earth.M_m + nav.height_m, rn = earth.N_m + nav.height_m;
  const Vec3 lever_n = nav.q_nb * lever_b;
  MeasurementBlock<3, L::kSize> m;
  m.z = Vec3((nav.lat_rad - fix.lat_rad) * rm, (nav.lon_rad - fix.lon_rad) * rn * earth.cos_lat,
             -(nav.height_m - fix.height_m)) + lever_n;
  m.H.setZero();
  m.H.template block<3, 3>(0, L::kPos) = Mat3::Identity();
  m.H.template block<3, 3>(0, L::kAtt) = skew(lever_n);
  m.r = fix.std_ned_m.cwiseProduct(fix.std_ned_m);
  return m;
}

/// omega_ib_b: the compensated body rate of the last step.
template <class L>
MeasurementBlock<3, L::kSize> gnss_velocity_block(const NavState& nav, const Vec3& lever_b, const Vec3& omega_ib_b,
                                                  const GnssFix& fix) {
  const Mat3 C_nb = nav.q_nb.toRotationMatrix();
  const EarthAt earth(nav.lat_rad);
  const Vec3 w_in = earth.omega_ie_n() + earth.omega_en_n(nav.height_m, nav.vel_n);
  const Vec3 omega_nb_b = omega_ib_b - C_nb.transpose() * w_in;
  const Vec3 lever_vel_n = C_nb * omega_nb_b.cross(lever_b);
  const Mat3 C_lever = -C_nb * skew(lever_b);  // d(lever velocity) / d(body-rate error)
  MeasurementBlock<3, L::kSize> m;
  m.z = nav.vel_n + lever_vel_n - fix.vel_n;
  m.H.setZero();
  m.H.template block<3, 3>(0, L::kVel) = Mat3::Identity();
  m.H.template block<3, 3>(0, L::kAtt) = skew(lever_vel_n) - C_nb * skew(lever_b) * C_nb.transpose() * skew(w_in);
  m.H.template block<3, 3>(0, L::kGyroBias) = C_lever;
  if constexpr (L::kHasScaleFactors) m.H.template block<3, 3>(0, at<L::kGyroScale>()) = C_lever * omega_ib_b.asDiagonal();
  m.r = fix.std_vel_m_s.cwiseProduct(fix.std_vel_m_s);
  return m;
}

/// The 3-axis model on the compensated sample m_used and the filter's field m_n_hat (§5): z at
/// nav's attitude, H's attitude-dependent columns at q_jacobian_nb (§5b; nav.q_nb for the plain EKF).
template <class L>
MeasurementBlock<3, L::kSize> magnetometer_block(const NavState& nav, const Vec3& m_used_b, const Vec3& m_n_hat,
                                                 double mag_white_T, const Quat& q_jacobian_nb) {
  const Mat3 C_bn_J = q_jacobian_nb.toRotationMatrix().transpose();
  MeasurementBlock<3, L::kSize> m;
  m.z = nav.q_nb.toRotationMatrix().transpose() * m_n_hat - m_used_b;
  m.H.setZero();
  m.H.template block<3, 3>(0, L::kAtt) = -C_bn_J * skew(m_n_hat);
  if constexpr (L::kHasMagBias) m.H.template block<3, 3>(0, at<L::kMagBias>()) = -Mat3::Identity();
  if constexpr (L::kHasFieldError) m.H.template block<3, 3>(0, at<L::kFieldError>()) = -C_bn_J;
  m.r.setConstant(mag_white_T * mag_white_T);
  return m;
}

/// Heading only (§5): one row, the yaw of the tilt-compensated field against the declination, z at
/// nav's attitude, the hard iron's column at q_jacobian_nb (§5b). Its gain must be held at zero on
/// the tilt (heading_gain_mask()).
template <class L>
MeasurementBlock<1, L::kSize> magnetometer_heading_block(const NavState& nav, const Vec3& m_used_b,
                                                         const Vec3& m_n_hat, double mag_white_T,
                                                         const Vec3& field_sigma_T, const Quat& q_jacobian_nb) {
  const Mat3 C_nb = nav.q_nb.toRotationMatrix();
  const double mh2 = m_n_hat.x() * m_n_hat.x() + m_n_hat.y() * m_n_hat.y();
  const Eigen::RowVector3d J(-m_n_hat.y() / mh2, m_n_hat.x() / mh2, 0.0);  // gradient of the azimuth
  MeasurementBlock<1, L::kSize> m;
  m.z(0) = wrap_pi(azimuth_rad(C_nb * m_used_b) - azimuth_rad(m_n_hat));
  m.H.setZero();
  m.H.template block<1, 3>(0, L::kAtt) = J * skew(m_n_hat);
  if constexpr (L::kHasMagBias) m.H.template block<1, 3>(0, at<L::kMagBias>()) = J * q_jacobian_nb.toRotationMatrix();
  m.r(0) = mag_white_T * mag_white_T / mh2;
  if constexpr (L::kHasFieldError)
    m.H.template block<1, 3>(0, at<L::kFieldError>()) = J;
  else
    m.r(0) += J.cwiseProduct(field_sigma_T.transpose()).squaredNorm();  // the model's declination variance
  return m;
}

/// The field strength alone (§5): free of the attitude, so it teaches the magnetometer blocks without
/// tying them to the heading (an unknown hard iron and the heading cannot be told apart by a 3-axis
/// sample, and the linearized model mistakes that for information). The norms' curvature enters
/// as Gaussian second-order terms: z += tr(A P)/2 per norm, R += tr(A P A P)/2,
/// A = (I - u u^T) / |m| with P the block's covariance.
template <class L>
MeasurementBlock<1, L::kSize> magnetometer_magnitude_block(const Vec3& m_used_b, const Vec3& m_n_hat, double mag_white_T,
                                                           const typename L::Mat& P) {
  MeasurementBlock<1, L::kSize> m;
  m.z(0) = m_n_hat.norm() - m_used_b.norm();
  m.H.setZero();
  m.r(0) = mag_white_T * mag_white_T;
  // the curvature of |v| about v, on a block's covariance Pb: (tr(A Pb), tr(A Pb A Pb)) / 2
  const auto second_order = [](const Vec3& v, const Mat3& Pb) {
    const Vec3 u = v.normalized();
    const Mat3 APb = (Mat3::Identity() - u * u.transpose()) * Pb / v.norm();
    return std::pair<double, double>(0.5 * APb.trace(), 0.5 * (APb * APb).trace());
  };
  if constexpr (L::kHasMagBias) {
    constexpr int b = at<L::kMagBias>();
    m.H.template block<1, 3>(0, b) = -m_used_b.normalized().transpose();
    const auto [mean, var] = second_order(m_used_b, P.template block<3, 3>(b, b));
    m.z(0) -= mean;
    m.r(0) += var;
  }
  if constexpr (L::kHasFieldError) {
    constexpr int f = at<L::kFieldError>();
    m.H.template block<1, 3>(0, f) = -m_n_hat.normalized().transpose();
    const auto [mean, var] = second_order(m_n_hat, P.template block<3, 3>(f, f));
    m.z(0) += mean;
    m.r(0) += var;
  }
  return m;
}

/// The heading update leaves the north and east tilt (roll and pitch) alone (§5, §6).
template <class L>
typename L::Vec heading_gain_mask() {
  typename L::Vec mask = L::Vec::Ones();
  mask.template segment<2>(L::kAtt).setZero();
  return mask;
}

}  // namespace insfusion
