// The streaming navigator: closed loop on perfect data, measurement timing, gates, and the
// batch driver against streaming pushes.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "insfusion/batch.hpp"
#include "insfusion/navigator.hpp"

using namespace insfusion;

namespace {

constexpr double kLat = 0.9, kHeight = 200.0;

FilterParams paper_like_params() {
  FilterParams p;
  p.noise.gyro_white_rad_s = 1.7e-3;
  p.noise.accel_white_m_s2 = 0.05;
  p.noise.gyro_markov_sigma_rad_s = 7e-4;
  p.noise.accel_markov_sigma_m_s2 = 0.03;
  return p;
}

InitialState stationary_start(const Mat3& C_nb) {
  InitialState init;
  init.nav.lat_rad = kLat;
  init.nav.height_m = kHeight;
  init.nav.q_nb = Quat(C_nb);
  Eigen::Matrix<double, kNumStates, 1> sig;
  sig << Vec3::Constant(3.0), Vec3::Constant(0.3), Vec3::Constant(0.02), Vec3::Constant(3e-3), Vec3::Constant(0.08);
  init.P0 = sig.cwiseProduct(sig).asDiagonal();
  return init;
}

GnssFix fix_at(double t, double north_offset_m = 0.0) {
  GnssFix f;
  f.t_s = t;
  f.lat_rad = kLat + north_offset_m / (meridian_radius_m(kLat) + kHeight);
  f.height_m = kHeight;
  f.vel_n = Vec3::Zero();
  f.std_ned_m = Vec3::Constant(0.5);
  f.std_vel_m_s = Vec3::Constant(0.05);
  return f;
}

}  // namespace

TEST_CASE("closed loop with perfect sensors and perfect GNSS stays on the truth") {
  const Mat3 C_nb = dcm_from_euler(Vec3(0.02, -0.01, 1.0));
  Navigator nav(paper_like_params(), stationary_start(C_nb));
  const double dt = 0.01;
  const Vec3 dtheta = C_nb.transpose() * omega_ie_n(kLat) * dt;
  const Vec3 dvel = -C_nb.transpose() * gravity_n(kLat, kHeight) * dt;
  MagSample mag;
  mag.model_n_T = Vec3(17e-6, 1e-6, 48e-6);
  mag.field_b_T = C_nb.transpose() * mag.model_n_T;
  for (int k = 1; k <= 30000; ++k) {
    const double t = k * dt;
    if (k % 100 == 0) nav.push_gnss(fix_at(t));
    mag.t_s = t;
    nav.push_mag(mag);
    nav.push_imu(t, dtheta, dvel);
  }
  const NavState& s = nav.nav();
  CHECK(std::abs(s.lat_rad - kLat) * 6.4e6 < 1e-6);
  CHECK(std::abs(s.height_m - kHeight) < 1e-6);
  CHECK(s.vel_n.norm() < 1e-8);
  CHECK((euler_from_dcm(s.q_nb.toRotationMatrix()) - euler_from_dcm(C_nb)).norm() < 1e-9);
  CHECK(nav.gyro_bias_rad_s().norm() < 1e-9);
  // The filter has converged: its position sigma is well below the GNSS sigma.
  CHECK(std::sqrt(nav.covariance()(kPos, kPos)) < 0.5);
  CHECK((nav.covariance() - nav.covariance().transpose()).norm() == 0.0);
}

