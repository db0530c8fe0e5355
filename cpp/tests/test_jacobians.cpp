// Every block of F and every H against numerical Jacobians of the nonlinear models
// (docs/algorithm.md §0, §0.1, §4, §5), for every state layout. The error state is injected
// exactly as it is defined:
//   lat_hat = lat + dr_N/(M+h), lon_hat = lon + dr_E/((N+h) cos lat), h_hat = h - dr_D,
//   v_hat = v + dv, C_hat = exp(-[phi x]) C,
//   sensors used = true + residual: omega = omega_true + x_bg + diag(omega_true) x_sg (likewise f),
//   m_used = C_bn m_true + x_mb, and the filter's field m_n_hat = m_true - x_fe.
#include <doctest/doctest.h>

#include <cmath>

#include "insfusion/error_model.hpp"
#include "insfusion/kalman.hpp"
#include "insfusion/measurements.hpp"

using namespace insfusion;

namespace {

struct Truth {
  double lat = 0.785, lon = 0.4, h = 300.0;
  Vec3 v = Vec3(15.0, -12.0, 1.5);
  Mat3 C = dcm_from_euler(Vec3(0.09, -0.05, 2.1));
  Vec3 omega_ib_b = Vec3(0.02, -0.01, 0.15);
  Vec3 f_b = Vec3(0.8, -0.3, -9.7);
  Vec3 field_n_T = Vec3(18e-6, 1.5e-6, 47e-6);
};

/// The hat state displaced from the truth by the error x; position kept as offsets from the
/// truth so that no large numbers are subtracted.
struct Perturbed {
  double dlat, dlon, dh;  // hat minus true
  Vec3 v;
  Mat3 C;
  Vec3 omega_ib_b, f_b;   // what the INS uses
  Vec3 m_used_b;          // the compensated magnetometer sample
  Vec3 m_n_hat;           // the filter's field
};

template <class L>
Perturbed perturb(const Truth& t, const typename L::Vec& x) {
  const double rm = meridian_radius_m(t.lat) + t.h, rn = prime_vertical_radius_m(t.lat) + t.h;
  Perturbed p;
  p.dlat = x(L::kPos) / rm;
  p.dlon = x(L::kPos + 1) / (rn * std::cos(t.lat));
  p.dh = -x(L::kPos + 2);
  p.v = t.v + x.template segment<3>(L::kVel);
  p.C = quat_from_rotvec(-x.template segment<3>(L::kAtt)).toRotationMatrix() * t.C;
  p.omega_ib_b = t.omega_ib_b + x.template segment<3>(L::kGyroBias);
  p.f_b = t.f_b + x.template segment<3>(L::kAccelBias);
  p.m_used_b = t.C.transpose() * t.field_n_T;
  p.m_n_hat = t.field_n_T;
  if constexpr (L::kHasScaleFactors) {
    p.omega_ib_b += t.omega_ib_b.cwiseProduct(x.template segment<3>(at<L::kGyroScale>()));
    p.f_b += t.f_b.cwiseProduct(x.template segment<3>(at<L::kAccelScale>()));
  }
  if constexpr (L::kHasMagBias) p.m_used_b += x.template segment<3>(at<L::kMagBias>());
  if constexpr (L::kHasFieldError) p.m_n_hat -= x.template segment<3>(at<L::kFieldError>());
  return p;
}

struct Rates {
  double lat, lon, h;
  Vec3 v;
  Mat3 C;
};

/// The continuous INS equations: lat' = vN/(M+h), lon' = vE/((N+h) cos lat), h' = -vD,
/// v' = C f + g - (2 w_ie + w_en) x v, C' = C [w_ib x] - [w_in x] C.
Rates ins_rates(double lat, double h, const Vec3& v, const Mat3& C, const Vec3& omega_ib_b, const Vec3& f_b) {
  const double rm = meridian_radius_m(lat) + h, rn = prime_vertical_radius_m(lat) + h;
  const Vec3 w_ie = omega_ie_n(lat), w_en = omega_en_n(lat, h, v);
  Rates r;
  r.lat = v.x() / rm;
  r.lon = v.y() / (rn * std::cos(lat));
  r.h = -v.z();
  r.v = C * f_b + gravity_n(lat, h) - (2.0 * w_ie + w_en).cross(v);
  r.C = C * skew(omega_ib_b) - skew(w_ie + w_en) * C;
  return r;
}

Vec3 vee(const Mat3& S) { return Vec3(S(2, 1) - S(1, 2), S(0, 2) - S(2, 0), S(1, 0) - S(0, 1)) / 2.0; }

/// Time derivative of the navigation error (dr, dv, phi) by the chain rule on its definition,
/// both states following the nonlinear equations.
template <class L>
Eigen::Matrix<double, 9, 1> error_rate(const Truth& t, const typename L::Vec& x) {
  const Perturbed p = perturb<L>(t, x);
  const Rates rt = ins_rates(t.lat, t.h, t.v, t.C, t.omega_ib_b, t.f_b);
  const Rates rh = ins_rates(t.lat + p.dlat, t.h + p.dh, p.v, p.C, p.omega_ib_b, p.f_b);
  const double M = meridian_radius_m(t.lat), N = prime_vertical_radius_m(t.lat);
  const double dM_dlat = 3.0 * wgs84::kE2 * std::sin(t.lat) * std::cos(t.lat) * M /
                         (1.0 - wgs84::kE2 * std::sin(t.lat) * std::sin(t.lat));
  const double dN_dlat = wgs84::kE2 * std::sin(t.lat) * std::cos(t.lat) * N /
                         (1.0 - wgs84::kE2 * std::sin(t.lat) * std::sin(t.lat));
  Eigen::Matrix<double, 9, 1> e;
  // dr_N = dlat (M + h), dr_E = dlon (N + h) cos lat, dr_D = -dh, differentiated in time.
  e(0) = (rh.lat - rt.lat) * (M + t.h) + p.dlat * (dM_dlat * rt.lat + rt.h);
  e(1) = (rh.lon - rt.lon) * (N + t.h) * std::cos(t.lat) +
         p.dlon * ((dN_dlat * rt.lat + rt.h) * std::cos(t.lat) - (N + t.h) * std::sin(t.lat) * rt.lat);
  e(2) = -(rh.h - rt.h);
  e.segment<3>(3) = rh.v - rt.v;
  // exp(-[phi x]) = C_hat C^T, so to first order [phi' x] = -d/dt (C_hat C^T).
  const Mat3 dE = rh.C * t.C.transpose() + p.C * rt.C.transpose();
  e.segment<3>(6) = -vee(dE);
  return e;
}

ImuNoise noise() {
  ImuNoise n;
  n.gyro_markov_time_s = 1800.0;
  n.accel_markov_time_s = 900.0;
  n.scale_time_s = 7200.0;
  return n;
}

MagErrorModel mag_errors() {
  MagErrorModel m;
  m.bias_time_s = 5e4;
  m.field_time_s = 2400.0;
  return m;
}

NavState nav_of(const Truth& t) {
  NavState s;
  s.lat_rad = t.lat;
  s.lon_rad = t.lon;
  s.height_m = t.h;
  s.vel_n = t.v;
  s.q_nb = Quat(t.C);
  return s;
}

NavState nav_of(const Truth& t, const Perturbed& p) {
  NavState s = nav_of(t);
  s.lat_rad += p.dlat;
  s.lon_rad += p.dlon;
  s.height_m += p.dh;
  s.vel_n = p.v;
  s.q_nb = Quat(p.C);
  return s;
}

/// Perturbation sizes per state: large enough to beat rounding, small enough to stay linear.
template <class L>
double step_for(int j) {
  if (j < L::kVel) return 10.0;
  if (j < L::kAtt) return 0.01;
  if (j < L::kGyroBias) return 1e-5;
  if (j < L::kAccelBias) return 1e-6;
  if (j < kBaseStates) return 1e-3;
  if (j >= L::kMagBias && L::kHasMagBias && j < L::kMagBias + 3) return 1e-8;        // tesla
  if (j >= L::kFieldError && L::kHasFieldError && j < L::kFieldError + 3) return 1e-8;
  return 1e-4;                                                                       // scale factors
}

template <class L>
typename L::Vec unit(int j) {
  typename L::Vec x = L::Vec::Zero();
  x(j) = step_for<L>(j);
  return x;
}

/// Central differences of a function of the hat state over every state.
template <class L, int M, typename Fn>
Eigen::Matrix<double, M, L::kSize> numerical_jacobian(Fn fn_of_x) {
  Eigen::Matrix<double, M, L::kSize> J;
  for (int j = 0; j < L::kSize; ++j)
    J.col(j) = (fn_of_x(unit<L>(j)) - fn_of_x(-unit<L>(j))) / (2.0 * step_for<L>(j));
  return J;
}

// Every layout of docs/algorithm.md §0.1.
#define LAYOUTS                                                                                             \
  StateLayout<false, false, false>, StateLayout<true, false, false>, StateLayout<false, true, false>,      \
      StateLayout<true, true, false>, StateLayout<false, false, true>, StateLayout<true, false, true>,    \
      StateLayout<false, true, true>, StateLayout<true, true, true>

}  // namespace

