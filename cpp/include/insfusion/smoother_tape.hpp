// What the smoother needs from a forward pass (docs/algorithm.md §10): one record per
// propagation, holding node j (its state, estimates and P+_j), the transition Phi_j and
// prediction P-_{j+1} into node j+1, the filter's correction dx_{j+1} there (every feedback until
// the next propagation), whether a GNSS reset happened there (§8a), and the batch rows that node
// j+1 is (none for a split step's middle; more than one after an IMU step too short to propagate,
// §8). The navigator fills it when given one; storage grows to the longest stretch recorded and
// is then reused.
#pragma once

#include <cstddef>
#include <vector>

#include "insfusion/feedback.hpp"
#include "insfusion/mechanization.hpp"

namespace insfusion {

/// Consecutive batch rows.
struct RowRange {
  std::size_t first = 0, count = 0;
  void add(std::size_t row) {
    if (count++ == 0) first = row;
  }
};

template <class L>
struct SmootherRecord {
  NavState nav;
  SensorEstimates est;
  typename L::Mat P_plus;
  typename L::Mat Phi;
  typename L::Mat P_minus_next;
  typename L::Vec dx_next;
  RowRange rows_of_next;  // the batch rows node j+1 is
  bool reset_next = false;  // a GNSS block reset its states at node j+1 (§8a): the pass restarts at j
};

template <class L>
class SmootherTape {
 public:
  using Record = SmootherRecord<L>;

  /// Node j, before the propagation that leaves it.
  void open(const NavState& nav, const SensorEstimates& est, const typename L::Mat& P_plus) {
    if (size_ == records_.size()) records_.emplace_back();
    Record& r = records_[size_++];
    r.nav = nav;
    r.est = est;
    r.P_plus = P_plus;
    r.dx_next.setZero();
    r.rows_of_next = RowRange{};
    r.reset_next = false;
  }

  /// The propagation of the open record.
  void set_transition(const typename L::Mat& Phi, const typename L::Mat& P_minus_next) {
    Record& r = records_[size_ - 1];
    r.Phi = Phi;
    r.P_minus_next = P_minus_next;
  }

  /// A feedback x (§7) at the node the open record leads to; before the first propagation it is
  /// part of node 0 itself and nothing is recorded.
  void add_correction(const typename L::Vec& x) {
    if (size_ > 0) records_[size_ - 1].dx_next += x;
  }

  /// A GNSS reset (§8a) at the node the open record leads to; before the first propagation it
  /// is part of node 0 itself and nothing is recorded.
  void mark_reset() {
    if (size_ > 0) records_[size_ - 1].reset_next = true;
  }

  /// The node current now is batch row `row`: the node the last record leads to, or before the
  /// first record, the node the stretch starts from.
  void mark_row(std::size_t row) {
    if (size_ > 0)
      records_[size_ - 1].rows_of_next.add(row);
    else
      rows_at_start_.add(row);
  }

  /// Forget the records (keeping their storage) for the next stretch.
  void clear() {
    size_ = 0;
    rows_at_start_ = RowRange{};
  }

  std::size_t size() const { return size_; }
  const Record& operator[](std::size_t i) const { return records_[i]; }
  /// The rows of the node the stretch starts from (row 0 at the start of the run).
  const RowRange& rows_at_start() const { return rows_at_start_; }

 private:
  std::vector<Record> records_;
  std::size_t size_ = 0;
  RowRange rows_at_start_;
};

}  // namespace insfusion
