// The streaming engine (docs/algorithm.md §7-8): predict at every IMU increment, GNSS and
// magnetometer updates at their own times (an IMU step is split at a measurement's time),
// closed-loop feedback and reset of the error state. Fixed-size storage only: nothing is
// allocated per sample.
#pragma once

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#include "insfusion/error_model.hpp"
#include "insfusion/kalman.hpp"
#include "insfusion/measurements.hpp"
#include "insfusion/mechanization.hpp"

namespace insfusion {

struct FilterParams {
  ImuNoise noise;
  double mag_white_T = 0.4e-6;
  double mag_gate_fraction = 0.10;
  double gnss_pos_nis_gate = 0.0;   // chi-square threshold, 0 = off
  double gnss_vel_nis_gate = 0.0;
  double mag_nis_gate = 0.0;
  Vec3 lever_arm_b_m = Vec3::Zero();
  bool second_order_phi = false;
  double time_tolerance_s = 1e-6;
  bool use_mag = true;
};

struct InitialState {
  double t_s = 0.0;
  NavState nav;
  Vec3 gyro_bias_rad_s = Vec3::Zero();
  Vec3 accel_bias_m_s2 = Vec3::Zero();
  StateMat P0 = StateMat::Identity();
};

enum class MeasurementKind : int { kGnssPosition = 0, kGnssVelocity = 1, kMagnetometer = 2 };
enum class UpdateStatus : int { kUsed = 1, kGated = 0, kStale = -1 };

/// What one measurement block did.
struct InnovationRecord {
  double t_s = 0.0;
  MeasurementKind kind = MeasurementKind::kGnssPosition;
  UpdateStatus status = UpdateStatus::kUsed;
  Vec3 z = Vec3::Zero();
  Vec3 s_diag = Vec3::Zero();
  double nis = 0.0;
};

class Navigator {
 public:
  static constexpr int kQueueCapacity = 64;
  static constexpr int kRecordCapacity = 2 * kQueueCapacity + 2;

  Navigator(const FilterParams& params, const InitialState& init)
      : params_(params), qc_(noise_densities(params.noise)) {
    reset(init);
  }

  void reset(const InitialState& init) {
    t_s_ = init.t_s;
    nav_ = init.nav;
    nav_.q_nb.normalize();
    gyro_bias_ = init.gyro_bias_rad_s;
    accel_bias_ = init.accel_bias_m_s2;
    P_ = init.P0;
    prev_ = ImuIncrement{};
    omega_ib_b_.setZero();
    queue_size_ = 0;
    num_records_ = 0;
  }

  /// IMU increments (raw, uncompensated) over (t, t_k]; var_att (rad^2) and var_vel ((m/s)^2)
  /// are the per-axis variance of an error in them that the noise model does not hold (§8).
  void push_imu(double t_k, const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att = 0.0,
                double var_vel = 0.0) {
    num_records_ = 0;
    if (!std::isfinite(t_k) || !dtheta_raw_b.allFinite() || !dvel_raw_b.allFinite())
      throw std::invalid_argument("push_imu: expected finite time and increments");
    if (!(var_att >= 0.0) || !std::isfinite(var_att))
      throw std::invalid_argument("push_imu: var_att: expected a finite variance >= 0");
    if (!(var_vel >= 0.0) || !std::isfinite(var_vel))
      throw std::invalid_argument("push_imu: var_vel: expected a finite variance >= 0");
    if (!(t_k > t_s_))
      throw std::invalid_argument("push_imu: time " + std::to_string(t_k) +
                                  " does not come after the state time " + std::to_string(t_s_));
    const double tol = params_.time_tolerance_s;
    Vec3 dtheta_rem = dtheta_raw_b, dvel_rem = dvel_raw_b;
    double var_att_rem = var_att, var_vel_rem = var_vel;
    while (queue_size_ > 0 && queue_[0].t_s <= t_k + tol) {
      const Pending p = queue_[0];
      for (int i = 1; i < queue_size_; ++i) queue_[i - 1] = queue_[i];
      --queue_size_;
      if (t_k - p.t_s > tol) {
        if (p.t_s - t_s_ > tol) {  // split the step at the measurement's time
          const double lam = (p.t_s - t_s_) / (t_k - t_s_);
          propagate(lam * dtheta_rem, lam * dvel_rem, lam * var_att_rem, lam * var_vel_rem, p.t_s - t_s_);
          dtheta_rem *= 1.0 - lam;
          dvel_rem *= 1.0 - lam;
          var_att_rem *= 1.0 - lam;
          var_vel_rem *= 1.0 - lam;
          t_s_ = p.t_s;
        }
      } else if (t_k - t_s_ > tol) {  // within tol of t_k: finish the step, then apply
        propagate(dtheta_rem, dvel_rem, var_att_rem, var_vel_rem, t_k - t_s_);
        dtheta_rem.setZero();
        dvel_rem.setZero();
        var_att_rem = var_vel_rem = 0.0;
        t_s_ = t_k;
      }
      apply(p);
    }
    if (t_k - t_s_ > tol) propagate(dtheta_rem, dvel_rem, var_att_rem, var_vel_rem, t_k - t_s_);
    t_s_ = t_k;
  }

