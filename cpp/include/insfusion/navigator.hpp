// The streaming engine for a state layout L (docs/algorithm.md §5a, §7-8): predict at every IMU
// increment, GNSS and magnetometer updates at their own times (an IMU step is split at a
// measurement's time), closed-loop feedback and reset of the error state. Fixed-size storage
// only: nothing is allocated per sample.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#include "insfusion/covariance_health.hpp"
#include "insfusion/covariance_interval.hpp"
#include "insfusion/error_model.hpp"
#include "insfusion/feedback.hpp"
#include "insfusion/kalman.hpp"
#include "insfusion/layout.hpp"
#include "insfusion/mag_anchor.hpp"
#include "insfusion/magnetometer.hpp"
#include "insfusion/measurements.hpp"
#include "insfusion/mechanization.hpp"
#include "insfusion/smoother_tape.hpp"

namespace insfusion {

struct FilterParams {
  ImuNoise noise;
  MagnetometerParams mag;
  LayoutFlags layout;
  double gnss_pos_nis_gate = 0.0;   // chi-square threshold, 0 = off
  double gnss_vel_nis_gate = 0.0;
  double gnss_reset_after_s = 0.0;  // reset a GNSS block to the fix after this long of rejections, 0 = never (§8a)
  Vec3 lever_arm_b_m = Vec3::Zero();
  bool second_order_phi = false;
  double covariance_interval_s = 0.0;  // P propagated, magnetometer means fused, once per interval; 0 = every step (§8c)
  double time_tolerance_s = 1e-6;
};

/// A covariance of any layout, stored inline (no heap): rows = cols = the layout's size.
using CovarianceMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxStates, kMaxStates>;

struct InitialState {
  double t_s = 0.0;
  NavState nav;
  SensorEstimates estimates;
  CovarianceMatrix P0 = CovarianceMatrix::Identity(kBaseStates, kBaseStates);
};

enum class MeasurementKind : int {
  kGnssPosition = 0, kGnssVelocity = 1, kMagnetometer = 2, kMagHeading = 3, kMagMagnitude = 4
};
enum class UpdateStatus : int {
  kUsed = 1, kGated = 0, kStale = -1, kGatedMagnitude = 2, kGatedDip = 3, kReset = 4
};

/// What one measurement block did (a heading block fills row 0 of z and s_diag, NaN elsewhere).
struct InnovationRecord {
  double t_s = 0.0;
  MeasurementKind kind = MeasurementKind::kGnssPosition;
  UpdateStatus status = UpdateStatus::kUsed;
  Vec3 z = Vec3::Zero();
  Vec3 s_diag = Vec3::Zero();
  double nis = 0.0;
};

/// A GNSS block's current run of rejections (§8a): the time and the innovation of its first fix
/// (since_s NaN: no run).
struct RejectionRun {
  double since_s = NAN;
  Vec3 first_z = Vec3::Zero();
};

template <class L>
class Navigator {
 public:
  using Layout = L;
  using StateVec = typename L::Vec;
  using StateMat = typename L::Mat;
  static constexpr int kQueueCapacity = 64;
  static constexpr int kRecordCapacity = 2 * kQueueCapacity + 2;  // two records per measurement at most

  Navigator(const FilterParams& params, const InitialState& init);

  void reset(const InitialState& init);

  /// IMU increments (raw, uncompensated) over (t, t_k]; var_att (rad^2) and var_vel ((m/s)^2)
  /// are the per-axis variance of an error in them that the noise model does not hold (§8).
  void push_imu(double t_k, const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att = 0.0,
                double var_vel = 0.0);

  void push_gnss(const GnssFix& fix);

  void push_mag(const MagSample& sample);