TEST_CASE_TEMPLATE("F matches the numerical Jacobian of the nonlinear error dynamics", L, LAYOUTS) {
  const Truth t;
  typename L::Mat F;
  typename L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  const auto F_num = numerical_jacobian<L, 9>([&](const typename L::Vec& x) { return error_rate<L>(t, x); });
  // The model holds the radii and gravity's latitude dependence constant in the perturbation
  // (docs/algorithm.md §4) and uses 2 gamma / R for the height gradient of gravity. Those
  // dropped terms are O(e2) ~ 1 % of the transport-rate terms they sit beside, so each entry
  // may differ from the numerical one by 2 % of the largest entry of its 3x3 block, plus the
  // gravity terms: d gamma/d lat / R ~ 8e-9 s^-2 and the 0.3 % of the 2 gamma / R gradient.
  // The scale-factor columns are linear in x (no dropped term): the same rule holds them tightly.
  for (int bi = 0; bi < 3; ++bi) {
    for (int bj = 0; bj < L::kSize / 3; ++bj) {
      const Mat3 num = F_num.template block<3, 3>(3 * bi, 3 * bj);
      const Mat3 model = F.template block<3, 3>(3 * bi, 3 * bj);
      // The gravity row of the velocity-position block is checked on its own (below), so that
      // its 3e-6 s^-2 does not hide the 1e-10 Coriolis-perturbation terms beside it.
      const bool gravity_block = bi == 1 && bj == 0;
      const double scale = gravity_block ? num.topRows<2>().cwiseAbs().maxCoeff() : num.cwiseAbs().maxCoeff();
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          double tol = 0.02 * scale + 1e-13;
          if (gravity_block && i == 2) tol += 2e-8;
          INFO("layout n = " << L::kSize << ", block (" << bi << "," << bj << ") entry (" << i << "," << j
                             << "): model " << model(i, j) << " numerical " << num(i, j));
          CHECK(std::abs(model(i, j) - num(i, j)) <= tol);
        }
    }
  }
  // Gauss-Markov rows: x' = -x / T, nothing else.
  const auto decays = [&](int b, double time_s) {
    INFO("Gauss-Markov block at " << b);
    CHECK((F.template block<3, 3>(b, b) + Mat3::Identity() / time_s).norm() < 1e-18);
    CHECK(F.template middleRows<3>(b).norm() == doctest::Approx(std::sqrt(3.0) / time_s));
  };
  decays(L::kGyroBias, 1800.0);
  decays(L::kAccelBias, 900.0);
  if constexpr (L::kHasMagBias) decays(at<L::kMagBias>(), 5e4);
  if constexpr (L::kHasFieldError) decays(at<L::kFieldError>(), 2400.0);
  if constexpr (L::kHasScaleFactors) {
    decays(at<L::kGyroScale>(), 7200.0);
    decays(at<L::kAccelScale>(), 7200.0);
  }
  // The magnetometer blocks do not drive the navigation error.
  if constexpr (L::kHasMagBias) CHECK(F.template block<9, 3>(0, at<L::kMagBias>()).norm() == 0.0);
  if constexpr (L::kHasFieldError) CHECK(F.template block<9, 3>(0, at<L::kFieldError>()).norm() == 0.0);
}

