// The 1-sigma of (roll, pitch, yaw) from the covariance P_att of the attitude error phi (n-frame,
// docs/algorithm.md §0: C_hat = exp(-[phi x]) C) and C(e + de) C(e)^T = I + [(E de) x], with
// E = [Rz Ry e1, Rz e2, e3] (columns: the roll, pitch and yaw axes in NED), give de = -E^-1 phi,
// so cov(de) = E^-1 P_att E^-T, where (solving E de = v row by row)
//   E^-1 = [[cy/cp, sy/cp, 0], [-sy, cy, 0], [cy tp, sy tp, 1]]   (c, s, t: cos, sin, tan);
// the variance of angle i is r P r^T for its row r of E^-1, over the symmetric part of P.
#pragma once

#include <cmath>

#include "insfusion/rotation.hpp"

namespace insfusion {

/// (sigma_roll, sigma_pitch, sigma_yaw) in rad from (roll, pitch, yaw) and P_att (rad^2).
inline Vec3 euler_std(const Vec3& euler_rad, const Mat3& P_att) {
  const double cy = std::cos(euler_rad(2)), sy = std::sin(euler_rad(2));
  const double cp = std::cos(euler_rad(1)), tp = std::tan(euler_rad(1));
  const double P01 = 0.5 * (P_att(0, 1) + P_att(1, 0)), P02 = 0.5 * (P_att(0, 2) + P_att(2, 0));
  const double P12 = 0.5 * (P_att(1, 2) + P_att(2, 1));
  const auto horizontal = [&](double a, double b) {   // r P r^T for r = (a, b, 0)
    return a * a * P_att(0, 0) + b * b * P_att(1, 1) + 2.0 * a * b * P01;
  };
  const double var_roll = horizontal(cy / cp, sy / cp);
  const double var_pitch = horizontal(-sy, cy);
  const double a = cy * tp, b = sy * tp;                // r = (a, b, 1)
  const double var_yaw = horizontal(a, b) + P_att(2, 2) + 2.0 * (a * P02 + b * P12);
  const auto sigma = [](double var) { return var <= 0.0 ? 0.0 : std::sqrt(var); };   // NaN stays NaN
  return Vec3(sigma(var_roll), sigma(var_pitch), sigma(var_yaw));
}

}  // namespace insfusion
