"""Strapdown mechanization (docs/algorithm.md §3) against closed-form motions of the INS
equations: a vehicle at rest on the rotating Earth (Schuler oscillation of an initial tilt) and
a vehicle driving due east along the equator (a great circle)."""
import dataclasses

import numpy as np
import pytest

from insfusion.reference import earth
from insfusion.reference.mechanization import NavState, strapdown_step
from insfusion.reference.rotation import dcm_from_euler, quat_from_dcm, quat_from_rotvec, \
    quat_multiply, euler_from_dcm, rotvec_from_dcm


def test_schuler_oscillation_of_a_tilt_at_rest():
    """At rest at the equator with C_nb = I: omega_ib_b = C_bn omega_ie_n and, since g_n is
    gravity (gravitation plus the centripetal term of the Earth's rotation), the specific force
    that holds the vehicle at rest is f_b = -C_bn g_n. Both are constant, so the increments are
    exact. A tilt phi_N = 1e-4 rad about north drives dvE' = -g phi_N, phi_N' = dvE / (N + h):
    a Schuler oscillation with period 2 pi sqrt((N + h) / g) (84.6 min with N = a at the
    equator). lat = 0 removes the Foucault coupling; about north the Earth rate does not couple
    phi_N to the other angles at the equator, so the east channel is a clean oscillator."""
    lat, lon, h = 0.0, 0.3, 0.0
    C_nb = np.eye(3)
    dt = 0.1
    dtheta_b = C_nb.T @ earth.omega_ie_n(lat) * dt
    dvel_b = -C_nb.T @ earth.gravity_n(lat, h) * dt
    tilt_n = np.array([1e-4, 0.0, 0.0])
    q_nb = quat_multiply(quat_from_rotvec(-tilt_n), quat_from_dcm(C_nb))  # C_hat = exp(-[phi x]) C
    state = NavState(lat, lon, h, np.zeros(3), q_nb)

    n_steps = int(3 * 3600 / dt)
    v_east = np.empty(n_steps)
    v_north = np.empty(n_steps)
    prev_dtheta, prev_dvel = np.zeros(3), np.zeros(3)
    for k in range(n_steps):
        state = strapdown_step(state, dtheta_b, dvel_b, prev_dtheta, prev_dvel, dt)
        prev_dtheta, prev_dvel = dtheta_b, dvel_b
        # The vertical channel is unstable: a height error grows like exp(t sqrt(2 g / R)),
        # time constant ~570 s, i.e. ~e^19 over 3 h, and the (1 - cos tilt) g it is fed would
        # reach kilometres, coupling back into the horizontal channels through R + h and the
        # Coriolis terms. Holding h and vD at truth (0 here) isolates the horizontal dynamics.
        state = dataclasses.replace(state, height_m=h, v_n=state.v_n * [1.0, 1.0, 0.0])
        v_east[k], v_north[k] = state.v_n[1], state.v_n[0]
    t = dt * np.arange(1, n_steps + 1)

    late = t > 60.0
    t_l, v_l = t[late], v_east[late]
    crossing = np.nonzero(np.sign(v_l[:-1]) != np.sign(v_l[1:]))[0]
    t_zero = t_l[crossing] - v_l[crossing] * (t_l[crossing + 1] - t_l[crossing]) / (
        v_l[crossing + 1] - v_l[crossing])
    assert len(t_zero) >= 4
    period_s = 2 * (t_zero[-1] - t_zero[0]) / (len(t_zero) - 1)

    _, N = earth.radii(lat)
    gamma = earth.gravity(lat, h)
    schuler_s = 2 * np.pi * np.sqrt((N + h) / gamma)
    assert period_s == pytest.approx(schuler_s, rel=0.01)
    assert period_s / 60 == pytest.approx(84.4, rel=0.01)
    # amplitude g phi / omega_s, and the tilt about north does not leak into north velocity
    assert np.max(np.abs(v_east)) == pytest.approx(gamma * 1e-4 * schuler_s / (2 * np.pi), rel=0.02)
    assert np.max(np.abs(v_north)) < 1e-3 * np.max(np.abs(v_east))


def test_free_inertial_due_east_along_the_equator():
    """Constant ground speed u due east at lat 0, height h, level, heading east: the n-frame
    turns about north at omega_in_n = [omega_e + u / (N + h), 0, 0] (N = a at the equator) and
    the body is fixed in it, so omega_ib_b = C_bn omega_in_n. v_n' = 0 in
    v_n' = C_nb f_b - (2 omega_ie_n + omega_en_n) x v_n + g_n gives
    f_n = [0, 0, (2 omega_e + u / (N + h)) u - gamma]. Both are constant in the body, so the
    increments are exact, and lon(t) = lon0 + u t / (N + h)."""
    u, h, lon0 = 20.0, 100.0, 0.5
    _, N = earth.radii(0.0)
    C_nb = dcm_from_euler(0.0, 0.0, np.pi / 2)
    omega_in_n = np.array([earth.OMEGA_E_RAD_S + u / (N + h), 0.0, 0.0])
    f_n = np.array([0.0, 0.0, (2 * earth.OMEGA_E_RAD_S + u / (N + h)) * u - earth.gravity(0.0, h)])
    # sanity of the derivation: the INS equations give v_n' = 0 for this f_n
    v_n = np.array([0.0, u, 0.0])
    v_dot = f_n - np.cross(2 * earth.omega_ie_n(0.0) + earth.omega_en_n(0.0, h, v_n), v_n) \
        + earth.gravity_n(0.0, h)
    np.testing.assert_allclose(v_dot, 0.0, atol=1e-15)
    np.testing.assert_allclose(earth.omega_in_n(0.0, h, v_n), omega_in_n, rtol=1e-15)

    dt = 0.01
    dtheta_b = C_nb.T @ omega_in_n * dt
    dvel_b = C_nb.T @ f_n * dt
    state = NavState(0.0, lon0, h, v_n.copy(), quat_from_dcm(C_nb))
    prev_dtheta, prev_dvel = np.zeros(3), np.zeros(3)
    n_steps = int(600 / dt)
    for _ in range(n_steps):
        state = strapdown_step(state, dtheta_b, dvel_b, prev_dtheta, prev_dvel, dt)
        prev_dtheta, prev_dvel = dtheta_b, dvel_b
    t_end = n_steps * dt
    lon_true = lon0 + u * t_end / (N + h)
    M, _ = earth.radii(0.0)
    north_err_m = state.lat_rad * (M + h)
    east_err_m = (state.lon_rad - lon_true) * (N + h)
    assert u * t_end == pytest.approx(12000.0)
    # "within a few cm" is the requirement; the step is exact to rounding here (~2e-5 m after
    # 60000 steps, mostly the rounding of lon += constant), so hold it to 1 mm
    assert abs(north_err_m) < 1e-3 and abs(east_err_m) < 1e-3 and abs(state.height_m - h) < 1e-3
    np.testing.assert_allclose(state.v_n, v_n, atol=1e-6)
    np.testing.assert_allclose(rotvec_from_dcm(state.C_nb @ C_nb.T), 0.0, atol=1e-8)
    np.testing.assert_allclose(euler_from_dcm(state.C_nb), [0.0, 0.0, np.pi / 2], atol=1e-8)
