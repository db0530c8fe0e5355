"""A self-contained report folder: report.md with PNG figures (matplotlib, Agg backend).

Figures for one run (the first run of the first mode, or a solution/truth pair given to
`insfusion plot`): trajectory, errors against time with the filter's +-3 sigma, horizontal error of
the integrated solution against GNSS alone and INS alone, bias estimates against their truth (when
the truth is known: simulated runs), GNSS innovations with +-3 sqrt(S), and position NEES.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path) -> None:
    """Lay out, write as PNG and release a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)


def label_time_axes(axes) -> None:
    """A legend on the first panel, "time, s" under the bottom row."""
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time, s")


def plot_trajectory(series_by_mode: dict[str, dict], path: Path) -> None:
    plt = _plt()
    n = len(series_by_mode)
    cols = min(n, 3)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 4.2 * rows), squeeze=False)
    for ax, (mode, s) in zip(axes.flat, series_by_mode.items()):
        ax.plot(s["truth_ne_m"][:, 1], s["truth_ne_m"][:, 0], "k-", lw=2.5, alpha=0.35, label="truth")
        ax.plot(s["est_ne_m"][:, 1], s["est_ne_m"][:, 0], "C0-", lw=0.8, label="insfusion")
        ax.set_title(mode)
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    save_figure(fig, path)


def plot_errors(s: dict, path: Path, title: str) -> None:
    plt = _plt()
    t = s["t_s"] - s["t_s"][0]
    panels = [("north, m", s["err_pos_ned_m"][:, 0], s["std_ned_m"][:, 0]),
              ("east, m", s["err_pos_ned_m"][:, 1], s["std_ned_m"][:, 1]),
              ("down, m", s["err_pos_ned_m"][:, 2], s["std_ned_m"][:, 2]),
              ("v north, m/s", s["err_vel_ned_m_s"][:, 0], s["std_vel_ned_m_s"][:, 0]),
              ("v east, m/s", s["err_vel_ned_m_s"][:, 1], s["std_vel_ned_m_s"][:, 1]),
              ("v down, m/s", s["err_vel_ned_m_s"][:, 2], s["std_vel_ned_m_s"][:, 2]),
              ("roll, deg", s["err_euler_deg"][:, 0], s["std_euler_deg"][:, 0]),
              ("pitch, deg", s["err_euler_deg"][:, 1], s["std_euler_deg"][:, 1]),
              ("heading, deg", s["err_euler_deg"][:, 2], s["std_euler_deg"][:, 2])]
    fig, axes = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    for ax, (name, e, sd) in zip(axes.flat, panels):
        ax.fill_between(t, -3 * sd, 3 * sd, color="C1", alpha=0.25, lw=0, label="±3σ (filter)")
        ax.plot(t, e, "C0-", lw=0.7, label="error")
        ax.set_ylabel(name)
        lim = np.nanpercentile(np.abs(np.r_[e, 3 * sd]), 99.5) * 1.2 if e.size else 1.0
        if np.isfinite(lim) and lim > 0:
            ax.set_ylim(-lim, lim)
    for ax in axes[-1]:
        ax.set_xlabel("time, s")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title)
    save_figure(fig, path)


def plot_subsystems(s: dict, path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    t0 = s["t_s"][0]
    if "ins_horizontal_m" in s:
        ax.semilogy(s["ins_t_s"] - t0, np.maximum(s["ins_horizontal_m"], 1e-3), "C3-", label="INS alone")
    if "gnss_horizontal_m" in s:
        ax.semilogy(s["gnss_t_s"] - t0, np.maximum(s["gnss_horizontal_m"], 1e-3), "C2.", ms=1.5, label="GNSS alone")
    e = np.hypot(s["err_pos_ned_m"][:, 0], s["err_pos_ned_m"][:, 1])
    ax.semilogy(s["t_s"] - t0, np.maximum(e, 1e-3), "C0-", label="insfusion (integrated)")
    ax.set_xlabel("time, s")
    ax.set_ylabel("horizontal position error, m")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)


