"""A ROS robot's wheel odometry (`nav_msgs/Odometry`) as a PeerEstimate: its twist, which REP
105 gives in the child frame (the robot's base), as a body velocity for `insfusion run --report`
to compare ours with (never fused). FLU to FRD: v_FRD = diag(1, -1, -1) v_FLU; 1-sigma from
the diagonal of `twist.covariance` (x, y, z variances at indices 0, 7, 14) where positive."""
from __future__ import annotations

import numpy as np

from ..dataset import PeerEstimate, PeerSeries
from ._common import C_FRD_FLU

ODOMETRY_TYPE = "nav_msgs/msg/Odometry"


def odometry_row(msg, t_ns: int, bag_ns: int) -> tuple:
    """(stamp ns, receive ns, vx, vy, vz FLU, their three variances) of one Odometry message."""
    v, cov = msg.twist.twist.linear, msg.twist.covariance
    return (t_ns, bag_ns, v.x, v.y, v.z, cov[0], cov[7], cov[14])


def odometry_peer(t_s: np.ndarray, V: np.ndarray, topic: str, child_frames: set[str], base_frame: str,
                  notes: list[str]) -> PeerEstimate | None:
    """The body velocity of odometry rows (odometry_row's values, stamps as t_s), or None with a
    note when the twist is not in the vehicle's base frame."""
    frames = {f.lstrip("/") for f in child_frames}
    if frames and frames != {base_frame}:
        notes.append(f"ros: {topic}: twist in frame(s) {', '.join(sorted(frames))}, not {base_frame}: "
                     f"not compared (pass base_frame=)")
        return None
    ok = np.all(np.isfinite(V[:, 0:3]), axis=1)
    var = V[ok, 3:6]
    std = np.sqrt(np.where(var > 0.0, var, np.nan))
    notes.append(f"ros: {topic} wheel odometry kept as Dataset.peer ({int(ok.sum())} twists in "
                 f"{base_frame}, FLU -> FRD; for comparison only)")
    return PeerEstimate(source=f"ROS {topic} (wheel odometry twist)",
                        velocity_body_m_s=PeerSeries(t_s=t_s[ok], value=V[ok, 0:3] @ C_FRD_FLU.T, std=std))
