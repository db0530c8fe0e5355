"""Error model F, G, Qc for every state layout (docs/algorithm.md §0.1, §4).

F is checked block by block against a numerical Jacobian of the *nonlinear* continuous INS
equations driven by the compensated sensor outputs of the §0.1 sensor models,

    omega_used = ((1 + s_g) ⊙ omega + b_g - bg_hat) ⊘ (1 + sg_hat)
               = omega + (x_bg + x_sg ⊙ omega) ⊘ (1 + sg_hat)          (likewise f_used),

with every optional block a Gauss-Markov residual x' = -x / T. The ODE is written here,
independently of the mechanization and of test_reference_error_model (which keeps checking the
15-state functions called as before). The full 27-state Jacobian is computed once; the F of each
layout must be its restriction to the blocks present.
"""
import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from insfusion.params import FilterParams
from insfusion.reference import earth, error_model as em
from insfusion.reference.layout import ALL_LAYOUTS, LAYOUT_15
from insfusion.reference.rotation import dcm_from_euler, skew

FULL = ALL_LAYOUTS[-1]
assert FULL.n == 27
OMEGA_E = earth.OMEGA_E_RAD_S

# ---- the scenario: every term of F switched on ------------------------------------------------
LAT_REF, LON_REF, H_REF = np.radians(45.0), np.radians(10.0), 300.0
V_N = np.array([12.0, 15.5, 1.2])
C_NB = dcm_from_euler(0.1, -0.05, 0.7)
F_B = C_NB.T @ np.array([0.6, -0.4, -9.7]) + np.array([0.2, 0.1, 0.0])
OMEGA_IB_B = np.array([0.02, -0.03, 0.1])   # rad/s, all three axes turning
T_GYRO, T_ACCEL = 200.0, 300.0
# short correlation times for the optional blocks, so that -1/T is well above rounding
T_MAG_BIAS, T_FIELD, T_SCALE = 500.0, 800.0, 400.0

# y = [dlat, dlon, dh, v_n (3), C_nb (9), x_bg, x_ba, x_mb, x_fe, x_sg, x_sa]
IY_VEL, IY_C = slice(3, 6), slice(6, 15)
IY_RESIDUAL = {"gyro_bias": slice(15, 18), "accel_bias": slice(18, 21), "mag_bias": slice(21, 24),
               "field_error": slice(24, 27), "gyro_scale": slice(27, 30),
               "accel_scale": slice(30, 33)}
TIME_S = {"gyro_bias": T_GYRO, "accel_bias": T_ACCEL, "mag_bias": T_MAG_BIAS,
          "field_error": T_FIELD, "gyro_scale": T_SCALE, "accel_scale": T_SCALE}
NY = 33


def ins_ode(y, sg_hat, sa_hat):
    """The continuous INS equations in NED (as in test_reference_error_model) for sensors that
    read the §0.1 models and are compensated with the scale estimates sg_hat, sa_hat."""
    lat, h = LAT_REF + y[0], H_REF + y[2]
    v = y[IY_VEL]
    C = y[IY_C].reshape(3, 3)
    M, N = earth.radii(lat)
    w_ie = OMEGA_E * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    w_en = np.array([v[1] / (N + h), -v[0] / (M + h), -v[1] * np.tan(lat) / (N + h)])
    r = {name: y[sl] for name, sl in IY_RESIDUAL.items()}
    w_used = OMEGA_IB_B + (r["gyro_bias"] + r["gyro_scale"] * OMEGA_IB_B) / (1 + sg_hat)
    f_used = F_B + (r["accel_bias"] + r["accel_scale"] * F_B) / (1 + sa_hat)
    dy = np.empty(NY)
    dy[0] = v[0] / (M + h)
    dy[1] = v[1] / ((N + h) * np.cos(lat))
    dy[2] = -v[2]
    dy[IY_VEL] = C @ f_used - np.cross(2 * w_ie + w_en, v) + np.array([0, 0, earth.gravity(lat, h)])
    dy[IY_C] = (C @ skew(w_used) - skew(w_ie + w_en) @ C).ravel()
    for name, sl in IY_RESIDUAL.items():
        dy[sl] = -y[sl] / TIME_S[name]
    return dy


