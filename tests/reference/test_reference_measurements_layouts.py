"""Measurement models for every state layout (docs/algorithm.md §5): GNSS position and velocity
(with the gyro-scale term), the 3-axis magnetometer with its bias and field-error blocks, the
heading-only and the field-strength-only magnetometer. Each H is checked against a numerical
Jacobian of the nonlinear innovation: the truth is fixed (attitude, sensors, true field), the
filter's state and estimates are the truth perturbed by the error x of §0 / §0.1
(bm_hat = b_m - x_mb, en_hat = e_n - x_fe, sg_hat = s_g - x_sg), and dz/dx must equal H. As
for F, the numerical Jacobian is taken once over the 27-state layout; each layout's H must be
its columns."""
import numpy as np
import pytest
from scipy.linalg import expm

from insfusion.reference import earth, measurements as meas
from insfusion.reference.layout import ALL_LAYOUTS, LAYOUT_15, Layout
from insfusion.reference.mechanization import NavState
from insfusion.reference.rotation import dcm_from_euler, quat_from_dcm, skew

FULL = ALL_LAYOUTS[-1]
LAT, LON, H = np.radians(47.0), np.radians(8.5), 420.0
V_N = np.array([14.0, -11.0, 0.8])
C_NB = dcm_from_euler(0.05, -0.08, 2.2)
LEVER_B = np.array([0.8, -0.3, -1.1])
OMEGA_IB_B = np.array([0.05, -0.2, 0.3])               # true body rate, rad/s
SIGMA_MAG_T = 0.4e-6
# the field: model, its error, the true field; a hard iron of a few microtesla
M_N_MODEL = np.array([21.0e-6, 1.2e-6, 43.0e-6])
E_N_TRUE = np.array([150e-9, -90e-9, 120e-9])
M_N_TRUE = M_N_MODEL + E_N_TRUE
B_M_TRUE = np.array([2.0e-6, -3.5e-6, 1.5e-6])
M_B_MEASURED = C_NB.T @ M_N_TRUE + B_M_TRUE            # §0.1 magnetometer model, no noise
FIELD_ERROR_SIGMA_T = np.array([137e-9, 89e-9, 141e-9])


def layout_id(layout):
    return "+".join(layout.extra_blocks) or "15"


def ins_state(x):
    """The INS state of §0 for the 27-state error x about the true state."""
    M, N = earth.radii(LAT)
    C_hat = expm(-skew(x[FULL["att"]])) @ C_NB
    return NavState(lat_rad=LAT + x[FULL.k_pos] / (M + H),
                    lon_rad=LON + x[FULL.k_pos + 1] / ((N + H) * np.cos(LAT)),
                    height_m=H - x[FULL.k_pos + 2], v_n=V_N + x[FULL["vel"]],
                    q_nb=quat_from_dcm(C_hat))


def mag_inputs(x):
    """(m_used, m_n_hat) of the filter for error x: bm_hat = b_m - x_mb, en_hat = e_n - x_fe."""
    bm_hat = B_M_TRUE - x[FULL["mag_bias"]]
    en_hat = E_N_TRUE - x[FULL["field_error"]]
    return M_B_MEASURED - bm_hat, M_N_MODEL + en_hat


def numerical_H(z_of_x, eps, rows):
    Hn = np.empty((rows, FULL.n))
    for j in range(FULL.n):
        step = np.zeros(FULL.n)
        step[j] = eps[j]
        Hn[:, j] = (z_of_x(step) - z_of_x(-step)) / (2 * eps[j])
    return Hn


def columns(H_full, layout):
    index = np.concatenate([np.arange(FULL.offset(b), FULL.offset(b) + 3) for b in layout.blocks])
    return H_full[:, index]


def eps_of(**by_block):
    base = {"pos": 10.0, "vel": 0.01, "att": 1e-4, "gyro_bias": 1e-4, "accel_bias": 1e-3,
            "mag_bias": 1e-7, "field_error": 1e-7, "gyro_scale": 1e-4, "accel_scale": 1e-3}
    base.update(by_block)
    return np.concatenate([np.full(3, base[b]) for b in FULL.blocks])


def assert_blocks_close(H, Hn, atol, what):
    for b in FULL.blocks:
        err = np.abs(H[:, FULL[b]] - Hn[:, FULL[b]])
        assert np.all(err <= atol[:, FULL[b]]), (
            f"{what} H[{b}]:\nanalytic\n{H[:, FULL[b]]}\nnumerical\n{Hn[:, FULL[b]]}\n"
            f"tolerance\n{atol[:, FULL[b]]}")


