// GNSS fixes that arrive late (docs/algorithm.md §8d). A receiver's fix reaches a real-time loop
// up to delay_s after the time it was measured at, when the IMU has moved on. This navigator keeps
// two earlier copies of the streaming navigator, taken 1.5 delay_s of state time apart, and every
// input since the older one. A fix stamped before the state time but after a copy is fused by
// going back: the newest copy before the fix's time is restored, the fix pushed (it waits in the
// queue for its time, §8) and the inputs since that copy pushed again in their order; a copy the
// replay passes is taken again. The state is then what it would have been with the fix pushed on
// time. Storage is sized at construction from delay_s and the IMU rate: nothing is allocated
// per sample. The replayed magnetometer samples leave no new records; the late fix's own records
// are the records of its push. delay_s = 0: a plain Navigator.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <vector>

#include "insfusion/navigator.hpp"

namespace insfusion {

template <class L>
class DelayedFixNavigator {
 public:
  DelayedFixNavigator(const FilterParams& params, const InitialState& init, double delay_s)
      : delay_s_(delay_s), now_(params, init), older_(now_), newer_(now_) {
    if (!(delay_s >= 0.0) || !std::isfinite(delay_s))
      throw std::invalid_argument("gnss delay_s: expected a finite delay >= 0 s");
    if (delay_s > 0.0) {
      // 3 delay_s of inputs at most between two copies' passes (1.5 delay_s apart), IMU and
      // magnetometer at up to four times the declared IMU rate, and room for the fixes.
      const double rate = std::max(params.noise.imu_rate_hz, 1.0);
      inputs_.reserve(static_cast<std::size_t>(std::ceil(3.0 * delay_s * rate * 8.0)) + 256);
    }
  }

  void push_imu(double t_k, const Vec3& dtheta_raw_b, const Vec3& dvel_raw_b, double var_att = 0.0,
                double var_vel = 0.0) {
    late_ = false;
    now_.push_imu(t_k, dtheta_raw_b, dvel_raw_b, var_att, var_vel);
    keep(Input::imu(t_k, dtheta_raw_b, dvel_raw_b, var_att, var_vel));
    if (delay_s_ > 0.0 && now_.time_s() - newer_.time_s() >= 1.5 * delay_s_) move_copies();
  }

  void push_mag(const MagSample& sample) {
    late_ = false;
    now_.push_mag(sample);
    keep(Input::of(sample));
  }

  void push_gnss(const GnssFix& fix) {
    late_ = false;
    const double tol = now_.params().time_tolerance_s;
    if (delay_s_ > 0.0 && inputs_.size() == inputs_.capacity()) move_copies();
    // a copy taken before the fix's time; or the start itself, where a fix at t_0 is applied at once
    auto before = [&](const Navigator<L>& copy, bool at_start) {
      return copy.time_s() < fix.t_s - tol || (at_start && copy.time_s() <= fix.t_s + tol);
    };
    const bool from_newer = before(newer_, newer_at_start_);
    if (!(delay_s_ > 0.0) || !(fix.t_s < now_.time_s() - tol) || !(from_newer || before(older_, older_at_start_))) {
      now_.push_gnss(fix);   // on time, or later than the copies reach: as the Navigator does (stale)
      keep(Input::of(fix));
      return;
    }
    Navigator<L> restored = from_newer ? newer_ : older_;
    restored.push_gnss(fix);   // queued, or at t_0 applied; throws on a bad fix before anything here has changed
    now_ = restored;
    const std::size_t start = from_newer ? newer_at_ : 0;
    late_ = true;
    num_late_ = 0;
    collect_records_of(fix);   // a fix at t_0 is applied by its push
    for (std::size_t i = start; i < inputs_.size(); ++i) {
      if (i == newer_at_ && !from_newer) newer_ = now_;   // the newer copy again, now with the fix
      replay(inputs_[i]);
      collect_records_of(fix);
    }
    if (!from_newer && newer_at_ == inputs_.size()) newer_ = now_;   // the newer copy was the state itself
    inputs_.insert(inputs_.begin() + static_cast<std::ptrdiff_t>(start), Input::of(fix));   // replayed first from now on
    if (start < newer_at_ || (start == newer_at_ && !from_newer)) ++newer_at_;
    ++replays_;
  }

