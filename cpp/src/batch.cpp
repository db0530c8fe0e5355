// The batch driver and free inertial navigation over row-major arrays (see batch.hpp).
#include "insfusion/batch.hpp"

#include "batch_rows.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace insfusion {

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
  batch_rows::Cursor cursor;
  batch_rows::advance_rows<L>(nav, cursor, in.n_imu, params, in, &out, nullptr);
  out.covariance_repairs = static_cast<std::size_t>(nav.covariance_repairs());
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
    batch_rows::write_nav_row(row[0], s, nav_out + k * kNavCols);
  }
}

}  // namespace insfusion