# ---- GNSS position: zero on every optional block ------------------------------------------
M0, N0 = earth.radii(LAT)
ANT_NED_M = C_NB @ LEVER_B + np.array([2.0, -3.0, 4.0])
LAT_G = LAT + ANT_NED_M[0] / (M0 + H)
LON_G = LON + ANT_NED_M[1] / ((N0 + H) * np.cos(LAT))
H_G = H - ANT_NED_M[2]


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_gnss_position_H_for_every_layout(layout):
    def z_of_x(x):
        return meas.gnss_position(ins_state(x), LEVER_B, LAT_G, LON_G, H_G, np.ones(3), FULL)[0]

    z, H_full, R = meas.gnss_position(ins_state(np.zeros(FULL.n)), LEVER_B, LAT_G, LON_G, H_G,
                                      np.ones(3), FULL)
    Hn = numerical_H(z_of_x, eps_of(), 3)
    # as test_reference_measurements.test_position_H: the radii at the INS position times the
    # difference to the fix, |z| / R ~ 1e-6, in the position columns; else truncation ~1e-9
    atol = np.full((3, FULL.n), 1e-8)
    atol[:, FULL["pos"]] = 2 * np.linalg.norm(ANT_NED_M) / earth.WGS84_A_M
    assert_blocks_close(H_full, Hn, atol, "gnss position")
    z_l, H_l, R_l = meas.gnss_position(ins_state(np.zeros(FULL.n)), LEVER_B, LAT_G, LON_G, H_G,
                                       np.ones(3), layout)
    assert H_l.shape == (3, layout.n)
    np.testing.assert_array_equal(H_l, columns(H_full, layout))
    np.testing.assert_array_equal(H_l[:, 15:], 0.0)
    np.testing.assert_array_equal(z_l, z)


# ---- GNSS velocity with the gyro-scale term ----------------------------------------------------
@pytest.mark.parametrize("sg_hat", [0.0, 2e-3], ids=["sg_hat=0", "sg_hat=2e-3"])
def test_gnss_velocity_H_with_the_scale_term(sg_hat):
    """The compensated rate of §3 is omega + (x_bg + x_sg ⊙ omega) ⊘ (1 + sg_hat) for the §0.1
    gyro model; H takes d omega = x_bg + diag(omega_ib_b) x_sg (§4, first order in sg_hat)."""
    def omega_used(x):
        d_omega = x[FULL["gyro_bias"]] + x[FULL["gyro_scale"]] * OMEGA_IB_B
        return OMEGA_IB_B + d_omega / (1 + sg_hat)

    def z_of_x(x):
        return meas.gnss_velocity(ins_state(x), LEVER_B, omega_used(x), V_N, np.ones(3), FULL)[0]

    H_full = meas.gnss_velocity(ins_state(np.zeros(FULL.n)), LEVER_B, OMEGA_IB_B, V_N,
                                np.ones(3), FULL)[1]
    Hn = numerical_H(z_of_x, eps_of(), 3)
    # as test_reference_measurements.test_velocity_H: |l| d omega_in / dx dropped (|l| / R on
    # velocity, |l| (omega_e + |v|/R) / R on position), else exact, truncation ~1e-9; and on the
    # two gyro columns the dropped 1 / (1 + sg_hat): sg_hat / (1 + sg_hat) of the entry, x1.1
    lever = np.linalg.norm(LEVER_B)
    A = earth.WGS84_A_M
    atol = np.full((3, FULL.n), 1e-8)
    atol[:, FULL["vel"]] = 2 * lever / A
    atol[:, FULL["pos"]] = 2 * lever * (earth.OMEGA_E_RAD_S + np.linalg.norm(V_N) / A) / A
    for b in ("gyro_bias", "gyro_scale"):
        atol[:, FULL[b]] += 1.1 * sg_hat / (1 + sg_hat) * np.abs(H_full[:, FULL[b]])
    assert_blocks_close(H_full, Hn, atol, "gnss velocity")
    # the term of §5: -C_nb [l_b x] diag(omega_ib_b), clearly nonzero here
    np.testing.assert_allclose(H_full[:, FULL["gyro_scale"]],
                               -C_NB @ skew(LEVER_B) @ np.diag(OMEGA_IB_B), rtol=0, atol=1e-15)
    assert np.min(np.abs(Hn[:, FULL["gyro_scale"]]).max(axis=0)) > 0.04


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_gnss_velocity_H_of_every_layout_is_columns_of_the_full_H(layout):
    state = ins_state(np.zeros(FULL.n))
    full = meas.gnss_velocity(state, LEVER_B, OMEGA_IB_B, V_N, np.ones(3), FULL)
    one = meas.gnss_velocity(state, LEVER_B, OMEGA_IB_B, V_N, np.ones(3), layout)
    assert one[1].shape == (3, layout.n)
    np.testing.assert_array_equal(one[1], columns(full[1], layout))
    np.testing.assert_array_equal(one[0], full[0])
    np.testing.assert_array_equal(one[2], full[2])