  double time_s() const { return t_s_; }
  const NavState& nav() const { return nav_; }
  const StateMat& covariance() const { return P_; }
  const SensorEstimates& estimates() const { return est_; }
  const Vec3& gyro_bias_rad_s() const { return est_.gyro_bias_rad_s; }
  const Vec3& accel_bias_m_s2() const { return est_.accel_bias_m_s2; }
  /// The magnetometer's fusion for the next sample: heading (true) or vector (§5a).
  bool mag_heading_mode() const { return params_.mag.fusion == MagFusion::kHeading || mag_state_.heading; }
  const FilterParams& params() const { return params_; }
  int queued() const { return queue_size_; }
  /// The records left by the last push call.
  int num_records() const { return num_records_; }
  const InnovationRecord& record(int i) const { return records_.at(i); }
  /// How often the covariance was found indefinite and repaired (§8b).
  int covariance_repairs() const { return covariance_repairs_; }
  /// Record what the smoother needs into tape from now on (§10); nullptr stops. Not owned.
  /// The smoother needs P at every step: refused with a covariance interval (§8c).
  void set_tape(SmootherTape<L>* tape) {
    if (tape && deferring())
      throw std::invalid_argument("the smoother needs the covariance at every IMU step: covariance_interval_s must be 0");
    tape_ = tape;
  }

 private:
  struct Pending {
    double t_s = 0.0;
    bool is_gnss = true;
    GnssFix gnss;
    MagSample mag;
    Pending() = default;
    explicit Pending(const GnssFix& fix) : t_s(fix.t_s), is_gnss(true), gnss(fix) {}
    explicit Pending(const MagSample& sample) : t_s(sample.t_s), is_gnss(false), mag(sample) {}
  };

  /// The block a magnetometer sample would be fused as now (§5a): its record's kind.
  MeasurementKind mag_kind(const MagSample& s) const {
    if (!hard_iron_learned(s.model_n_T + est_.field_error_T)) return MeasurementKind::kMagMagnitude;
    return mag_heading_mode() ? MeasurementKind::kMagHeading : MeasurementKind::kMagnetometer;
  }

  void push_measurement(const Pending& p);

  /// Compensate the raw increments (§3), mechanize over dt and propagate the covariance (§4), with
  /// the increment variance added to Q (§8).
  void propagate(const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att, double var_vel, double dt);

  void apply(const Pending& p);

  /// §8c: whether P and the magnetometer are deferred to the end of an interval.
  bool deferring() const { return params_.covariance_interval_s > 0.0; }

  /// §8c: P brought up to the state time, then the mean of the magnetometer samples since the last one fused.
  void catch_up();

  /// §8c: the attitude known to 1 deg (every attitude variance), so that a magnetometer mean is linear enough.
  bool attitude_known() const {
    constexpr double kSigmaRad = 1.0 * M_PI / 180.0;
    return P_.diagonal().template segment<3>(L::kAtt).maxCoeff() <= kSigmaRad * kSigmaRad;
  }

  /// A magnetometer sample (§5a): compensate, check, choose the block, update.
  void apply_mag(const MagSample& s);

  /// The field-strength block of a sample at the current estimates (§5, §5a).
  void apply_magnitude(const MagSample& s, UpdateStatus checks);

  /// Step 0 of §5a: the sample goes into the hard-iron sphere fit, which sets the hard-iron block.
  void learn_hard_iron(const MagSample& s, const Vec3& m_used_b, const Vec3& m_n_hat, bool magnitude_ok);

  /// One block: statistics (st: the block's, already computed at the current P), gates (checks:
  /// the status of the checks made before, kUsed when passed), sequential Joseph update, feedback
  /// (§6, §7).
  template <int M>
  void apply_block(double t_s, MeasurementKind kind, const MeasurementBlock<M, L::kSize>& m,
                   const InnovationStats<M>& st, double nis_gate, UpdateStatus checks,
                   const StateVec* gain_mask = nullptr) {
    UpdateStatus status = checks;
    if (status == UpdateStatus::kUsed && nis_gate > 0.0 && st.nis > nis_gate) status = UpdateStatus::kGated;
    Vec3 z = Vec3::Constant(NAN), s_diag = Vec3::Constant(NAN);
    z.template head<M>() = m.z;
    s_diag.template head<M>() = st.s_diag;
    add_record(t_s, kind, status, z, s_diag, st.nis);
    if (status == UpdateStatus::kUsed) update(m, gain_mask);
  }

  /// The same, with the block's statistics computed here.
  template <int M>
  void apply_block(double t_s, MeasurementKind kind, const MeasurementBlock<M, L::kSize>& m, double nis_gate,
                   UpdateStatus checks, const StateVec* gain_mask = nullptr) {
    apply_block(t_s, kind, m, innovation_stats(P_, m), nis_gate, checks, gain_mask);
  }

