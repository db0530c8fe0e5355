"""The README metrics (Table 1 rows) from the errors of one run, and their average over runs.

Per epoch k (errors estimate minus truth, docs/results.md "Metrics"):
- horizontal position  e_k = sqrt(dN_k^2 + dE_k^2)                 (m)
- vertical position    e_k = |dD_k|                                (m)
- velocity (3-D)       e_k = |dv_k| = sqrt(dvN^2 + dvE^2 + dvD^2)  (m/s)
- roll and pitch       e_k = sqrt((droll_k^2 + dpitch_k^2) / 2)    (deg), jointly: the RMS over
                       both angles, so that it is comparable with a per-angle RMS
- heading              e_k = |wrap(dyaw_k)|, wrapped to (-180, 180] (deg)
Per run: RMS = sqrt(mean_k e_k^2), max = max_k e_k, p95 = the 95th percentile of e_k.
Over runs (and modes): the mean of the per-run RMS (the report's "RMS averaged over the runs"),
the largest max, the mean p95; the pooled RMS sqrt(mean of the per-run mean squares) is kept too.
"""
from __future__ import annotations

import math

import numpy as np

from ..vectors import row_norms
from .errors import NavErrors

TABLE_KEYS = ("horizontal_position_m", "vertical_position_m", "velocity_m_s", "roll_pitch_deg", "heading_deg")
LABELS = {"horizontal_position_m": "horizontal position error, m", "vertical_position_m": "vertical position error, m",
          "velocity_m_s": "velocity error, m/s", "roll_pitch_deg": "roll and pitch error, deg",
          "heading_deg": "heading error, deg"}


def error_magnitudes(err: NavErrors) -> dict[str, np.ndarray]:
    """Per-epoch error e_k of each Table 1 row (NaN-free rows only)."""
    d = err.pos_ned_m
    de = np.degrees(err.euler_rad)
    # sqrt of a sum of squares: a quarter of np.hypot's time over 30 min
    return {"horizontal_position_m": np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]),
            "vertical_position_m": np.abs(d[:, 2]),
            "velocity_m_s": row_norms(err.vel_ned_m_s),
            "roll_pitch_deg": np.sqrt((de[:, 0] ** 2 + de[:, 1] ** 2) / 2.0),
            "heading_deg": np.abs(de[:, 2])}


def summarize(e: np.ndarray) -> dict[str, float]:
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"rms": math.nan, "max": math.nan, "p95": math.nan, "ms": math.nan}
    ms = float(np.mean(e ** 2))
    return {"rms": math.sqrt(ms), "max": float(np.max(e)), "p95": float(np.percentile(e, 95.0)), "ms": ms}


def metrics_from_errors(err: NavErrors, skip_s: float = 0.0,
                        keys: tuple[str, ...] = TABLE_KEYS) -> dict[str, dict[str, float]]:
    """{row: {rms, max, p95, ms}} over the epochs with t >= t0 + skip_s."""
    keep = err.t_s >= err.t_s[0] + skip_s
    mags = error_magnitudes(err)
    return {k: summarize(mags[k][keep]) for k in keys}


def average_runs(per_run: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    """Mean RMS, largest max, mean p95 and pooled RMS over runs; rows absent or NaN stay NaN."""
    out = {}
    keys = [k for k in TABLE_KEYS if any(k in r for r in per_run)]
    for k in keys:
        rows = [r[k] for r in per_run if k in r and math.isfinite(r[k]["rms"])]
        if not rows:
            out[k] = {"rms": math.nan, "max": math.nan, "p95": math.nan, "pooled_rms": math.nan, "runs": 0}
            continue
        out[k] = {"rms": float(np.mean([r["rms"] for r in rows])), "max": float(np.max([r["max"] for r in rows])),
                  "p95": float(np.mean([r["p95"] for r in rows])),
                  "pooled_rms": math.sqrt(float(np.mean([r["ms"] for r in rows]))), "runs": len(rows)}
    return out


def rms_table(metrics: dict[str, dict[str, float]]) -> dict[str, float | None]:
    """{row: RMS} with every Table 1 key; None where the subsystem has no such output."""
    out = {}
    for k in TABLE_KEYS:
        v = metrics.get(k, {}).get("rms", math.nan)
        out[k] = None if v is None or not math.isfinite(v) else float(v)
    return out
