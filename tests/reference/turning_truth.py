"""The truth of the layout tests (test_reference_navigator_layouts.py,
test_reference_mag_field_strength.py): a vehicle at a fixed point on the rotating Earth, tilted by
(roll, pitch) and turning in yaw at a constant rate, whose IMU increments are built so that the
§3 mechanization reproduces it exactly (the coning and sculling terms inverted step by step).
Any error of the INS then comes from the sensor errors a test puts in."""
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from insfusion.reference import earth
from insfusion.reference.rotation import cross, dcm_from_euler, rotvec_from_dcm, skew

LAT, LON, H = np.radians(40.0), np.radians(-3.0), 600.0
IMU_DT, T0 = 0.01, 500.0
YAW0 = 0.3
M_N_MODEL = np.array([23.0e-6, 0.5e-6, 40.0e-6])   # the model field, NED: |m| = 46 uT, horizontal 23.005 uT


def layout_id(layout):
    return "+".join(layout.extra_blocks) or "15"


def C_true(t, yaw_rate, roll=0.0, pitch=0.0):
    return dcm_from_euler(roll, pitch, YAW0 + yaw_rate * (t - T0))


def yaw_error_rad(nav_rows, yaw_rate):
    """The yaw of nav rows (§8: t in column 0, yaw in 9) minus the true yaw, wrapped."""
    return np.angle(np.exp(1j * (nav_rows[:, 9] - (YAW0 + yaw_rate * (nav_rows[:, 0] - T0)))))


def dip_rotation(angle_rad):
    """A rotation of the field about the horizontal axis across the horizontal field: the dip
    changes, the azimuth does not (a heading update sees nothing)."""
    axis = np.cross(M_N_MODEL, [0.0, 0.0, 1.0])
    return expm(skew(angle_rad * axis / np.linalg.norm(axis)))


@lru_cache(maxsize=None)
def exact_increments(n, yaw_rate, roll=0.0, pitch=0.0):
    """(t, dtheta, dvel) for n IMU samples such that §3 gives C_true(t_k), v = 0, a fixed
    position: phi_b = rotvec(C(k-1)^T exp([zeta x]) C(k)), zeta = omega_ie dt (at rest, §3.4),
    solved for dtheta through the coning term; dv_rot_scul = C(k-1)^T (I - [zeta x] / 2)^-1
    (-g_n dt) (§3.2 with v = 0), solved for dvel through the rotation and sculling terms."""
    zeta = earth.omega_ie_n(LAT) * IMU_DT
    exp_zeta = expm(skew(zeta))
    dv_f_n = np.linalg.solve(np.eye(3) - 0.5 * skew(zeta), -earth.gravity_n(LAT, H) * IMU_DT)
    t = T0 + IMU_DT * np.arange(n)
    dtheta, dvel = np.zeros((n, 3)), np.zeros((n, 3))
    prev_theta, prev_vel = np.zeros(3), np.zeros(3)
    for k in range(1, n):
        C0 = C_true(t[k - 1], yaw_rate, roll, pitch)
        phi_b = rotvec_from_dcm(C0.T @ exp_zeta @ C_true(t[k], yaw_rate, roll, pitch))
        theta = np.linalg.solve(np.eye(3) + skew(prev_theta) / 12.0, phi_b)
        A = np.eye(3) + 0.5 * skew(theta) + skew(prev_theta) / 12.0
        vel = np.linalg.solve(A, C0.T @ dv_f_n - cross(prev_vel, theta) / 12.0)
        dtheta[k], dvel[k] = theta, vel
        prev_theta, prev_vel = theta, vel
    t.flags.writeable = dtheta.flags.writeable = dvel.flags.writeable = False
    return t, dtheta, dvel