  /// A GNSS block whose states start at index b (§8a): used within its gate; beyond it rejected,
  /// or, once its rejections have lasted gnss_reset_after_s, its states reset to the fix.
  /// run: the block's run of rejections. unchecked_motion: a position block of a fix without
  /// velocity, whose reset also widens what moved the position unchecked (§8a).
  void apply_gnss_block(double t_s, MeasurementKind kind, int b, const MeasurementBlock<3, L::kSize>& m,
                        double nis_gate, RejectionRun& run, bool unchecked_motion);

  /// §8a: after a position reset from fixes without velocity, the velocity and the accelerometer
  /// bias that moved the position by dz over run_s as a constant acceleration error would:
  /// P_vv += diag((2 dz / T)^2), P_ba += C_bn diag((2 dz / T^2)^2) C_nb.
  void widen_unchecked_motion(const Vec3& dz, double run_s);

  /// Whether the hard iron's 1-sigma in the horizontal plane is down to mag.learned_fraction of the
  /// horizontal field (always, without the block): until then the 3-axis model is too far from
  /// linear in the heading for the attitude to learn from it (§5a).
  bool hard_iron_learned(const Vec3& m_n_hat) const {
    if constexpr (L::kHasMagBias) {
      constexpr int b = at<L::kMagBias>();
      // C_hb: the north and east rows of C_nb
      const Eigen::Matrix<double, 2, 3> C_hb = nav_.q_nb.toRotationMatrix().template topRows<2>();
      const Eigen::Matrix2d P_h = C_hb * P_.template block<3, 3>(b, b) * C_hb.transpose();
      // the larger eigenvalue of [[p, r], [r, q]]: (p + q) / 2 + hypot((p - q) / 2, r)
      const double p = P_h(0, 0), q = P_h(1, 1), r = 0.5 * (P_h(0, 1) + P_h(1, 0));
      const double sd = std::sqrt(std::max(0.5 * (p + q) + std::hypot(0.5 * (p - q), r), 0.0));
      return sd <= params_.mag.learned_fraction * std::hypot(m_n_hat.x(), m_n_hat.y());
    } else {
      return true;
    }
  }

  /// Joseph update by a block and feedback (§6, §7).
  template <int M>
  void update(const MeasurementBlock<M, L::kSize>& m, const StateVec* gain_mask) {
    StateVec x = StateVec::Zero();
    kalman_update(x, P_, m, gain_mask);
    feedback(x);
  }

  /// §8b: throws when the state or P is not finite (nothing non-finite leaves the navigator);
  /// with repair, an indefinite P is repaired and counted.
  void check_health(bool repair);

  /// Closed loop: correct the navigation state and every estimate, reset x (§7).
  void feedback(const StateVec& x);

  /// §5b: the anchor after this IMU step or before this magnetometer sample; returns q_J.
  Quat follow_mag_anchor() {
    const double speed_sigma = std::sqrt(std::max(P_.template block<3, 3>(L::kVel, L::kVel).trace(), 0.0));
    return mag_anchor_.follow(nav_.q_nb, nav_.vel_n, speed_sigma, omega_ib_b_, params_.mag.anchor);
  }

  void add_record(double t_s, MeasurementKind kind, UpdateStatus status, const Vec3& z, const Vec3& s_diag,
                  double nis);

