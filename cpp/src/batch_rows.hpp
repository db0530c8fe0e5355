// The row loop shared by the batch driver and the batch smoother (docs/algorithm.md §8, §10):
// array rows to measurements, the pass over the IMU rows, and state rows to the output buffers.
// Private to the library.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "insfusion/batch.hpp"
#include "insfusion/smoother_tape.hpp"

namespace insfusion::batch_rows {

inline GnssFix gnss_fix_from_row(const double* g) {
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

inline MagSample mag_sample_from_row(const double* m) {
  MagSample s;
  s.t_s = m[0];
  s.field_b_T = Vec3(m[1], m[2], m[3]);
  s.model_n_T = Vec3(m[4], m[5], m[6]);
  return s;
}

/// One navigation row: t, lat, lon, h, vN, vE, vD, roll, pitch, yaw.
inline void write_nav_row(double t_s, const NavState& s, double* r) {
  const Vec3 rpy = euler_from_dcm(s.q_nb.toRotationMatrix());
  r[0] = t_s;
  r[1] = s.lat_rad;
  r[2] = s.lon_rad;
  r[3] = s.height_m;
  for (int i = 0; i < 3; ++i) r[4 + i] = s.vel_n(i);
  for (int i = 0; i < 3; ++i) r[7 + i] = rpy(i);
}

/// Write a state of layout L (navigation, estimates, covariance) into row k of the outputs.
template <class L>
void write_state_row(double t_s, const NavState& nav, const SensorEstimates& e, const typename L::Mat& P, std::size_t k,
                     BatchOutputs& out) {
  write_nav_row(t_s, nav, out.nav + k * kNavCols);
  for (int i = 0; i < L::kSize; ++i) out.std_dev[k * L::kSize + i] = std::sqrt(std::max(P(i, i), 0.0));
  double* c = out.cov_blocks + k * kCovBlockCols;
  for (int b = 0; b < 3; ++b)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) c[9 * b + 3 * i + j] = P(3 * b + i, 3 * b + j);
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

/// Where a pass over the arrays stands: the next IMU, GNSS and magnetometer rows.
struct Cursor {
  std::size_t row = 0, ig = 0, im = 0;
};

/// Process IMU rows [c.row, row_end) (§8): row 0 is the initial state after the measurements at
/// t_0; each later row pushes the measurements due, then the IMU sample. After each row the
/// records are drained and the state row written into *out (if given), and the row is marked
/// on the navigator's smoother tape (if given).
template <class L>
void advance_rows(Navigator<L>& nav, Cursor& c, std::size_t row_end, const FilterParams& params,
                  const BatchInputs& in, BatchOutputs* out, SmootherTape<L>* tape) {
  const double tol = params.time_tolerance_s;
  auto push_until = [&](double t_limit) {
    for (; c.ig < in.n_gnss && in.gnss[c.ig * kGnssCols] <= t_limit; ++c.ig) {
      nav.push_gnss(gnss_fix_from_row(in.gnss + c.ig * kGnssCols));
      if (out) drain_records(nav, *out);
    }
    if (!params.mag.use) return;
    for (; c.im < in.n_mag && in.mag[c.im * kMagCols] <= t_limit; ++c.im) {
      nav.push_mag(mag_sample_from_row(in.mag + c.im * kMagCols));
      if (out) drain_records(nav, *out);
    }
  };
  for (; c.row < row_end; ++c.row) {
    const double* row = in.imu + c.row * kImuCols;
    push_until(row[0] + tol);
    if (c.row > 0) {
      const double* var = in.imu_increment_var ? in.imu_increment_var + c.row * kImuVarCols : nullptr;
      nav.push_imu(row[0], Vec3(row[1], row[2], row[3]), Vec3(row[4], row[5], row[6]), var ? var[0] : 0.0,
                   var ? var[1] : 0.0);
      if (out) drain_records(nav, *out);
    }
    if (out) write_state_row<L>(nav.time_s(), nav.nav(), nav.estimates(), nav.covariance(), c.row, *out);
    if (tape) tape->mark_row(c.row);
  }
}

}  // namespace insfusion::batch_rows