TEST_CASE("a fix between two IMU samples is applied at its own time") {
  const Mat3 C_nb = Mat3::Identity();
  const double dt = 1.0 / 128.0;  // binary-exact times: the split fraction is exactly 1/2
  const Vec3 dtheta = omega_ie_n(kLat) * dt;
  const Vec3 dvel = (-gravity_n(kLat, kHeight) + Vec3(0.5, 0.0, 0.0)) * dt;  // accelerating north
  const double t_fix = 10.5 * dt;

  // A: the navigator splits the step at the fix.
  Navigator a(paper_like_params(), stationary_start(C_nb));
  // B: the same IMU data delivered as two half samples around the fix.
  Navigator b(paper_like_params(), stationary_start(C_nb));
  // C: the fix stamped at the next IMU sample (what rounding to a sample would do).
  Navigator c(paper_like_params(), stationary_start(C_nb));
  for (int k = 1; k <= 20; ++k) {
    const double t = k * dt;
    if (k == 11) {
      a.push_gnss(fix_at(t_fix, 2.0));
      b.push_imu(t_fix, 0.5 * dtheta, 0.5 * dvel);
      b.push_gnss(fix_at(t_fix, 2.0));
      b.push_imu(t, 0.5 * dtheta, 0.5 * dvel);
      GnssFix late = fix_at(t_fix, 2.0);
      late.t_s = t;
      c.push_gnss(late);
    } else {
      b.push_imu(t, dtheta, dvel);
    }
    a.push_imu(t, dtheta, dvel);
    c.push_imu(t, dtheta, dvel);
  }
  CHECK(a.nav().lat_rad == doctest::Approx(b.nav().lat_rad).epsilon(1e-15));
  CHECK((a.nav().vel_n - b.nav().vel_n).norm() < 1e-12);
  CHECK((a.covariance() - b.covariance()).norm() < 1e-12 * a.covariance().norm());
  // Rounding the fix to the next sample gives a measurably different answer.
  CHECK((a.nav().vel_n - c.nav().vel_n).norm() > 1e-6);
}

TEST_CASE("stale measurements are recorded and not used; queued ones wait for the IMU") {
  Navigator nav(paper_like_params(), stationary_start(Mat3::Identity()));
  nav.push_imu(1.0, Vec3::Zero(), -gravity_n(kLat, kHeight));
  nav.push_gnss(fix_at(0.5));
  REQUIRE(nav.num_records() == 2);  // position and velocity
  CHECK(nav.record(0).status == UpdateStatus::kStale);
  CHECK(nav.record(1).status == UpdateStatus::kStale);
  nav.push_gnss(fix_at(1.5));
  CHECK(nav.queued() == 1);
  CHECK(nav.num_records() == 0);
  nav.push_imu(2.0, Vec3::Zero(), -gravity_n(kLat, kHeight));
  CHECK(nav.queued() == 0);
  REQUIRE(nav.num_records() == 2);
  CHECK(nav.record(0).t_s == 1.5);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
}

TEST_CASE("the magnitude gate rejects a magnetometer that reads 0.87 of the model") {
  const Mat3 C_nb = Mat3::Identity();
  Navigator nav(paper_like_params(), stationary_start(C_nb));
  MagSample mag;
  mag.t_s = 0.0;
  mag.model_n_T = Vec3(15e-6, 1e-6, 50e-6);
  mag.field_b_T = 0.87 * mag.model_n_T;
  nav.push_mag(mag);
  REQUIRE(nav.num_records() == 1);
  CHECK(nav.record(0).status == UpdateStatus::kGated);
  mag.field_b_T = 0.95 * mag.model_n_T;
  nav.push_mag(mag);
  REQUIRE(nav.num_records() == 1);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
}

TEST_CASE("the magnetometer NIS gate rejects a field of the right size pointing the wrong way") {
  FilterParams params = paper_like_params();
  params.mag_nis_gate = 30.0;
  Navigator nav(params, stationary_start(Mat3::Identity()));
  MagSample mag;
  mag.model_n_T = Vec3(15e-6, 1e-6, 50e-6);
  mag.field_b_T = dcm_from_euler(Vec3(0.0, 1.4, 0.0)) * mag.model_n_T;  // 80 deg off, same magnitude
  nav.push_mag(mag);
  REQUIRE(nav.num_records() == 1);
  CHECK(nav.record(0).status == UpdateStatus::kGated);
  CHECK(nav.record(0).nis > 30.0);
  mag.field_b_T = mag.model_n_T + Vec3(4e-7, -4e-7, 2e-7);  // within the noise
  nav.push_mag(mag);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
}