  FilterParams params_;
  typename L::NoiseVec qc_;
  double t_s_ = 0.0;
  NavState nav_;
  SensorEstimates est_;
  StateMat P_ = StateMat::Identity();
  StateMat F_ = StateMat::Zero();
  typename L::NoiseInput G_ = L::NoiseInput::Zero();
  ImuIncrement prev_;
  Vec3 omega_ib_b_ = Vec3::Zero();
  MagFusionState mag_state_;
  MagAnchor mag_anchor_;
  DeferredSums deferred_;
  RejectionRun pos_rejections_, vel_rejections_;
  int covariance_repairs_ = 0;
  std::array<Pending, kQueueCapacity> queue_{};
  int queue_size_ = 0;
  std::array<InnovationRecord, kRecordCapacity> records_{};
  int num_records_ = 0;
  SmootherTape<L>* tape_ = nullptr;
};

template <class L>
Navigator<L>::Navigator(const FilterParams& params, const InitialState& init)
    : params_(params), qc_(noise_densities<L>(params.noise, params.mag.errors)) {
  reset(init);
}

template <class L>
void Navigator<L>::reset(const InitialState& init) {
  if (init.P0.rows() != L::kSize || init.P0.cols() != L::kSize)
    throw std::invalid_argument("P0: expected " + std::to_string(L::kSize) + "x" + std::to_string(L::kSize) +
                                " for this state layout, got " + std::to_string(init.P0.rows()) + "x" +
                                std::to_string(init.P0.cols()));
  t_s_ = init.t_s;
  nav_ = init.nav;
  nav_.q_nb.normalize();
  est_ = SensorEstimates{};
  est_.gyro_bias_rad_s = init.estimates.gyro_bias_rad_s;
  est_.accel_bias_m_s2 = init.estimates.accel_bias_m_s2;
  if constexpr (L::kHasMagBias) est_.mag_bias_T = init.estimates.mag_bias_T;
  if constexpr (L::kHasFieldError) est_.field_error_T = init.estimates.field_error_T;
  if constexpr (L::kHasScaleFactors) {
    est_.gyro_scale = init.estimates.gyro_scale;
    est_.accel_scale = init.estimates.accel_scale;
  }
  P_ = 0.5 * (init.P0 + init.P0.transpose());  // exactly symmetric, as the prediction and the updates keep it
  prev_ = ImuIncrement{};
  omega_ib_b_.setZero();
  mag_state_ = MagFusionState{};
  mag_state_.t_prev_s = init.t_s;
  mag_anchor_ = MagAnchor{nav_.q_nb};
  deferred_ = DeferredSums{};
  deferred_.t_P_s = init.t_s;
  pos_rejections_ = vel_rejections_ = RejectionRun{};
  covariance_repairs_ = 0;
  queue_size_ = 0;
  num_records_ = 0;
}

template <class L>
void Navigator<L>::push_imu(double t_k, const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att,
                            double var_vel) {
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
  if (deferring() && t_s_ - deferred_.t_P_s >= params_.covariance_interval_s - tol) catch_up();
  check_health(false);
}

template <class L>
void Navigator<L>::push_gnss(const GnssFix& fix) {
  num_records_ = 0;
  const bool vel_ok = fix.has_velocity() ? (fix.std_vel_m_s.array() > 0.0).all() : fix.vel_n.array().isNaN().all();
  if (!std::isfinite(fix.t_s) || !std::isfinite(fix.lat_rad) || !std::isfinite(fix.lon_rad) ||
      !std::isfinite(fix.height_m) || !(fix.std_ned_m.array() > 0.0).all() || !vel_ok)
    throw std::invalid_argument(
        "push_gnss: expected finite time and position, positive position 1-sigma, and either a finite "
        "velocity with positive 1-sigma or an all-NaN velocity");
  push_measurement(Pending(fix));
}

template <class L>
void Navigator<L>::push_mag(const MagSample& sample) {
  num_records_ = 0;
  if (!std::isfinite(sample.t_s) || !sample.field_b_T.allFinite() || !sample.model_n_T.allFinite())
    throw std::invalid_argument("push_mag: expected finite time, measured field and model field");
  if (!params_.mag.use) return;
  push_measurement(Pending(sample));
}

template <class L>
void Navigator<L>::push_measurement(const Pending& p) {
  const Vec3 kNotComputed = Vec3::Constant(NAN);
  const double tol = params_.time_tolerance_s;
  if (p.t_s < t_s_ - tol) {
    if (p.is_gnss) {
      add_record(p.t_s, MeasurementKind::kGnssPosition, UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
      if (p.gnss.has_velocity())
        add_record(p.t_s, MeasurementKind::kGnssVelocity, UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
    } else {
      add_record(p.t_s, mag_kind(p.mag), UpdateStatus::kStale, kNotComputed, kNotComputed, NAN);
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

template <class L>
void Navigator<L>::propagate(const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att, double var_vel,
                             double dt) {
  ImuIncrement cur;
  cur.dtheta_b = dtheta_raw_b - est_.gyro_bias_rad_s * dt;
  cur.dvel_b = dvel_raw_b - est_.accel_bias_m_s2 * dt;
  if constexpr (L::kHasScaleFactors) {
    cur.dtheta_b = cur.dtheta_b.cwiseQuotient(Vec3::Ones() + est_.gyro_scale);
    cur.dvel_b = cur.dvel_b.cwiseQuotient(Vec3::Ones() + est_.accel_scale);
  }
  if (tape_) tape_->open(nav_, est_, P_);
  mechanize(nav_, cur, prev_, dt);
  omega_ib_b_ = cur.dtheta_b / dt;
  prev_ = cur;
  follow_mag_anchor();
  if (deferring()) {  // P waits for the end of the interval (§8c)
    deferred_.add_step(cur.dtheta_b, cur.dvel_b, var_att, var_vel);
    return;
  }
  const Vec3 f_b = cur.dvel_b / dt;
  error_model_jacobians<L>(nav_, f_b, omega_ib_b_, params_.noise, params_.mag.errors, F_, G_);
  // P = Phi P Phi^T + Qd (§4), computed in the cheapest equivalent form.
  StateMat Q = block_process_noise<L>(G_, qc_, dt);
  Q.diagonal().template segment<3>(L::kAtt).array() += var_att;
  Q.diagonal().template segment<3>(L::kVel).array() += var_vel;
  if (params_.second_order_phi) {
    const StateMat Phi = second_order_transition<L::kSize, kBaseStates, L::kDynamicsTrail>(F_, dt);
    kalman_predict_trapezoidal<L::kSize, kBaseStates, L::kDynamicsTrail>(P_, Phi, Q);
    if (tape_) tape_->set_transition(Phi, P_);
  } else {
    kalman_predict_first_order<L::kSize, kBaseStates, L::kDynamicsTrail>(P_, F_, dt, Q);
    if (tape_) tape_->set_transition(transition_matrix(F_, dt, false), P_);
  }
}

template <class L>
void Navigator<L>::apply(const Pending& p) {
  if (deferring() && !p.is_gnss && attitude_known()) {  // summed, fused as a mean at the end of the interval (§8c)
    deferred_.add_mag(nav_.q_nb, est_.mag_bias_T, p.mag);
    return;
  }
  if (deferring()) catch_up();
  if (p.is_gnss) {
    apply_gnss_block(p.t_s, MeasurementKind::kGnssPosition, L::kPos,
                     gnss_position_block<L>(nav_, params_.lever_arm_b_m, p.gnss), params_.gnss_pos_nis_gate,
                     pos_rejections_, !p.gnss.has_velocity());
    if (p.gnss.has_velocity())
      apply_gnss_block(p.t_s, MeasurementKind::kGnssVelocity, L::kVel,
                       gnss_velocity_block<L>(nav_, params_.lever_arm_b_m, omega_ib_b_, p.gnss),
                       params_.gnss_vel_nis_gate, vel_rejections_, false);
    check_health(true);
  } else {
    apply_mag(p.mag);
  }
}

template <class L>
void Navigator<L>::catch_up() {
  propagate_over_interval<L>(P_, F_, G_, qc_, nav_, params_.noise, params_.mag.errors, deferred_, t_s_,
                             params_.time_tolerance_s);
  if (deferred_.mag_count > 0) apply_mag(deferred_.take_mag_mean(t_s_, nav_.q_nb, est_.mag_bias_T));
}

template <class L>
void Navigator<L>::apply_gnss_block(double t_s, MeasurementKind kind, int b, const MeasurementBlock<3, L::kSize>& m,
                                    double nis_gate, RejectionRun& run, bool unchecked_motion) {
  const InnovationStats<3> st = innovation_stats(P_, m);
  if (!(nis_gate > 0.0) || st.nis <= nis_gate) {
    run = RejectionRun{};
    add_record(t_s, kind, UpdateStatus::kUsed, m.z, st.s_diag, st.nis);
    update(m, nullptr);
    return;
  }
  if (std::isnan(run.since_s)) run = RejectionRun{t_s, m.z};
  const double t_reset = params_.gnss_reset_after_s;
  if (!(t_reset > 0.0) || t_s - run.since_s < t_reset - params_.time_tolerance_s) {
    add_record(t_s, kind, UpdateStatus::kGated, m.z, st.s_diag, st.nis);
    return;
  }
  // Reset (§8a): x[b..b+2] = z puts the antenna on the fix; P forgets the block, keeps R.
  add_record(t_s, kind, UpdateStatus::kReset, m.z, st.s_diag, st.nis);
  StateVec x = StateVec::Zero();
  x.template segment<3>(b) = m.z;
  P_.template middleRows<3>(b).setZero();
  P_.template middleCols<3>(b).setZero();
  P_.template block<3, 3>(b, b) = m.r.asDiagonal();
  if (unchecked_motion) widen_unchecked_motion(m.z - run.first_z, std::max(t_s - run.since_s, t_reset));
  feedback(x);
  if (tape_) tape_->mark_reset();
  run = RejectionRun{};
}

template <class L>
void Navigator<L>::widen_unchecked_motion(const Vec3& dz, double run_s) {
  const Mat3 C_nb = nav_.q_nb.toRotationMatrix();
  const Vec3 accel_n = 2.0 * dz / (run_s * run_s);
  P_.template block<3, 3>(L::kVel, L::kVel) += (2.0 * dz / run_s).cwiseAbs2().asDiagonal();
  P_.template block<3, 3>(L::kAccelBias, L::kAccelBias) +=
      C_nb.transpose() * accel_n.cwiseAbs2().asDiagonal() * C_nb;
}

template <class L>
void Navigator<L>::apply_mag(const MagSample& s) {
  const MagnetometerParams& mp = params_.mag;
  const Vec3 m_used_b = s.field_b_T - est_.mag_bias_T;
  const Vec3 m_n_hat = s.model_n_T + est_.field_error_T;
  const bool magnitude_ok = magnitude_check_passes<L>(P_, m_used_b, m_n_hat, mp.gate_fraction);
  if (!hard_iron_learned(m_n_hat)) {  // the field strength alone until the hard iron is known (§5a)
    learn_hard_iron(s, m_used_b, m_n_hat, magnitude_ok);
    mag_state_.t_prev_s = s.t_s;
    return;
  }
  mag_state_.learning = false;
  const bool dip_ok = dip_check_passes(nav_.q_nb * m_used_b, m_n_hat, mp.dip_gate_rad);
  const UpdateStatus checks = !magnitude_ok ? UpdateStatus::kGatedMagnitude
                              : !dip_ok     ? UpdateStatus::kGatedDip
                                            : UpdateStatus::kUsed;
  const double white = s.white_scale * mp.white_T;
  const Quat q_jacobian_nb = follow_mag_anchor();
  const auto vector = magnetometer_block<L>(nav_, m_used_b, m_n_hat, white, q_jacobian_nb);
  // The vector block's statistics, computed once: for the mode choice and for the block itself.
  const bool choosing = mp.fusion == MagFusion::kAuto && checks == UpdateStatus::kUsed;
  InnovationStats<3> vector_stats;
  if (choosing || !mag_heading_mode()) vector_stats = innovation_stats(P_, vector);
  if (choosing) update_auto_mode(mag_state_, s.t_s, vector_stats.nis, mp);
  if (!mag_heading_mode()) {
    apply_block(s.t_s, MeasurementKind::kMagnetometer, vector, vector_stats, mp.nis_gate, checks);
    return;
  }
  const StateVec tilt_held = heading_gain_mask<L>();
  apply_block(s.t_s, MeasurementKind::kMagHeading,
              magnetometer_heading_block<L>(nav_, m_used_b, m_n_hat, white, mp.errors.field_sigma_T, q_jacobian_nb),
              mp.heading_nis_gate, checks, mp.heading_holds_tilt ? &tilt_held : nullptr);
  // In heading mode the magnetometer blocks go on learning from the field strength (§5a).
  if constexpr (L::kHasMagBias || L::kHasFieldError) apply_magnitude(s, checks);
}

template <class L>
void Navigator<L>::learn_hard_iron(const MagSample& s, const Vec3& m_used_b, const Vec3& m_n_hat, bool magnitude_ok) {
  if constexpr (L::kHasMagBias) {
    constexpr int b = at<L::kMagBias>();
    const double white = s.white_scale * params_.mag.white_T;
    const auto m = magnetometer_magnitude_block<L>(m_used_b, m_n_hat, white, P_);
    const InnovationStats<1> st = innovation_stats(P_, m);
    add_record(s.t_s, MeasurementKind::kMagMagnitude, magnitude_ok ? UpdateStatus::kUsed : UpdateStatus::kGatedMagnitude,
               Vec3(m.z(0), NAN, NAN), Vec3(st.s_diag(0), NAN, NAN), st.nis);
    if (!magnitude_ok) return;
    const double field = m_n_hat.norm();
    if (!mag_state_.learning)
      start_hard_iron_fit(mag_state_, est_.mag_bias_T, P_.template block<3, 3>(b, b), field);
    Vec3 b_hat;
    Mat3 P_b;
    if (!bin_hard_iron_sample(mag_state_, s.field_b_T, field, white, b_hat, P_b)) return;
    if (tape_) {  // the feedback that makes the same change (§10)
      StateVec dx = StateVec::Zero();
      dx.template segment<3>(b) = b_hat - est_.mag_bias_T;
      tape_->add_correction(dx);
    }
    est_.mag_bias_T = b_hat;
    P_.template middleRows<3>(b).setZero();
    P_.template middleCols<3>(b).setZero();
    P_.template block<3, 3>(b, b) = P_b;
  }
}

template <class L>
void Navigator<L>::apply_magnitude(const MagSample& s, UpdateStatus checks) {
  const Vec3 m_used_b = s.field_b_T - est_.mag_bias_T;
  const Vec3 m_n_hat = s.model_n_T + est_.field_error_T;
  apply_block(s.t_s, MeasurementKind::kMagMagnitude,
              magnetometer_magnitude_block<L>(m_used_b, m_n_hat, s.white_scale * params_.mag.white_T, P_),
              params_.mag.heading_nis_gate,
              checks);
}

template <class L>
void Navigator<L>::check_health(bool repair) {
  const bool finite = std::isfinite(nav_.lat_rad) && std::isfinite(nav_.lon_rad) && std::isfinite(nav_.height_m) &&
                      nav_.vel_n.allFinite() && nav_.q_nb.coeffs().allFinite() &&
                      std::isfinite(P_.diagonal().sum());  // a NaN or infinite variance makes the sum so
  if (!finite || (repair && !P_.allFinite()))
    throw std::runtime_error("numerical failure at t = " + std::to_string(t_s_) +
                             " s: the navigation state or its covariance is no longer finite (§8b)");
  if (repair && repair_covariance(P_)) ++covariance_repairs_;
}

template <class L>
void Navigator<L>::feedback(const StateVec& x) {
  apply_feedback<L>(x, nav_, est_);
  if (tape_) tape_->add_correction(x);
}

template <class L>
void Navigator<L>::add_record(double t_s, MeasurementKind kind, UpdateStatus status, const Vec3& z,
                              const Vec3& s_diag, double nis) {
  if (num_records_ == kRecordCapacity) throw std::runtime_error("innovation record buffer full");
  InnovationRecord& r = records_[num_records_++];
  r.t_s = t_s;
  r.kind = kind;
  r.status = status;
  r.z = z;
  r.s_diag = s_diag;
  r.nis = nis;
}

// The library compiles each layout's navigator once (cpp/src/navigator_instance.cpp.in); users
// of the header link to those instead of compiling their own.
#ifndef INSFUSION_INSTANTIATING_NAVIGATOR
#define INSFUSION_EXTERN_NAVIGATOR(mb, fe, sf) extern template class Navigator<StateLayout<mb, fe, sf>>;
INSFUSION_FOR_EACH_LAYOUT(INSFUSION_EXTERN_NAVIGATOR)
#undef INSFUSION_EXTERN_NAVIGATOR
#endif

}  // namespace insfusion
