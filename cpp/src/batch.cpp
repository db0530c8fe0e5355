// The batch driver and free inertial navigation over row-major arrays (see batch.hpp).
#include "insfusion/batch.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace insfusion {
namespace {

GnssFix gnss_fix_from_row(const double* g) {
  GnssFix f;
  f.t_s = g[0];
  f.lat_rad = g[1];
  f.lon_rad = g[2];
  f.height_m = g[3];
  f.vel_n = Vec3(g[4], g[5], g[6]);
  f.std_ned_m = Vec3(g[7], g[8], g[9]);
  f.std_vel_m_s = Vec3(g[10], g[11], g[12]);
  return f;
}

MagSample mag_sample_from_row(const double* m) {
  MagSample s;
  s.t_s = m[0];
  s.field_b_T = Vec3(m[1], m[2], m[3]);
  s.model_n_T = Vec3(m[4], m[5], m[6]);
  return s;
}

/// One navigation row: t, lat, lon, h, vN, vE, vD, roll, pitch, yaw.
void write_nav_row(double t_s, const NavState& s, double* r) {
  const Vec3 rpy = euler_from_dcm(s.q_nb.toRotationMatrix());
  r[0] = t_s;
  r[1] = s.lat_rad;
  r[2] = s.lon_rad;
  r[3] = s.height_m;
  for (int i = 0; i < 3; ++i) r[4 + i] = s.vel_n(i);
  for (int i = 0; i < 3; ++i) r[7 + i] = rpy(i);
}

/// Write the navigator's state into row k of the outputs.
template <class L>
void write_state_row(const Navigator<L>& nav, std::size_t k, BatchOutputs& out) {
  write_nav_row(nav.time_s(), nav.nav(), out.nav + k * kNavCols);
  const auto& P = nav.covariance();
  for (int i = 0; i < L::kSize; ++i) out.std_dev[k * L::kSize + i] = std::sqrt(std::max(P(i, i), 0.0));
  double* c = out.cov_blocks + k * kCovBlockCols;
  for (int b = 0; b < 3; ++b)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) c[9 * b + 3 * i + j] = P(3 * b + i, 3 * b + j);
  const SensorEstimates& e = nav.estimates();
  for (int i = 0; i < 3; ++i) out.bias[k * kBiasCols + i] = e.gyro_bias_rad_s(i);
  for (int i = 0; i < 3; ++i) out.bias[k * kBiasCols + 3 + i] = e.accel_bias_m_s2(i);
  constexpr int kExtra = L::kSize - kBaseStates;
  if constexpr (kExtra > 0) {
    double* x = out.extra + k * kExtra;
    const auto put = [&x](const Vec3& v) {
      for (int i = 0; i < 3; ++i) *x++ = v(i);
    };
    if constexpr (L::kHasMagBias) put(e.mag_bias_T);
    if constexpr (L::kHasFieldError) put(e.field_error_T);
    if constexpr (L::kHasScaleFactors) {
      put(e.gyro_scale);
      put(e.accel_scale);
    }
  }
}

template <class L>
void drain_records(const Navigator<L>& nav, BatchOutputs& out) {
  for (int i = 0; i < nav.num_records(); ++i) {
    const InnovationRecord& rec = nav.record(i);
    double* r = out.innovations + out.n_innovations * kInnovationCols;
    r[0] = rec.t_s;
    r[1] = static_cast<double>(rec.kind);
    r[2] = static_cast<double>(rec.status);
    for (int j = 0; j < 3; ++j) r[3 + j] = rec.z(j);
    for (int j = 0; j < 3; ++j) r[6 + j] = rec.s_diag(j);
    r[9] = rec.nis;
    ++out.n_innovations;
  }
}

}  // namespace