TEST_CASE("the batch driver equals streaming pushes") {
  const Mat3 C_nb = dcm_from_euler(Vec3(0.0, 0.0, 0.5));
  const InitialState init = stationary_start(C_nb);
  const FilterParams params = paper_like_params();
  const int n = 500;
  std::vector<double> imu(n * kImuCols), gnss, mag;
  for (int k = 0; k < n; ++k) {
    const double t = 100.0 + 0.01 * k;
    const Vec3 dth = C_nb.transpose() * omega_ie_n(kLat) * 0.01 + Vec3(1e-5 * std::sin(k), 0, 0);
    const Vec3 dv = -C_nb.transpose() * gravity_n(kLat, kHeight) * 0.01 + Vec3(0, 1e-3 * std::cos(k), 0);
    double* r = &imu[k * kImuCols];
    r[0] = t;
    for (int i = 0; i < 3; ++i) r[1 + i] = dth(i), r[4 + i] = dv(i);
    if (k % 100 == 37) {
      const GnssFix f = fix_at(t + 0.003, 1.0);
      const double row[kGnssCols] = {f.t_s, f.lat_rad, f.lon_rad, f.height_m, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.05, 0.05, 0.05};
      gnss.insert(gnss.end(), row, row + kGnssCols);
    }
    if (k % 2 == 0) {
      const Vec3 m_n(16e-6, 2e-6, 49e-6), m_b = C_nb.transpose() * m_n + Vec3(3e-7, 0, 0);
      const double row[kMagCols] = {t, m_b(0), m_b(1), m_b(2), m_n(0), m_n(1), m_n(2)};
      mag.insert(mag.end(), row, row + kMagCols);
    }
  }
  BatchInputs in{imu.data(), std::size_t(n), gnss.data(), gnss.size() / kGnssCols, mag.data(), mag.size() / kMagCols};
  std::vector<double> nav_out(n * kNavCols), std_out(n * kStdCols), cov(n * kCovBlockCols), bias(n * kBiasCols),
      innov(innovation_capacity(in) * kInnovationCols);
  BatchOutputs out{nav_out.data(), std_out.data(), cov.data(), bias.data(), innov.data(), 0};
  run_batch(params, init, in, out);

  InitialState init_t = init;
  init_t.t_s = imu[0];
  Navigator nav(params, init_t);
  std::size_t ig = 0, im = 0, records = 0;
  for (int k = 0; k < n; ++k) {
    const double t = imu[k * kImuCols];
    for (; ig < in.n_gnss && gnss[ig * kGnssCols] <= t + 1e-6; ++ig) {
      GnssFix f = fix_at(gnss[ig * kGnssCols], 1.0);
      nav.push_gnss(f);
    }
    for (; im < in.n_mag && mag[im * kMagCols] <= t + 1e-6; ++im) {
      const double* r = &mag[im * kMagCols];
      nav.push_mag(MagSample{r[0], Vec3(r[1], r[2], r[3]), Vec3(r[4], r[5], r[6])});
      records += nav.num_records();
    }
    if (k > 0) {
      const double* r = &imu[k * kImuCols];
      nav.push_imu(t, Vec3(r[1], r[2], r[3]), Vec3(r[4], r[5], r[6]));
      records += nav.num_records();
    }
  }
  CHECK(out.n_innovations == records);
  CHECK(out.n_innovations == 2 * in.n_gnss + in.n_mag);
  const double* last = &nav_out[(n - 1) * kNavCols];
  CHECK(last[1] == nav.nav().lat_rad);
  CHECK(last[4] == nav.nav().vel_n.x());
  CHECK(std_out[(n - 1) * kStdCols + kAtt + 2] == std::sqrt(nav.covariance()(kAtt + 2, kAtt + 2)));
}

TEST_CASE("bad batch input is rejected with the array, row and column named") {
  std::vector<double> imu = {0.0, 0, 0, 0, 0, 0, 0, 0.01, 0, 0, 0, 0, 0, 0, 0.005, 0, 0, 0, 0, 0, 0};
  BatchInputs in{imu.data(), 3, nullptr, 0, nullptr, 0};
  CHECK_THROWS_WITH_AS(validate_batch_inputs(in), doctest::Contains("imu: row 2"), std::invalid_argument);
  imu[14] = 0.02;
  imu[16] = NAN;
  CHECK_THROWS_WITH_AS(validate_batch_inputs(in), doctest::Contains("imu: row 2, column 2"), std::invalid_argument);
}