def rk4(y, dt, sg_hat, sa_hat, steps=2):
    h = dt / steps
    for _ in range(steps):
        k1 = ins_ode(y, sg_hat, sa_hat)
        k2 = ins_ode(y + 0.5 * h * k1, sg_hat, sa_hat)
        k3 = ins_ode(y + 0.5 * h * k2, sg_hat, sa_hat)
        k4 = ins_ode(y + h * k3, sg_hat, sa_hat)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def true_state():
    y = np.zeros(NY)
    y[IY_VEL] = V_N
    y[IY_C] = C_NB.ravel()
    return y


def perturbed(y, x):
    """The INS ('hat') state for the 27-state error x, per §0 and §0.1 (the residuals are
    states of y themselves: zero on the truth)."""
    lat, h = LAT_REF + y[0], H_REF + y[2]
    M, N = earth.radii(lat)
    y_hat = y.copy()
    y_hat[0] += x[FULL.k_pos] / (M + h)
    y_hat[1] += x[FULL.k_pos + 1] / ((N + h) * np.cos(lat))
    y_hat[2] -= x[FULL.k_pos + 2]
    y_hat[IY_VEL] += x[FULL["vel"]]
    y_hat[IY_C] = (expm(-skew(x[FULL["att"]])) @ y[IY_C].reshape(3, 3)).ravel()
    for name, sl in IY_RESIDUAL.items():
        y_hat[sl] = x[FULL[name]]
    return y_hat


def error_between(y_hat, y):
    """Inverse of `perturbed`."""
    lat, h = LAT_REF + y[0], H_REF + y[2]
    M, N = earth.radii(lat)
    x = np.empty(FULL.n)
    x[FULL.k_pos] = (y_hat[0] - y[0]) * (M + h)
    x[FULL.k_pos + 1] = (y_hat[1] - y[1]) * (N + h) * np.cos(lat)
    x[FULL.k_pos + 2] = -(y_hat[2] - y[2])
    x[FULL["vel"]] = y_hat[IY_VEL] - y[IY_VEL]
    E = y_hat[IY_C].reshape(3, 3) @ y[IY_C].reshape(3, 3).T     # = exp(-[phi x])
    x[FULL["att"]] = -Rotation.from_matrix(E).as_rotvec()
    for name, sl in IY_RESIDUAL.items():
        x[FULL[name]] = y_hat[sl] - y[sl]
    return x


DT_S = 0.01


def error_rate(x, sg_hat, sa_hat):
    """d/dt of the error, Richardson-combined central differences in time (see
    test_reference_error_model.error_rate: the combination leaves O(dt^4))."""
    y = true_state()
    y_hat = perturbed(y, x)

    def central(dt):
        forward = error_between(rk4(y_hat, dt, sg_hat, sa_hat), rk4(y, dt, sg_hat, sa_hat))
        backward = error_between(rk4(y_hat, -dt, sg_hat, sa_hat), rk4(y, -dt, sg_hat, sa_hat))
        return (forward - backward) / (2 * dt)

    return (4 * central(DT_S / 2) - central(DT_S)) / 3


# perturbation per block: as in test_reference_error_model for the 15; the optional blocks
# perturb the INS like the biases do (x_sg |omega| ~ 1e-4 rad/s, x_sa |f| ~ 1e-2 m/s^2), and
# the magnetometer blocks are at their physical size (T)
EPS_BY_BLOCK = {"pos": 100.0, "vel": 0.1, "att": 1e-3, "gyro_bias": 1e-4, "accel_bias": 1e-3,
                "mag_bias": 1e-6, "field_error": 1e-7, "gyro_scale": 1e-3, "accel_scale": 1e-3}
EPS = np.concatenate([np.full(3, EPS_BY_BLOCK[b]) for b in FULL.blocks])

# scale estimates of the linearization point: zero (F exact to first order), or 3e-3 (F drops
# the factor 1 / (1 + s_hat) of the sensor errors, §4 "to first order (scale estimates small)")
SCALE_HATS = [0.0, 3e-3]


