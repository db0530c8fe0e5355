// The streaming navigator: closed loop on perfect data, measurement timing, gates, and the
// batch driver against streaming pushes.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "insfusion/batch.hpp"
#include "insfusion/navigator.hpp"
#include "layout15.hpp"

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

struct Increments {
  Vec3 dtheta_b, dvel_b;
};

/// The increments over dt of an IMU at rest at kLat, kHeight with attitude C_nb: the earth's rate
/// and the specific force against gravity, in the body frame.
Increments at_rest(const Mat3& C_nb, double dt) {
  return {C_nb.transpose() * omega_ie_n(kLat) * dt, -C_nb.transpose() * gravity_n(kLat, kHeight) * dt};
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
  Navigator<L15> nav(paper_like_params(), stationary_start(C_nb));
  const double dt = 0.01;
  const auto [dtheta, dvel] = at_rest(C_nb, dt);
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
  Navigator<L15> a(paper_like_params(), stationary_start(C_nb));
  // B: the same IMU data delivered as two half samples around the fix.
  Navigator<L15> b(paper_like_params(), stationary_start(C_nb));
  // C: the fix stamped at the next IMU sample (what rounding to a sample would do).
  Navigator<L15> c(paper_like_params(), stationary_start(C_nb));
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
  Navigator<L15> nav(paper_like_params(), stationary_start(Mat3::Identity()));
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
  Navigator<L15> nav(paper_like_params(), stationary_start(C_nb));
  MagSample mag;
  mag.t_s = 0.0;
  mag.model_n_T = Vec3(15e-6, 1e-6, 50e-6);
  mag.field_b_T = 0.87 * mag.model_n_T;
  nav.push_mag(mag);
  REQUIRE(nav.num_records() == 1);
  CHECK(nav.record(0).status == UpdateStatus::kGatedMagnitude);
  mag.field_b_T = 0.95 * mag.model_n_T;
  nav.push_mag(mag);
  REQUIRE(nav.num_records() == 1);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
}