# ---- magnetometer, vector ------------------------------------------------------------------
def z_vector(x):
    m_used, m_n_hat = mag_inputs(x)
    return meas.magnetometer_vector(ins_state(x), m_used, m_n_hat, SIGMA_MAG_T, FULL)[0]


def test_magnetometer_vector_H():
    m_used, m_n_hat = mag_inputs(np.zeros(FULL.n))
    z, H_full, R = meas.magnetometer_vector(ins_state(np.zeros(FULL.n)), m_used, m_n_hat,
                                            SIGMA_MAG_T, FULL)
    # on the truth the sample minus the bias estimate is the field the filter expects: z = 0
    np.testing.assert_allclose(z, 0.0, atol=1e-20)
    np.testing.assert_allclose(R, SIGMA_MAG_T**2 * np.eye(3), rtol=1e-15)
    Hn = numerical_H(z_vector, eps_of(), 3)
    # z is linear in x_mb and x_fe and C_hat^T = C^T exp([phi x]) in phi: truncation
    # eps_phi^2 |m| / 6 ~ 1e-13 T/rad on the attitude (entries ~5e-5), rounding |m| 1e-16 / eps
    # ~ 5e-14 on the magnetometer columns (entries ~1): 3e-13 everywhere
    assert_blocks_close(H_full, Hn, np.full((3, FULL.n), 3e-13), "magnetometer vector")
    np.testing.assert_array_equal(H_full[:, FULL["mag_bias"]], -np.eye(3))
    np.testing.assert_allclose(H_full[:, FULL["field_error"]], -C_NB.T, rtol=1e-15)
    np.testing.assert_allclose(np.abs(Hn[:, FULL["field_error"]]), np.abs(C_NB.T), atol=1e-9)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_magnetometer_vector_of_every_layout_is_columns_of_the_full_H(layout):
    m_used, m_n_hat = mag_inputs(np.zeros(FULL.n))
    state = ins_state(np.zeros(FULL.n))
    full = meas.magnetometer_vector(state, m_used, m_n_hat, SIGMA_MAG_T, FULL)
    one = meas.magnetometer_vector(state, m_used, m_n_hat, SIGMA_MAG_T, layout)
    assert one[1].shape == (3, layout.n)
    np.testing.assert_array_equal(one[1], columns(full[1], layout))
    np.testing.assert_array_equal(one[0], full[0])
    np.testing.assert_array_equal(one[2], full[2])
    if layout == LAYOUT_15:
        # the name of before the layouts, with m_used = m_b and m_n_hat = m_n
        np.testing.assert_array_equal(meas.magnetometer(state, m_used, m_n_hat, SIGMA_MAG_T)[1],
                                      one[1])


# ---- magnetometer, heading -----------------------------------------------------------------
def z_heading(x):
    m_used, m_n_hat = mag_inputs(x)
    return meas.magnetometer_heading(ins_state(x), m_used, m_n_hat, SIGMA_MAG_T,
                                     FIELD_ERROR_SIGMA_T, FULL)[0]


