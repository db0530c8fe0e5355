"""What each sensor's updates did, in words for the Solution's notes: counts of used, rejected
(by reason), reset and stale records (docs/algorithm.md §8, §8a)."""
from __future__ import annotations

import numpy as np

from .params import (KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE,
                     STATUS_GATED, STATUS_GATED_DIP, STATUS_GATED_MAGNITUDE, STATUS_RESET, STATUS_STALE, STATUS_USED)


def summarize_updates(innovations: np.ndarray) -> list[str]:
    """One line per sensor: how many updates, how many used, and every rejection by its reason."""
    lines = []
    status = innovations[:, 2]
    gnss = {KIND_GNSS_POSITION: "GNSS position", KIND_GNSS_VELOCITY: "GNSS velocity"}
    for kind, name in gnss.items():
        rows = innovations[:, 1] == kind
        if not rows.any():
            continue
        line = (f"{name}: {int(rows.sum())} updates, {int(np.sum(rows & (status == STATUS_USED)))} used, "
                f"{int(np.sum(rows & (status == STATUS_GATED)))} rejected by the NIS gate")
        resets = innovations[rows & (status == STATUS_RESET), 0]
        if resets.size:
            at = ", ".join(f"{t:.1f}" for t in resets[:5]) + (", ..." if resets.size > 5 else "")
            line += (f", {resets.size} reset to the fix after a run of rejections (t = {at} s; "
                     "docs/algorithm.md §8a)")
        stale = int(np.sum(rows & (status == STATUS_STALE)))
        if stale:
            line += f", {stale} before the first IMU sample"
        lines.append(line)
    kind = innovations[:, 1]
    mag = (kind == KIND_MAG) | (kind == KIND_MAG_HEADING) | (kind == KIND_MAG_MAGNITUDE)
    if mag.any():
        used = mag & (status == STATUS_USED)
        line = (f"magnetometer: {int(mag.sum())} records; used: {int(np.sum(used & (kind == KIND_MAG)))} 3-axis, "
                f"{int(np.sum(used & (kind == KIND_MAG_HEADING)))} heading only, "
                f"{int(np.sum(used & (kind == KIND_MAG_MAGNITUDE)))} field strength only (the hard iron and the field "
                f"model's error learning, the attitude untouched); rejected: "
                f"{int(np.sum(mag & (status == STATUS_GATED_MAGNITUDE)))} by the magnitude check, "
                f"{int(np.sum(mag & (status == STATUS_GATED_DIP)))} by the dip check, "
                f"{int(np.sum(mag & (status == STATUS_GATED)))} by the NIS gate")
        stale = int(np.sum(mag & (status == STATUS_STALE)))
        if stale:
            line += f", {stale} before the first IMU sample"
        lines.append(line)
        if not np.any(used & (kind != KIND_MAG_MAGNITUDE)):
            why = ("the hard iron was still being learned from the field strength, which needs the vehicle to turn"
                   if np.any(used) else "every sample failed the checks above")
            lines.append(f"magnetometer: the attitude never used it ({why})")
    return lines