TEST_CASE("the transport-rate terms of F are checked tightly where no term is dropped") {
  // At the equator moving due north the dropped e2 terms vanish in the position rows
  // (dM/dlat = 0 at lat 0), so the position block must match to rounding.
  using L = Layout15;
  Truth t;
  t.lat = 0.0;
  t.v = Vec3(20.0, 0.0, 0.0);
  L::Mat F;
  L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  for (int j = 0; j < L::kAtt; ++j) {
    const Vec3 num = (error_rate<L>(t, unit<L>(j)) - error_rate<L>(t, -unit<L>(j))).head<3>() / (2.0 * step_for<L>(j));
    CHECK((F.block<3, 1>(L::kPos, j) - num).norm() < 1e-10 * (1.0 + F.block<3, 1>(L::kPos, j).norm()));
  }
}

TEST_CASE_TEMPLATE("G maps sensor noise into the velocity and attitude errors and drives every Gauss-Markov block", L,
                   LAYOUTS) {
  const Truth t;
  typename L::Mat F;
  typename L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  // Accelerometer noise enters exactly like an accelerometer bias, gyro noise like a gyro bias.
  CHECK((G.template block<9, 3>(0, L::kNoiseAccel) - F.template block<9, 3>(0, L::kAccelBias)).norm() == 0.0);
  CHECK((G.template block<9, 3>(0, L::kNoiseGyro) - F.template block<9, 3>(0, L::kGyroBias)).norm() == 0.0);
  for (int b = L::kGyroBias; b < L::kSize; b += 3) {
    INFO("block at " << b);
    CHECK((G.template block<3, 3>(b, L::noise_of(b)) - Mat3::Identity()).norm() == 0.0);
    CHECK(G.template middleRows<3>(b).norm() == doctest::Approx(std::sqrt(3.0)));
  }
  // Every noise drives exactly one block: G has no column left empty.
  for (int w = 0; w < L::kNumNoises; ++w) CHECK(G.col(w).norm() > 0.0);
}