TEST_CASE("an increment variance adds to the attitude and velocity blocks however the step is split") {
  // Stationary and level over one short step, F dt ~ 1e-6: P grows by Q to first order.
  const Mat3 C_nb = Mat3::Identity();
  const double dt = 1.0 / 128.0;
  const Vec3 dtheta = omega_ie_n(kLat) * dt;
  const Vec3 dvel = -gravity_n(kLat, kHeight) * dt;
  const double var_att = 1e-6, var_vel = 4e-4;
  Navigator plain(paper_like_params(), stationary_start(C_nb));
  Navigator whole(paper_like_params(), stationary_start(C_nb));
  Navigator split(paper_like_params(), stationary_start(C_nb));
  plain.push_imu(dt, dtheta, dvel);
  whole.push_imu(dt, dtheta, dvel, var_att, var_vel);
  GnssFix uninformative = fix_at(0.3 * dt);
  uninformative.std_ned_m = Vec3::Constant(1e9);
  uninformative.std_vel_m_s = Vec3::Constant(1e9);
  split.push_gnss(uninformative);
  split.push_imu(dt, dtheta, dvel, var_att, var_vel);
  const StateMat added = whole.covariance() - plain.covariance();
  for (int i = 0; i < 3; ++i) {
    CHECK(added(kAtt + i, kAtt + i) == doctest::Approx(var_att).epsilon(1e-4));
    CHECK(added(kVel + i, kVel + i) == doctest::Approx(var_vel).epsilon(1e-4));
    CHECK(added(kPos + i, kPos + i) < 1e-3 * var_vel);  // only through F dt
    CHECK(added(kGyroBias + i, kGyroBias + i) == 0.0);
  }
  const StateMat split_added = split.covariance() - plain.covariance();
  CHECK((split_added - added).norm() < 1e-3 * added.norm());
  CHECK_THROWS_AS(split.push_imu(2 * dt, dtheta, dvel, -1e-9, 0.0), std::invalid_argument);
  CHECK_THROWS_AS(split.push_imu(2 * dt, dtheta, dvel, 0.0, NAN), std::invalid_argument);
}

TEST_CASE("the batch driver passes each row's increment variance and checks it") {
  std::vector<double> imu, var;
  const double dt = 0.01;
  for (int k = 0; k < 4; ++k) {
    const Vec3 dvel = -gravity_n(kLat, kHeight) * dt;
    imu.insert(imu.end(), {k * dt, 0, 0, 0, dvel(0), dvel(1), k == 0 ? 0.0 : dvel(2)});
    var.insert(var.end(), {1e-6 * k, 1e-4 * k});
  }
  BatchInputs in{imu.data(), 4, nullptr, 0, nullptr, 0, var.data()};
  std::vector<double> nav(4 * kNavCols), sd(4 * kStdCols), cov(4 * kCovBlockCols), bias(4 * kBiasCols);
  BatchOutputs out{nav.data(), sd.data(), cov.data(), bias.data(), nullptr, 0};
  run_batch(paper_like_params(), stationary_start(Mat3::Identity()), in, out);
  Navigator stream(paper_like_params(), stationary_start(Mat3::Identity()));
  for (int k = 1; k < 4; ++k)
    stream.push_imu(k * dt, Vec3::Zero(), Vec3(imu[7 * k + 4], imu[7 * k + 5], imu[7 * k + 6]), var[2 * k],
                    var[2 * k + 1]);
  for (int i = 0; i < kNumStates; ++i) CHECK(sd[3 * kStdCols + i] == std::sqrt(stream.covariance()(i, i)));
  var[5] = -1e-3;
  CHECK_THROWS_WITH_AS(validate_batch_inputs(in), doctest::Contains("imu_increment_var: row 2, column 1"),
                       std::invalid_argument);
}
