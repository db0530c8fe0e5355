// The attitude the magnetometer's Jacobian is evaluated at (docs/algorithm.md §5b): an anchor q_a,
// held while the vehicle stands still, q_J = q_a. After every IMU step and before each magnetometer
// sample it moves to the estimate, q_a = q_nb, unless
//   still:  |v_n| <= still_speed + 3 sqrt(tr P_vv)  and  |omega_ib_b| <= still_rate  (compensated rate),
// and also when the estimate has turned from the anchor by more than turn_rad,
//   angle(q_a^-1 q_nb) > turn_rad,  angle(q) = 2 atan2(|q_vec|, |q_w|).
// Standing still, the hard iron and the heading share one direction the magnetometer cannot see;
// evaluated at q_nb, which the updates move, that direction turns with the estimate and the filter
// mistakes the turn for information. Held at q_a it stays put while the vehicle does.
#pragma once

#include <cmath>

#include "insfusion/rotation.hpp"

namespace insfusion {

/// The rotation angle of a unit quaternion, in [0, pi].
inline double rotation_angle_rad(const Quat& q) { return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())); }

struct MagAnchorParams {
  double turn_rad = 0.0;            // 0 = off: q_J = q_nb
  double still_rate_rad_s = 0.035;
  double still_speed_m_s = 0.5;
};

struct MagAnchor {
  Quat q_anchor_nb = Quat::Identity();

  /// q_J for the estimate (q_nb, v_n; speed_sigma = sqrt(tr P_vv)) at the compensated body rate
  /// omega_ib_b, moving the anchor first unless the vehicle stands still near it.
  const Quat& follow(const Quat& q_nb, const Vec3& v_n, double speed_sigma_m_s, const Vec3& omega_ib_b,
                     const MagAnchorParams& p) {
    if (!(p.turn_rad > 0.0)) return q_nb;
    const bool still =
        v_n.norm() <= p.still_speed_m_s + 3.0 * speed_sigma_m_s && omega_ib_b.norm() <= p.still_rate_rad_s;
    if (!still || rotation_angle_rad(q_anchor_nb.conjugate() * q_nb) > p.turn_rad) q_anchor_nb = q_nb;
    return q_anchor_nb;
  }
};

}  // namespace insfusion
