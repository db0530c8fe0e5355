// The per-sample path allocates nothing: every operator new is counted while the batch
// driver runs over a log with GNSS and magnetometer updates, while the late-fix navigator
// (§8d) replays, and while an indefinite covariance is repaired (§8b).
#include <doctest/doctest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "insfusion/batch.hpp"
#include "insfusion/covariance_health.hpp"
#include "insfusion/delayed_fixes.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting) ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace insfusion;

static void run_counting_allocations(const LayoutFlags& layout, double covariance_interval_s = 0.0) {
  const int n = 3000;
  std::vector<double> imu(n * kImuCols), gnss, mag;
  for (int k = 0; k < n; ++k) {
    double* r = &imu[k * kImuCols];
    r[0] = 0.01 * k;
    r[6] = -9.81 * 0.01;
    if (k % 100 == 50) {
      const double row[kGnssCols] = {r[0] + 0.004, 0.8, 0.1, 10.0, 0.1, 0.0, 0.0, 2, 2, 3, 0.2, 0.2, 0.2};
      gnss.insert(gnss.end(), row, row + kGnssCols);
    }
    const double m[kMagCols] = {r[0], 17e-6, 0.0, 48e-6, 17e-6, 0.0, 48e-6};
    mag.insert(mag.end(), m, m + kMagCols);
  }
  InitialState init;
  init.nav.lat_rad = 0.8;
  init.nav.lon_rad = 0.1;
  init.nav.height_m = 10.0;
  FilterParams params;
  params.noise.gyro_white_rad_s = 1e-3;
  params.noise.accel_white_m_s2 = 0.05;
  params.layout = layout;
  params.mag.fusion = MagFusion::kAuto;
  params.covariance_interval_s = covariance_interval_s;
  const int n_states = state_size(layout);
  init.P0 = CovarianceMatrix::Identity(n_states, n_states);
  if (covariance_interval_s > 0.0)   // the attitude known to 1 deg at first: interval means (§8c)
    init.P0 *= 1e-6;
  BatchInputs in{imu.data(), std::size_t(n), gnss.data(), gnss.size() / kGnssCols, mag.data(), mag.size() / kMagCols};
  std::vector<double> nav(n * kNavCols), sd(n * n_states), cov(n * kCovBlockCols), bias(n * kBiasCols),
      innov(innovation_capacity(in) * kInnovationCols), extra(n * (n_states - kBaseStates) + 1);
  BatchOutputs out{nav.data(), sd.data(), cov.data(), bias.data(), innov.data(), 0, extra.data()};
  g_allocations = 0;
  g_counting = true;
  run_batch(params, init, in, out);
  g_counting = false;
  // one record per magnetometer sample, or fewer where the interval means are fused (§8c)
  const long mag_records = long(out.n_innovations) - 2 * long(in.n_gnss);
  if (covariance_interval_s > 0.0)
    CHECK(mag_records < long(in.n_mag));
  else
    CHECK(mag_records == long(in.n_mag));
  // The Navigator itself lives on the stack inside run_batch: nothing at all is allocated.
  CHECK(g_allocations.load() == 0);
}

TEST_CASE("run_batch makes no heap allocation") {
  SUBCASE("15 states") { run_counting_allocations(LayoutFlags{}); }
  SUBCASE("27 states, magnetometer in auto mode") { run_counting_allocations(LayoutFlags{true, true, true}); }
  SUBCASE("27 states, covariance interval of 0.1 s (§8c)") { run_counting_allocations(LayoutFlags{true, true, true}, 0.1); }
}

TEST_CASE("the late-fix navigator makes no heap allocation after its construction (§8d)") {
  using L = StateLayout<true, true, false>;
  InitialState init;
  init.nav.lat_rad = 0.8;
  init.nav.height_m = 10.0;
  init.P0 = CovarianceMatrix::Identity(L::kSize, L::kSize) * 1e-6;
  FilterParams params;
  params.noise.gyro_white_rad_s = 1e-3;
  params.noise.accel_white_m_s2 = 0.05;
  params.layout = LayoutFlags{true, true, false};
  params.covariance_interval_s = 0.1;
  DelayedFixNavigator<L> nav(params, init, 0.11);
  g_allocations = 0;
  g_counting = true;
  for (int k = 1; k <= 3000; ++k) {
    const double t = 0.01 * k;
    if (k % 100 == 60) {   // the fix of 0.1 s ago
      GnssFix f;
      f.t_s = t - 0.1;
      f.lat_rad = 0.8;
      f.height_m = 10.0;
      f.vel_n = Vec3::Zero();
      f.std_ned_m = Vec3::Constant(2.0);
      f.std_vel_m_s = Vec3::Constant(0.2);
      nav.push_gnss(f);
    }
    nav.push_mag(MagSample{t, Vec3(17e-6, 0.0, 48e-6), Vec3(17e-6, 0.0, 48e-6)});
    nav.push_imu(t, Vec3::Zero(), Vec3(0.0, 0.0, -9.81 * 0.01));
  }
  g_counting = false;
  CHECK(nav.replays() == 30);
  CHECK(g_allocations.load() == 0);
}

TEST_CASE("the covariance repair of the largest layout makes no heap allocation (§8b)") {
  using Mat = Eigen::Matrix<double, kMaxStates, kMaxStates>;
  Mat P = Mat::Identity();
  P(0, kMaxStates - 1) = P(kMaxStates - 1, 0) = 1.02;   // |correlation| > 1: indefinite
  P(4, 4) = -0.5;                                       // and a negative variance
  g_allocations = 0;
  g_counting = true;
  const bool repaired = repair_covariance(P);
  g_counting = false;
  CHECK(repaired);
  CHECK(P(4, 4) == 0.5);
  CHECK(Eigen::LLT<Mat>(P + 1e-12 * Mat::Identity()).info() == Eigen::Success);
  CHECK(g_allocations.load() == 0);
}
