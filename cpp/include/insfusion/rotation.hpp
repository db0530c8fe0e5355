// Rotations: Hamilton quaternion q_nb (scalar first) rotating body vectors into NED,
// DCM C_nb, ZYX Euler angles (C_nb = Rz(yaw) Ry(pitch) Rx(roll)), rotation vectors and
// skew matrices, azimuth and dip of NED vectors (docs/algorithm.md §2, §5).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "insfusion/earth.hpp"

namespace insfusion {

using Quat = Eigen::Quaterniond;  // Eigen stores (x, y, z, w); w() is the scalar part

/// [a x]: the matrix with [a x] b = a x b.
inline Mat3 skew(const Vec3& a) {
  Mat3 s;
  s << 0.0, -a.z(), a.y(),
       a.z(), 0.0, -a.x(),
       -a.y(), a.x(), 0.0;
  return s;
}

/// exp of a rotation vector: angle a = |r| about r/|r|, q = (cos(a/2), sin(a/2)/a r). Below
/// a = 0.01 rad (an IMU step's rotation, nearly always) both from their Taylor series to a^4:
/// the next terms, a^6/46080 and a^6/645120, are below 2.2e-17, under half an ulp of 1.
inline Quat quat_from_rotvec(const Vec3& r) {
  const double a2 = r.squaredNorm();
  if (a2 < 1e-4) {
    const double half_sinc = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0;  // sin(a/2)/a
    return Quat(1.0 - a2 / 8.0 + a2 * a2 / 384.0, half_sinc * r.x(), half_sinc * r.y(), half_sinc * r.z());
  }
  const double angle = std::sqrt(a2);
  const double s = std::sin(0.5 * angle) / angle;
  return Quat(std::cos(0.5 * angle), s * r.x(), s * r.y(), s * r.z());
}

/// log of a DCM: the rotation vector r with exp([r x]) = C.
inline Vec3 rotvec_from_dcm(const Mat3& C) {
  const Eigen::AngleAxisd aa(C);
  return aa.angle() * aa.axis();
}

/// ZYX Euler angles (roll, pitch, yaw) of C_nb; yaw in (-pi, pi].
inline Vec3 euler_from_dcm(const Mat3& C_nb) {
  const double roll = std::atan2(C_nb(2, 1), C_nb(2, 2));
  const double pitch = -std::asin(std::clamp(C_nb(2, 0), -1.0, 1.0));
  double yaw = std::atan2(C_nb(1, 0), C_nb(0, 0));
  if (yaw == -M_PI) yaw = M_PI;  // atan2(-0, x < 0); the range is (-pi, pi]
  return Vec3(roll, pitch, yaw);
}

/// C_nb = Rz(yaw) Ry(pitch) Rx(roll).
inline Mat3 dcm_from_euler(const Vec3& rpy) {
  const double cr = std::cos(rpy.x()), sr = std::sin(rpy.x());
  const double cp = std::cos(rpy.y()), sp = std::sin(rpy.y());
  const double cy = std::cos(rpy.z()), sy = std::sin(rpy.z());
  Mat3 C;
  C << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
       sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
       -sp, cp * sr, cp * cr;
  return C;
}

inline Quat quat_from_euler(const Vec3& rpy) { return Quat(dcm_from_euler(rpy)).normalized(); }

/// An angle wrapped to (-pi, pi].
inline double wrap_pi(double a) {
  const double w = std::remainder(a, 2.0 * M_PI);
  return w <= -M_PI ? w + 2.0 * M_PI : w;
}

/// Azimuth of a NED vector from north, clockwise: atan2(E, N).
inline double azimuth_rad(const Vec3& v_n) { return std::atan2(v_n.y(), v_n.x()); }

/// Dip (inclination) of a NED vector below the horizontal: atan2(D, |horizontal|).
inline double dip_rad(const Vec3& v_n) { return std::atan2(v_n.z(), std::hypot(v_n.x(), v_n.y())); }

}  // namespace insfusion