def test_magnetometer_heading_H():
    m_used, m_n_hat = mag_inputs(np.zeros(FULL.n))
    z, H_full, R = meas.magnetometer_heading(ins_state(np.zeros(FULL.n)), m_used, m_n_hat,
                                             SIGMA_MAG_T, FIELD_ERROR_SIGMA_T, FULL)
    assert z.shape == (1,) and H_full.shape == (1, FULL.n) and R.shape == (1, 1)
    np.testing.assert_allclose(z, 0.0, atol=1e-15)
    # azimuth is nonlinear in u: the central difference leaves (eps / |m_h|)^2 / 6 relative;
    # eps = 1e-9 T on the field blocks (|m_h| = 2.1e-5 T: 4e-10 relative), 1e-5 rad on the
    # attitude (1e-11); rounding of z (~1e-16 rad) / 2 eps: 5e-8 rad/T against entries ~5e4
    # rad/T, 5e-12 against ~1 on attitude. 1e-8 relative to the largest entry of each block.
    Hn = numerical_H(z_heading, eps_of(att=1e-5, mag_bias=1e-9, field_error=1e-9), 1)
    atol = np.zeros((1, FULL.n))
    for b in FULL.blocks:
        atol[:, FULL[b]] = 1e-8 * np.abs(H_full[:, FULL[b]]).max() + 1e-12
    assert_blocks_close(H_full, Hn, atol, "magnetometer heading")
    # §5's closed form of the attitude row, and the magnetometer rows clearly nonzero
    m_N, m_E, m_D = M_N_TRUE
    mh2 = m_N**2 + m_E**2
    np.testing.assert_allclose(H_full[0, FULL["att"]], [m_D * m_N / mh2, m_D * m_E / mh2, -1.0],
                               rtol=1e-14)
    J = np.array([-m_E, m_N, 0.0]) / mh2
    np.testing.assert_allclose(H_full[0, FULL["mag_bias"]], J @ C_NB, rtol=1e-13)
    np.testing.assert_allclose(H_full[0, FULL["field_error"]], J, rtol=1e-14)
    # heading depends on no navigation error but attitude
    np.testing.assert_array_equal(H_full[0, :FULL.k_att], 0.0)
    np.testing.assert_array_equal(H_full[0, FULL.k_gyro_bias:FULL.k_mag_bias], 0.0)
    np.testing.assert_array_equal(H_full[0, FULL.k_gyro_scale:], 0.0)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_magnetometer_heading_of_every_layout(layout):
    """H: the full H's columns. R: sigma^2 / mh2, plus the declination variance
    J diag(sigma_fe^2) J^T when the layout has no field-error block (§5)."""
    m_used, m_n_hat = mag_inputs(np.zeros(FULL.n))
    state = ins_state(np.zeros(FULL.n))
    full = meas.magnetometer_heading(state, m_used, m_n_hat, SIGMA_MAG_T, FIELD_ERROR_SIGMA_T,
                                     FULL)
    one = meas.magnetometer_heading(state, m_used, m_n_hat, SIGMA_MAG_T, FIELD_ERROR_SIGMA_T,
                                    layout)
    assert one[1].shape == (1, layout.n)
    np.testing.assert_array_equal(one[1], columns(full[1], layout))
    m_N, m_E = m_n_hat[0], m_n_hat[1]
    mh2 = m_N**2 + m_E**2
    r_white = SIGMA_MAG_T**2 / mh2
    sigma_N, sigma_E = FIELD_ERROR_SIGMA_T[0], FIELD_ERROR_SIGMA_T[1]
    r_declination = (m_E**2 * sigma_N**2 + m_N**2 * sigma_E**2) / mh2**2
    expected = r_white if layout.has("field_error") else r_white + r_declination
    np.testing.assert_allclose(one[2], [[expected]], rtol=1e-14)
    # the comparison sees the declination term: (0.24 deg)^2 against (1.08 deg)^2 of white
    # noise here, 5 % of R, far above the 1e-14 resolved
    assert r_declination > 0.04 * r_white


def test_heading_R_is_the_variance_of_z():
    """Monte Carlo: with white magnetometer noise sigma and a field-model error drawn from
    N(0, diag(sigma_fe^2)) that the layout does not estimate, the spread of z is R (§5). 20000
    draws: the sample variance is within 4 sqrt(2/N) = 4 % of the true one."""
    rng = np.random.default_rng(8)
    state = ins_state(np.zeros(FULL.n))
    n = 20000
    noise = SIGMA_MAG_T * rng.normal(size=(n, 3))
    field_errors = FIELD_ERROR_SIGMA_T * rng.normal(size=(n, 3))
    z = np.array([meas.magnetometer_heading(state, C_NB.T @ (M_N_MODEL + e) + w, M_N_MODEL,
                                            SIGMA_MAG_T, FIELD_ERROR_SIGMA_T, LAYOUT_15)[0][0]
                  for w, e in zip(noise, field_errors)])
    R = meas.magnetometer_heading(state, C_NB.T @ M_N_MODEL, M_N_MODEL, SIGMA_MAG_T,
                                  FIELD_ERROR_SIGMA_T, LAYOUT_15)[2][0, 0]
    assert np.var(z) == pytest.approx(R, rel=4 * np.sqrt(2 / n))
    assert abs(np.mean(z)) < 4 * np.sqrt(R / n)


def test_heading_innovation_is_the_yaw_error_and_wraps():
    """z = INS yaw minus the yaw the field gives (§5), wrapped to (-pi, pi]: with the field at
    an azimuth of 179 deg and an INS yaw 2 deg too large, the raw difference is -358 deg."""
    azimuth = np.radians(179.0)
    m_n = 30e-6 * np.array([np.cos(azimuth), np.sin(azimuth), 1.2])
    C_true = dcm_from_euler(0.1, -0.2, 0.4)
    m_b = C_true.T @ m_n
    for yaw_error in (np.radians(2.0), np.radians(-3.0), 0.0):
        C_ins = dcm_from_euler(0.0, 0.0, yaw_error) @ C_true          # Rz(dyaw) C: yaw + dyaw
        state = NavState(LAT, LON, H, V_N, quat_from_dcm(C_ins))
        z = meas.magnetometer_heading(state, m_b, m_n, SIGMA_MAG_T, FIELD_ERROR_SIGMA_T)[0][0]
        assert z == pytest.approx(yaw_error, abs=1e-13)
    assert meas.wrap_pi(np.pi) == np.pi and meas.wrap_pi(-np.pi) == np.pi
    assert meas.wrap_pi(np.radians(-358.0)) == pytest.approx(np.radians(2.0), abs=1e-15)
    assert meas.wrap_pi(0.3) == 0.3


