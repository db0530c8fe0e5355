"""Kalman measurement update for one block (docs/algorithm.md §6).

    S = H P H^T + R,  nis = z^T S^-1 z;  rejected if a chi-square gate is set and nis > gate.
    Otherwise sequential scalar Joseph updates, row by row (= the vector update for diagonal R):
    K = P h^T / (h P h^T + r),  x += K (z_i - h x),  P = (I - K h) P (I - K h)^T + r K K^T
    Optionally some gain rows are forced to zero after K is formed, any set of state rows (the
    navigator uses it for the heading block: the north and east tilt rows kAtt+0, kAtt+1, §6.2);
    the Joseph form is the exact covariance for any gain, and the covariance among the rows
    without gain, P[no_gain, no_gain], is left exactly as it was.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# A set of state rows: a sequence of indices in [0, n) (repeats allowed), or a boolean mask of
# length n (True: no gain); empty means every row gets its gain
ZeroGainRows = Sequence[int] | np.ndarray


@dataclass
class BlockUpdate:
    accepted: bool
    x: np.ndarray        # (n,) error-state estimate; zero when rejected
    P: np.ndarray        # (n, n) covariance after the update; the input P when rejected
    S_diag: np.ndarray   # (m,) diagonal of the innovation covariance
    nis: float           # normalized innovation squared z^T S^-1 z


def innovation_statistics(P: np.ndarray, z: np.ndarray, H: np.ndarray,
                          R: np.ndarray) -> tuple[np.ndarray, float]:
    """S = H P H^T + R and nis = z^T S^-1 z (§6.1)."""
    S = H @ P @ H.T + R
    nis = float(z @ np.linalg.solve(S, z))
    return S, nis


def zero_gain_mask(n: int, zero_gain_rows: ZeroGainRows = ()) -> np.ndarray:
    """(n,) boolean mask of the state rows that get no gain, from indices in [0, n) or a
    boolean mask of length n. Negative or out-of-range indices are errors (NumPy would wrap a
    negative index onto another row without a word)."""
    rows = np.asarray(zero_gain_rows)
    if rows.dtype == bool:
        if rows.shape != (n,):
            raise ValueError(f"zero_gain_rows: a boolean mask of shape {rows.shape}, expected "
                             f"({n},)")
        return rows.copy()
    rows = rows.reshape(-1)
    if rows.size == 0:
        return np.zeros(n, dtype=bool)
    if not np.issubdtype(rows.dtype, np.integer):
        raise ValueError(f"zero_gain_rows: state row indices (integers) or a boolean mask, got "
                         f"{rows.dtype}")
    if np.any((rows < 0) | (rows >= n)):
        raise ValueError(f"zero_gain_rows: indices must be in [0, {n}), got {rows.tolist()}")
    mask = np.zeros(n, dtype=bool)
    mask[rows] = True
    return mask


def sequential_update(P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                      zero_gain_rows: ZeroGainRows = ()) -> tuple[np.ndarray, np.ndarray]:
    """Scalar Joseph updates in row order from x = 0 (§6.2). R must be diagonal. The state rows
    in zero_gain_rows (indices or a boolean mask, see zero_gain_mask) get no gain:
    K[zero_gain_rows] = 0 in every scalar update, after K = a / s is formed (§5, §6.2)."""
    if np.any(R != np.diag(np.diag(R))):
        raise ValueError("sequential_update needs a diagonal R")
    no_gain = zero_gain_mask(P.shape[0], zero_gain_rows)
    any_zeroed = bool(np.any(no_gain))
    x = np.zeros(P.shape[0])
    for h_i, z_i, r_i in zip(H, z, np.diag(R)):
        a = P @ h_i
        s = h_i @ a + r_i
        K = a / s
        if any_zeroed:
            K[no_gain] = 0.0
        x = x + K * (z_i - h_i @ x)
        B = P - np.multiply.outer(K, h_i @ P)
        P = B - np.multiply.outer(B @ h_i, K) + r_i * np.multiply.outer(K, K)
        P = 0.5 * (P + P.T)
    return x, P


def update_block(P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                 nis_gate: float, zero_gain_rows: ZeroGainRows = ()) -> BlockUpdate:
    """§6.1-6.2 for one block; nis_gate <= 0 means no chi-square gate; zero_gain_rows as in
    sequential_update (the statistics S, nis do not depend on them)."""
    S, nis = innovation_statistics(P, z, H, R)
    S_diag = np.diag(S).copy()
    if nis_gate > 0.0 and nis > nis_gate:
        return BlockUpdate(False, np.zeros(P.shape[0]), P, S_diag, nis)
    x, P_new = sequential_update(P, z, H, R, zero_gain_rows)
    return BlockUpdate(True, x, P_new, S_diag, nis)