@pytest.fixture(scope="module", params=SCALE_HATS, ids=["s_hat=0", "s_hat=3e-3"])
def full_pair(request):
    s_hat = request.param
    F = em.system_matrix(LAT_REF, H_REF, V_N, C_NB, F_B, T_GYRO, T_ACCEL, FULL, OMEGA_IB_B,
                         mag_bias_time_s=T_MAG_BIAS, field_error_time_s=T_FIELD,
                         scale_time_s=T_SCALE)
    F_num = np.empty((FULL.n, FULL.n))
    for j in range(FULL.n):
        step = np.zeros(FULL.n)
        step[j] = EPS[j]
        F_num[:, j] = ((error_rate(step, s_hat, -s_hat) - error_rate(-step, s_hat, -s_hat))
                       / (2 * EPS[j]))
    return s_hat, F, F_num


def tolerance(F, s_hat):
    """Per-entry tolerance of |F - F_num| on the 27-state layout.
    - what §4 drops in the 15 base blocks: the bounds of test_reference_error_model
      (x3 margin): the gravity gradient and d gamma / d lat (velocity D row, position columns)
      and the latitude derivatives of the radii (velocity N E rows, attitude rows);
    - rounding: a quantity of size s carries 1e-16 s, divided by dt and eps_j; sizes s per row:
      position |v| dt (eps for position columns), velocity |v|, attitude 1, residual rows their
      own eps (x10 margin);
    - truncation of the central differences: 1e-6 of the block's largest entry (as in
      test_reference_error_model);
    - the dropped 1 / (1 + s_hat) on the sensor-error columns (accel bias and scale into
      velocity, gyro bias and scale into attitude): s_hat / (1 + s_hat) of the entry, x1.1."""
    A, E2 = earth.WGS84_A_M, earth.WGS84_E2
    v = np.linalg.norm(V_N)
    gamma = earth.gravity(LAT_REF, H_REF)
    L = FULL
    tol = np.zeros_like(F)
    tol[L.k_vel:L.k_vel + 2, L["pos"]] += 3 * E2 * v**2 / A**2
    tol[L.k_vel + 2, L["pos"]] += 3 * E2 * gamma / A
    tol[L["att"], L["pos"]] += 3 * E2 * v / A**2

    s = np.ones_like(F)
    s[L["pos"], :] = v * DT_S
    s[L["pos"], L["pos"]] = EPS[L["pos"]][None, :]
    s[L["vel"], :] = v
    for name in ("gyro_bias", "accel_bias") + L.extra_blocks:
        s[L[name], :] = EPS[L[name]][:, None]
    tol += 10 * 1e-16 * s / (DT_S * EPS[None, :])

    for I in L.blocks:
        for J in L.blocks:
            block = np.abs(F[L[I], L[J]])
            tol[L[I], L[J]] += 1e-6 * block.max()
    for rows, cols in (("vel", "accel_bias"), ("vel", "accel_scale"), ("att", "gyro_bias"),
                       ("att", "gyro_scale")):
        tol[L[rows], L[cols]] += 1.1 * s_hat / (1 + s_hat) * np.abs(F[L[rows], L[cols]])
    return tol


def test_full_F_against_numerical_jacobian(full_pair):
    s_hat, F, F_num = full_pair
    tol = tolerance(F, s_hat)
    for I in FULL.blocks:
        for J in FULL.blocks:
            err = np.abs(F[FULL[I], FULL[J]] - F_num[FULL[I], FULL[J]])
            assert np.all(err <= tol[FULL[I], FULL[J]]), (
                f"F[{I}, {J}]:\nanalytic\n{F[FULL[I], FULL[J]]}\nnumerical\n"
                f"{F_num[FULL[I], FULL[J]]}\ntolerance\n{tol[FULL[I], FULL[J]]}")


