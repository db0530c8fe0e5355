// The covariance interval (docs/algorithm.md §8c): an interval of one IMU step is the per-step
// filter with the second-order Phi; longer intervals fuse one magnetometer mean per interval;
// the smoother's tape is refused.
#include <doctest/doctest.h>

#include <cmath>

#include "insfusion/navigator.hpp"
#include "slow_turn.hpp"

using namespace insfusion;
using namespace insfusion::slow_turn;

namespace {

/// 5 s of a slowly turning, accelerating IMU with a magnetometer sample at every IMU time and a
/// GNSS fix every second (at IMU times too); returns the number of magnetometer records.
template <class L>
int drive(Navigator<L>& nav, const Mat3& C_nb) {
  int mag_records = 0;
  const Vec3 m_n(16e-6, 2e-6, 49e-6);
  for (int k = 1; k <= 500; ++k) {
    const double t = 100.0 + kDt * k;
    const Vec3 dtheta = C_nb.transpose() * omega_ie_n(kLat) * kDt + Vec3(1e-5 * std::sin(0.1 * k), 0.0, 2e-4);
    const Vec3 dvel = -C_nb.transpose() * gravity_n(kLat, kHeight) * kDt + Vec3(1e-3 * std::cos(0.1 * k), 0.0, 0.0);
    // the sample before the fix at the same time: both paths then fuse it before the fix
    nav.push_mag(MagSample{t, C_nb.transpose() * m_n + Vec3(2e-7, -1e-7, 3e-7), m_n});
    if (k % 100 == 0) {
      GnssFix f;
      f.t_s = t;
      f.lat_rad = kLat + 1.0 / 6.4e6;
      f.height_m = kHeight;
      f.vel_n = Vec3(0.01, 0.0, 0.0);
      f.std_ned_m = Vec3::Constant(0.5);
      f.std_vel_m_s = Vec3::Constant(0.05);
      nav.push_gnss(f);
    }
    nav.push_imu(t, dtheta, dvel);
    for (int i = 0; i < nav.num_records(); ++i)
      if (nav.record(i).kind != MeasurementKind::kGnssPosition && nav.record(i).kind != MeasurementKind::kGnssVelocity)
        ++mag_records;
  }
  return mag_records;
}

}  // namespace

TEST_CASE("an interval of one IMU step is the per-step filter with the second-order Phi (§8c)") {
  const Mat3 C_nb = dcm_from_euler(Vec3(0.02, -0.01, 0.5));
  SUBCASE("15 states") {
    using L = StateLayout<false, false, false>;
    Navigator<L> per_step(params_with(0.0, true, {}), start<L>(C_nb)), interval(params_with(kDt, false, {}), start<L>(C_nb));
    CHECK(drive(per_step, C_nb) == drive(interval, C_nb));
    CHECK((per_step.covariance() - interval.covariance()).cwiseAbs().maxCoeff() <=
          1e-9 * per_step.covariance().cwiseAbs().maxCoeff());
    CHECK(std::abs(per_step.nav().lat_rad - interval.nav().lat_rad) * 6.4e6 < 1e-9);
    CHECK((per_step.nav().vel_n - interval.nav().vel_n).norm() < 1e-11);
  }
  SUBCASE("21 states: magnetometer bias and field error, with the hard-iron learning") {
    using L = StateLayout<true, true, false>;
    const LayoutFlags layout{true, true, false};
    Navigator<L> per_step(params_with(0.0, true, layout), start<L>(C_nb)),
        interval(params_with(kDt, false, layout), start<L>(C_nb));
    CHECK(drive(per_step, C_nb) == drive(interval, C_nb));
    CHECK((per_step.covariance() - interval.covariance()).cwiseAbs().maxCoeff() <=
          1e-9 * per_step.covariance().cwiseAbs().maxCoeff());
    CHECK((per_step.estimates().mag_bias_T - interval.estimates().mag_bias_T).norm() < 1e-15);
    CHECK((per_step.nav().vel_n - interval.nav().vel_n).norm() < 1e-11);
  }
}

TEST_CASE("with 0.1 s intervals each interval leaves one magnetometer record, at its end (§8c)") {
  using L = StateLayout<false, false, false>;
  const Mat3 C_nb = dcm_from_euler(Vec3(0.0, 0.0, 0.5));
  Navigator<L> nav(params_with(0.1, false, {}), start<L>(C_nb));
  // 500 samples, one mean per 10; the fixes fall on interval ends and add none.
  CHECK(drive(nav, C_nb) == 50);
}

TEST_CASE("while the attitude is not known to 1 deg each magnetometer sample is fused alone (§8c)") {
  using L = StateLayout<false, false, false>;
  const Mat3 C_nb = dcm_from_euler(Vec3(0.0, 0.0, 0.5));
  InitialState uncertain = start<L>(C_nb);
  uncertain.P0.block<3, 3>(L::kAtt, L::kAtt) = Mat3::Identity() * std::pow(0.05, 2);   // 3 deg
  Navigator<L> known(params_with(0.1, false, {}), start<L>(C_nb)), not_known(params_with(0.1, false, {}), uncertain);
  CHECK(drive(known, C_nb) == 50);       // means from the start: 0.6 deg
  CHECK(drive(not_known, C_nb) > 60);    // single samples first
}

TEST_CASE("the smoother's tape is refused with a covariance interval (§8c)") {
  using L = StateLayout<false, false, false>;
  Navigator<L> nav(params_with(0.1, false, {}), start<L>(Mat3::Identity()));
  SmootherTape<L> tape;
  CHECK_THROWS_AS(nav.set_tape(&tape), std::invalid_argument);
}
