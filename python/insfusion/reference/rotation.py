"""Rotations (docs/algorithm.md §2).

Hamilton quaternions, scalar first, q = [w, x, y, z]; q_nb rotates body vectors into NED,
v_n = C_nb v_b. Rotation vector r: C = exp([r x]), q = [cos(|r|/2), sin(|r|/2) r/|r|].
Euler ZYX: C_nb = Rz(yaw) Ry(pitch) Rx(roll).
"""
from __future__ import annotations

import numpy as np

SMALL_ROTVEC_RAD = 1e-8  # §2: below this angle quat_from_rotvec uses [1, r/2], normalized
I3 = np.eye(3)           # the 3x3 identity, shared (read-only): np.eye costs a call per use
I3.setflags(write=False)


def skew(a: np.ndarray) -> np.ndarray:
    """[a x], the matrix with [a x] b = a x b."""
    return np.array([[0.0, -a[2], a[1]],
                     [a[2], 0.0, -a[0]],
                     [-a[1], a[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p * q."""
    p_w, p_v = p[0], p[1:]
    q_w, q_v = q[0], q[1:]
    w = p_w * q_w - p_v @ q_v
    v = p_w * q_v + q_w * p_v + cross(p_v, q_v)
    return np.concatenate(([w], v))


def quat_normalize(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q)


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation exp([r x]) (§2)."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r)
    if angle < SMALL_ROTVEC_RAD:
        return quat_normalize(np.concatenate(([1.0], 0.5 * r)))
    return np.concatenate(([np.cos(0.5 * angle)], np.sin(0.5 * angle) * r / angle))


def dcm_from_quat(q: np.ndarray) -> np.ndarray:
    """Direction cosine matrix of a unit quaternion (C_nb from q_nb)."""
    w, x, y, z = q
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])


def quat_from_dcm(C: np.ndarray) -> np.ndarray:
    """Unit quaternion, w >= 0, of a rotation matrix (Shepperd: divide by the largest component)."""
    trace = C[0, 0] + C[1, 1] + C[2, 2]
    largest = int(np.argmax([trace, C[0, 0], C[1, 1], C[2, 2]]))
    if largest == 0:
        w = 0.5 * np.sqrt(1.0 + trace)
        q = np.array([w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w),
                      (C[1, 0] - C[0, 1]) / (4 * w)])
    elif largest == 1:
        x = 0.5 * np.sqrt(1.0 + C[0, 0] - C[1, 1] - C[2, 2])
        q = np.array([(C[2, 1] - C[1, 2]) / (4 * x), x, (C[0, 1] + C[1, 0]) / (4 * x),
                      (C[0, 2] + C[2, 0]) / (4 * x)])
    elif largest == 2:
        y = 0.5 * np.sqrt(1.0 - C[0, 0] + C[1, 1] - C[2, 2])
        q = np.array([(C[0, 2] - C[2, 0]) / (4 * y), (C[0, 1] + C[1, 0]) / (4 * y), y,
                      (C[1, 2] + C[2, 1]) / (4 * y)])
    else:
        z = 0.5 * np.sqrt(1.0 - C[0, 0] - C[1, 1] + C[2, 2])
        q = np.array([(C[1, 0] - C[0, 1]) / (4 * z), (C[0, 2] + C[2, 0]) / (4 * z),
                      (C[1, 2] + C[2, 1]) / (4 * z), z])
    if q[0] < 0.0:
        q = -q
    return quat_normalize(q)


def rotvec_from_dcm(C: np.ndarray) -> np.ndarray:
    """Rotation vector r with exp([r x]) = C, |r| <= pi (inverse of exp, §2)."""
    q = quat_from_dcm(C)
    w, v = q[0], q[1:]
    s = np.linalg.norm(v)
    if s < SMALL_ROTVEC_RAD:
        return 2.0 * v / w  # angle/s -> 2/w as s -> 0
    return 2.0 * np.arctan2(s, w) * v / s


def dcm_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """C_nb = Rz(yaw) Ry(pitch) Rx(roll) (§0)."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def euler_from_dcm(C_nb: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] (rad) of C_nb; yaw in (-pi, pi] (§2, 1-based C32 = C_nb[2, 1] etc.)."""
    roll = np.arctan2(C_nb[2, 1], C_nb[2, 2])
    pitch = -np.arcsin(min(max(C_nb[2, 0], -1.0), 1.0))   # (np.clip: 8 us a call on a scalar)
    yaw = np.arctan2(C_nb[1, 0], C_nb[0, 0])
    if yaw == -np.pi:
        yaw = np.pi
    return np.array([roll, pitch, yaw])
