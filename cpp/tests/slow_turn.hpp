// The navigator set-up of the covariance-interval and late-fix tests: a start at 0.9 rad of
// latitude with the attitude known to 0.6 deg, and filter parameters for any layout.
#pragma once

#include "insfusion/navigator.hpp"

namespace insfusion::slow_turn {

constexpr double kLat = 0.9, kHeight = 200.0, kDt = 0.01, kT0 = 100.0;

template <class L>
InitialState start(const Mat3& C_nb) {
  InitialState init;
  init.t_s = kT0;
  init.nav.lat_rad = kLat;
  init.nav.height_m = kHeight;
  init.nav.q_nb = Quat(C_nb);
  typename L::Vec sig = L::Vec::Constant(1e-6);   // the magnetometer blocks: 1 uT, 1 nT... small
  // the attitude known to 0.6 deg: magnetometer means from the start (§8c)
  sig.template head<15>() << Vec3::Constant(3.0), Vec3::Constant(0.3), Vec3::Constant(0.01), Vec3::Constant(3e-3),
      Vec3::Constant(0.08);
  init.P0 = sig.cwiseProduct(sig).asDiagonal();
  return init;
}

inline FilterParams params_with(double covariance_interval_s, bool second_order_phi, const LayoutFlags& layout) {
  FilterParams p;
  p.noise.gyro_white_rad_s = 1.7e-3;
  p.noise.accel_white_m_s2 = 0.05;
  p.noise.gyro_markov_sigma_rad_s = 7e-4;
  p.noise.accel_markov_sigma_m_s2 = 0.03;
  p.second_order_phi = second_order_phi;
  p.covariance_interval_s = covariance_interval_s;
  p.layout = layout;
  return p;
}

}  // namespace insfusion::slow_turn