TEST_CASE_TEMPLATE("noise densities: white sigma^2 / fs, Gauss-Markov 2 sigma^2 / T per block", L, LAYOUTS) {
  ImuNoise n = noise();
  n.gyro_white_rad_s = 2e-3;
  n.gyro_scale_sigma = 5e-4;
  n.accel_scale_sigma = 1e-3;
  MagErrorModel m = mag_errors();
  m.field_sigma_T = Vec3(100e-9, 80e-9, 120e-9);
  const typename L::NoiseVec q = noise_densities<L>(n, m);
  CHECK(q(L::kNoiseGyro) == doctest::Approx(4e-6 / 100.0));
  if constexpr (L::kHasMagBias) CHECK(q(L::noise_of(at<L::kMagBias>())) == doctest::Approx(2e-10 / 5e4));
  if constexpr (L::kHasFieldError)
    CHECK(q(L::noise_of(at<L::kFieldError>()) + 2) == doctest::Approx(2.0 * 120e-9 * 120e-9 / 2400.0));
  if constexpr (L::kHasScaleFactors) {
    CHECK(q(L::noise_of(at<L::kGyroScale>())) == doctest::Approx(2.0 * 25e-8 / 7200.0));
    CHECK(q(L::noise_of(at<L::kAccelScale>()) + 1) == doctest::Approx(2e-6 / 7200.0));
  }
}

