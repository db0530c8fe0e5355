// Strapdown mechanization in NED on increments (docs/algorithm.md §3; Shin 2005 §2.2):
//   velocity  v_k = v_{k-1} + (I - [zeta x]/2) C_nb dv_rot_scul_b + (g_n - (2 w_ie + w_en) x v) dt
//   position  trapezoidal in lat, lon, h
//   attitude  q_nb,k = exp(-zeta_mid) * q_nb,k-1 * exp(dtheta + dtheta_prev x dtheta / 12)
#pragma once

#include "insfusion/earth.hpp"
#include "insfusion/rotation.hpp"

namespace insfusion {

/// The INS navigation state: geodetic position, NED velocity, attitude.
struct NavState {
  double lat_rad = 0.0;
  double lon_rad = 0.0;
  double height_m = 0.0;
  Vec3 vel_n = Vec3::Zero();
  Quat q_nb = Quat::Identity();
};

/// Compensated IMU increments over one step, and the previous step's (for coning and sculling).
struct ImuIncrement {
  Vec3 dtheta_b = Vec3::Zero();  // rad
  Vec3 dvel_b = Vec3::Zero();    // m/s
};

/// One strapdown step over dt from `nav` with the increments `cur` and the previous `prev`.
inline void mechanize(NavState& nav, const ImuIncrement& cur, const ImuIncrement& prev, double dt) {
  const EarthAt earth_old(nav.lat_rad);
  const Vec3 w_ie_old = earth_old.omega_ie_n();
  const Vec3 w_en_old = earth_old.omega_en_n(nav.height_m, nav.vel_n);
  const Vec3 g_old = earth_old.gravity_n(nav.height_m);

  // Velocity: rotation and sculling compensation in the body frame, frame rotation in NED.
  const Vec3 dv_rot_scul_b = cur.dvel_b + 0.5 * cur.dtheta_b.cross(cur.dvel_b) +
                             (prev.dtheta_b.cross(cur.dvel_b) + prev.dvel_b.cross(cur.dtheta_b)) / 12.0;
  const Vec3 zeta = (w_ie_old + w_en_old) * dt;
  const Mat3 C_nb_old = nav.q_nb.toRotationMatrix();
  const Vec3 dv_f_n = (Mat3::Identity() - 0.5 * skew(zeta)) * (C_nb_old * dv_rot_scul_b);
  const Vec3 dv_g_n = (g_old - (2.0 * w_ie_old + w_en_old).cross(nav.vel_n)) * dt;
  const Vec3 vel_old = nav.vel_n;
  nav.vel_n = vel_old + dv_f_n + dv_g_n;

  // Position: trapezoidal integration of the velocity.
  const double h_old = nav.height_m, lat_old = nav.lat_rad;
  nav.height_m = h_old - 0.5 * (vel_old.z() + nav.vel_n.z()) * dt;
  const double h_mid = 0.5 * (h_old + nav.height_m);
  nav.lat_rad = lat_old + 0.5 * (vel_old.x() + nav.vel_n.x()) * dt / (earth_old.M_m + h_mid);
  const double lat_mid = 0.5 * (lat_old + nav.lat_rad);
  const EarthAt earth_mid(lat_mid);
  nav.lon_rad += 0.5 * (vel_old.y() + nav.vel_n.y()) * dt / ((earth_mid.N_m + h_mid) * earth_mid.cos_lat);

  // Attitude: body rotation with coning, then the n-frame rotation at the midpoint.
  const Vec3 vel_mid = 0.5 * (vel_old + nav.vel_n);
  const Vec3 zeta_mid = (earth_mid.omega_ie_n() + earth_mid.omega_en_n(h_mid, vel_mid)) * dt;
  const Vec3 phi_b = cur.dtheta_b + prev.dtheta_b.cross(cur.dtheta_b) / 12.0;
  nav.q_nb = (quat_from_rotvec(-zeta_mid) * nav.q_nb * quat_from_rotvec(phi_b)).normalized();
}

}  // namespace insfusion
