// Closed-loop feedback (docs/algorithm.md §7): an error-state vector x corrects the navigation
// state and every estimate,
//   lat -= dr_N / Rm,  lon -= dr_E / (Rn cos lat),  h += dr_D,  v_n -= dv,
//   q_nb = quat_from_rotvec(phi) q_nb,  bg_hat += x_bg,  ba_hat += x_ba,  (and the extra blocks)
// The filter applies it after each update; the smoother (§10) applies its smoothed error to a
// stored filter state the same way.
#pragma once

#include "insfusion/earth.hpp"
#include "insfusion/layout.hpp"
#include "insfusion/mechanization.hpp"
#include "insfusion/rotation.hpp"

namespace insfusion {

/// The estimates the filter feeds back into (§0.1, §7); those of blocks absent from the layout
/// stay zero.
struct SensorEstimates {
  Vec3 gyro_bias_rad_s = Vec3::Zero();
  Vec3 accel_bias_m_s2 = Vec3::Zero();
  Vec3 mag_bias_T = Vec3::Zero();      // body FRD
  Vec3 field_error_T = Vec3::Zero();   // NED
  Vec3 gyro_scale = Vec3::Zero();
  Vec3 accel_scale = Vec3::Zero();
};

/// Correct nav and est by the error x of layout L (§7); Rm, Rn and lat from before the correction.
template <class L>
void apply_feedback(const typename L::Vec& x, NavState& nav, SensorEstimates& est) {
  const EarthAt earth(nav.lat_rad);
  const double rm = earth.M_m + nav.height_m, rn = earth.N_m + nav.height_m;
  nav.lat_rad -= x(L::kPos) / rm;
  nav.lon_rad -= x(L::kPos + 1) / (rn * earth.cos_lat);
  nav.height_m += x(L::kPos + 2);
  nav.vel_n -= x.template segment<3>(L::kVel);
  nav.q_nb = (quat_from_rotvec(x.template segment<3>(L::kAtt)) * nav.q_nb).normalized();
  est.gyro_bias_rad_s += x.template segment<3>(L::kGyroBias);
  est.accel_bias_m_s2 += x.template segment<3>(L::kAccelBias);
  if constexpr (L::kHasMagBias) est.mag_bias_T += x.template segment<3>(at<L::kMagBias>());
  if constexpr (L::kHasFieldError) est.field_error_T += x.template segment<3>(at<L::kFieldError>());
  if constexpr (L::kHasScaleFactors) {
    est.gyro_scale += x.template segment<3>(at<L::kGyroScale>());
    est.accel_scale += x.template segment<3>(at<L::kAccelScale>());
  }
}

}  // namespace insfusion