namespace {

/// The fix and the lever arm for the GNSS tests: the "measurements" are the models evaluated at
/// the truth, so z(x = 0) = 0.
struct GnssCase {
  Vec3 lever_b = Vec3(1.2, -0.4, -0.8);
  GnssFix fix;
};

GnssCase gnss_case(const Truth& t) {
  using L = Layout15;
  GnssCase c;
  const NavState s = nav_of(t);
  const Vec3 lever_n = s.q_nb * c.lever_b;
  const double rm = meridian_radius_m(t.lat) + t.h, rn = prime_vertical_radius_m(t.lat) + t.h;
  c.fix.lat_rad = t.lat + lever_n.x() / rm;
  c.fix.lon_rad = t.lon + lever_n.y() / (rn * std::cos(t.lat));
  c.fix.height_m = t.h - lever_n.z();
  c.fix.vel_n = Vec3::Zero();
  c.fix.vel_n = gnss_velocity_block<L>(s, c.lever_b, t.omega_ib_b, c.fix).z;  // z = v_ant - 0
  return c;
}

}  // namespace

TEST_CASE_TEMPLATE("each measurement H matches the numerical Jacobian of its model", L, LAYOUTS) {
  const Truth t;
  const GnssCase g = gnss_case(t);
  const typename L::Vec zero = L::Vec::Zero();
  const Perturbed none = perturb<L>(t, zero);
  const NavState at_truth = nav_of(t, none);

  SUBCASE("GNSS position with lever arm") {
    const auto fn = [&](const typename L::Vec& x) {
      return Vec3(gnss_position_block<L>(nav_of(t, perturb<L>(t, x)), g.lever_b, g.fix).z);
    };
    CHECK(fn(zero).norm() < 1e-6);  // lever arm placed the fix exactly (to the radius approximation)
    const auto H = gnss_position_block<L>(at_truth, g.lever_b, g.fix).H;
    CHECK((H - numerical_jacobian<L, 3>(fn)).cwiseAbs().maxCoeff() < 1e-6);
  }
  SUBCASE("GNSS velocity with lever arm and body rate") {
    const auto fn = [&](const typename L::Vec& x) {
      const Perturbed p = perturb<L>(t, x);
      return Vec3(gnss_velocity_block<L>(nav_of(t, p), g.lever_b, p.omega_ib_b, g.fix).z);
    };
    CHECK(fn(zero).norm() < 1e-12);
    const auto H = gnss_velocity_block<L>(at_truth, g.lever_b, t.omega_ib_b, g.fix).H;
    const auto Hn = numerical_jacobian<L, 3>(fn);
    // The model omits the dependence of the lever-arm term on omega_in's perturbation by dr and
    // dv (|l_b| / R ~ 2e-7 per m/s): allowed in the position and velocity columns only.
    INFO("H - numerical:\n" << (H - Hn));
    constexpr int kRest = L::kSize - L::kAtt;
    CHECK((H.template block<3, kRest>(0, L::kAtt) - Hn.template block<3, kRest>(0, L::kAtt)).cwiseAbs().maxCoeff() <
          1e-9);
    CHECK((H.template block<3, 3>(0, L::kVel) - Hn.template block<3, 3>(0, L::kVel)).cwiseAbs().maxCoeff() <
          5.0 * g.lever_b.norm() / 6.3e6);
    CHECK(Hn.template block<3, 3>(0, L::kPos).cwiseAbs().maxCoeff() <
          5.0 * g.lever_b.norm() * (7.3e-5 + 20.0 / 6.3e6) / 6.3e6);
    if constexpr (L::kHasScaleFactors) CHECK(H.template block<3, 3>(0, at<L::kGyroScale>()).norm() > 1e-3);
  }
  SUBCASE("magnetometer, 3-axis") {
    const auto fn = [&](const typename L::Vec& x) {
      const Perturbed p = perturb<L>(t, x);
      return Vec3(magnetometer_block<L>(nav_of(t, p), p.m_used_b, p.m_n_hat, 0.4e-6, nav_of(t, p).q_nb).z);
    };
    CHECK(fn(zero).norm() < 1e-18);
    const auto H = magnetometer_block<L>(at_truth, none.m_used_b, none.m_n_hat, 0.4e-6, at_truth.q_nb).H;
    // Entries ~5e-5 T/rad and ~1 (T/T); the model is exactly linear in x_mb and x_fe, and the
    // central difference of the rotation is exact to O(phi^2) ~ 1e-10 relative.
    CHECK((H - numerical_jacobian<L, 3>(fn)).cwiseAbs().maxCoeff() < 1e-10);
  }
  SUBCASE("magnetometer, heading only") {
    const auto fn = [&](const typename L::Vec& x) {
      const Perturbed p = perturb<L>(t, x);
      return Eigen::Matrix<double, 1, 1>(
          magnetometer_heading_block<L>(nav_of(t, p), p.m_used_b, p.m_n_hat, 0.4e-6, Vec3::Zero(), nav_of(t, p).q_nb).z);
    };
    CHECK(std::abs(fn(zero)(0)) < 1e-12);
    const auto H = magnetometer_heading_block<L>(at_truth, none.m_used_b, none.m_n_hat, 0.4e-6, Vec3::Zero(), at_truth.q_nb).H;
    const auto Hn = numerical_jacobian<L, 1>(fn);
    INFO("H:\n" << H << "\nnumerical:\n" << Hn);
    // Attitude entries ~1 rad/rad, field entries ~5e4 rad/T: 1e-6 relative to each.
    CHECK((H - Hn).template segment<3>(L::kAtt).cwiseAbs().maxCoeff() < 1e-6);
    CHECK(std::abs(H(0, L::kAtt + 2) + 1.0) < 1e-12);  // a yaw error is the heading innovation
    if constexpr (L::kHasMagBias)
      CHECK((H - Hn).template segment<3>(at<L::kMagBias>()).cwiseAbs().maxCoeff() < 1e-6 * 5e4);
    if constexpr (L::kHasFieldError)
      CHECK((H - Hn).template segment<3>(at<L::kFieldError>()).cwiseAbs().maxCoeff() < 1e-6 * 5e4);
    CHECK((H - Hn).template head<9>().norm() < 1e-6);   // and nothing on position or velocity
  }
}

