// Rotations: Euler round trips, the rotation-vector exponential against Rodrigues' formula.
#include <doctest/doctest.h>

#include <cmath>

#include "insfusion/rotation.hpp"

using namespace insfusion;

TEST_CASE("Euler angles survive a round trip through the DCM and the quaternion") {
  for (const Vec3 rpy : {Vec3(0.1, -0.2, 2.9), Vec3(-1.2, 0.7, -3.0), Vec3(0.0, 1.5, 0.3)}) {
    CHECK((euler_from_dcm(dcm_from_euler(rpy)) - rpy).norm() < 1e-12);
    const Quat q = quat_from_euler(rpy);
    CHECK((euler_from_dcm(q.toRotationMatrix()) - rpy).norm() < 1e-12);
  }
}

TEST_CASE("dcm_from_euler is Rz(yaw) Ry(pitch) Rx(roll) and rotates body to NED") {
  // Yaw 90 deg: the body's forward axis points east.
  const Mat3 C_nb = dcm_from_euler(Vec3(0.0, 0.0, M_PI / 2.0));
  CHECK((C_nb * Vec3(1, 0, 0) - Vec3(0, 1, 0)).norm() < 1e-15);
  // Pitch up 30 deg: forward axis rises, i.e. has a negative down component.
  CHECK((dcm_from_euler(Vec3(0.0, M_PI / 6.0, 0.0)) * Vec3(1, 0, 0)).z() == doctest::Approx(-0.5));
}

TEST_CASE("quat_from_rotvec matches Rodrigues' formula, including tiny angles") {
  for (const Vec3 r : {Vec3(0.3, -0.4, 1.2), Vec3(1e-9, -2e-9, 3e-10), Vec3(0.0, 0.0, M_PI - 1e-3)}) {
    const double a = r.norm();
    const Mat3 K = skew(r / a);
    const Mat3 rodrigues = Mat3::Identity() + std::sin(a) * K + (1.0 - std::cos(a)) * K * K;
    CHECK((quat_from_rotvec(r).toRotationMatrix() - rodrigues).norm() < 1e-14);
    CHECK((rotvec_from_dcm(rodrigues) - r).norm() < 1e-9);
  }
}

TEST_CASE("quat_from_rotvec's series below 0.01 rad agrees with sin and cos to rounding") {
  // Angles on both sides of the series' limit, and one an IMU step typically turns by.
  for (const double a : {1e-6, 1e-3, 0.0099, 0.00999999, 0.0100001, 0.05}) {
    const Vec3 axis = Vec3(0.36, -0.48, 0.8);  // unit
    const Vec3 r = a * axis;
    const Quat q = quat_from_rotvec(r);
    CHECK(std::abs(q.w() - std::cos(0.5 * a)) < 3e-16);
    CHECK((q.vec() - std::sin(0.5 * a) * axis).norm() < 3e-16 * a);
    CHECK(std::abs(q.norm() - 1.0) < 3e-16);
  }
}

TEST_CASE("skew is the cross product") {
  const Vec3 a(1.0, -2.0, 0.5), b(0.3, 0.7, -1.1);
  CHECK((skew(a) * b - a.cross(b)).norm() < 1e-15);
}