def plot_biases(s: dict, path: Path) -> bool:
    if "gyro_bias_deg_h" not in s:
        return False
    plt = _plt()
    t = s["t_s"] - s["t_s"][0]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for i, axis in enumerate("xyz"):
        for row, (key, std, true, unit) in enumerate([
                ("gyro_bias_deg_h", "std_gyro_bias_deg_h", "true_gyro_bias_deg_h", "gyro bias, deg/h"),
                ("accel_bias_m_s2", "std_accel_bias_m_s2", "true_accel_bias_m_s2", "accel bias, m/s²")]):
            ax = axes[row, i]
            est, sd = s[key][:, i], s[std][:, i]
            ax.fill_between(t, est - 3 * sd, est + 3 * sd, color="C1", alpha=0.25, lw=0, label="estimate ±3σ")
            ax.plot(t, est, "C0-", lw=0.8, label="estimate")
            if true in s:
                ax.plot(t, s[true][:, i], "k--", lw=1.0, label="truth")
            ax.set_ylabel(f"{unit} ({axis})")
    for ax in axes[-1]:
        ax.set_xlabel("time, s")
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, path)
    return True


def plot_innovations(s: dict, path: Path) -> bool:
    inn = s.get("innovations")
    if inn is None or inn.shape[0] == 0:
        return False
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(12, 7), sharex=True)
    t0 = s["t_s"][0]
    for col, (kind, name, unit) in enumerate([(0, "GNSS position", "m"), (1, "GNSS velocity", "m/s")]):
        rows = inn[(inn[:, 1] == kind) & (inn[:, 2] == 1)]
        for i, axis in enumerate("NED"):
            ax = axes[i, col]
            if rows.shape[0]:
                sd = np.sqrt(np.clip(rows[:, 6 + i], 0, None))
                ax.fill_between(rows[:, 0] - t0, -3 * sd, 3 * sd, color="C1", alpha=0.25, lw=0, label="±3√S")
                ax.plot(rows[:, 0] - t0, rows[:, 3 + i], "C0.", ms=1.5, label="innovation")
            ax.set_ylabel(f"{name} {axis}, {unit}")
    label_time_axes(axes)
    save_figure(fig, path)
    return True


def plot_nees(nees_series: dict, bounds: tuple[float, float], path: Path, runs: int) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    t = nees_series["t_s"] - nees_series["t_s"][0]
    for b, c in (("position", "C0"), ("velocity", "C2"), ("attitude", "C3")):
        if b in nees_series:
            ax.semilogy(t, np.maximum(nees_series[b], 1e-3), c, lw=0.8, label=b)
    for v in bounds:
        ax.axhline(v, color="k", ls="--", lw=0.8)
    ax.axhline(3.0, color="k", lw=0.5)
    ax.set_xlabel("time, s")
    ax.set_ylabel(f"NEES, average of {runs} runs")
    ax.set_title("NEES (3 dof) with its 95 % bounds")
    ax.legend()
    save_figure(fig, path)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items() if k not in ("results",)}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def table_json(table: dict) -> dict:
    """The study's table without the per-run results, JSON-ready (NaN -> null)."""
    return _jsonable(table)


