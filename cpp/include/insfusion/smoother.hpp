// The batch smoother (docs/algorithm.md §10): the filter over whole arrays, as run_batch, then a
// Rauch-Tung-Striebel backward pass over its stored states. Memory stays bounded on long runs:
// the forward pass keeps a copy of the navigator every checkpoint_rows rows, and the backward pass
// recomputes one stretch at a time from its checkpoint, keeping that stretch's records only
// (identical numbers to keeping all of them, one more forward pass of work). The stretch before
// is recomputed on a second thread while one is smoothed, when the machine has two cores.
#pragma once

#include <cstddef>

#include "insfusion/batch.hpp"

namespace insfusion {

constexpr std::size_t kDefaultCheckpointRows = 500;

struct SmootherSummary {
  /// The filter fused heading-only samples with their gain held off roll and pitch, so the
  /// smoother ran on its own forward pass with the hold released (§10).
  bool heading_hold_released = false;
};

/// run_batch into `filtered`, then the smoothed rows into `smoothed` (its nav, std_dev,
/// cov_blocks, bias and extra; same shapes; its innovations are not written). Row k of both is
/// the state at IMU sample k; the last rows are equal unless the heading hold was released.
SmootherSummary run_batch_smoothed(const FilterParams& params, const InitialState& init, const BatchInputs& in,
                                   BatchOutputs& filtered, BatchOutputs& smoothed,
                                   std::size_t checkpoint_rows = kDefaultCheckpointRows);

}  // namespace insfusion
