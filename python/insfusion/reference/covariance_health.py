"""Numerical health of the covariance (docs/algorithm.md §8b): the finiteness guard and the repair
of an indefinite P on its correlation matrix."""
from __future__ import annotations

import numpy as np

INDEFINITE_TOLERANCE = 1e-9


class NumericalFailure(RuntimeError):
    """The navigation state or its covariance is no longer finite (§8b)."""


def check_finite(t_s: float, state_values: np.ndarray, P: np.ndarray, whole_P: bool) -> None:
    """§8b: the state and diag P (or, with whole_P, all of P) must be finite."""
    covariance = P if whole_P else np.diag(P)
    if not (np.all(np.isfinite(state_values)) and np.all(np.isfinite(covariance))):
        raise NumericalFailure(f"numerical failure at t = {t_s:.6f} s: the navigation state or its covariance "
                               "is no longer finite (§8b)")


def repair_covariance(P: np.ndarray) -> tuple[np.ndarray, bool]:
    """(P, False) when P is positive definite or only semidefinite; else (the repaired P, True)."""
    try:
        np.linalg.cholesky(P)
        return P, False
    except np.linalg.LinAlgError:
        pass
    P = P.copy()
    repaired = False
    for i in np.flatnonzero(np.diag(P) < 0.0):        # a negative variance: its magnitude, alone
        v = -P[i, i]
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = v
        repaired = True
    sd = np.sqrt(np.diag(P))
    inv = np.divide(1.0, sd, out=np.zeros_like(sd), where=sd > 0.0)
    C = P * np.outer(inv, inv)
    lam, V = np.linalg.eigh(C)
    if lam.min() >= -INDEFINITE_TOLERANCE:
        return P, repaired
    P = (V * np.maximum(lam, 0.0)) @ V.T * np.outer(sd, sd)
    return 0.5 * (P + P.T), True
