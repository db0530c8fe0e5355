"""Fixed-interval smoother: the Rauch-Tung-Striebel backward pass over the nodes of the
closed-loop filter (docs/algorithm.md §10).

The filter resets its error state to zero after every feedback (§7), so the pass works on the
error between the stored filter states, never on the total state. Node j is the filter's state
at t_j after every update there and before the propagation that leaves t_j; the propagation
j -> j+1 used Phi_j and predicted P-_{j+1}; dx_{j+1} is the sum of the error vectors fed back
at node j+1 (and the hard-iron fit's change, §5a step 0). At the last node J: dxs_J = 0,
Ps_J = P+_J; for j = J-1 down to 0:

    e      = dx_{j+1} + dxs_{j+1}                  (smoothed error at j+1 relative to the
                                                    nominal state the filter predicted there)
    A_j    = P+_j Phi_j^T (P-_{j+1})^-1            (by a Cholesky factorization of P-_{j+1})
    dxs_j  = A_j e
    Ps_j   = P+_j + A_j (Ps_{j+1} - P-_{j+1}) A_j^T,   then Ps_j = (Ps_j + Ps_j^T) / 2

except after a reset (§10 Resets): when a GNSS block reset its states at node j+1 (§8a), the
pass restarts at node j as at a last node, dxs_j = 0, Ps_j = P+_j; nothing after a reset reaches
the nodes before it.

The smoothed state at node j is node j's state with the feedback of §7 applied with x = dxs_j
(navigator.feedback); its covariance is Ps_j.

The nodes need the covariance at every step: with covariance_interval_s > 0 (§8c) the navigator
refuses to record them (ValueError), and so does run_batch(smooth=True).
"""
from __future__ import annotations

import numpy as np


def solve_spd(P: np.ndarray, B: np.ndarray) -> np.ndarray:
    """P^-1 B for a symmetric positive definite P, by the Cholesky factor of P equilibrated by
    its diagonal (P = D C D, D = diag(sqrt(P_ii)), C = L L^T): the states range from metres to
    rad/s, and the scaling makes the solve's accuracy depend on C's condition alone. Raises
    numpy.linalg.LinAlgError when P is not positive definite."""
    diag = np.diag(P)
    if not np.all(diag > 0.0):
        raise np.linalg.LinAlgError("solve_spd: the diagonal of P is not positive")
    d = np.sqrt(diag)
    L = np.linalg.cholesky(P / np.outer(d, d))
    Y = np.linalg.solve(L, B / d[:, None])
    return np.linalg.solve(L.T, Y) / d[:, None]


def smoother_gain(P_plus: np.ndarray, Phi: np.ndarray, P_minus_next: np.ndarray) -> np.ndarray:
    """A_j = P+_j Phi_j^T (P-_{j+1})^-1 (§10), as (P-_{j+1}^-1 Phi_j P+_j)^T (P+, P- symmetric)."""
    return solve_spd(P_minus_next, Phi @ P_plus).T


def rts_backward(P_plus: np.ndarray, Phi: np.ndarray, P_minus: np.ndarray, dx: np.ndarray,
                 reset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The backward pass of §10 over J + 1 nodes.

    P_plus (J+1, n, n): P+_j of every node; Phi (J, n, n): Phi_j of the propagation j -> j+1;
    P_minus (J, n, n): P_minus[j] = P-_{j+1}, the covariance that propagation predicted;
    dx (J+1, n): dx[j] = dx_j, the corrections fed back at node j (dx[0] does not enter: node 0's
    own corrections are already in its state); reset (J,) bool or None (no reset): reset[j], a
    GNSS block reset its states at node j+1 (§8a), and the pass restarts at node j (§10 Resets:
    dxs_j = 0, Ps_j = P+_j; dx_{j+1}, P-_{j+1} and Phi_j do not enter).
    Returns dxs (J+1, n), the smoothed error of every node relative to its filter state
    (dxs[J] = 0), and Ps (J+1, n, n), the smoothed covariances (Ps[J] = P+_J)."""
    P_plus = np.asarray(P_plus, dtype=float)
    Phi = np.asarray(Phi, dtype=float)
    P_minus = np.asarray(P_minus, dtype=float)
    dx = np.asarray(dx, dtype=float)
    if P_plus.ndim != 3 or P_plus.shape[1] != P_plus.shape[2] or P_plus.shape[0] < 1:
        raise ValueError(f"P_plus: shape {P_plus.shape}, expected (J+1, n, n) with J >= 0")
    n_nodes, n = P_plus.shape[0], P_plus.shape[1]
    for name, a, shape in (("Phi", Phi, (n_nodes - 1, n, n)),
                           ("P_minus", P_minus, (n_nodes - 1, n, n)),
                           ("dx", dx, (n_nodes, n))):
        if a.shape != shape:
            raise ValueError(f"{name}: shape {a.shape}, expected {shape} for {n_nodes} nodes of "
                             f"{n} states")
    reset = (np.zeros(n_nodes - 1, dtype=bool) if reset is None
             else np.asarray(reset, dtype=bool))
    if reset.shape != (n_nodes - 1,):
        raise ValueError(f"reset: shape {reset.shape}, expected ({n_nodes - 1},) for "
                         f"{n_nodes} nodes")
    dxs = np.zeros((n_nodes, n))
    Ps = np.empty((n_nodes, n, n))
    Ps[-1] = P_plus[-1]
    for j in range(n_nodes - 2, -1, -1):
        if reset[j]:
            # §10 Resets: node j restarts as a last node (its dxs_j stays 0)
            Ps[j] = P_plus[j]
            continue
        e = dx[j + 1] + dxs[j + 1]
        A = smoother_gain(P_plus[j], Phi[j], P_minus[j])
        dxs[j] = A @ e
        P = P_plus[j] + A @ (Ps[j + 1] - P_minus[j]) @ A.T
        Ps[j] = 0.5 * (P + P.T)
    return dxs, Ps
