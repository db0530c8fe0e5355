// The batch smoother with checkpoints (see smoother.hpp, docs/algorithm.md §10).
#include "insfusion/smoother.hpp"

#include <algorithm>
#include <array>
#include <functional>
#include <future>
#include <stdexcept>
#include <thread>
#include <vector>

#include "batch_rows.hpp"
#include "insfusion/rts.hpp"

namespace insfusion {
namespace {

/// A node's smoothed error and the filter state it corrects.
template <class L>
struct SmoothedNode {
  SmoothedError<L::kSize> error;
  NavState nav;
  SensorEstimates est;
};

/// Write the smoothed state of a node (its filter state corrected by the smoothed error, §7)
/// into its rows, each at its IMU sample's time.
template <class L>
void write_smoothed_rows(const SmoothedNode<L>& node, const RowRange& rows, const BatchInputs& in, BatchOutputs& out) {
  if (rows.count == 0) return;
  NavState nav = node.nav;
  SensorEstimates est = node.est;
  apply_feedback<L>(node.error.dx, nav, est);
  for (std::size_t k = rows.first; k < rows.first + rows.count; ++k)
    batch_rows::write_state_row<L>(in.imu[k * kImuCols], nav, est, node.error.P, k, out);
}

template <class L>
struct Checkpoint {
  Navigator<L> nav;
  batch_rows::Cursor cursor;
};

/// The forward pass from nav over every row, keeping a checkpoint every `rows` rows; writes the
/// filter's rows into *out if given.
template <class L>
std::vector<Checkpoint<L>> forward_with_checkpoints(Navigator<L>& nav, const FilterParams& params, const BatchInputs& in,
                                                    BatchOutputs* out, std::size_t rows) {
  std::vector<Checkpoint<L>> checkpoints;
  checkpoints.reserve((in.n_imu + rows - 1) / rows);
  batch_rows::Cursor cursor;
  while (cursor.row < in.n_imu) {
    checkpoints.push_back({nav, cursor});
    batch_rows::advance_rows<L>(nav, cursor, std::min(cursor.row + rows, in.n_imu), params, in, out, nullptr);
  }
  return checkpoints;
}

/// Whether the filter fused a heading-only sample with its gain held off roll and pitch.
bool held_heading_updates(const FilterParams& params, const BatchOutputs& out) {
  if (!params.mag.heading_holds_tilt) return false;
  for (std::size_t i = 0; i < out.n_innovations; ++i) {
    const double* r = out.innovations + i * kInnovationCols;
    if (r[1] == double(MeasurementKind::kMagHeading) && r[2] == double(UpdateStatus::kUsed)) return true;
  }
  return false;
}

template <class L>
SmootherSummary run_smoothed_in(const FilterParams& params, InitialState init, const BatchInputs& in,
                                BatchOutputs& filtered, BatchOutputs& smoothed, std::size_t checkpoint_rows) {
  init.t_s = in.imu[0];
  Navigator<L> nav(params, init);
  filtered.n_innovations = 0;
  std::vector<Checkpoint<L>> checkpoints = forward_with_checkpoints(nav, params, in, &filtered, checkpoint_rows);
  filtered.covariance_repairs = static_cast<std::size_t>(nav.covariance_repairs());
  SmootherSummary summary;
  if (held_heading_updates(params, filtered)) {
    // An RTS pass needs the filter's own (optimal) gains: a forward pass of its own without the hold.
    FilterParams released = params;
    released.mag.heading_holds_tilt = false;
    nav = Navigator<L>(released, init);
    checkpoints = forward_with_checkpoints<L>(nav, released, in, nullptr, checkpoint_rows);
    summary.heading_hold_released = true;
  }
  // The last node: the pass's final state, uncorrected.
  SmoothedNode<L> next{{L::Vec::Zero(), nav.covariance()}, nav.nav(), nav.estimates()};
  auto recompute = [&](std::size_t s, SmootherTape<L>& tape) {
    Navigator<L> replay = checkpoints[s].nav;
    batch_rows::Cursor c = checkpoints[s].cursor;
    const std::size_t row_end = s + 1 < checkpoints.size() ? checkpoints[s + 1].cursor.row : in.n_imu;
    tape.clear();
    replay.set_tape(&tape);
    batch_rows::advance_rows<L>(replay, c, row_end, params, in, nullptr, &tape);
  };
  // Stretch s-1 is recomputed (on a second core when there is one) while stretch s is smoothed.
  const bool ahead_in_parallel = std::thread::hardware_concurrency() > 1;
  std::array<SmootherTape<L>, 2> tapes;
  recompute(checkpoints.size() - 1, tapes[(checkpoints.size() - 1) % 2]);
  for (std::size_t s = checkpoints.size(); s-- > 0;) {
    std::future<void> ahead;
    if (s > 0 && ahead_in_parallel)
      ahead = std::async(std::launch::async, recompute, s - 1, std::ref(tapes[(s - 1) % 2]));
    const SmootherTape<L>& tape = tapes[s % 2];
    for (std::size_t i = tape.size(); i-- > 0;) {
      const SmootherRecord<L>& r = tape[i];
      write_smoothed_rows(next, r.rows_of_next, in, smoothed);
      if (r.reset_next)  // the pass restarts before a GNSS reset, as at a last node (§10)
        next.error = SmoothedError<L::kSize>{L::Vec::Zero(), r.P_plus};
      else
        next.error = rts_backward_step<L::kSize>(r.P_plus, r.Phi, r.P_minus_next, r.dx_next, next.error);
      next.nav = r.nav;
      next.est = r.est;
    }
    write_smoothed_rows(next, tape.rows_at_start(), in, smoothed);
    if (ahead.valid())
      ahead.get();
    else if (s > 0)
      recompute(s - 1, tapes[(s - 1) % 2]);
  }
  return summary;
}

}  // namespace

SmootherSummary run_batch_smoothed(const FilterParams& params, const InitialState& init, const BatchInputs& in,
                                   BatchOutputs& filtered, BatchOutputs& smoothed, std::size_t checkpoint_rows) {
  validate_batch_inputs(in);
  if (checkpoint_rows < 1) throw std::invalid_argument("run_batch_smoothed: checkpoint_rows: expected at least 1");
  if (state_size(params.layout) > kBaseStates && (filtered.extra == nullptr || smoothed.extra == nullptr))
    throw std::invalid_argument("run_batch_smoothed: this state layout needs the extra output buffers");
  return with_layout(params.layout, [&](auto layout) {
    return run_smoothed_in<decltype(layout)>(params, init, in, filtered, smoothed, checkpoint_rows);
  });
}

}  // namespace insfusion