def write_study_report(table: dict, folder: str | Path, config_name: str = "") -> Path:
    """report.md + figures + table1.json for a Monte Carlo study (run_study's result)."""
    from .table import nees_text, nis_text, side_by_side
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    results = table.get("results", [])
    series = {r["mode"]: r["series"] for r in results if "series" in r}
    figs = []
    if series:
        plot_trajectory(series, folder / "trajectory.png")
        figs.append(("Trajectories (first run of each mode)", "trajectory.png"))
        mode, s = next(iter(series.items()))
        plot_errors(s, folder / "errors.png", f"errors against time, {mode}, first run (±3σ: the filter's own)")
        figs.append((f"Errors against time with ±3σ, {mode}", "errors.png"))
        plot_subsystems(s, folder / "subsystems.png")
        figs.append((f"Integrated against GNSS alone and INS alone, {mode}", "subsystems.png"))
        if plot_biases(s, folder / "biases.png"):
            figs.append((f"Bias estimates against their truth, {mode}", "biases.png"))
        if plot_innovations(s, folder / "innovations.png"):
            figs.append((f"GNSS innovations with ±3√S, {mode}", "innovations.png"))
    if results:
        n = min(r["nees"]["position"].size for r in results)
        avg = {b: np.mean([r["nees"][b][:n] for r in results], axis=0) for b in ("position", "velocity", "attitude")}
        avg["t_s"] = results[0]["nees_t_s"][:n]
        plot_nees(avg, tuple(table["nees"]["bounds_95"]), folder / "nees.png", len(results))
        figs.append(("NEES against time", "nees.png"))
    lines = ["# insfusion reproduction of the report's Table 1", "",
             f"Configuration: {config_name or 'preset paper'}; {table['runs']} run(s) × modes "
             f"{', '.join(table['modes'])} ({len(results)} runs); seeds {table.get('seeds')}.", "",
             "RMS per run averaged over the runs (definitions: docs/results.md).", "",
             side_by_side(table, markdown=True), "", "```", nees_text(table["nees"]),
             *([nees_text(table["nees_smoothed"], "the smoother")] if "nees_smoothed" in table else []),
             nis_text(table["nis"]),
             *[nees_text(c["nees"], name) for name, c in table.get("compare", {}).items()], "```", "",
             "Per mode (RMS):", ""]
    from .metrics import TABLE_KEYS
    lines.append("| mode | " + " | ".join(TABLE_KEYS) + " |")
    lines.append("|---|" + "---|" * len(TABLE_KEYS))
    for mode, row in table["per_mode"].items():
        lines.append(f"| {mode} | " + " | ".join("—" if row[k] is None else f"{row[k]:.3f}" for k in TABLE_KEYS) + " |")
    growth = table.get("ins_only_horizontal_error_at_s", {})
    if growth:
        lines += ["", "INS alone, mean horizontal error after " +
                  ", ".join(f"{k} s: {v:.1f} m" for k, v in sorted(growth.items(), key=lambda kv: float(kv[0])))]
    for caption, name in figs:
        lines += ["", f"## {caption}", "", f"![{caption}]({name})"]
    (folder / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (folder / "table1.json").write_text(json.dumps(table_json(table), indent=2) + "\n", encoding="utf-8")
    return folder / "report.md"


def write_pair_report(series: dict, metrics: dict, folder: str | Path, nees_summary: dict | None = None) -> Path:
    """Report for one solution/truth pair (insfusion plot)."""
    from .metrics import LABELS, TABLE_KEYS
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    plot_trajectory({"solution": series}, folder / "trajectory.png")
    plot_errors(series, folder / "errors.png", "errors against time (±3σ: the solution's own)")
    figs = [("Trajectory", "trajectory.png"), ("Errors against time with ±3σ", "errors.png")]
    if plot_biases(series, folder / "biases.png"):
        figs.append(("Bias estimates", "biases.png"))
    if plot_innovations(series, folder / "innovations.png"):
        figs.append(("GNSS innovations with ±3√S", "innovations.png"))
    lines = ["# insfusion evaluation", "", "| quantity | RMS | max | 95th percentile |", "|---|---|---|---|"]
    for k in TABLE_KEYS:
        m = metrics[k]
        lines.append(f"| {LABELS[k]} | {m['rms']:.4g} | {m['max']:.4g} | {m['p95']:.4g} |")
    if nees_summary:
        lines += ["", "Mean NEES (3 dof, from the 1-sigma columns): " +
                  ", ".join(f"{k} {v:.2f}" for k, v in nees_summary.items())]
    for caption, name in figs:
        lines += ["", f"## {caption}", "", f"![{caption}]({name})"]
    (folder / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return folder / "report.md"