def test_new_F_blocks_are_the_ones_of_section_4(full_pair):
    """The new blocks are nonzero where §4 puts them and the numerical Jacobian sees them (so
    the comparison above is not between zeros): C_nb diag(f_b), -C_nb diag(omega_ib_b), -I/T."""
    _, F, F_num = full_pair
    L = FULL
    np.testing.assert_allclose(F[L["vel"], L["accel_scale"]], C_NB @ np.diag(F_B), rtol=1e-15)
    np.testing.assert_allclose(F[L["att"], L["gyro_scale"]], -C_NB @ np.diag(OMEGA_IB_B),
                               rtol=1e-15)
    for name in L.extra_blocks:
        np.testing.assert_array_equal(F[L[name], L[name]], -np.eye(3) / TIME_S[name])
        np.testing.assert_allclose(np.diag(F_num[L[name], L[name]]), -1 / TIME_S[name],
                                   rtol=1e-6)
    # each column is one body axis: |C_nb diag(f_b)| column j has norm |f_b[j]| (smallest here
    # 0.064 m/s^2), |C_nb diag(omega_ib_b)| column j has norm |omega_ib_b[j]| (smallest 0.02)
    np.testing.assert_allclose(np.linalg.norm(F_num[L["vel"], L["accel_scale"]], axis=0),
                               np.abs(F_B), rtol=1e-2)
    np.testing.assert_allclose(np.linalg.norm(F_num[L["att"], L["gyro_scale"]], axis=0),
                               np.abs(OMEGA_IB_B), rtol=1e-2)
    # the optional blocks drive nothing but what §4 lists: the magnetometer blocks only
    # themselves; the scale blocks only velocity/attitude and themselves
    for name in ("mag_bias", "field_error"):
        column = F[:, L[name]].copy()
        column[L[name]] = 0.0
        assert not np.any(column)
        row = F[L[name], :].copy()
        row[:, L[name]] = 0.0
        assert not np.any(row)


def restricted(F_full, layout):
    """The rows and columns of the full layout that belong to the blocks of `layout`."""
    index = np.concatenate([np.arange(FULL.offset(b), FULL.offset(b) + 3) for b in layout.blocks])
    return F_full[np.ix_(index, index)]


def layout_id(layout):
    return "+".join(layout.extra_blocks) or "15"


def system_matrix_of(layout):
    return em.system_matrix(LAT_REF, H_REF, V_N, C_NB, F_B, T_GYRO, T_ACCEL, layout, OMEGA_IB_B,
                            mag_bias_time_s=T_MAG_BIAS, field_error_time_s=T_FIELD,
                            scale_time_s=T_SCALE)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_F_of_every_layout_is_the_restriction_of_the_full_F(layout, full_pair):
    """No block of F depends on which other optional blocks are present: every layout's F is
    the full F (checked above) restricted to its blocks, exactly."""
    _, F_full, _ = full_pair
    F = system_matrix_of(layout)
    assert F.shape == (layout.n, layout.n)
    np.testing.assert_array_equal(F, restricted(F_full, layout))


def test_15_state_F_is_the_old_call():
    """The 15-state layout is the default, and omega_ib_b and the optional times are not needed
    for it: the call of before the layouts gives the same matrix."""
    old_call = em.system_matrix(LAT_REF, H_REF, V_N, C_NB, F_B, T_GYRO, T_ACCEL)
    np.testing.assert_array_equal(old_call, system_matrix_of(LAYOUT_15))
    assert old_call.shape == (15, 15)


@pytest.mark.parametrize("missing", ["omega_ib_b", "mag_bias_time_s", "field_error_time_s",
                                     "scale_time_s"])
def test_F_refuses_a_missing_input_of_a_block_present(missing):
    kwargs = dict(mag_bias_time_s=T_MAG_BIAS, field_error_time_s=T_FIELD, scale_time_s=T_SCALE)
    omega = OMEGA_IB_B
    if missing == "omega_ib_b":
        omega = None
    else:
        kwargs[missing] = None
    with pytest.raises(ValueError, match=missing):
        em.system_matrix(LAT_REF, H_REF, V_N, C_NB, F_B, T_GYRO, T_ACCEL, FULL, omega, **kwargs)


def optional_params():
    return FilterParams(imu_rate_hz=200.0, gyro_white_rad_s=np.radians(0.1),
                        accel_white_m_s2=0.05, gyro_markov_sigma_rad_s=np.radians(0.04),
                        gyro_markov_time_s=T_GYRO, accel_markov_sigma_m_s2=0.03,
                        accel_markov_time_s=T_ACCEL, mag_bias_sigma_T=5e-6,
                        mag_bias_time_s=T_MAG_BIAS,
                        field_error_sigma_T=np.array([150e-9, 90e-9, 140e-9]),
                        field_error_time_s=T_FIELD, gyro_scale_sigma=2e-3,
                        accel_scale_sigma=1e-3, scale_time_s=T_SCALE)