# ---- magnetometer, field strength -------------------------------------------------------------
ZERO_P_FULL = np.zeros((FULL.n, FULL.n))


def z_strength(x):
    """The first-order z (P with no magnetometer uncertainty) for the error x: H is the
    Jacobian of the two norms alone (§5: 'H is unchanged')."""
    m_used, m_n_hat = mag_inputs(x)
    return meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, FULL, ZERO_P_FULL)[0]


# an error state about which the Jacobian is also taken: the estimates 2-3 uT and 0.2 uT off
X_OFF = np.zeros(FULL.n)
X_OFF[FULL["mag_bias"]] = [2.0e-6, -3.0e-6, 1.0e-6]
X_OFF[FULL["field_error"]] = [0.2e-6, -0.1e-6, 0.15e-6]
X_OFF[FULL["att"]] = [0.01, -0.02, 0.05]
X_OFF[FULL["pos"]] = [3.0, -2.0, 1.0]


def covariance_full(seed=3, mag_bias_sigma_T=(3e-6, 5e-6, 4e-6),
                    field_error_sigma_T=(2e-6, 1.5e-6, 2.5e-6)):
    """A 27-state covariance, every pair of states correlated, with magnetometer blocks of a
    few microtesla (the regime where the second-order terms of §5 matter)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(FULL.n, FULL.n))
    G = A @ A.T
    d = np.sqrt(np.diag(G))
    corr = 0.5 * np.eye(FULL.n) + 0.5 * G / np.outer(d, d)
    sig = {"pos": np.full(3, 2.0), "vel": np.full(3, 0.1), "att": np.full(3, 0.01),
           "gyro_bias": np.full(3, 1e-4), "accel_bias": np.full(3, 0.01),
           "mag_bias": np.asarray(mag_bias_sigma_T), "field_error": np.asarray(field_error_sigma_T),
           "gyro_scale": np.full(3, 1e-3), "accel_scale": np.full(3, 1e-3)}
    s = np.concatenate([sig[b] for b in FULL.blocks])
    return corr * np.outer(s, s)


def sub_covariance(P_full, layout):
    """The layout's P: the rows and columns of its blocks in the 27-state P."""
    index = np.concatenate([np.arange(FULL.offset(b), FULL.offset(b) + 3) for b in layout.blocks])
    return P_full[np.ix_(index, index)]


def second_order_terms(v, P_block):
    """§5 written out for one norm: with Q = I - u u^T, u = v / |v|, A = Q / |v|:
    (tr(A P) / 2, tr(A P A P) / 2)."""
    norm = np.linalg.norm(v)
    Q = np.eye(3) - np.outer(v, v) / norm**2
    QP = Q @ P_block
    return np.trace(QP) / (2 * norm), np.sum(QP * QP.T) / (2 * norm**2)