  const Navigator<L>& current() const { return now_; }
  double time_s() const { return now_.time_s(); }
  /// The records left by the last push call (a late fix: its own, from the replay).
  int num_records() const { return late_ ? num_late_ : now_.num_records(); }
  const InnovationRecord& record(int i) const { return late_ ? late_records_.at(i) : now_.record(i); }
  /// How many fixes were fused by going back.
  int replays() const { return replays_; }

 private:
  struct Input {
    enum class Kind { kImu, kGnss, kMag } kind = Kind::kImu;
    double t_s = 0.0;
    Vec3 dtheta_b = Vec3::Zero(), dvel_b = Vec3::Zero();
    double var_att = 0.0, var_vel = 0.0;
    GnssFix fix;
    MagSample mag;
    static Input imu(double t_k, const Vec3& dtheta, const Vec3& dvel, double var_att, double var_vel) {
      Input in;
      in.t_s = t_k;
      in.dtheta_b = dtheta;
      in.dvel_b = dvel;
      in.var_att = var_att;
      in.var_vel = var_vel;
      return in;
    }
    static Input of(const GnssFix& f) {
      Input in;
      in.kind = Kind::kGnss;
      in.t_s = f.t_s;
      in.fix = f;
      return in;
    }
    static Input of(const MagSample& m) {
      Input in;
      in.kind = Kind::kMag;
      in.t_s = m.t_s;
      in.mag = m;
      return in;
    }
  };

  /// The late fix's records among those of the navigator's last push.
  void collect_records_of(const GnssFix& fix) {
    for (int r = 0; r < now_.num_records(); ++r) {
      const InnovationRecord& rec = now_.record(r);
      const bool gnss = rec.kind == MeasurementKind::kGnssPosition || rec.kind == MeasurementKind::kGnssVelocity;
      if (gnss && rec.t_s == fix.t_s && num_late_ < int(late_records_.size())) late_records_[num_late_++] = rec;
    }
  }

  void keep(const Input& in) {
    if (!(delay_s_ > 0.0)) return;
    while (inputs_.size() == inputs_.capacity()) move_copies();   // faster data than sized for: a shorter reach
    inputs_.push_back(in);
  }

  /// older = newer, newer = now; the inputs before the new older copy are dropped.
  void move_copies() {
    older_ = newer_;
    older_at_start_ = newer_at_start_;
    newer_at_start_ = false;
    inputs_.erase(inputs_.begin(), inputs_.begin() + static_cast<std::ptrdiff_t>(newer_at_));
    newer_ = now_;
    newer_at_ = inputs_.size();
  }

  void replay(const Input& in) {
    switch (in.kind) {
      case Input::Kind::kImu: now_.push_imu(in.t_s, in.dtheta_b, in.dvel_b, in.var_att, in.var_vel); break;
      case Input::Kind::kGnss: now_.push_gnss(in.fix); break;
      case Input::Kind::kMag: now_.push_mag(in.mag); break;
    }
  }

  double delay_s_;
  Navigator<L> now_, older_, newer_;
  std::vector<Input> inputs_;     // since older_, in push order; capacity fixed at construction
  std::size_t newer_at_ = 0;      // inputs_[newer_at_..] came after newer_
  bool older_at_start_ = true, newer_at_start_ = true;   // the copy is the initial state (no IMU pushed)
  std::array<InnovationRecord, Navigator<L>::kRecordCapacity> late_records_{};
  int num_late_ = 0;
  bool late_ = false;
  int replays_ = 0;
};

}  // namespace insfusion