def test_system_matrix_for_takes_the_times_of_the_params():
    p = optional_params()
    np.testing.assert_array_equal(
        em.system_matrix_for(p, FULL, LAT_REF, H_REF, V_N, C_NB, F_B, OMEGA_IB_B),
        system_matrix_of(FULL))


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_G_for_every_layout(layout, full_pair):
    """G (n x n-3): the 15-state G in the top-left corner; each optional block driven by its
    own noise with I (§4). White sensor noise enters the INS as the residual bias does, so G's
    sensor columns equal the numerical F's bias columns in the navigation rows."""
    G = em.noise_input_matrix(C_NB, layout)
    assert G.shape == (layout.n, layout.n - 3)
    np.testing.assert_array_equal(G[:15, :12], em.noise_input_matrix(C_NB))
    for name in layout.extra_blocks:
        np.testing.assert_array_equal(G[layout[name], layout.noise_slice(name)], np.eye(3))
    assert np.count_nonzero(G) == 9 + 9 + 3 + 3 + layout.n_extra   # one I3 per optional block
    s_hat, _, F_num = full_pair
    if s_hat == 0.0:
        rows = slice(0, 9)
        np.testing.assert_allclose(G[rows, layout.noise_slice("gyro")],
                                   F_num[rows, FULL["gyro_bias"]], atol=1e-8)
        np.testing.assert_allclose(G[rows, layout.noise_slice("accel")],
                                   F_num[rows, FULL["accel_bias"]], atol=1e-8)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_noise_density_for_every_layout(layout):
    """Qc: the 15-state densities, then 2 sigma^2 / T per axis of each optional block (§4)."""
    p = dataclasses.replace(optional_params(), mag_bias_states=layout.mag_bias_states,
                            field_error_states=layout.field_error_states,
                            scale_factor_states=layout.scale_factor_states)
    Qc = em.noise_density(p)
    np.testing.assert_array_equal(Qc, em.noise_density(p, layout))
    assert Qc.shape == (layout.n - 3, layout.n - 3)
    assert np.count_nonzero(Qc - np.diag(np.diag(Qc))) == 0
    np.testing.assert_array_equal(Qc[:12, :12], em.noise_density(optional_params()))
    expected = {"mag_bias": np.full(3, 2 * 5e-6**2 / T_MAG_BIAS),
                "field_error": 2 * np.array([150e-9, 90e-9, 140e-9])**2 / T_FIELD,
                "gyro_scale": np.full(3, 2 * 2e-3**2 / T_SCALE),
                "accel_scale": np.full(3, 2 * 1e-3**2 / T_SCALE)}
    for name in layout.extra_blocks:
        np.testing.assert_allclose(np.diag(Qc)[layout.noise_slice(name)], expected[name],
                                   rtol=1e-15)


def test_discretization_for_the_full_layout():
    """Phi and the trapezoidal Qd work for n = 27, and Qd is as close to Van Loan's exact one as
    for 15 states (the optional blocks are slow: |F dt| <= 1e-2 in the couplings they add)."""
    p = dataclasses.replace(optional_params(), mag_bias_states=True, field_error_states=True,
                            scale_factor_states=True)
    F = system_matrix_of(FULL)
    G = em.noise_input_matrix(C_NB, FULL)
    Qc = em.noise_density(p)
    dt = 0.01
    Phi = em.transition_matrix(F, dt, True)
    assert Phi.shape == (27, 27)
    Phi_exact, Qd_exact = em.van_loan(F, G, Qc, dt)
    np.testing.assert_allclose(Phi_exact, expm(F * dt), atol=1e-13)
    Qd = em.discrete_noise(em.transition_matrix(F, dt, False), G, Qc, dt)
    # as test_trapezoidal_Qd_close_to_van_loan for 15 states: second order, ~2e-5 relative
    assert np.linalg.norm(Qd - Qd_exact) / np.linalg.norm(Qd_exact) < 1e-4
    # the optional blocks' own variance grows by 2 sigma^2 / T dt to O(dt^2)
    for name in FULL.extra_blocks:
        q = np.diag(Qc)[FULL.noise_slice(name)] * dt
        np.testing.assert_allclose(np.diag(Qd)[FULL[name]], q, rtol=1e-4)
