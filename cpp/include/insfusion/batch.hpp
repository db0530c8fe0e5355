// The batch driver (docs/algorithm.md §8-9): whole arrays in one call through the streaming
// engine of the layout that the parameters choose. Inputs are row-major float64 arrays; outputs are written into caller-owned buffers,
// so the per-sample loop allocates nothing.
//   imu  (N, 7)  [t, dtheta xyz, dvel xyz]      increments over (t_{k-1}, t_k]
//   gnss (M, 13) [t, lat, lon, h, vN, vE, vD, std_n, std_e, std_d, std_vn, std_ve, std_vd]
//   mag  (K, 7)  [t, m_b xyz, m_n NED]          tesla
//   imu_increment_var (N, 2) [var_att rad^2, var_vel (m/s)^2], optional (nullptr: zeros)
// The driver is compiled into the static library (cpp/src/batch.cpp).
#pragma once

#include <cstddef>

#include "insfusion/navigator.hpp"

namespace insfusion {

constexpr int kImuCols = 7, kGnssCols = 13, kMagCols = 7, kImuVarCols = 2;
constexpr int kNavCols = 10, kCovBlockCols = 27, kBiasCols = 6, kInnovationCols = 10;

struct BatchInputs {
  const double* imu = nullptr;
  std::size_t n_imu = 0;
  const double* gnss = nullptr;
  std::size_t n_gnss = 0;
  const double* mag = nullptr;
  std::size_t n_mag = 0;
  const double* imu_increment_var = nullptr;  // (n_imu, 2) rows, or nullptr: zeros
};

/// Caller-owned output buffers, row-major; n = state_size(params.layout); innovations needs room
/// for 2 n_gnss + 2 n_mag rows (a magnetometer sample in heading mode leaves two).
struct BatchOutputs {
  double* nav = nullptr;          // (N, 10) t, lat, lon, h, vN, vE, vD, roll, pitch, yaw
  double* std_dev = nullptr;      // (N, n) sqrt(diag P)
  double* cov_blocks = nullptr;   // (N, 3, 3, 3) position, velocity, attitude blocks of P
  double* bias = nullptr;         // (N, 6) gyro rad/s, accel m/s^2
  double* innovations = nullptr;  // (R, 10) t, kind, status, z[3], diag S[3], nis
  std::size_t n_innovations = 0;  // rows written
  double* extra = nullptr;        // (N, n - 15) estimates of the optional blocks in layout order; may be
                                  // nullptr when n = 15
  std::size_t covariance_repairs = 0;  // the filter's repairs of an indefinite P (§8b)
};

inline std::size_t innovation_capacity(const BatchInputs& in) { return 2 * in.n_gnss + 2 * in.n_mag; }

/// Throws std::invalid_argument naming the array, row and column of the first bad value.
void validate_batch_inputs(const BatchInputs& in);

/// Run the navigator of the layout params.layout over whole arrays (§8 batch driver); init.t_s is
/// taken from imu row 0 and init.P0 must be n x n. Validates the inputs first; out must have room
/// for N rows and innovation_capacity(in) records.
void run_batch(const FilterParams& params, const InitialState& init, const BatchInputs& in, BatchOutputs& out);

/// Free inertial navigation (no measurements, no covariance) over the raw increments, writing
/// (N, 10) navigation rows. The INS-alone subsystem, and the simulator's consistency checks.
void run_free_inertial(const NavState& start, const double* imu, std::size_t n_imu, double* nav_out);

}  // namespace insfusion
