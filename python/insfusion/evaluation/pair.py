"""Evaluate a solution file against a truth file (insfusion evaluate / plot): any tool's output
converted to the solution format (DESIGN.md §5) works; the 1-sigma, bias and innovation columns
are used when present.

SOLUTION: a solution.csv or a folder holding one (innovations.csv beside it is read if present).
TRUTH: a truth.csv or a dataset folder holding one.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..dataset import DatasetError, read_csv_columns, read_trajectory
from ..params import INNOVATION_COLUMNS
from ..solution import BIAS_COLUMNS, BIAS_STD_COLUMNS, EXTRA_STD_COLUMNS, STD_COLUMNS
from .consistency import nees_diagonal
from .errors import nav_errors
from .metrics import metrics_from_errors
from .series import run_series


def _file(path: str | Path, name: str) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / name
    if not p.is_file():
        raise DatasetError(f"{p}: no such file (expected {name} or a folder holding it)")
    return p


def load_pair(solution: str | Path, truth: str | Path):
    sol_path, truth_path = _file(solution, "solution.csv"), _file(truth, "truth.csv")
    est, ref = read_trajectory(sol_path), read_trajectory(truth_path)
    for path, traj in ((sol_path, est), (truth_path, ref)):
        if traj.t_s.size == 0:
            raise DatasetError(f"{path}: no epochs (a header line and no rows)")
    cols = read_csv_columns(sol_path, ["t_s"], STD_COLUMNS + EXTRA_STD_COLUMNS + BIAS_COLUMNS + BIAS_STD_COLUMNS)
    inn_path = sol_path.parent / "innovations.csv"
    inn = None
    if inn_path.is_file():
        # z, S and nis are NaN where a record has none (stale, or the unused rows of a 1-row block)
        c = read_csv_columns(inn_path, list(INNOVATION_COLUMNS[:3]), list(INNOVATION_COLUMNS[3:]))
        inn = np.column_stack([c[k] for k in INNOVATION_COLUMNS])
    return est, ref, cols, inn


def evaluate_files(solution: str | Path, truth: str | Path, skip_s: float = 0.0) -> dict:
    """{"metrics": {row: {rms, max, p95}}, "nees": {...} or None, "epochs": N, ...}."""
    est, ref, cols, inn = load_pair(solution, truth)
    err = nav_errors(est, ref)
    span_s = float(err.t_s[-1] - err.t_s[0])
    kept = err.t_s >= err.t_s[0] + skip_s   # the metrics' epochs, and the NEES's
    if not kept.any():
        raise ValueError(f"--skip {skip_s:g} s leaves no epochs (the solution spans {span_s:.1f} s)")
    out = {"metrics": {k: {s: v[s] for s in ("rms", "max", "p95")} for k, v in metrics_from_errors(err, skip_s).items()},
           "epochs": int(err.t_s.size), "duration_s": span_s}
    std = _std_columns(cols, est.t_s.size)
    out["nees"] = None
    if std is not None:
        ne = nees_diagonal(err, *std)
        out["nees"] = {k: float(np.nanmean(v[kept])) for k, v in ne.items()}
        out["nees_note"] = "from the 1-sigma columns (diagonal covariance), attitude in Euler angles"
    return out, (err, est, ref, std, cols, inn)


def _std_columns(cols: dict, n: int):
    need = ["std_north_m", "std_east_m", "std_height_m", "std_vel_n_m_s", "std_vel_e_m_s", "std_vel_d_m_s",
            "std_roll_deg", "std_pitch_deg", "std_yaw_deg"]
    if not all(k in cols and np.all(np.isfinite(cols[k])) for k in need):
        return None
    pos = np.column_stack([cols["std_north_m"], cols["std_east_m"], cols["std_height_m"]])
    vel = np.column_stack([cols["std_vel_n_m_s"], cols["std_vel_e_m_s"], cols["std_vel_d_m_s"]])
    att = np.radians(np.column_stack([cols["std_roll_deg"], cols["std_pitch_deg"], cols["std_yaw_deg"]]))
    return pos, vel, att


def pair_series(err, est, ref, std, cols, inn, step: int | None = None) -> dict:
    n = err.t_s.size
    if step is None:
        dt = float(np.median(np.diff(err.t_s))) if n > 1 else 1.0
        step = max(int(round(1.0 / dt)), 1) if dt > 0 else 1
    if std is None:
        nan = np.full((n, 3), math.nan)
        std = (nan, nan, nan)
    extra = {}
    if all(k in cols for k in BIAS_COLUMNS + BIAS_STD_COLUMNS):
        s = slice(None, None, step)
        extra = {"gyro_bias_deg_h": np.column_stack([cols[k] for k in BIAS_COLUMNS[:3]])[s],
                 "std_gyro_bias_deg_h": np.column_stack([cols[k] for k in BIAS_STD_COLUMNS[:3]])[s],
                 "accel_bias_m_s2": np.column_stack([cols[k] for k in BIAS_COLUMNS[3:]])[s],
                 "std_accel_bias_m_s2": np.column_stack([cols[k] for k in BIAS_STD_COLUMNS[3:]])[s]}
    return run_series(err, est, ref, *std, step=step, innovations=inn, **extra)
