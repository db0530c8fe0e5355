"""A report for a run without a truth (a real log): report.md with PNG figures of the track
against the GNSS fixes, the attitude and its +-3 sigma, the bias estimates with +-3 sigma, the
innovations with +-3 sqrt(S), the run's summary and, when the log carries another estimator's
solution, ours against it (evaluation/peer_report.py). Written by `insfusion run --report DIR`."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..dataset import Dataset
from ..solution import RAD_S_TO_DEG_H, Solution
from .errors import ned_difference
from .peer_comparison import peer_differences
from .peer_report import peer_section, peer_source
from .report import _plt, label_time_axes, plot_innovations, save_figure


def _track_ne_m(solution: Solution, ds: Dataset) -> tuple[np.ndarray, np.ndarray | None]:
    traj = solution.trajectory
    origin = (traj.lat_rad[:1], traj.lon_rad[:1], traj.height_m[:1])
    est = ned_difference(traj.lat_rad, traj.lon_rad, traj.height_m, *origin)
    fixes = None
    if ds.gnss is not None and ds.gnss.t_s.size:
        g = ds.gnss
        fixes = ned_difference(g.lat_rad, g.lon_rad, g.height_m, *origin)
    return est, fixes


def plot_track(solution: Solution, ds: Dataset, path: Path) -> None:
    plt = _plt()
    est, fixes = _track_ne_m(solution, ds)
    fig, ax = plt.subplots(figsize=(6, 5.5))
    if fixes is not None:
        ax.plot(fixes[:, 1], fixes[:, 0], "k.", ms=3, alpha=0.5, label="GNSS fixes")
    ax.plot(est[:, 1], est[:, 0], "C0-", lw=0.9, label="insfusion")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    save_figure(fig, path)


def _bands(ax, t, value, sigma, label, unit):
    ax.fill_between(t, value - 3 * sigma, value + 3 * sigma, color="C1", alpha=0.3, lw=0, label="±3σ")
    ax.plot(t, value, "C0-", lw=0.8, label="estimate")
    ax.set_ylabel(f"{label}, {unit}")


def plot_attitude_and_biases(solution: Solution, path: Path) -> None:
    plt = _plt()
    t = solution.trajectory.t_s - solution.trajectory.t_s[0]
    euler = np.degrees(solution.trajectory.euler_rad)
    euler[:, 2] = np.degrees(np.unwrap(solution.trajectory.euler_rad[:, 2]))
    sd_euler = np.degrees(solution.std_euler_rad)
    fig, axes = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    for i, name in enumerate(("roll", "pitch", "heading")):
        _bands(axes[i, 0], t, euler[:, i], sd_euler[:, i], name, "deg")
        _bands(axes[i, 1], t, solution.gyro_bias_rad_s[:, i] * RAD_S_TO_DEG_H,
               solution.std_gyro_bias_rad_s[:, i] * RAD_S_TO_DEG_H, f"gyro bias {'xyz'[i]}", "deg/h")
        _bands(axes[i, 2], t, solution.accel_bias_m_s2[:, i], solution.std_accel_bias_m_s2[:, i],
               f"accel bias {'xyz'[i]}", "m/s²")
    label_time_axes(axes)
    save_figure(fig, path)


def write_run_report(solution: Solution, ds: Dataset, folder: str | Path, summary: str) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    plot_track(solution, ds, folder / "track.png")
    plot_attitude_and_biases(solution, folder / "attitude_biases.png")
    series = {"t_s": solution.trajectory.t_s, "innovations": solution.innovations}
    has_innovations = plot_innovations(series, folder / "innovations.png")
    traj = solution.trajectory
    lines = [f"# insfusion run: {ds.source}", "",
             f"{traj.t_s.size} epochs over {traj.t_s[-1] - traj.t_s[0]:.1f} s, engine {solution.engine}.",
             "", "```", summary.rstrip(), "```", "",
             "## Track and GNSS fixes", "", "![track](track.png)", "",
             "## Attitude and bias estimates with the filter's ±3σ", "", "![attitude](attitude_biases.png)", ""]
    if has_innovations:
        lines += ["## GNSS innovations with ±3√S", "", "![innovations](innovations.png)", ""]
    rows = peer_differences(solution, ds)
    if rows:
        lines += peer_section(rows, peer_source(ds), float(traj.t_s[0]), folder)
    final = {"roll": solution.std_euler_rad[-1, 0], "pitch": solution.std_euler_rad[-1, 1],
             "heading": solution.std_euler_rad[-1, 2]}
    lines += ["Final 1-sigma: " + ", ".join(f"{k} {math.degrees(v):.3f} deg" for k, v in final.items())
              + f", horizontal {float(np.hypot(*solution.std_ned_m[-1, :2])):.2f} m."]
    (folder / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return folder / "report.md"