  void push_gnss(const GnssFix& fix) {
    num_records_ = 0;
    const bool vel_ok = fix.has_velocity() ? (fix.std_vel_m_s.array() > 0.0).all() : fix.vel_n.array().isNaN().all();
    if (!std::isfinite(fix.t_s) || !std::isfinite(fix.lat_rad) || !std::isfinite(fix.lon_rad) ||
        !std::isfinite(fix.height_m) || !(fix.std_ned_m.array() > 0.0).all() || !vel_ok)
      throw std::invalid_argument(
          "push_gnss: expected finite time and position, positive position 1-sigma, and either a finite "
          "velocity with positive 1-sigma or an all-NaN velocity");
    Pending p;
    p.t_s = fix.t_s;
    p.is_gnss = true;
    p.gnss = fix;
    push_measurement(p);
  }

  void push_mag(const MagSample& sample) {
    num_records_ = 0;
    if (!std::isfinite(sample.t_s) || !sample.field_b_T.allFinite() || !sample.model_n_T.allFinite())
      throw std::invalid_argument("push_mag: expected finite time, measured field and model field");
    if (!params_.use_mag) return;
    Pending p;
    p.t_s = sample.t_s;
    p.is_gnss = false;
    p.mag = sample;
    push_measurement(p);
  }

  double time_s() const { return t_s_; }
  const NavState& nav() const { return nav_; }
  const StateMat& covariance() const { return P_; }
  const Vec3& gyro_bias_rad_s() const { return gyro_bias_; }
  const Vec3& accel_bias_m_s2() const { return accel_bias_; }
  const FilterParams& params() const { return params_; }
  int queued() const { return queue_size_; }
  /// The records left by the last push call.
  int num_records() const { return num_records_; }
  const InnovationRecord& record(int i) const { return records_.at(i); }

 private:
  struct Pending {
    double t_s = 0.0;
    bool is_gnss = true;
    GnssFix gnss;
    MagSample mag;
  };