TEST_CASE("the heading block's R: noise over the horizontal field, plus the declination variance without a field state") {
  const Truth t;
  const NavState s = nav_of(t);
  const Vec3 m_b = t.C.transpose() * t.field_n_T;
  const Vec3 sigma_field(137e-9, 89e-9, 141e-9);
  const double mh2 = t.field_n_T.head<2>().squaredNorm();
  const auto with_state = magnetometer_heading_block<StateLayout<true, true, false>>(s, m_b, t.field_n_T, 0.4e-6, sigma_field, s.q_nb);
  CHECK(with_state.r(0) == doctest::Approx(0.16e-12 / mh2).epsilon(1e-12));
  const auto without = magnetometer_heading_block<Layout15>(s, m_b, t.field_n_T, 0.4e-6, sigma_field, s.q_nb);
  // var(D) = (m_E^2 s_N^2 + m_N^2 s_E^2) / mh2^2: the declination's variance from the field's.
  const double m_n = t.field_n_T.x(), m_e = t.field_n_T.y();
  const double var_decl = (m_e * m_e * 137e-9 * 137e-9 + m_n * m_n * 89e-9 * 89e-9) / (mh2 * mh2);
  CHECK(without.r(0) == doctest::Approx(0.16e-12 / mh2 + var_decl).epsilon(1e-12));
}

