"""Consistency of the filter's reported covariance: NEES per epoch against the truth, its average
over M runs against chi-square bounds, and NIS per sensor from the innovations.

NEES_k = e_k^T P_k^-1 e_k for each 3-dof block: position (dN, dE, dD in metres against the
position block of cov_blocks), velocity, attitude (phi from C_hat C^T against the phi block).
For a consistent filter NEES_k ~ chi2(3), mean 3; the average over M independent runs at one epoch
times M is chi2(3M), so its two-sided 95 % interval is chi2_{3M}(0.025)/M .. chi2_{3M}(0.975)/M.
NIS (from the engines' innovation rows, column `nis`) ~ chi2(3) per used update of each sensor.
"""
from __future__ import annotations

import numpy as np

from ..chi_square import gate_for_probability
from ..params import KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG, STATUS_USED
from .errors import NavErrors

BLOCKS = ("position", "velocity", "attitude")
SENSORS = {KIND_GNSS_POSITION: "gnss_position", KIND_GNSS_VELOCITY: "gnss_velocity", KIND_MAG: "magnetometer"}


def chi2_quantile(p: float, dof: float) -> float:
    """The x with P(X <= x) = p for X chi-square with dof degrees of freedom (exact: chi_square.py)."""
    return gate_for_probability(1.0 - p, dof)


def nees_bounds(runs: int, dof: int = 3) -> tuple[float, float]:
    """Two-sided 95 % interval of the average NEES over `runs` independent runs."""
    m = max(int(runs), 1)
    return chi2_quantile(0.025, dof * m) / m, chi2_quantile(0.975, dof * m) / m


def quadratic_form(e: np.ndarray, P: np.ndarray) -> np.ndarray:
    """e_k^T P_k^-1 e_k for (N, d) errors and (N, d, d) symmetric covariances.

    For d = 3 in closed form, scaled by the 1-sigma first (u = e / s, R = P / (s s^T), the
    correlations): u^T R^-1 u = u^T adj(R) u / det(R), a tenth of the time of a batched solve."""
    if e.shape[1] != 3:
        x = np.linalg.solve(P, e[..., None])[..., 0]
        return np.einsum("ni,ni->n", e, x)
    s = np.sqrt(np.diagonal(P, axis1=1, axis2=2))
    u = e / s
    r01 = P[:, 0, 1] / (s[:, 0] * s[:, 1])
    r02 = P[:, 0, 2] / (s[:, 0] * s[:, 2])
    r12 = P[:, 1, 2] / (s[:, 1] * s[:, 2])
    a00, a11, a22 = 1.0 - r12 ** 2, 1.0 - r02 ** 2, 1.0 - r01 ** 2   # adj(R), unit diagonal of R
    a01, a02, a12 = r02 * r12 - r01, r01 * r12 - r02, r01 * r02 - r12
    det = 1.0 + 2.0 * r01 * r02 * r12 - r01 ** 2 - r02 ** 2 - r12 ** 2
    x, y, z = u.T
    return (a00 * x * x + a11 * y * y + a22 * z * z + 2.0 * (a01 * x * y + a02 * x * z + a12 * y * z)) / det


def nees(err: NavErrors, cov_blocks: np.ndarray, step: int = 1) -> dict[str, np.ndarray]:
    """NEES of each block at every step-th epoch; cov_blocks (N, 3, 3, 3): position, velocity,
    attitude, one per error epoch."""
    if cov_blocks.shape[0] != err.t_s.size:
        raise ValueError(f"nees: {cov_blocks.shape[0]} covariances for {err.t_s.size} error epochs")
    err, cov_blocks = err.every(step), cov_blocks[::step]
    phi = err.phi_rad if err.phi_rad is not None else err.euler_rad
    return {"position": quadratic_form(err.pos_ned_m, cov_blocks[:, 0]),
            "velocity": quadratic_form(err.vel_ned_m_s, cov_blocks[:, 1]),
            "attitude": quadratic_form(phi, cov_blocks[:, 2])}


def nees_diagonal(err: NavErrors, std_ned_m: np.ndarray, std_vel: np.ndarray, std_euler_rad: np.ndarray):
    """NEES from 1-sigma columns only (a solution.csv without the full blocks): the errors per axis
    over their 1-sigma, squared and summed; attitude in Euler angles. An approximation where the
    blocks have large off-diagonal terms."""
    def q(e, s):
        return np.sum((e / np.where(s > 0, s, np.nan)) ** 2, axis=1)
    return {"position": q(err.pos_ned_m, std_ned_m), "velocity": q(err.vel_ned_m_s, std_vel),
            "attitude": q(err.euler_rad, std_euler_rad)}


def summarize_nees(per_run: list[dict[str, np.ndarray]], dof: int = 3) -> dict:
    """Average over runs at each epoch (runs of one length), then over time; bounds for M runs.

    Returns per block: mean (time average of the run average), median, fraction of epochs whose
    run average lies within the 95 % bounds, and the bounds themselves."""
    m = len(per_run)
    lo, hi = nees_bounds(m, dof)
    out = {"runs": m, "dof": dof, "bounds_95": [lo, hi]}
    for b in BLOCKS:
        series = [r[b] for r in per_run if b in r]
        if not series:
            continue
        n = min(s.size for s in series)
        avg = np.mean(np.stack([s[:n] for s in series]), axis=0)
        ok = np.isfinite(avg)
        out[b] = {"mean": float(np.mean(avg[ok])), "median": float(np.median(avg[ok])),
                  "fraction_in_bounds": float(np.mean((avg[ok] >= lo) & (avg[ok] <= hi)))}
    return out


def nis_by_sensor(innovations: np.ndarray) -> dict[str, dict[str, float]]:
    """Mean NIS and the share of used updates above chi2_3(0.95) = 7.815 per sensor (dof 3)."""
    out = {}
    for kind, name in SENSORS.items():
        rows = innovations[(innovations[:, 1] == kind) & (innovations[:, 2] == STATUS_USED)]
        if rows.shape[0] == 0:
            continue
        nis = rows[:, 9]
        out[name] = {"updates": int(rows.shape[0]), "mean": float(np.mean(nis)),
                     "fraction_above_95": float(np.mean(nis > 7.814727903251178))}
    return out


def average_nis(per_run: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    out = {}
    for name in SENSORS.values():
        rows = [r[name] for r in per_run if name in r]
        if rows:
            w = np.array([r["updates"] for r in rows], float)
            out[name] = {"updates": int(w.sum()), "mean": float(np.average([r["mean"] for r in rows], weights=w)),
                         "fraction_above_95": float(np.average([r["fraction_above_95"] for r in rows], weights=w)),
                         "dof": 3}
    return out
