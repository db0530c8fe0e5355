"""The report's Table 1 and the side-by-side text table."""
from __future__ import annotations

from .metrics import LABELS, TABLE_KEYS

# DESIGN.md §1: RMS averaged over the report's simulated 30-minute runs.
PAPER_TABLE1 = {"horizontal_position_m": 2.77, "vertical_position_m": 3.56, "velocity_m_s": 0.058,
                "roll_pitch_deg": 0.062, "heading_deg": 0.17}
# The report's GNSS alone (its sensor table): total RMS. Velocity is per axis there.
PAPER_GNSS = {"horizontal_position_m": 4.38, "vertical_position_m": 5.93, "velocity_m_s": 0.2,
              "roll_pitch_deg": None, "heading_deg": None}


def _fmt(v, key: str) -> str:
    if v is None:
        return "—"
    if abs(v) >= 1e4:
        return f"{v:.3g}"
    return f"{v:.3f}" if key in ("velocity_m_s", "roll_pitch_deg", "heading_deg") else f"{v:.2f}"


def side_by_side(table: dict, markdown: bool = False) -> str:
    """Rows: Table 1 quantities; columns: report, insfusion (and its smoother, when run), the
    filters compared on the same data (e.g. the report's own 15-state filter), GNSS alone, INS alone."""
    cols = [("report (Table 1)", table["paper"]), ("insfusion", table["insfusion"])]
    if "smoothed" in table:
        cols.append(("insfusion smoothed", table["smoothed"]))
    cols += [(name, c["rms"]) for name, c in table.get("compare", {}).items()]
    cols += [("GNSS alone", table.get("gnss_only", {})), ("INS alone", table.get("ins_only", {}))]
    head = ["quantity (RMS)"] + [c for c, _ in cols]
    rows = [[LABELS[k]] + [_fmt(t.get(k), k) for _, t in cols] for k in TABLE_KEYS]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    fmt = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([fmt(head), fmt(["-" * w for w in widths])] + [fmt(r) for r in rows])


def nees_text(nees: dict, label: str = "") -> str:
    lo, hi = nees["bounds_95"]
    parts = [f"NEES{' of ' + label if label else ''} (3 dof, average of {nees['runs']} runs per epoch; 95 % bounds "
             f"{lo:.2f}-{hi:.2f}):"]
    for b in ("position", "velocity", "attitude"):
        if b in nees:
            v = nees[b]
            parts.append(f"  {b}: mean {v['mean']:.2f}, epochs within bounds {100 * v['fraction_in_bounds']:.0f} %")
    return "\n".join(parts)


def nis_text(nis: dict) -> str:
    parts = ["NIS per sensor (3 dof, expected mean 3, 5 % above 7.81):"]
    for name, v in nis.items():
        parts.append(f"  {name}: mean {v['mean']:.2f}, above 7.81: {100 * v['fraction_above_95']:.1f} % "
                     f"of {v['updates']} updates")
    return "\n".join(parts)