TEST_CASE_TEMPLATE("the block-diagonal process noise equals G Qc G^T dt for every layout", L, LAYOUTS) {
  const Truth t;
  typename L::Mat F;
  typename L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  typename L::NoiseVec qc;
  for (int i = 0; i < qc.size(); ++i) qc(i) = 1e-6 * (1.0 + 0.1 * i);   // a different density on every axis
  const typename L::Mat dense = process_noise(G, qc, 0.01);
  const typename L::Mat blocks = block_process_noise<L>(G, qc, 0.01);
  CHECK((blocks - dense).cwiseAbs().maxCoeff() <= 1e-15 * dense.cwiseAbs().maxCoeff());
  CHECK(dense.cwiseAbs().maxCoeff() > 0.0);
}

TEST_CASE_TEMPLATE("F X over the navigation rows' nonzero columns equals the dense product", L, LAYOUTS) {
  const Truth t;
  typename L::Mat F;
  typename L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  const typename L::Mat X = L::Mat::Random();
  const typename L::Mat dense = F * X;
  const typename L::Mat fast = error_model_times<L::kSize, kBaseStates, L::kDynamicsTrail>(F, X);
  CHECK((fast - dense).cwiseAbs().maxCoeff() <= 1e-14 * dense.cwiseAbs().maxCoeff());
}

TEST_CASE_TEMPLATE("Phi and Phi P Phi^T + Qd through F's structure equal the dense products, first and second order", L,
                   LAYOUTS) {
  const Truth t;
  typename L::Mat F;
  typename L::NoiseInput G;
  error_model_jacobians<L>(nav_of(t), t.f_b, t.omega_ib_b, noise(), mag_errors(), F, G);
  const double T = 0.1;   // a covariance interval (§8c): (F T)^2 matters
  const typename L::Mat dense_phi = transition_matrix(F, T, true);
  const typename L::Mat phi = second_order_transition<L::kSize, kBaseStates, L::kDynamicsTrail>(F, T);
  CHECK((phi - dense_phi).cwiseAbs().maxCoeff() <= 1e-14 * dense_phi.cwiseAbs().maxCoeff());
  CHECK((0.5 * (F * T) * (F * T)).cwiseAbs().maxCoeff() > 1e-9);   // the second-order term is not negligible here
  const typename L::Mat A = L::Mat::Random();
  const typename L::Mat P0 = A * A.transpose() + L::Mat::Identity();
  const typename L::Mat Q = block_process_noise<L>(G, noise_densities<L>(noise(), mag_errors()), T);
  typename L::Mat expected = P0;
  kalman_predict(expected, dense_phi, typename L::Mat(0.5 * (dense_phi * Q * dense_phi.transpose() + Q)));
  typename L::Mat P = P0;
  kalman_predict_trapezoidal<L::kSize, kBaseStates, L::kDynamicsTrail>(P, phi, Q);
  CHECK((P - expected).cwiseAbs().maxCoeff() <= 1e-13 * expected.cwiseAbs().maxCoeff());
  CHECK((P - P.transpose()).cwiseAbs().maxCoeff() == 0.0);   // the lower triangle is mirrored over the block left out
  // The first-order prediction (Phi = I + F T) through the same structured products.
  const typename L::Mat dense_phi1 = transition_matrix(F, T, false);
  typename L::Mat expected1 = P0;
  kalman_predict(expected1, dense_phi1, typename L::Mat(0.5 * (dense_phi1 * Q * dense_phi1.transpose() + Q)));
  typename L::Mat P1 = P0;
  kalman_predict_first_order<L::kSize, kBaseStates, L::kDynamicsTrail>(P1, F, T, Q);
  CHECK((P1 - expected1).cwiseAbs().maxCoeff() <= 1e-13 * expected1.cwiseAbs().maxCoeff());
  CHECK((P1 - expected).cwiseAbs().maxCoeff() > 1e-9 * expected.cwiseAbs().maxCoeff());   // the two orders differ here
}
