// Magnetometer fusion (docs/algorithm.md §5a): the checks on a sample and the choice of its block.
//   magnitude  | |m_used| - |m_n_hat| | <= fraction |m_n_hat| + 3 sqrt(a P a^T),
//              a = [m_used / |m_used| on x_mb, m_n_hat / |m_n_hat| on x_fe]
//   dip        | dip(C_nb m_used) - dip(m_n_hat) | <= dip gate
//   auto       a_nis += alpha (min(nis / 3, gate / 3) - a_nis), alpha = min(1, dt / window);
//              vector -> heading when a_nis > 3, heading -> vector when a_nis < 1.5
//   learning   until the hard iron is known: the linear sphere fit y = m_b.m_b - F^2 = [2 m_b, -1] . [b, c]
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include "insfusion/error_model.hpp"
#include "insfusion/mag_anchor.hpp"
#include "insfusion/rotation.hpp"

namespace insfusion {

enum class MagFusion : int { kVector = 0, kHeading = 1, kAuto = 2 };

struct MagnetometerParams {
  bool use = true;
  double white_T = 0.4e-6;
  double gate_fraction = 0.10;       // the report's magnitude gate
  double dip_gate_rad = 0.0;         // 0 = off
  double nis_gate = 0.0;             // chi-square, 3 dof (vector block); 0 = off
  double heading_nis_gate = 0.0;     // chi-square, 1 dof (heading block); 0 = off
  MagFusion fusion = MagFusion::kVector;
  double auto_window_s = 10.0;
  double learned_fraction = 0.1;     // horizontal hard-iron 1-sigma / horizontal field below which the attitude learns
  bool heading_holds_tilt = true;    // heading mode's gain held off roll and pitch (§5a); the smoother's pass releases it (§10)
  MagAnchorParams anchor;            // the attitude of H's attitude columns (§5b)
  MagErrorModel errors;
};

/// The magnetometer's memory: the auto mode's running mean of the vector NIS per degree of freedom,
/// and the hard-iron sphere fit of a learning phase (§5a step 0).
struct MagFusionState {
  bool heading = false;
  double a_nis = 1.0;
  double t_prev_s = 0.0;
  bool learning = false;
  double fit_unit_T = 1.0;                              // F0: the fit's unit
  Vec3 bin_direction = Vec3::Zero();                    // the open bin's first direction (zero: none)
  Vec3 bin_sum_T = Vec3::Zero();                        // its sums of m_b and of F, and its count
  double bin_field_sum_T = 0.0;
  int bin_count = 0;
  Eigen::Matrix4d info = Eigen::Matrix4d::Zero();       // L of theta = [b / F0, c / F0^2]
  Eigen::Vector4d info_vec = Eigen::Vector4d::Zero();   // eta
};

constexpr double kMagAutoEnterHeading = 3.0, kMagAutoLeaveHeading = 1.5;
constexpr double kHardIronFitMinSpacingRad = 2.0 * M_PI / 180.0;  // a bin holds one direction to within this,
constexpr double kHardIronFitSpacingNoise = 8.0;                   // or 8 sigma / |m| when that is more

/// Step 0 of §5a: the linear sphere fit |m_b - b|^2 = F^2, i.e. y = m_b.m_b - F^2 = [2 m_b, -1] . [b, c],
/// solved in units of the field at the start of the phase (b / F0, c / F0^2: a well-conditioned L).
inline void start_hard_iron_fit(MagFusionState& s, const Vec3& b_hat, const Mat3& P_b, double field_T) {
  const double f0 = field_T;
  const double c_sigma = 2.0 * (b_hat.norm() + 3.0 * std::sqrt(P_b.diagonal().maxCoeff())) / f0;  // c's prior: wide
  s.fit_unit_T = f0;
  s.info.setZero();
  s.info.topLeftCorner<3, 3>() = (P_b / (f0 * f0)).inverse();
  s.info(3, 3) = 1.0 / (c_sigma * c_sigma);
  const Vec3 b = b_hat / f0;
  s.info_vec = s.info * Eigen::Vector4d(b.x(), b.y(), b.z(), b.squaredNorm());
  s.bin_count = 0;
  s.learning = true;
}

/// One (mean) sample into the fit, white_T its noise; returns the new (b, P_b) in tesla.
inline std::pair<Vec3, Mat3> add_to_hard_iron_fit(MagFusionState& s, const Vec3& m_b, double field_T,
                                                  double white_T) {
  const double f0 = s.fit_unit_T;
  const Vec3 m = m_b / f0;
  const Eigen::Vector4d a(2.0 * m.x(), 2.0 * m.y(), 2.0 * m.z(), -1.0);
  const double y = m.squaredNorm() - (field_T / f0) * (field_T / f0);
  const double w2 = (white_T / f0) * (white_T / f0);
  const double vy = 4.0 * w2 * m.squaredNorm() + 6.0 * w2 * w2;
  s.info.noalias() += a * a.transpose() / vy;
  s.info_vec += a * (y / vy);
  // L is symmetric positive definite: its Cholesky solve, not Eigen's closed-form 4x4 inverse,
  // which loses digits with the fit's condition number (1e5 with few directions turned to)
  const Eigen::Matrix4d cov = s.info.llt().solve(Eigen::Matrix4d::Identity());
  const Eigen::Vector4d theta = cov * s.info_vec;
  return {theta.head<3>() * f0, cov.topLeftCorner<3, 3>() * (f0 * f0)};
}

/// A sample that passed check 1 into the open bin of one direction; when it is turned too far from
/// the bin's first sample, the bin closes into the fit (returns true: the block changed) and the
/// sample starts the next. (b, P_b) then hold the block's new estimate and covariance.
inline bool bin_hard_iron_sample(MagFusionState& s, const Vec3& m_b, double field_T, double white_T, Vec3& b,
                                 Mat3& P_b) {
  const Vec3 u = m_b.normalized();
  bool entered = false;
  if (s.bin_count > 0) {
    const double angle = std::atan2(s.bin_direction.cross(u).norm(), s.bin_direction.dot(u));
    if (angle > std::max(kHardIronFitMinSpacingRad, kHardIronFitSpacingNoise * white_T / m_b.norm())) {
      std::tie(b, P_b) = add_to_hard_iron_fit(s, s.bin_sum_T / s.bin_count, s.bin_field_sum_T / s.bin_count,
                                              white_T / std::sqrt(double(s.bin_count)));
      s.bin_count = 0;
      entered = true;
    }
  }
  if (s.bin_count == 0) {
    s.bin_direction = u;
    s.bin_sum_T.setZero();
    s.bin_field_sum_T = 0.0;
  }
  s.bin_sum_T += m_b;
  s.bin_field_sum_T += field_T;
  ++s.bin_count;
  return entered;
}

/// Check 1 of §5a: the compensated magnitude against the filter's, widened by 3 sigma of the
/// magnetometer blocks' uncertainty.
template <class L>
bool magnitude_check_passes(const typename L::Mat& P, const Vec3& m_used_b, const Vec3& m_n_hat, double fraction) {
  const double d = m_used_b.norm() - m_n_hat.norm();
  const Vec3 u = m_used_b.normalized(), w = m_n_hat.normalized();
  double var = 0.0;  // a^T P a, a = u on the hard-iron block and w on the field-error block, block by block
  if constexpr (L::kHasMagBias) var += u.dot(P.template block<3, 3>(at<L::kMagBias>(), at<L::kMagBias>()) * u);
  if constexpr (L::kHasFieldError)
    var += w.dot(P.template block<3, 3>(at<L::kFieldError>(), at<L::kFieldError>()) * w);
  if constexpr (L::kHasMagBias && L::kHasFieldError)
    var += 2.0 * u.dot(P.template block<3, 3>(at<L::kMagBias>(), at<L::kFieldError>()) * w);
  return std::abs(d) <= fraction * m_n_hat.norm() + 3.0 * std::sqrt(std::max(var, 0.0));
}

/// Check 2 of §5a: the dip of the measured field in NED (u_n = C_nb m_used) against the filter's.
inline bool dip_check_passes(const Vec3& u_n, const Vec3& m_n_hat, double dip_gate_rad) {
  return !(dip_gate_rad > 0.0) || std::abs(dip_rad(u_n) - dip_rad(m_n_hat)) <= dip_gate_rad;
}

/// Step 4 of §5a: fold a checked sample's vector NIS into the running mean, switch with hysteresis.
inline void update_auto_mode(MagFusionState& s, double t_s, double vector_nis, const MagnetometerParams& p) {
  double c = vector_nis / 3.0;
  if (p.nis_gate > 0.0) c = std::min(c, p.nis_gate / 3.0);
  const double alpha = std::min(1.0, (t_s - s.t_prev_s) / p.auto_window_s);
  s.a_nis += alpha * (c - s.a_nis);
  s.t_prev_s = t_s;
  if (!s.heading && s.a_nis > kMagAutoEnterHeading) s.heading = true;
  else if (s.heading && s.a_nis < kMagAutoLeaveHeading) s.heading = false;
}

}  // namespace insfusion
