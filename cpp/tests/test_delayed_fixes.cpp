// GNSS fixes that arrive late (docs/algorithm.md §8d): pushed 110 ms after their time, they leave
// the state where the same fixes pushed on time leave a plain Navigator; beyond the reach they
// are stale, as before.
#include <doctest/doctest.h>

#include <cmath>
#include <deque>

#include "insfusion/delayed_fixes.hpp"
#include "slow_turn.hpp"

using namespace insfusion;
using namespace insfusion::slow_turn;

namespace {

GnssFix fix_at(double t, int k) {
  GnssFix f;
  f.t_s = t;
  f.lat_rad = kLat + (3.0 + std::sin(0.37 * k)) / 6.4e6;   // a few metres off, differently each time
  f.height_m = kHeight + 1.0;
  f.vel_n = Vec3(0.05, -0.02, 0.0);
  f.std_ned_m = Vec3::Constant(0.5);
  f.std_vel_m_s = Vec3::Constant(0.05);
  return f;
}

/// 6 s at 100 Hz with a magnetometer sample at every IMU time and a fix every second (at an IMU
/// time + 4 ms); each fix pushed `late_steps` IMU samples after its time. Returns the GNSS
/// records of the pushes that fused fixes.
template <class Nav>
int drive(Nav& nav, const Mat3& C_nb, int late_steps) {
  const Vec3 m_n(16e-6, 2e-6, 49e-6);
  std::deque<GnssFix> waiting;
  int gnss_records = 0;
  auto count = [&]() {
    for (int i = 0; i < nav.num_records(); ++i)
      if (nav.record(i).kind == MeasurementKind::kGnssPosition && nav.record(i).status == UpdateStatus::kUsed)
        ++gnss_records;
  };
  for (int k = 1; k <= 600; ++k) {
    const double t = kT0 + kDt * k;
    if (k % 100 == 37) waiting.push_back(fix_at(t - kDt + 0.004, k));
    while (!waiting.empty() && (late_steps == 0 || k - int(std::lround((waiting.front().t_s - kT0) / kDt)) >= late_steps)) {
      nav.push_gnss(waiting.front());
      count();
      waiting.pop_front();
    }
    nav.push_mag(MagSample{t, C_nb.transpose() * m_n + Vec3(2e-7 * std::sin(0.2 * k), -1e-7, 3e-7), m_n});
    const Vec3 dtheta = C_nb.transpose() * omega_ie_n(kLat) * kDt + Vec3(1e-5 * std::sin(0.1 * k), 0.0, 2e-4);
    const Vec3 dvel = -C_nb.transpose() * gravity_n(kLat, kHeight) * kDt + Vec3(1e-3 * std::cos(0.1 * k), 0.0, 0.0);
    nav.push_imu(t, dtheta, dvel);
    count();
  }
  return gnss_records;
}

template <class L>
void check_same(const Navigator<L>& a, const Navigator<L>& b) {
  CHECK(a.time_s() == b.time_s());
  CHECK(std::abs(a.nav().lat_rad - b.nav().lat_rad) * 6.4e6 < 1e-9);
  CHECK((a.nav().vel_n - b.nav().vel_n).norm() < 1e-12);
  CHECK((a.estimates().gyro_bias_rad_s - b.estimates().gyro_bias_rad_s).norm() < 1e-15);
  CHECK((a.covariance() - b.covariance()).cwiseAbs().maxCoeff() <= 1e-12 * a.covariance().cwiseAbs().maxCoeff());
}

template <class L>
void late_equals_on_time(const LayoutFlags& layout, double covariance_interval_s) {
  const Mat3 C_nb = dcm_from_euler(Vec3(0.02, -0.01, 0.5));
  const FilterParams params = params_with(covariance_interval_s, false, layout);
  Navigator<L> on_time(params, start<L>(C_nb));
  DelayedFixNavigator<L> late(params, start<L>(C_nb), 0.11);
  CHECK(drive(on_time, C_nb, 0) == 6);
  CHECK(drive(late, C_nb, 11) == 6);     // each late push reports its fix as used
  CHECK(late.replays() == 6);
  check_same(late.current(), on_time);
  // the fixes moved the state: without them it is elsewhere
  DelayedFixNavigator<L> too_late(params, start<L>(C_nb), 0.11);
  drive(too_late, C_nb, 50);   // 0.5 s late: beyond the reach (at most 3 delay_s + two steps), stale
  CHECK(too_late.replays() == 0);
  CHECK(std::abs(too_late.current().nav().lat_rad - on_time.nav().lat_rad) * 6.4e6 > 0.1);
}

}  // namespace

TEST_CASE("fixes pushed 110 ms late leave the state of fixes pushed on time (§8d)") {
  SUBCASE("15 states, covariance at every step") { late_equals_on_time<StateLayout<false, false, false>>({}, 0.0); }
  SUBCASE("21 states, 0.1 s covariance interval") {
    late_equals_on_time<StateLayout<true, true, false>>({true, true, false}, 0.1);
  }
}

TEST_CASE("a fix later than the reach is stale; a delay of 0 is the plain navigator (§8d)") {
  using L = StateLayout<false, false, false>;
  const Mat3 C_nb = dcm_from_euler(Vec3(0.0, 0.0, 0.5));
  const FilterParams params = params_with(0.0, false, {});
  DelayedFixNavigator<L> nav(params, start<L>(C_nb), 0.0);
  Navigator<L> plain(params, start<L>(C_nb));
  CHECK(drive(nav, C_nb, 11) == 0);     // every fix stale
  CHECK(drive(plain, C_nb, 11) == 0);
  check_same(nav.current(), plain);
  nav.push_gnss(fix_at(nav.time_s() - 0.5, 0));
  REQUIRE(nav.num_records() == 2);
  CHECK(nav.record(0).status == UpdateStatus::kStale);
  CHECK_THROWS_AS(DelayedFixNavigator<L>(params, start<L>(C_nb), -1.0), std::invalid_argument);
}