@pytest.mark.parametrize("x0", [np.zeros(FULL.n), X_OFF], ids=["truth", "off"])
def test_magnetometer_field_strength_H(x0):
    """§5: H_mb = -m_used^T / |m_used|, H_fe = -m_n_hat^T / |m_n_hat|, zero elsewhere: no
    attitude column. Against the numerical Jacobian of the first-order z = |m_n_hat| - |m_used|
    (P without magnetometer uncertainty: the second-order terms vanish and z, R are exactly the
    first-order ones) with the filter's estimates from the error x of §0.1
    (bm_hat = b_m - x_mb, en_hat = e_n - x_fe), taken at the truth and at estimates a few
    microtesla off (H is built at the estimates: the derivative there). The norms are
    nonlinear: central differences leave (eps / |m|)^2 / 6 ~ 1e-10 relative with eps = 1e-9 T,
    rounding of z (|m| 1e-16 = 5e-21 T) over 2 eps ~ 3e-12: 1e-9 on the entries (~1). z does not
    depend on the other states at all: their columns are exactly zero, numerically too (a
    perturbed attitude, position, ... gives the very same z). H does not depend on P (§5: H
    unchanged by the second-order terms): the same H, bit for bit, with a P of microtesla."""
    m_used, m_n_hat = mag_inputs(x0)
    z, H_full, R = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, FULL,
                                                    ZERO_P_FULL)
    assert z.shape == (1,) and H_full.shape == (1, FULL.n) and R.shape == (1, 1)
    if not np.any(x0):
        # on the truth the compensated sample has the size of the filter's field
        np.testing.assert_allclose(z, 0.0, atol=1e-20)
    np.testing.assert_allclose(z, [np.linalg.norm(m_n_hat) - np.linalg.norm(m_used)], rtol=0,
                               atol=0)
    np.testing.assert_array_equal(R, [[SIGMA_MAG_T**2]])
    np.testing.assert_array_equal(
        meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, FULL,
                                         covariance_full())[1], H_full)

    def z_at(dx):
        return z_strength(x0 + dx)

    Hn = numerical_H(z_at, eps_of(mag_bias=1e-9, field_error=1e-9), 1)
    atol = np.zeros((1, FULL.n))
    for b in ("mag_bias", "field_error"):
        atol[:, FULL[b]] = 1e-9
    assert_blocks_close(H_full, Hn, atol, "magnetometer field strength")
    # the closed forms, and no attitude (nor any other) column
    np.testing.assert_allclose(H_full[0, FULL["mag_bias"]], -m_used / np.linalg.norm(m_used),
                               rtol=1e-15)
    np.testing.assert_allclose(H_full[0, FULL["field_error"]],
                               -m_n_hat / np.linalg.norm(m_n_hat), rtol=1e-15)
    mag_cols = np.r_[FULL["mag_bias"], FULL["field_error"]]
    others = np.setdiff1d(np.arange(FULL.n), np.arange(FULL.n)[mag_cols])
    np.testing.assert_array_equal(H_full[0, others], 0.0)
    np.testing.assert_array_equal(Hn[0, others], 0.0)
    np.testing.assert_array_equal(H_full[0, FULL["att"]], 0.0)
    # unit rows: a 1 T change of a block along the field changes the size by 1 T
    np.testing.assert_allclose(np.linalg.norm(H_full[0, FULL["mag_bias"]]), 1.0, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(H_full[0, FULL["field_error"]]), 1.0, rtol=1e-15)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=layout_id)
def test_magnetometer_field_strength_of_every_layout(layout):
    """H: the full H's columns (all zero without the magnetometer blocks). z and R carry the
    second-order term of each magnetometer block present (§5), on that block of the layout's P
    (here a P of microtesla, correlated everywhere):
    z = |m_n_hat| + [fe] tr(A_n P_fe) / 2 - |m_used| - [mb] tr(A_b P_mb) / 2,
    R = sigma^2 + [mb] tr(A_b P_mb A_b P_mb) / 2 + [fe] tr(A_n P_fe A_n P_fe) / 2,
    without the declination term of the heading block. Only the two blocks of P are read: the
    rest of P (and the cross-covariances) can be anything. Without a magnetometer block P is not
    needed: z and R are the first-order ones."""
    m_used, m_n_hat = mag_inputs(X_OFF)
    P_full = covariance_full()
    P = sub_covariance(P_full, layout)
    full = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, FULL, P_full)
    one = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, layout, P)
    assert one[1].shape == (1, layout.n)
    np.testing.assert_array_equal(one[1], columns(full[1], layout))
    z, r = np.linalg.norm(m_n_hat) - np.linalg.norm(m_used), SIGMA_MAG_T**2
    if layout.has("mag_bias"):
        mean, var = second_order_terms(m_used, P_full[FULL["mag_bias"], FULL["mag_bias"]])
        z, r = z - mean, r + var
        assert mean > 0.1e-6 and var > 0.1 * SIGMA_MAG_T**2       # not negligible here
    if layout.has("field_error"):
        mean, var = second_order_terms(m_n_hat, P_full[FULL["field_error"], FULL["field_error"]])
        z, r = z + mean, r + var
        assert mean > 0.05e-6 and var > 0.01 * SIGMA_MAG_T**2
    np.testing.assert_allclose(one[0], [z], rtol=1e-12, atol=1e-12 * np.linalg.norm(m_n_hat))
    np.testing.assert_allclose(one[2], [[r]], rtol=1e-12, atol=0)
    # only the magnetometer blocks of P are read
    P_other = sub_covariance(covariance_full(seed=11), layout)
    for b in ("mag_bias", "field_error"):
        if layout.has(b):
            P_other[layout[b], layout[b]] = P[layout[b], layout[b]]
    other = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, layout, P_other)
    for a, b in zip(one, other):
        np.testing.assert_array_equal(a, b)
    if not (layout.has("mag_bias") or layout.has("field_error")):
        np.testing.assert_array_equal(one[1], 0.0)
        for a, b in zip(one, meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T,
                                                              layout)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(one[0], [np.linalg.norm(m_n_hat) - np.linalg.norm(m_used)])
        np.testing.assert_array_equal(one[2], [[SIGMA_MAG_T**2]])


