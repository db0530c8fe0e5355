"""The report section on the log's own second opinion (evaluation/peer_comparison.py): a table
of ours-minus-peer differences beside the GNSS fixes against the same peer, a figure of the
differences over time inside our +-3 sigma, and the same rows as JSON."""
from __future__ import annotations

import json
from pathlib import Path

from .peer_comparison import Difference
from .report import _plt, save_figure

FIGURE_GROUPS = ("position", "velocity", "body velocity", "attitude", "gyro bias", "accel bias")


def _fmt(v, pct: bool = False) -> str:
    if v is None:
        return "—"
    return f"{100.0 * v:.0f} %" if pct else f"{v:.4g}"


def peer_table(rows: list[Difference]) -> list[str]:
    lines = ["| quantity | unit | samples | mean | RMS | max abs | within our 3σ |",
             "|---|---|---|---|---|---|---|"]
    for d in rows:
        r = d.row()
        lines.append(f"| {d.group}: {d.quantity} | {d.unit} | {r['samples']} | {_fmt(r['mean'])} | "
                     f"{_fmt(r['rms'])} | {_fmt(r['max_abs'])} | {_fmt(r['within_3sigma'], pct=True)} |")
    return lines


def plot_peer(rows: list[Difference], t0: float, path: Path) -> bool:
    """One row of panels per quantity group with a 1-sigma (GNSS-fix differences drawn on the
    position panels); False when there is nothing to draw."""
    groups = [g for g in FIGURE_GROUPS if any(d.group == g and d.sigma is not None for d in rows)]
    if not groups:
        return False
    plt = _plt()
    fig, axes = plt.subplots(len(groups), 3, figsize=(13, 2.3 * len(groups) + 0.6), sharex=True, squeeze=False)
    for i, group in enumerate(groups):
        axis_rows = [d for d in rows if d.group == group and d.sigma is not None]
        for j, d in enumerate(axis_rows[:3]):
            ax = axes[i, j]
            t = d.t_s - t0
            ax.fill_between(t, -3 * d.sigma, 3 * d.sigma, color="C1", alpha=0.3, lw=0, label="our ±3σ")
            if group == "position":
                fixes = next((g for g in rows if g.group == "GNSS fixes" and g.quantity == d.quantity), None)
                if fixes is not None:
                    ax.plot(fixes.t_s - t0, fixes.diff, "k.", ms=2, alpha=0.5, label="GNSS − peer")
            ax.plot(t, d.diff, "C0-", lw=0.8, label="ours − peer")
            ax.set_ylabel(f"{group} {d.quantity}, {d.unit}", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time, s")
    save_figure(fig, path)
    return True


def peer_section(rows: list[Difference], source: str, t0: float, folder: Path) -> list[str]:
    """report.md lines for the section, writing peer.png and peer_comparison.json into folder."""
    (folder / "peer_comparison.json").write_text(
        json.dumps({"peer": source, "rows": [d.row() for d in rows]}, indent=1) + "\n", encoding="utf-8")
    text = ("Ours minus the peer's at the peer's samples: neither is a truth, so a difference holds "
            "both estimators' errors; a device's own heading may keep its own reference (magnetic, "
            "or wherever it pointed at power-up).")
    if any(d.group == "GNSS fixes" for d in rows):
        text += " The GNSS rows are the fixes minus the peer's position at the antenna, for scale."
    lines = [f"## Against the log's own estimate: {source}", "", text, ""]
    lines += peer_table(rows) + [""]
    if plot_peer(rows, t0, folder / "peer.png"):
        lines += ["![peer](peer.png)", ""]
    return lines


def peer_source(ds) -> str:
    names = [s for s in ((ds.peer.source if ds.peer else ""),
                         (ds.orientation.source if ds.orientation is not None else "")) if s]
    return "; ".join(dict.fromkeys(names))