TEST_CASE("the magnetometer NIS gate rejects a field of the right size pointing the wrong way") {
  FilterParams params = paper_like_params();
  params.mag.nis_gate = 30.0;
  Navigator<L15> nav(params, stationary_start(Mat3::Identity()));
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

namespace {

/// A start for a layout: the 15-state sigmas of stationary_start, then hard_iron_sigma_T for the
/// magnetometer bias, 0.15 uT for the field error.
template <class L>
InitialState start_with_blocks(const Mat3& C_nb, double hard_iron_sigma_T = 0.5e-6) {
  InitialState init = stationary_start(C_nb);
  const CovarianceMatrix P15 = init.P0;
  init.P0 = CovarianceMatrix::Zero(L::kSize, L::kSize);
  init.P0.topLeftCorner(kNumStates, kNumStates) = P15;
  if constexpr (L::kHasMagBias)
    init.P0.template block<3, 3>(at<L::kMagBias>(), at<L::kMagBias>()) =
        Mat3::Identity() * hard_iron_sigma_T * hard_iron_sigma_T;
  if constexpr (L::kHasFieldError)
    init.P0.template block<3, 3>(at<L::kFieldError>(), at<L::kFieldError>()) = Mat3::Identity() * 2.25e-14;
  return init;
}

}  // namespace

TEST_CASE("while the hard iron is not learned only the field strength is fused, widened by its 1-sigma") {
  using L = StateLayout<true, false, false>;
  FilterParams params = paper_like_params();
  params.layout = LayoutFlags{true, false, false};
  params.mag.dip_gate_rad = 10.0 * M_PI / 180.0;
  Navigator<L> nav(params, start_with_blocks<L>(Mat3::Identity(), 5e-6));
  MagSample mag;
  mag.model_n_T = Vec3(15e-6, 1e-6, 50e-6);
  mag.field_b_T = 0.87 * mag.model_n_T;  // 6.8 uT short: within 10 % + 3 x 5 uT
  const Quat q_before = nav.nav().q_nb;
  nav.push_mag(mag);
  CHECK(nav.record(0).kind == MeasurementKind::kMagMagnitude);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
  CHECK(std::isnan(nav.record(0).z(1)));
  CHECK(nav.nav().q_nb.coeffs() == q_before.coeffs());   // the attitude is not touched
  CHECK(nav.estimates().mag_bias_T == Vec3::Zero());     // one direction, one open bin: nothing learned
  // 5 uT is not 5 % of the 15 uT horizontal field: still learning, the dip is not checked yet;
  // a sample turned by 54 deg closes the first bin, which enters the sphere fit
  mag.field_b_T = dcm_from_euler(Vec3(0.0, 0.95, 0.0)).transpose() * mag.model_n_T;
  nav.push_mag(mag);
  CHECK(nav.record(0).kind == MeasurementKind::kMagMagnitude);
  CHECK(nav.nav().q_nb.coeffs() == q_before.coeffs());
  // the hard iron moves (0.57 uT: one bin says little while c, standing for |b|^2, is free)
  CHECK(nav.estimates().mag_bias_T.norm() > 1e-7);
}

TEST_CASE("once the hard iron is learned: the 3-axis block, the magnitude check and the dip check") {
  using L = StateLayout<true, false, false>;
  FilterParams params = paper_like_params();
  params.layout = LayoutFlags{true, false, false};
  params.mag.dip_gate_rad = 10.0 * M_PI / 180.0;
  Navigator<L> nav(params, start_with_blocks<L>(Mat3::Identity(), 0.5e-6));
  MagSample mag;
  mag.model_n_T = Vec3(15e-6, 1e-6, 50e-6);
  mag.field_b_T = 0.86 * mag.model_n_T;  // 7.3 uT short: outside 10 % (5.2 uT) + 3 x 0.5 uT
  nav.push_mag(mag);
  CHECK(nav.record(0).kind == MeasurementKind::kMagnetometer);
  CHECK(nav.record(0).status == UpdateStatus::kGatedMagnitude);
  mag.field_b_T = 0.95 * mag.model_n_T;
  nav.push_mag(mag);
  CHECK(nav.record(0).status == UpdateStatus::kUsed);
  // A field of the model's size dipping 55 deg less than the model's (73 deg): the dip check.
  mag.field_b_T = dcm_from_euler(Vec3(0.0, 0.95, 0.0)).transpose() * mag.model_n_T;
  nav.push_mag(mag);
  CHECK(nav.record(0).status == UpdateStatus::kGatedDip);
}

TEST_CASE("a heading-only magnetometer update never moves roll or pitch") {
  FilterParams params = paper_like_params();
  params.mag.fusion = MagFusion::kHeading;
  const Mat3 C_nb = dcm_from_euler(Vec3(0.05, -0.08, 1.0));
  InitialState init = stationary_start(C_nb);
  init.P0(kAtt + 2, kAtt + 2) = 0.1;  // yaw poorly known, correlated with the tilt below
  init.P0(kAtt, kAtt + 2) = init.P0(kAtt + 2, kAtt) = 0.3 * std::sqrt(0.1 * 4e-4);
  Navigator<L15> nav(params, init);
  MagSample mag;
  mag.model_n_T = Vec3(17e-6, 1e-6, 48e-6);
  mag.field_b_T = dcm_from_euler(Vec3(0.05, -0.08, 1.2)).transpose() * mag.model_n_T;  // yaw 1.2 rad really
  const Vec3 before = euler_from_dcm(nav.nav().q_nb.toRotationMatrix());
  nav.push_mag(mag);
  REQUIRE(nav.record(0).kind == MeasurementKind::kMagHeading);
  REQUIRE(nav.record(0).status == UpdateStatus::kUsed);
  const Vec3 after = euler_from_dcm(nav.nav().q_nb.toRotationMatrix());
  CHECK(std::abs(after.x() - before.x()) < 1e-14);
  CHECK(std::abs(after.y() - before.y()) < 1e-14);
  CHECK(after.z() - before.z() > 0.05);  // yaw moved toward 1.2 rad
  CHECK(std::isnan(nav.record(0).z(1)));
  // The same sample in vector mode does move the tilt through the correlation.
  params.mag.fusion = MagFusion::kVector;
  Navigator<L15> vec(params, init);
  vec.push_mag(mag);
  CHECK(std::abs(euler_from_dcm(vec.nav().q_nb.toRotationMatrix()).x() - before.x()) > 1e-6);
}

namespace {

/// A vehicle at rest with GNSS at 1 Hz and a magnetometer at 100 Hz, in auto fusion with the
/// default gates; run_for adds error_b to the magnetometer for `seconds` and counts what was used.
struct AutoFusionRig {
  using L = StateLayout<true, true, false>;
  Navigator<L> nav;
  MagSample mag;
  double t = 0.0;
  int used_3_axis = 0, used_heading = 0, gated_magnitude = 0;

  static FilterParams params() {
    FilterParams p = paper_like_params();
    p.layout = LayoutFlags{true, true, false};
    p.mag.fusion = MagFusion::kAuto;
    p.mag.nis_gate = 30.0;  // the defaults: 3 dof, and the same tail probability for 1 dof
    p.mag.heading_nis_gate = 23.3;
    p.mag.dip_gate_rad = 10.0 * M_PI / 180.0;
    p.mag.auto_window_s = 2.0;
    return p;
  }
  AutoFusionRig() : nav(params(), start_with_blocks<L>(Mat3::Identity())) { mag.model_n_T = Vec3(17e-6, 1e-6, 48e-6); }

  void run_for(double seconds, const Vec3& error_b) {
    used_3_axis = used_heading = gated_magnitude = 0;
    const Vec3 dtheta = omega_ie_n(kLat) * 0.01, dvel = -gravity_n(kLat, kHeight) * 0.01;
    for (int k = 0; k < int(seconds * 100); ++k) {
      t += 0.01;
      if (k % 100 == 0) nav.push_gnss(fix_at(t));
      nav.push_imu(t, dtheta, dvel);
      mag.t_s = t;
      mag.field_b_T = mag.model_n_T + error_b;
      nav.push_mag(mag);
      for (int i = 0; i < nav.num_records(); ++i) {
        const InnovationRecord& r = nav.record(i);
        used_3_axis += r.kind == MeasurementKind::kMagnetometer && r.status == UpdateStatus::kUsed;
        used_heading += r.kind == MeasurementKind::kMagHeading && r.status == UpdateStatus::kUsed;
        gated_magnitude += r.status == UpdateStatus::kGatedMagnitude;
      }
    }
  }
};

}  // namespace

TEST_CASE("a 20 uT disturbance fails the magnitude check: nothing learned, the magnetometer used again at once") {
  AutoFusionRig rig;
  rig.run_for(5.0, Vec3::Zero());
  const Vec3 hard_iron = rig.nav.estimates().mag_bias_T;
  const Quat q = rig.nav.nav().q_nb;
  rig.run_for(10.0, Vec3(12e-6, -10e-6, 12e-6));  // 20 uT, |m| 32 % up
  CHECK(rig.gated_magnitude == 1000);
  CHECK_FALSE(rig.nav.mag_heading_mode());         // rejected samples leave the auto mode alone
  CHECK((rig.nav.estimates().mag_bias_T - hard_iron).norm() < 1e-12);
  CHECK(q.angularDistance(rig.nav.nav().q_nb) < 2e-4);  // the gyros' drift only
  rig.run_for(1.0, Vec3::Zero());
  CHECK(rig.used_3_axis > 95);
}

TEST_CASE("auto fusion turns to heading under a direction error the chi-square gate rejects, and back") {
  AutoFusionRig rig;
  rig.run_for(5.0, Vec3::Zero());
  CHECK_FALSE(rig.nav.mag_heading_mode());
  // 8 uT east: the strength changes by 1.5 %, the dip by 2.3 deg (both checks pass), the heading by 24 deg
  rig.run_for(10.0, Vec3(0.0, 8e-6, 0.0));
  CHECK(rig.nav.mag_heading_mode());
  CHECK(rig.used_heading == 0);                    // the heading gate rejects it too
  rig.run_for(1.0, Vec3::Zero());
  CHECK(rig.used_heading > 90);                    // the heading is used again at once
  rig.run_for(15.0, Vec3::Zero());
  CHECK_FALSE(rig.nav.mag_heading_mode());         // and the 3-axis fusion after a few windows
  CHECK(rig.used_3_axis > 0);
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
  std::vector<double> nav_out(n * kNavCols), std_out(n * kNumStates), cov(n * kCovBlockCols), bias(n * kBiasCols),
      innov(innovation_capacity(in) * kInnovationCols);
  BatchOutputs out{nav_out.data(), std_out.data(), cov.data(), bias.data(), innov.data(), 0};
  run_batch(params, init, in, out);

  InitialState init_t = init;
  init_t.t_s = imu[0];
  Navigator<L15> nav(params, init_t);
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
  CHECK(std_out[(n - 1) * kNumStates + kAtt + 2] == std::sqrt(nav.covariance()(kAtt + 2, kAtt + 2)));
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
  const auto [dtheta, dvel] = at_rest(C_nb, dt);
  const double var_att = 1e-6, var_vel = 4e-4;
  Navigator<L15> plain(paper_like_params(), stationary_start(C_nb));
  Navigator<L15> whole(paper_like_params(), stationary_start(C_nb));
  Navigator<L15> split(paper_like_params(), stationary_start(C_nb));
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
  std::vector<double> nav(4 * kNavCols), sd(4 * kNumStates), cov(4 * kCovBlockCols), bias(4 * kBiasCols);
  BatchOutputs out{nav.data(), sd.data(), cov.data(), bias.data(), nullptr, 0};
  run_batch(paper_like_params(), stationary_start(Mat3::Identity()), in, out);
  Navigator<L15> stream(paper_like_params(), stationary_start(Mat3::Identity()));
  for (int k = 1; k < 4; ++k)
    stream.push_imu(k * dt, Vec3::Zero(), Vec3(imu[7 * k + 4], imu[7 * k + 5], imu[7 * k + 6]), var[2 * k],
                    var[2 * k + 1]);
  for (int i = 0; i < kNumStates; ++i) CHECK(sd[3 * kNumStates + i] == std::sqrt(stream.covariance()(i, i)));
  var[5] = -1e-3;
  CHECK_THROWS_WITH_AS(validate_batch_inputs(in), doctest::Contains("imu_increment_var: row 2, column 1"),
                       std::invalid_argument);
}

TEST_CASE("a real 50 m GNSS jump: rejected by the gate, then the position resets to the fix (§8a)") {
  const Mat3 C_nb = Mat3::Identity();
  FilterParams params = paper_like_params();
  params.gnss_pos_nis_gate = 30.0;
  params.gnss_vel_nis_gate = 30.0;
  params.gnss_reset_after_s = 5.0;
  Navigator<L15> nav(params, stationary_start(C_nb));
  const double dt = 0.01;
  const auto [dtheta, dvel] = at_rest(C_nb, dt);
  std::vector<UpdateStatus> pos_status;  // one per second from the jump at t = 60 s
  for (int k = 1; k < 8000; ++k) {
    const double t = k * dt;
    nav.push_imu(t, dtheta, dvel);
    if (k % 100 != 0) continue;
    nav.push_gnss(fix_at(t, t >= 60.0 ? 50.0 : 0.0));
    REQUIRE(nav.num_records() == 2);
    CHECK(nav.record(1).status == UpdateStatus::kUsed);  // the velocity never jumped
    if (t >= 60.0) pos_status.push_back(nav.record(0).status);
    if (nav.record(0).status == UpdateStatus::kReset) {
      // The antenna is on the fix; P forgets the position block and keeps the fix's own R.
      CHECK(std::abs((nav.nav().lat_rad - kLat) * (meridian_radius_m(kLat) + kHeight) - 50.0) < 1e-6);
      CHECK(nav.covariance().block<3, 3>(kPos, kPos).isApprox(Mat3::Identity() * 0.25, 1e-12));
      CHECK(nav.covariance().block<3, 12>(kPos, 3).norm() == 0.0);
      CHECK(nav.covariance().block<12, 3>(3, kPos).norm() == 0.0);
    }
  }
  REQUIRE(pos_status.size() == 20);
  for (int i = 0; i < 5; ++i) CHECK(pos_status[i] == UpdateStatus::kGated);  // t = 60 .. 64 s
  CHECK(pos_status[5] == UpdateStatus::kReset);                               // t = 65 s: 5 s of rejections
  for (size_t i = 6; i < pos_status.size(); ++i) CHECK(pos_status[i] == UpdateStatus::kUsed);
}

TEST_CASE("a position-only fix's reset also widens the velocity and accel bias it never checked (§8a)") {
  // The velocity estimate starts 0.5 m/s off north with a 1 cm/s 1-sigma: the filter explains
  // the first fixes with a wrong tilt and accelerometer bias, the position drifts off faster and
  // faster, and the gate rejects every fix. A reset of the position alone leaves what drove the
  // drift in place, and it drifts off again (resets every 9 s). The reset widens the velocity by
  // (2 dz / T)^2 and the accelerometer bias by C_bn diag((2 dz / T^2)^2) C_nb, dz the growth of
  // the innovation over the run of rejections, T its length: the next fixes then find both.
  const Mat3 C_nb = Mat3::Identity();
  FilterParams params = paper_like_params();
  params.gnss_pos_nis_gate = 30.0;
  params.gnss_reset_after_s = 5.0;
  InitialState init = stationary_start(C_nb);
  init.nav.vel_n = Vec3(0.5, 0.0, 0.0);
  init.P0.block<3, 3>(kVel, kVel) = Mat3::Identity() * 1e-4;
  init.P0.block<3, 3>(kPos, kPos) = Mat3::Identity() * 0.01;
  Navigator<L15> nav(params, init);
  const double dt = 0.01;
  const auto [dtheta, dvel] = at_rest(C_nb, dt);
  int resets = 0;
  double run_since_s = NAN;
  Vec3 run_first_z = Vec3::Zero();
  for (int k = 1; k <= 6000; ++k) {
    const double t = k * dt;
    nav.push_imu(t, dtheta, dvel);
    if (k % 100 != 0) continue;
    GnssFix f = fix_at(t);
    f.std_ned_m = Vec3::Constant(0.05);
    f.vel_n = Vec3::Constant(NAN);
    const StateMat P_before = nav.covariance();
    const Mat3 C_nb_hat = nav.nav().q_nb.toRotationMatrix();  // the estimate's; the reset leaves it
    nav.push_gnss(f);
    REQUIRE(nav.num_records() == 1);
    const InnovationRecord& r = nav.record(0);
    if (r.status == UpdateStatus::kUsed) run_since_s = NAN;
    if (r.status == UpdateStatus::kGated && std::isnan(run_since_s)) {
      run_since_s = t;
      run_first_z = r.z;
    }
    if (r.status != UpdateStatus::kReset) continue;
    ++resets;
    const double run_s = t - run_since_s;
    const Vec3 dz = r.z - run_first_z;
    CHECK(std::abs(dz.x()) > 1.0);  // the drift grew over the run
    const StateMat& P = nav.covariance();
    const Mat3 widened_vel = P_before.block<3, 3>(kVel, kVel) + Mat3((2.0 * dz / run_s).cwiseAbs2().asDiagonal());
    const Mat3 widened_ba = P_before.block<3, 3>(kAccelBias, kAccelBias) +
                            C_nb_hat.transpose() * (2.0 * dz / (run_s * run_s)).cwiseAbs2().asDiagonal() * C_nb_hat;
    CHECK((P.block<3, 3>(kVel, kVel) - widened_vel).norm() < 1e-12 * widened_vel.norm());
    CHECK((P.block<3, 3>(kAccelBias, kAccelBias) - widened_ba).norm() < 1e-12 * widened_ba.norm());
    CHECK((P.block<3, 3>(kAtt, kAtt) - P_before.block<3, 3>(kAtt, kAtt)).norm() == 0.0);
    run_since_s = NAN;
  }
  CHECK(resets == 1);                                        // once, and the fixes are used after it
  CHECK(std::abs(nav.nav().vel_n.x()) < 0.02);               // they found the velocity
  CHECK(std::abs((nav.nav().lat_rad - kLat) * 6.4e6) < 0.1);
}

TEST_CASE("isolated GNSS outliers never reset, however long the rejections add up to (§8a)") {
  const Mat3 C_nb = Mat3::Identity();
  FilterParams params = paper_like_params();
  params.gnss_pos_nis_gate = 30.0;
  params.gnss_reset_after_s = 2.0;
  Navigator<L15> nav(params, stationary_start(C_nb));
  const double dt = 0.01;
  const auto [dtheta, dvel] = at_rest(C_nb, dt);
  int gated = 0, reset = 0;
  for (int k = 1; k <= 12000; ++k) {
    const double t = k * dt;
    nav.push_imu(t, dtheta, dvel);
    if (k % 100 != 0) continue;
    const int second = k / 100;
    const bool outlier = second > 30 && second % 2 == 0;  // every other fix 40 m off
    nav.push_gnss(fix_at(t, outlier ? 40.0 : 0.0));
    gated += nav.record(0).status == UpdateStatus::kGated;
    reset += nav.record(0).status == UpdateStatus::kReset;
  }
  CHECK(gated == 45);
  CHECK(reset == 0);
  CHECK(std::abs(nav.nav().lat_rad - kLat) * 6.4e6 < 0.1);
}