@pytest.mark.parametrize("layout", [L for L in ALL_LAYOUTS if L.has("mag_bias")
                                    or L.has("field_error")], ids=layout_id)
def test_field_strength_needs_P_with_a_magnetometer_block(layout):
    """P is required with kMagBias or kFieldError (no silent first-order fallback), and must be
    the layout's n x n."""
    m_used, m_n_hat = mag_inputs(X_OFF)
    with pytest.raises(ValueError, match="P is required"):
        meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, layout)
    with pytest.raises(ValueError, match="shape"):
        meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, layout,
                                         np.eye(layout.n + 3))


def test_field_strength_R_is_the_variance_of_z():
    """Monte Carlo: white noise of sigma per axis on the sample, 20000 draws: the spread of
    z = |m_n| - |m + w| is sigma^2 = R to first order (|m + w| ~ |m| + u . w), within
    4 sqrt(2/N) = 4 %; its mean is -sigma^2 / |m| (the second-order term
    |w_perp|^2 / (2 |m|)), within 4 standard errors. (The 15-state layout: no magnetometer block,
    no P, no second-order term of the blocks.)"""
    rng = np.random.default_rng(12)
    n = 20000
    m_b = C_NB.T @ M_N_MODEL
    noise = SIGMA_MAG_T * rng.normal(size=(n, 3))
    z = np.array([meas.magnetometer_field_strength(m_b + w, M_N_MODEL, SIGMA_MAG_T,
                                                   LAYOUT_15)[0][0] for w in noise])
    R = meas.magnetometer_field_strength(m_b, M_N_MODEL, SIGMA_MAG_T, LAYOUT_15)[2][0, 0]
    assert np.var(z) == pytest.approx(R, rel=4 * np.sqrt(2 / n))
    bias = -SIGMA_MAG_T**2 / np.linalg.norm(M_N_MODEL)
    assert abs(np.mean(z) - bias) < 4 * np.sqrt(R / n)


# ---- the second-order terms against a Monte Carlo of the true norms -----------------------------
MC_DRAWS = 40000
# P_mb: 3, 5, 4 uT with correlations; P_fe: the same shape at 0.8 of it (2.7 to 4.5 uT)
MC_SIGMA_T = np.array([3.0e-6, 5.0e-6, 4.0e-6])
MC_CORR = np.array([[1.0, 0.3, -0.2], [0.3, 1.0, 0.4], [-0.2, 0.4, 1.0]])
MC_P_MB = MC_CORR * np.outer(MC_SIGMA_T, MC_SIGMA_T)
MC_P_FE = 0.8 * MC_P_MB


def mc_layout(blocks):
    return Layout(mag_bias_states="mag_bias" in blocks, field_error_states="field_error" in blocks)


@pytest.mark.parametrize("blocks", [("mag_bias",), ("field_error",), ("mag_bias", "field_error")],
                         ids=lambda b: "+".join(b))
