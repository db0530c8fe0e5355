// Runs the batch filter from the installed static library on a short stationary log and checks
// that it stays at rest; exit code 0 on success.
#include <insfusion/batch.hpp>

#include <cmath>
#include <cstdio>
#include <vector>

int main() {
  using namespace insfusion;
  const double lat = 0.8, dt = 0.01;
  const int n = 2000;
  std::vector<double> imu(n * kImuCols);
  for (int k = 0; k < n; ++k) {
    const Vec3 dtheta = omega_ie_n(lat) * dt, dvel = -gravity_n(lat, 0.0) * dt;
    double* r = &imu[k * kImuCols];
    r[0] = k * dt;
    for (int i = 0; i < 3; ++i) r[1 + i] = dtheta(i), r[4 + i] = dvel(i);
  }
  std::vector<double> gnss;
  for (int s = 1; s < 20; ++s) {
    const double row[kGnssCols] = {double(s), lat, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1};
    gnss.insert(gnss.end(), row, row + kGnssCols);
  }
  FilterParams params;
  params.noise.gyro_white_rad_s = 1e-3;
  params.noise.accel_white_m_s2 = 0.05;
  InitialState init;
  init.nav.lat_rad = lat;
  BatchInputs in{imu.data(), std::size_t(n), gnss.data(), gnss.size() / kGnssCols, nullptr, 0};
  std::vector<double> nav(n * kNavCols), sd(n * kBaseStates), cov(n * kCovBlockCols), bias(n * kBiasCols),
      innov(innovation_capacity(in) * kInnovationCols);
  BatchOutputs out{nav.data(), sd.data(), cov.data(), bias.data(), innov.data(), 0};
  run_batch(params, init, in, out);
  const double* last = &nav[(n - 1) * kNavCols];
  const double speed = std::sqrt(last[4] * last[4] + last[5] * last[5] + last[6] * last[6]);
  std::printf("consumer: %zu updates, final speed %.3g m/s\n", out.n_innovations, speed);
  return (out.n_innovations == 2 * 19 && speed < 1e-6) ? 0 : 1;
}