  void push_measurement(const Pending& p) {
    const Vec3 kNotComputed = Vec3::Constant(NAN);
    const double tol = params_.time_tolerance_s;
    if (p.t_s < t_s_ - tol) {
      if (p.is_gnss) {
        add_record(p.t_s, MeasurementKind::kGnssPosition, UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
        if (p.gnss.has_velocity())
          add_record(p.t_s, MeasurementKind::kGnssVelocity, UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
      } else {
        add_record(p.t_s, MeasurementKind::kMagnetometer, UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
      }
      return;
    }
    if (p.t_s <= t_s_ + tol) {
      apply(p);
      return;
    }
    if (queue_size_ == kQueueCapacity)
      throw std::runtime_error("measurement queue full: more than 64 measurements pushed ahead of the IMU");
    int i = queue_size_;  // stable insertion by time
    while (i > 0 && queue_[i - 1].t_s > p.t_s) {
      queue_[i] = queue_[i - 1];
      --i;
    }
    queue_[i] = p;
    ++queue_size_;
  }

  /// Mechanize the raw increments over dt and propagate the covariance (§3, §4), with the
  /// increment variance added to Q (§8).
  void propagate(const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att, double var_vel, double dt) {
    ImuIncrement cur;
    cur.dtheta_b = dtheta_raw_b - gyro_bias_ * dt;
    cur.dvel_b = dvel_raw_b - accel_bias_ * dt;
    mechanize(nav_, cur, prev_, dt);
    omega_ib_b_ = cur.dtheta_b / dt;
    const Vec3 f_b = cur.dvel_b / dt;
    error_model_jacobians(nav_, f_b, params_.noise, F_, G_);
    // P = Phi P Phi^T + Qd (§4), computed in the cheapest equivalent form.
    StateMat Q = process_noise(G_, qc_, dt);
    Q.diagonal().segment<3>(kAtt).array() += var_att;
    Q.diagonal().segment<3>(kVel).array() += var_vel;
    if (params_.second_order_phi)
      kalman_predict_trapezoidal(P_, transition_matrix(F_, dt, true), Q);
    else
      kalman_predict_first_order(P_, F_, dt, Q);
    prev_ = cur;
  }

  void apply(const Pending& p) {
    if (p.is_gnss) {
      apply_block(p.t_s, MeasurementKind::kGnssPosition,
                  gnss_position_block(nav_, params_.lever_arm_b_m, p.gnss), params_.gnss_pos_nis_gate, true);
      if (p.gnss.has_velocity())
        apply_block(p.t_s, MeasurementKind::kGnssVelocity,
                    gnss_velocity_block(nav_, params_.lever_arm_b_m, omega_ib_b_, p.gnss),
                    params_.gnss_vel_nis_gate, true);
    } else {
      apply_block(p.t_s, MeasurementKind::kMagnetometer, magnetometer_block(nav_, params_.mag_white_T, p.mag),
                  params_.mag_nis_gate, magnetometer_gate_passes(p.mag, params_.mag_gate_fraction));
    }
  }

  /// One block: statistics, gates, sequential Joseph update, feedback (§6, §7).
  void apply_block(double t_s, MeasurementKind kind, const MeasurementBlock<3>& m, double nis_gate,
                   bool passes_other_gates) {
    const InnovationStats<3> st = innovation_stats(P_, m);
    const bool used = passes_other_gates && !(nis_gate > 0.0 && st.nis > nis_gate);
    add_record(t_s, kind, used ? UpdateStatus::kUsed : UpdateStatus::kGated, m.z, st.s_diag, st.nis);
    if (!used) return;
    StateVec x = StateVec::Zero();
    kalman_update(x, P_, m);
    feedback(x);
  }

  /// Closed loop: correct the navigation state and the bias estimates, reset x (§7).
  void feedback(const StateVec& x) {
    const double rm = meridian_radius_m(nav_.lat_rad) + nav_.height_m;
    const double rn = prime_vertical_radius_m(nav_.lat_rad) + nav_.height_m;
    const double cos_lat = std::cos(nav_.lat_rad);
    nav_.lat_rad -= x(kPos) / rm;
    nav_.lon_rad -= x(kPos + 1) / (rn * cos_lat);
    nav_.height_m += x(kPos + 2);
    nav_.vel_n -= x.segment<3>(kVel);
    nav_.q_nb = (quat_from_rotvec(x.segment<3>(kAtt)) * nav_.q_nb).normalized();
    gyro_bias_ += x.segment<3>(kGyroBias);
    accel_bias_ += x.segment<3>(kAccelBias);
  }

  void add_record(double t_s, MeasurementKind kind, UpdateStatus status, const Vec3& z, const Vec3& s_diag,
                  double nis) {
    if (num_records_ == kRecordCapacity) throw std::runtime_error("innovation record buffer full");
    InnovationRecord& r = records_[num_records_++];
    r.t_s = t_s;
    r.kind = kind;
    r.status = status;
    r.z = z;
    r.s_diag = s_diag;
    r.nis = nis;
  }

  FilterParams params_;
  NoiseDensityVec qc_;
  double t_s_ = 0.0;
  NavState nav_;
  Vec3 gyro_bias_ = Vec3::Zero();
  Vec3 accel_bias_ = Vec3::Zero();
  StateMat P_ = StateMat::Identity();
  StateMat F_ = StateMat::Zero();
  NoiseInputMat G_ = NoiseInputMat::Zero();
  ImuIncrement prev_;
  Vec3 omega_ib_b_ = Vec3::Zero();
  std::array<Pending, kQueueCapacity> queue_{};
  int queue_size_ = 0;
  std::array<InnovationRecord, kRecordCapacity> records_{};
  int num_records_ = 0;
};

}  // namespace insfusion