void validate_batch_inputs(const BatchInputs& in) {
  auto check_finite = [](const char* name, const double* a, std::size_t rows, int cols, int first_optional) {
    for (std::size_t i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j)
        if (!std::isfinite(a[i * cols + j]) && (j < first_optional || !std::isnan(a[i * cols + j])))
          throw std::invalid_argument(std::string(name) + ": row " + std::to_string(i) + ", column " +
                                      std::to_string(j) + ": expected a finite number");
  };
  auto check_time = [](const char* name, const double* a, std::size_t rows, int cols, bool strictly) {
    for (std::size_t i = 1; i < rows; ++i) {
      const double dt = a[i * cols] - a[(i - 1) * cols];
      if (strictly ? !(dt > 0.0) : !(dt >= 0.0))
        throw std::invalid_argument(std::string(name) + ": row " + std::to_string(i) + ": time " +
                                    std::to_string(a[i * cols]) + " does not come after row " +
                                    std::to_string(i - 1) + " (time must increase)");
    }
  };
  if (in.n_imu < 1) throw std::invalid_argument("imu: expected at least one row");
  check_finite("imu", in.imu, in.n_imu, kImuCols, kImuCols);
  check_time("imu", in.imu, in.n_imu, kImuCols, true);
  if (in.imu_increment_var) {
    check_finite("imu_increment_var", in.imu_increment_var, in.n_imu, kImuVarCols, kImuVarCols);
    for (std::size_t i = 0; i < in.n_imu * kImuVarCols; ++i)
      if (in.imu_increment_var[i] < 0.0)
        throw std::invalid_argument("imu_increment_var: row " + std::to_string(i / kImuVarCols) + ", column " +
                                    std::to_string(i % kImuVarCols) + ": expected a variance >= 0");
  }
  // GNSS: velocity columns may be NaN (absent); a velocity std is needed only with a velocity.
  check_finite("gnss", in.gnss, in.n_gnss, kGnssCols, 4);
  for (std::size_t i = 0; i < in.n_gnss; ++i) {
    const double* g = in.gnss + i * kGnssCols;
    for (int j = 7; j < 10; ++j)
      if (!(g[j] > 0.0))
        throw std::invalid_argument("gnss: row " + std::to_string(i) + ", column " + std::to_string(j) +
                                    ": expected a positive position 1-sigma");
    const bool has_vel = std::isfinite(g[4]) && std::isfinite(g[5]) && std::isfinite(g[6]);
    if (!has_vel && !(std::isnan(g[4]) && std::isnan(g[5]) && std::isnan(g[6])))
      throw std::invalid_argument("gnss: row " + std::to_string(i) +
                                  ", columns 4-6: expected a finite velocity or NaN in all three (absent)");
    for (int j = 10; j < 13 && has_vel; ++j)
      if (!(g[j] > 0.0))
        throw std::invalid_argument("gnss: row " + std::to_string(i) + ", column " + std::to_string(j) +
                                    ": expected a positive velocity 1-sigma");
  }
  check_time("gnss", in.gnss, in.n_gnss, kGnssCols, false);
  check_finite("mag", in.mag, in.n_mag, kMagCols, kMagCols);
  check_time("mag", in.mag, in.n_mag, kMagCols, false);
}

namespace {

template <class L>
void run_batch_in(const FilterParams& params, InitialState init, const BatchInputs& in, BatchOutputs& out) {
  init.t_s = in.imu[0];
  Navigator<L> nav(params, init);
  out.n_innovations = 0;
  const double tol = params.time_tolerance_s;
  std::size_t ig = 0, im = 0;
  auto push_until = [&](double t_limit) {
    for (; ig < in.n_gnss && in.gnss[ig * kGnssCols] <= t_limit; ++ig) {
      nav.push_gnss(gnss_fix_from_row(in.gnss + ig * kGnssCols));
      drain_records(nav, out);
    }
    if (!params.mag.use) return;
    for (; im < in.n_mag && in.mag[im * kMagCols] <= t_limit; ++im) {
      nav.push_mag(mag_sample_from_row(in.mag + im * kMagCols));
      drain_records(nav, out);
    }
  };
  push_until(in.imu[0] + tol);
  write_state_row(nav, 0, out);
  for (std::size_t k = 1; k < in.n_imu; ++k) {
    const double* row = in.imu + k * kImuCols;
    push_until(row[0] + tol);
    const double* var = in.imu_increment_var ? in.imu_increment_var + k * kImuVarCols : nullptr;
    nav.push_imu(row[0], Vec3(row[1], row[2], row[3]), Vec3(row[4], row[5], row[6]), var ? var[0] : 0.0,
                 var ? var[1] : 0.0);
    drain_records(nav, out);
    write_state_row(nav, k, out);
  }
}

}  // namespace

void run_batch(const FilterParams& params, const InitialState& init, const BatchInputs& in, BatchOutputs& out) {
  validate_batch_inputs(in);
  if (state_size(params.layout) > kBaseStates && out.extra == nullptr)
    throw std::invalid_argument("run_batch: this state layout needs the extra output buffer");
  with_layout(params.layout, [&](auto layout) { run_batch_in<decltype(layout)>(params, init, in, out); });
}

void run_free_inertial(const NavState& start, const double* imu, std::size_t n_imu, double* nav_out) {
  NavState s = start;
  ImuIncrement prev;
  for (std::size_t k = 0; k < n_imu; ++k) {
    const double* row = imu + k * kImuCols;
    if (k > 0) {
      const double dt = row[0] - imu[(k - 1) * kImuCols];
      if (!(dt > 0.0))
        throw std::invalid_argument("imu: row " + std::to_string(k) + ": time does not increase");
      ImuIncrement cur;
      cur.dtheta_b = Vec3(row[1], row[2], row[3]);
      cur.dvel_b = Vec3(row[4], row[5], row[6]);
      mechanize(s, cur, prev, dt);
      prev = cur;
    }
    write_nav_row(row[0], s, nav_out + k * kNavCols);
  }
}

}  // namespace insfusion