def test_field_strength_second_order_terms_against_monte_carlo(blocks):
    """The block's claim (§5): z = H x + v with v ~ N(0, R), x the true residual of the blocks.
    Truth: the field M_N_TRUE, the attitude C_NB. Draws of x ~ N(0, P) (P_mb, P_fe of several
    microtesla; block-diagonal between the two blocks, the other states far from them), each
    giving the filter's compensated sample m_used = C_bn m_true + x_mb (so |m_used| is the true
    |C_bn m + x_mb|) and field m_n_hat = m_true - x_fe, no white noise; the block built there with
    that P. The error e = z - H x is then the pure curvature of the norms: first order, its mean
    is tr(A_b P_mb) / 2 - tr(A_n P_fe) / 2 (+379, -306, +73 nT here) and its spread is not in
    R = sigma^2 at all; the corrected z takes out the mean and the corrected R adds the spread.

    Tolerances. Sampling: 40000 draws; the mean within 4 standard errors of e (~2.5 nT each);
    the mean square of e within 4 standard errors of it (e is a weighted chi-square: ~ 2 %
    relative each). Truncation: the next terms of |v + x| are of relative order (sigma / |m|)^2
    = (5 / 48)^2 ~ 1.1 % of the second-order ones; we allow 5 % of tr(A P) / 2 on the mean
    (~19 nT) and 5 % on the mean square. (Observed with 400000 draws: corrected mean -2.0, +0.4,
    -1.6 nT, variance / corrected R extra 0.979, 1.002, 0.997.) The first-order z misses its mean
    by about the whole term (within the same tolerances: so the corrected one is far better, at
    least 10 times, which is asserted too), and a first-order R would leave all the variance
    unexplained.

    With white noise of sigma_mag on the sample as well: the mean square of z - H x against the
    whole R, within the same relative tolerance (plus 1 % for the noise's own curvature and its
    cross terms with the blocks, which the note leaves out), while sigma^2 alone is more than 1.5
    times too small."""
    L = mc_layout(blocks)
    P_zero_mag = np.diag(np.full(L.n, 1e-2))     # the other states: anything, never read
    P = P_zero_mag.copy()
    for b, P_block in (("mag_bias", MC_P_MB), ("field_error", MC_P_FE)):
        if L.has(b):
            P_zero_mag[L[b], L[b]] = 0.0
            P[L[b], L[b]] = P_block
    rng = np.random.default_rng(2024)
    X = rng.multivariate_normal(np.zeros(L.n), P, size=MC_DRAWS)
    W = SIGMA_MAG_T * rng.normal(size=(MC_DRAWS, 3))
    m_b_true = C_NB.T @ M_N_TRUE
    e2, e1, extra_R, e_noisy, R_noisy = (np.empty(MC_DRAWS) for _ in range(5))
    for i, x in enumerate(X):
        x_mb = x[L["mag_bias"]] if L.has("mag_bias") else np.zeros(3)
        x_fe = x[L["field_error"]] if L.has("field_error") else np.zeros(3)
        m_used, m_n_hat = m_b_true + x_mb, M_N_TRUE - x_fe
        z, H_, R = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, L, P)
        z1, H1, R1 = meas.magnetometer_field_strength(m_used, m_n_hat, SIGMA_MAG_T, L,
                                                      P_zero_mag)
        np.testing.assert_array_equal(H1, H_)
        assert R1[0, 0] == SIGMA_MAG_T**2
        e2[i], e1[i], extra_R[i] = z[0] - H_[0] @ x, z1[0] - H_[0] @ x, R[0, 0] - SIGMA_MAG_T**2
        zw, Hw, Rw = meas.magnetometer_field_strength(m_used + W[i], m_n_hat, SIGMA_MAG_T, L, P)
        e_noisy[i], R_noisy[i] = zw[0] - Hw[0] @ x, Rw[0, 0]

    # the first-order mean error, predicted from the note's terms at the truth
    m_true_norm = np.linalg.norm(M_N_TRUE)
    trace_b = second_order_terms(m_b_true, MC_P_MB)[0] if L.has("mag_bias") else 0.0
    trace_n = second_order_terms(M_N_TRUE, MC_P_FE)[0] if L.has("field_error") else 0.0
    predicted_first = trace_b - trace_n
    scale = trace_b + trace_n                               # the size of the corrections
    assert scale > 0.25e-6 and np.mean(extra_R) > 0.5 * SIGMA_MAG_T**2   # they matter here
    se = np.std(e2) / np.sqrt(MC_DRAWS)
    mean_tol = 4 * se + 0.05 * scale
    assert abs(np.mean(e2)) < mean_tol, (np.mean(e2), mean_tol)
    assert abs(np.mean(e1) - predicted_first) < mean_tol, (np.mean(e1), predicted_first)
    assert abs(np.mean(e1)) > 10 * abs(np.mean(e2))
    assert abs(np.mean(e1)) > 0.07e-6                      # first order: tens of nT at least

    def matches_R(e, R_of_draw, allowance):
        """E[e^2] = E[R] (R varies a little with the draw: A_b at m_used), within 4 standard
        errors of the mean of e^2 (relative std(e^2) / mean(e^2) / sqrt(N), ~ 2 % here: e is a
        weighted chi-square) plus the truncation allowance."""
        sq = e**2
        tol = 4 * np.std(sq) / np.mean(sq) / np.sqrt(MC_DRAWS) + allowance
        return abs(np.mean(sq) / np.mean(R_of_draw) - 1) < tol, (np.mean(sq), np.mean(R_of_draw),
                                                                 tol)

    ok, info = matches_R(e2, extra_R, 0.05)
    assert ok, info
    # the first-order R's extra is zero: its squared error, all of it unexplained
    assert np.mean(e1**2) > 0.5 * np.mean(extra_R)
    # with white noise: the whole R (the noise's own curvature and its cross terms with the
    # blocks' ~ 1 % more)
    ok, info = matches_R(e_noisy, R_noisy, 0.06)
    assert ok, info
    assert np.mean(e_noisy**2) > 1.5 * SIGMA_MAG_T**2
    assert abs(np.mean(e_noisy)) < mean_tol + SIGMA_MAG_T**2 / m_true_norm
