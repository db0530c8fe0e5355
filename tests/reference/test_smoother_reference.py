"""The fixed-interval smoother of the reference (docs/algorithm.md §10): the backward pass
against the batch least-squares solution of a linear-Gaussian problem run in closed loop as the
filter runs, and on the navigator: the nodes it records, smoothed covariances never above the
filtered ones, the last row the filter's, the smoothed track nearer the truth; rows whose IMU
step was too short to propagate sharing a node (§10 Rows); and in heading mode the smoother's
own forward pass with the heading gain's hold released (§10 Heading-only updates).

Truth of the navigator tests: the vehicle of turning_truth (at rest, tilted, turning in yaw at
6 deg/s), with a gyro bias, white sensor noise, GNSS fixes 3.7 ms after IMU samples (split
steps) and a magnetometer every 0.1 s (test_reference_navigator_layouts' builders).
"""

import numpy as np
import pytest

from insfusion.params import (KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO,
                              MAG_FUSION_HEADING, STATUS_GATED, STATUS_USED)
from insfusion.reference import Navigator, earth, run_batch
from insfusion.reference import kalman, smoother
from insfusion.reference.layout import LAYOUT_15, Layout
from insfusion.reference.batch import used_held_heading_update
from insfusion.reference.navigator import feedback
from insfusion.reference.rotation import dcm_from_euler, rotvec_from_dcm
from test_reference_navigator_layouts import (C_true, make_gnss, make_imu, make_init, make_mag,
                                              make_params, yaw_error_rad)
from turning_truth import H, LAT, LON, T0

# ---- (a) linear-Gaussian: the backward pass = the batch least-squares solution --------------

N_LIN, STEPS = 4, 36


def _spd(rng, n, scale):
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T / n + 0.2 * np.eye(n))


def _linear_problem(seed):
    """A time-varying linear system x_{j+1} = Phi_j x_j + w_j (w ~ N(0, Q_j), Q_j full), prior
    x_0 ~ N(m0, P0), and measurement blocks y = H x + v (v ~ N(0, R), R diagonal) at some nodes:
    none at most, one or two blocks at others (node 0 among them)."""
    rng = np.random.default_rng(seed)
    Phi = [0.93 * np.eye(N_LIN) + 0.12 * rng.standard_normal((N_LIN, N_LIN))
           for _ in range(STEPS)]
    Q = [_spd(rng, N_LIN, 0.05) for _ in range(STEPS)]
    P0 = _spd(rng, N_LIN, 2.0)
    m0 = rng.standard_normal(N_LIN)
    x = m0 + np.linalg.cholesky(P0) @ rng.standard_normal(N_LIN)
    blocks = {j: [] for j in range(STEPS + 1)}
    for j in range(STEPS + 1):
        if j > 0:
            x = Phi[j - 1] @ x + np.linalg.cholesky(Q[j - 1]) @ rng.standard_normal(N_LIN)
        n_blocks = 1 if j == 0 else rng.choice([0, 0, 0, 1, 2])
        for _ in range(n_blocks):
            m = int(rng.integers(1, 3))
            Hm = rng.standard_normal((m, N_LIN))
            R = np.diag(rng.uniform(0.05, 0.5, m))
            y = Hm @ x + np.sqrt(np.diag(R)) * rng.standard_normal(m)
            blocks[j].append((Hm, R, y))
    assert sum(len(b) for b in blocks.values()) >= 8
    assert any(len(b) == 2 for b in blocks.values())
    return Phi, Q, P0, m0, blocks


def _closed_loop_filter(Phi, Q, P0, m0, blocks):
    """The filter as the navigator runs it: a nominal state x_hat, the error x = x_hat - x_true
    estimated from x = 0 by the reference's Kalman block (innovation computed minus measured,
    z = H x_hat - y), fed back (x_hat -= x) and reset after each block (§6, §7). Records the
    nodes of §10: x_hat and P+ before each propagation, Phi and P-, the sum of x per node."""
    x_hat, P = m0.copy(), P0.copy()
    nodes = {"x_hat": [], "P_plus": [], "Phi": [], "P_minus": [], "dx": []}
    for j in range(len(Phi) + 1):
        if j > 0:
            x_hat = Phi[j - 1] @ x_hat                    # the nominal: the model, no noise
            P = Phi[j - 1] @ P @ Phi[j - 1].T + Q[j - 1]
            P = 0.5 * (P + P.T)
            nodes["Phi"].append(Phi[j - 1])
            nodes["P_minus"].append(P)
        dx = np.zeros(N_LIN)
        for Hm, R, y in blocks[j]:
            result = kalman.update_block(P, Hm @ x_hat - y, Hm, R, 0.0)
            P = result.P
            x_hat = x_hat - result.x                      # feedback, x reset to zero
            dx += result.x
        nodes["x_hat"].append(x_hat)
        nodes["P_plus"].append(P)
        nodes["dx"].append(dx)
    return {k: np.array(v) for k, v in nodes.items()}


def _batch_least_squares(Phi, Q, P0, m0, blocks):
    """The MAP estimate of all the states from all the measurements, built independently: the
    information matrix Lambda and vector b of the stacked problem (prior, dynamics, measurements)
    over X = [x_0 ... x_J]; X = Lambda^-1 b, covariance Lambda^-1 (its diagonal blocks are the
    marginal covariances)."""
    J, n = len(Phi), N_LIN
    size = (J + 1) * n
    Lam, b = np.zeros((size, size)), np.zeros(size)

    def add(rows, W, r):
        """Residual r - rows X, weight W: Lambda += rows^T W rows, b += rows^T W r."""
        Lam[...] += rows.T @ W @ rows
        b[...] += rows.T @ W @ r

    def select(j, M):
        rows = np.zeros((M.shape[0], size))
        rows[:, j * n:(j + 1) * n] = M
        return rows

    add(select(0, np.eye(n)), np.linalg.inv(P0), m0)
    for j in range(J):
        rows = select(j + 1, np.eye(n)) - select(j, Phi[j])
        add(rows, np.linalg.inv(Q[j]), np.zeros(n))
    for j, bl in blocks.items():
        for Hm, R, y in bl:
            add(select(j, Hm), np.linalg.inv(R), y)
    X = np.linalg.solve(Lam, b).reshape(J + 1, n)
    cov = np.linalg.inv(Lam)
    marginal = np.array([cov[j * n:(j + 1) * n, j * n:(j + 1) * n] for j in range(J + 1)])
    return X, marginal


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_backward_pass_equals_batch_least_squares(seed):
    """On a linear-Gaussian problem in closed loop the smoothed state x_hat_j - dxs_j (the
    feedback of x = dxs) and Ps_j are the least-squares estimate and marginal covariance of
    all the measurements, to 1e-9 (states in units of their own sigma; covariances as
    (a_ij - b_ij) / sqrt(b_ii b_jj))."""
    problem = _linear_problem(seed)
    nodes = _closed_loop_filter(*problem)
    dxs, Ps = smoother.rts_backward(nodes["P_plus"], nodes["Phi"], nodes["P_minus"], nodes["dx"])
    X, cov = _batch_least_squares(*problem)
    sigma = np.sqrt(np.einsum("jii->ji", cov))
    x_smoothed = nodes["x_hat"] - dxs
    err_x = np.abs(x_smoothed - X) / sigma
    err_P = np.abs(Ps - cov) / np.einsum("ji,jk->jik", sigma, sigma)
    assert err_x.max() < 1e-9, err_x.max()
    assert err_P.max() < 1e-9, err_P.max()
    assert np.array_equal(dxs[-1], np.zeros(N_LIN)) and np.array_equal(Ps[-1], nodes["P_plus"][-1])
    # not vacuous: the smoothed estimates differ from the filtered ones by many times the
    # tolerance, and the measurements of a node's future tighten its covariance
    assert (np.abs(x_smoothed - nodes["x_hat"]) / sigma)[:-1].max() > 0.1
    var_s, var_f = np.einsum("jii->ji", Ps), np.einsum("jii->ji", nodes["P_plus"])
    assert np.all(var_s <= var_f * (1 + 1e-12)) and np.all(var_s[0] < 0.5 * var_f[0])


def test_backward_pass_needs_the_filter_corrections():
    """e = dx_{j+1} + dxs_{j+1}: the pass without the corrections of the nodes (dx = 0) is not
    the least-squares solution (so the test above can fail on the composition)."""
    problem = _linear_problem(1)
    nodes = _closed_loop_filter(*problem)
    dxs, _ = smoother.rts_backward(nodes["P_plus"], nodes["Phi"], nodes["P_minus"],
                                   np.zeros_like(nodes["dx"]))
    X, cov = _batch_least_squares(*problem)
    sigma = np.sqrt(np.einsum("jii->ji", cov))
    assert (np.abs(nodes["x_hat"] - dxs - X) / sigma).max() > 0.05


def test_rts_backward_rejects_inconsistent_shapes_and_indefinite_P():
    n = 3
    P = np.tile(np.eye(n), (3, 1, 1))
    with pytest.raises(ValueError, match="Phi"):
        smoother.rts_backward(P, P, P[:2], np.zeros((3, n)))
    with pytest.raises(ValueError, match="dx"):
        smoother.rts_backward(P, P[:2], P[:2], np.zeros((2, n)))
    bad = P[:2].copy()
    bad[0] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(np.linalg.LinAlgError):
        smoother.rts_backward(P, P[:2], bad, np.zeros((3, n)))
    # one node: nothing to smooth
    dxs, Ps = smoother.rts_backward(P[:1], P[:0], P[:0], np.zeros((1, n)))
    assert np.array_equal(dxs, np.zeros((1, n))) and np.array_equal(Ps, P[:1])


def test_solve_spd_is_unit_free():
    """The Cholesky solve of badly scaled covariances (metres to rad/s): P^-1 B to the accuracy
    of the correlation matrix's condition, whatever the units."""
    rng = np.random.default_rng(5)
    n = 15
    corr = _spd(rng, n, 1.0)
    d = np.sqrt(np.diag(corr))
    corr /= np.outer(d, d)
    scale = np.logspace(-6, 2, n)
    P = corr * np.outer(scale, scale)
    B = rng.standard_normal((n, 4)) * scale[:, None]
    X = smoother.solve_spd(P, B)
    np.testing.assert_allclose((P @ X) / scale[:, None], B / scale[:, None], atol=1e-12)


# ---- the navigator: nodes, rows, covariances ---------------------------------------------------

DURATION_S = 12.0
GYRO_BIAS = np.array([2e-4, -1.5e-4, 1e-4])


def _inputs(seed=3, hard_iron_T=np.zeros(3)):
    """IMU with a gyro bias, fixes 3.7 ms after IMU samples (they split the steps), the
    magnetometer every 0.1 s on IMU times."""
    rng = np.random.default_rng(seed)
    imu = make_imu(DURATION_S, rng, 1e-3, 0.02, gyro_bias=GYRO_BIAS)
    gnss = make_gnss(T0 + 0.2037 + np.arange(int(DURATION_S)), rng)
    mag = make_mag(imu[10::10, 0], rng, 0.4e-6, hard_iron_T=hard_iron_T)
    return imu, gnss, mag


CASES = {
    # 15 states, yaw 3 deg off, vector magnetometer
    "n15": (LAYOUT_15, {}, {"dyaw_rad": np.radians(3.0)}),
    # 21 states, the magnetometer blocks (the hard iron learned from the start: 3-axis updates),
    # second-order Phi
    "n21_mag_blocks": (Layout(True, True, False), {"second_order_phi": True,
                                                   "mag_bias_sigma_T": 0.3e-6},
                       {"dyaw_rad": np.radians(3.0), "mag_bias_T": np.array([0.3e-6, 0.0, 0.0])}),
}


def _case(name, **param_changes):
    layout, changes, init_kwargs = CASES[name]
    params = make_params(layout, **{**changes, **param_changes})
    return params, make_init(layout, params, **init_kwargs)


@pytest.fixture(scope="module")
def smoothed_runs():
    imu, gnss, mag = _inputs()
    runs = {}
    for name in CASES:
        params, init = _case(name)
        runs[name] = (params, init, run_batch(params, init, imu, gnss, mag, smooth=True))
    return imu, gnss, mag, runs


def _drive(params, init, imu, gnss, mag, heading_holds_tilt=True):
    """The batch driver's push order (§8) through a recording streaming Navigator; returns it
    and the node current at each row (§10 Rows)."""
    nav = Navigator(params, init, t0_s=imu[0, 0], record_nodes=True,
                    heading_holds_tilt=heading_holds_tilt)
    tol = params.time_tolerance_s
    ig = im = 0
    node_of_row = [nav.node_index]
    for k in range(1, len(imu)):
        while ig < len(gnss) and gnss[ig, 0] <= imu[k, 0] + tol:
            g = gnss[ig]
            nav.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            ig += 1
        while im < len(mag) and mag[im, 0] <= imu[k, 0] + tol:
            nav.push_mag(mag[im, 0], mag[im, 1:4], mag[im, 4:7])
            im += 1
        nav.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7])
        node_of_row.append(nav.node_index)
    return nav, np.array(node_of_row)


@pytest.mark.parametrize("name", list(CASES))
def test_smoothed_covariance_never_above_the_filtered(name, smoothed_runs):
    """(b) Ps_j <= P+_j in the order of symmetric matrices at every node: the eigenvalues of
    D^-1 (P+_j - Ps_j) D^-1, D = diag(sqrt(P+_j)), are >= -1e-9 (and likewise P+_{j+1} <=
    P-_{j+1}); and on the rows, the smoothed std and the principal 3x3 blocks are never above
    the filter's."""
    imu, gnss, mag, runs = smoothed_runs
    params, init, out = runs[name]
    _assert_smoothed_covariance_never_above_the_filtered(params, init, imu, gnss, mag)
    s = out["smoothed"]
    assert np.linalg.eigvalsh(out["cov_blocks"] - s["cov_blocks"]).min() >= (
        -1e-9 * np.abs(out["cov_blocks"]).max())
    assert np.all(s["std"] <= out["std"] * (1 + 1e-12))
    # and it does smooth: the first row's attitude sigmas shrink by far, the horizontal gyro
    # biases' too (the vertical one is hardly observable in 12 s)
    assert np.all(s["std"][0, 6:9] < 0.4 * out["std"][0, 6:9])
    assert np.all(s["std"][0, 9:11] < 0.9 * out["std"][0, 9:11])


def _normalized_min_eig(M, P):
    """Smallest eigenvalue of D^-1 M D^-1 per node, D = diag(sqrt(P_ii))."""
    d = np.sqrt(np.einsum("jii->ji", P))
    return np.linalg.eigvalsh(M / np.einsum("ji,jk->jik", d, d)).min(axis=1)


def _covariance_orders(params, init, imu, gnss, mag, heading_holds_tilt=True):
    """(min over the propagations of the normalized eigenvalues of P-_{j+1} - P+_{j+1},
    the same of P+_j - Ps_j over the nodes) of a recording run."""
    nav, _ = _drive(params, init, imu, gnss, mag, heading_holds_tilt)
    nodes = nav.smoother_nodes()
    _, Ps = smoother.rts_backward(nodes.P_plus, nodes.Phi, nodes.P_minus, nodes.dx)
    return (_normalized_min_eig(nodes.P_minus - nodes.P_plus[1:], nodes.P_minus).min(),
            _normalized_min_eig(nodes.P_plus - Ps, nodes.P_plus).min())


def _assert_smoothed_covariance_never_above_the_filtered(params, init, imu, gnss, mag,
                                                         heading_holds_tilt=True):
    """Every update leaves P+_{j+1} <= P-_{j+1} (what the backward pass takes for granted), and
    then Ps_j <= P+_j at every node, eigenvalues normalized by the diagonal >= -1e-9."""
    updates, smoothed = _covariance_orders(params, init, imu, gnss, mag, heading_holds_tilt)
    assert updates >= -1e-9
    assert smoothed >= -1e-9


# ---- heading-only updates: the smoother's own forward pass, the hold released ------------------

def _truth_errors(nav_rows):
    """Errors of §8 nav rows against the turning vehicle: position (NED m), velocity (m/s),
    attitude (rad, the rotation vector of C_nb_hat C_nb^T, n-frame)."""
    M, N = earth.radii(LAT)
    pos = np.column_stack([(nav_rows[:, 1] - LAT) * (M + H),
                           (nav_rows[:, 2] - LON) * (N + H) * np.cos(LAT),
                           -(nav_rows[:, 3] - H)])
    att = np.array([rotvec_from_dcm(dcm_from_euler(*row[7:10]) @ C_true(row[0]).T)
                    for row in nav_rows])
    return pos, nav_rows[:, 4:7], att


def _rms(a):
    """Root mean square of the vector norm of the rows."""
    return float(np.sqrt(np.mean(np.sum(np.square(a), axis=1))))


def _heading_case(**param_changes):
    params = make_params(LAYOUT_15, mag_fusion=MAG_FUSION_HEADING, **param_changes)
    return params, make_init(LAYOUT_15, params, dyaw_rad=np.radians(3.0))


@pytest.fixture(scope="module")
def heading_run():
    """The heading-mode run (15 states, mag_fusion 1, yaw 3 deg off) on the inputs of the
    navigator tests: every magnetometer sample a heading-only update."""
    imu, gnss, mag = _inputs()
    params, init = _heading_case()
    return params, init, imu, gnss, mag, run_batch(params, init, imu, gnss, mag, smooth=True)


def test_heading_mode_smooths_a_released_pass(heading_run):
    """§10 Heading-only updates: the filter used heading updates with the hold, so the smoother
    runs on its own forward pass with the full gain (heading_hold_released True), and its track
    is nearer the truth than the filter's in position, velocity and attitude (measured RMS on
    this run: filter 0.466 m, 0.073 m/s, 0.41 deg; smoothed 0.125 m, 0.030 m/s, 0.22 deg). The
    filtered rows are those of the run without smoothing."""
    params, init, imu, gnss, mag, out = heading_run
    f, s = out, out["smoothed"]
    records = f["innovations"]
    assert np.sum((records[:, 1] == KIND_MAG_HEADING) & (records[:, 2] == STATUS_USED)) >= 100
    assert s["heading_hold_released"] is True
    pos_f, vel_f, att_f = _truth_errors(f["nav"])
    pos_s, vel_s, att_s = _truth_errors(s["nav"])
    assert _rms(pos_s) < 0.5 * _rms(pos_f)
    assert _rms(vel_s) < 0.6 * _rms(vel_f)
    assert _rms(att_s) < 0.7 * _rms(att_f)
    assert _rms(att_s[:, :2]) < 0.85 * _rms(att_f[:, :2])          # tilt, and yaw
    assert _rms(att_s[:, 2:]) < 0.6 * _rms(att_f[:, 2:])
    plain = run_batch(params, init, imu, gnss, mag)
    for key, value in plain.items():
        assert np.array_equal(value, out[key], equal_nan=True), key
    assert np.array_equal(s["nav"][:, 0], imu[:, 0])


def test_heading_mode_smoothed_rows_are_those_of_the_released_pass(heading_run):
    """The smoothed rows are the backward pass over the nodes of a Navigator with
    heading_holds_tilt=False (§6's full gain), driven as the batch driver does; its nodes are
    Bayesian updates (P+ <= P-) and its smoothed covariances never above its filtered ones.
    The held filter's are not (P+ above P- by 6 % of the diagonal in some direction on this run,
    the smoothed covariance 33 % above the filtered one): why §10 releases the hold. The last
    smoothed row is the released pass's last state, not the filter's."""
    params, init, imu, gnss, mag, out = heading_run
    s = out["smoothed"]
    nav, node_of_row = _drive(params, init, imu, gnss, mag, heading_holds_tilt=False)
    assert not nav.heading_holds_tilt
    nodes = nav.smoother_nodes()
    dxs, Ps = smoother.rts_backward(nodes.P_plus, nodes.Phi, nodes.P_minus, nodes.dx)
    for k in (0, 250, 777, len(imu) - 1):
        j = node_of_row[k]
        state, estimates = feedback(nodes.nav[j], nodes.estimates[j], dxs[j])
        assert s["nav"][k, 1] == state.lat_rad and np.array_equal(s["nav"][k, 4:7], state.v_n)
        assert np.array_equal(s["std"][k], np.sqrt(np.diag(Ps[j])))
        assert np.array_equal(s["bias"][k], estimates[:6])
    # the released pass's last row is its filter state ...
    assert np.array_equal(s["std"][-1], np.sqrt(np.diag(nav.P)))
    assert np.array_equal(s["nav"][-1, 1:7], nav.nav_row()[1:7])
    # ... not the held filter's
    assert np.abs(s["nav"][-1, 7:9] - out["nav"][-1, 7:9]).max() > 1e-6
    assert not np.array_equal(s["std"][-1], out["std"][-1])
    _assert_smoothed_covariance_never_above_the_filtered(params, init, imu, gnss, mag,
                                                         heading_holds_tilt=False)
    held_updates, held_smoothed = _covariance_orders(params, init, imu, gnss, mag)
    assert held_updates < -0.01 and held_smoothed < -0.1


def test_released_heading_gain_moves_the_tilt():
    """heading_holds_tilt=False gives the heading block the full gain of §6: one heading update
    at t_0 (diagonal P0; H[kAtt] = [m_D m_N, m_D m_E, -mh2] / mh2 has tilt entries) moves roll
    and pitch, which the held gain leaves exactly; the records are the same (statistics before
    the update)."""
    params, init = _heading_case()
    imu, _, mag = _inputs()
    navs = {}
    for hold in (True, False):
        nav = Navigator(params, init, t0_s=imu[0, 0], heading_holds_tilt=hold)
        assert nav.heading_holds_tilt is hold
        nav.push_mag(imu[0, 0], mag[0, 1:4], mag[0, 4:7])
        navs[hold] = nav
    held, released = navs[True], navs[False]
    assert held.records[0, 1] == KIND_MAG_HEADING and held.records[0, 2] == STATUS_USED
    assert np.array_equal(held.records, released.records, equal_nan=True)
    euler0 = Navigator(params, init, t0_s=imu[0, 0]).euler_rad
    assert np.array_equal(held.euler_rad[:2], euler0[:2])
    assert np.abs(released.euler_rad[:2] - euler0[:2]).min() > 1e-7
    assert released.euler_rad[2] == pytest.approx(held.euler_rad[2], abs=1e-4)
    assert np.all(np.diag(released.P)[6:8] < np.diag(held.P)[6:8])


@pytest.mark.parametrize("case", ["all_gated", "mag_off"])
def test_heading_mode_without_a_used_heading_update_is_not_released(case):
    """Only a heading update that was used (kind 3, status 1) releases the hold: heading mode
    with every heading block rejected by its chi-square gate, or with the magnetometer off,
    smooths the filter's own nodes (heading_hold_released False, the last row the filter's)."""
    changes = ({"mag_heading_nis_gate": 1e-12} if case == "all_gated" else {"use_mag": False})
    params, init = _heading_case(**changes)
    imu, gnss, mag = _inputs()
    n = 401
    out = run_batch(params, init, imu[:n], gnss, mag, smooth=True)
    records = out["innovations"]
    heading = records[records[:, 1] == KIND_MAG_HEADING]
    if case == "all_gated":
        assert len(heading) >= 30 and np.all(heading[:, 2] == STATUS_GATED)
    else:
        assert len(heading) == 0
    s = out["smoothed"]
    assert s["heading_hold_released"] is False
    for key in ("std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(s[key][-1], out[key][-1]), key
    assert np.array_equal(s["nav"][-1, :7], out["nav"][-1, :7])


def test_used_held_heading_update_reads_the_records():
    """The decision of §10 from the records (§8): kind 3 with status 1, and nothing else."""
    def records(*kind_status):
        r = np.full((len(kind_status), 10), np.nan)
        r[:, 0] = np.arange(len(kind_status))
        r[:, 1:3] = kind_status
        return r
    assert not used_held_heading_update(np.zeros((0, 10)))
    assert not used_held_heading_update(records((0, 1), (1, 1), (2, 1), (4, 1)))
    assert not used_held_heading_update(records((3, 0), (3, -1), (3, 2), (3, 3), (2, 1)))
    assert used_held_heading_update(records((2, 1), (3, 0), (3, 1)))
    assert type(used_held_heading_update(records((3, 1)))) is bool


# ---- §10 Rows: a step too short to propagate ----------------------------------------------------

def test_rows_of_a_skipped_step_share_the_node_of_the_row_before():
    """An IMU step of 0.4 us (< time_tolerance_s) is not propagated (§8): row 151 opens no node
    and shares row 150's (§10 Rows), so the two smoothed rows are one state, each with the time
    of its own IMU sample. A fix 1.2 us after sample 150 (after t_150 + tol: not pushed before
    row 150; within tol of t_151) is applied with sample 151 at the state time t_150, to the
    node of both rows: filter rows 150 and 151 differ by it, the smoothed ones do not."""
    params, init = _case("n15")
    imu, gnss, mag = _inputs()
    n = 301
    imu = np.insert(imu[:n], 151, imu[150], axis=0)
    imu[151, 0] = imu[150, 0] + 0.4e-6
    imu[151, 1:] *= 0.4e-6 / 0.01
    fix = gnss[0].copy()
    fix[0] = imu[150, 0] + 1.2e-6
    gnss = np.insert(gnss, np.searchsorted(gnss[:, 0], fix[0]), fix, axis=0)
    gnss = gnss[gnss[:, 0] <= imu[-1, 0]]
    mag = mag[mag[:, 0] <= imu[-1, 0]]
    out = run_batch(params, init, imu, gnss, mag, smooth=True)
    nav, node_of_row = _drive(params, init, imu, gnss, mag)
    assert node_of_row[151] == node_of_row[150] and node_of_row[152] == node_of_row[151] + 1
    assert np.all(np.diff(np.delete(node_of_row, 151)) >= 1)
    f, s = out, out["smoothed"]
    records = f["innovations"]
    assert np.sum(records[:, 0] == fix[0]) == 2 and np.all(records[records[:, 0] == fix[0], 2]
                                                            == STATUS_USED)
    assert f["nav"][150, 1] != f["nav"][151, 1]                  # the fix between the rows
    assert not np.array_equal(f["std"][150], f["std"][151])
    for key in ("std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(s[key][150], s[key][151]), key
    assert np.array_equal(s["nav"][150, 1:], s["nav"][151, 1:])
    assert np.array_equal(s["nav"][:, 0], imu[:, 0]) and s["nav"][151, 0] == imu[151, 0]
    # the node holds the state after the fix: the filter's row 151, smoothed from there
    nodes = nav.smoother_nodes()
    j = node_of_row[151]
    assert nodes.nav[j].lat_rad == f["nav"][151, 1]
    assert np.array_equal(np.sqrt(np.diag(nodes.P_plus[j])), f["std"][151])
    assert s["heading_hold_released"] is False


@pytest.mark.parametrize("name", list(CASES))
def test_last_smoothed_row_is_the_filter_row(name, smoothed_runs):
    """(c) dxs_J = 0, Ps_J = P+_J: the last smoothed row is the filter's (the attitude through
    the feedback's renormalization of q_nb, to rounding)."""
    _, _, _, runs = smoothed_runs
    _, _, out = runs[name]
    s = out["smoothed"]
    assert s["heading_hold_released"] is False              # vector mode: the filter's nodes
    for key in ("std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(s[key][-1], out[key][-1]), key
    assert np.array_equal(s["nav"][-1, :7], out["nav"][-1, :7])
    np.testing.assert_allclose(s["nav"][-1, 7:], out["nav"][-1, 7:], rtol=0, atol=1e-15)
    assert np.array_equal(s["nav"][:, 0], out["nav"][:, 0])            # the rows' times
    # and the rows before differ from the filter's
    assert np.abs(s["nav"][:-1, 9] - out["nav"][:-1, 9]).max() > 1e-4


@pytest.mark.parametrize("name", list(CASES))
def test_smoothed_track_is_nearer_the_truth(name, smoothed_runs):
    """The smoothed yaw, horizontal position and gyro bias are nearer the truth than the
    filter's over the run (a sign error in the pass or in the feedback of dxs would not be).
    With the field-error block the yaw keeps an error the field's declination error explains
    (0.4 deg here, within its sigma): a smaller gain."""
    imu, _, _, runs = smoothed_runs
    _, _, out = runs[name]
    f, s = out, out["smoothed"]

    def rms(a):
        return float(np.sqrt(np.mean(np.square(a))))

    yaw_gain = 0.5 if name == "n15" else 0.7
    assert rms(yaw_error_rad(s["nav"])) < yaw_gain * rms(yaw_error_rad(f["nav"]))
    pos_f = (f["nav"][:, 1:3] - [LAT, LON]) * [6.37e6, 6.37e6 * np.cos(LAT)]
    pos_s = (s["nav"][:, 1:3] - [LAT, LON]) * [6.37e6, 6.37e6 * np.cos(LAT)]
    assert rms(pos_s) < rms(pos_f)
    assert rms(s["bias"][:, :3] - GYRO_BIAS) < 0.8 * rms(f["bias"][:, :3] - GYRO_BIAS)
    # the smoothed errors are consistent with the smoothed sigmas (yaw within 4 sigma)
    assert np.all(np.abs(yaw_error_rad(s["nav"])) < 4.0 * s["std"][:, 8] + 1e-4)


@pytest.mark.parametrize("name", list(CASES))
def test_nodes_of_a_run(name, smoothed_runs):
    """§10 Nodes: one node per propagation plus node 0 (a fix inside an IMU step splits it:
    two); the node of each row holds that row's filter state and P (the batch driver applies
    nothing between a row and the next propagation); Phi_j and P-_{j+1} are the propagation's
    (P-_{j+1} = Phi_j P+_j Phi_j^T + Qd); every estimate's total change is the sum of the
    corrections of the nodes; and run_batch's smoothed rows are those of the streaming nodes."""
    imu, gnss, mag, runs = smoothed_runs
    params, init, out = runs[name]
    nav, node_of_row = _drive(params, init, imu, gnss, mag)
    nodes = nav.smoother_nodes()
    n_fixes = np.sum((gnss[:, 0] > imu[0, 0]) & (gnss[:, 0] <= imu[-1, 0]))
    assert len(nodes.nav) == len(imu) + n_fixes == node_of_row[-1] + 1
    assert len(nodes.Phi) == len(nodes.P_minus) == len(nodes.nav) - 1
    assert node_of_row[0] == 0 and np.all(np.diff(node_of_row) >= 1)
    assert np.sum(np.diff(node_of_row) == 2) == n_fixes
    for k in range(0, len(imu), 97):
        j = node_of_row[k]
        node = nodes.nav[j]
        assert node.lat_rad == out["nav"][k, 1] and np.array_equal(node.v_n, out["nav"][k, 4:7])
        assert np.array_equal(np.sqrt(np.diag(nodes.P_plus[j])), out["std"][k])
        assert np.array_equal(nodes.estimates[j][:6], out["bias"][k])
        assert nodes.t_s[j] == imu[k, 0]
    # P- of each propagation is above Phi P+ Phi^T by the (positive) process noise
    for j in range(0, len(nodes.Phi), 131):
        Qd = nodes.P_minus[j] - nodes.Phi[j] @ nodes.P_plus[j] @ nodes.Phi[j].T
        assert np.linalg.eigvalsh(0.5 * (Qd + Qd.T)).min() > -1e-15 * np.abs(nodes.P_minus[j]).max()
    # dx: the estimates change by feedback alone (and the hard-iron fit, recorded as one)
    total = nodes.dx.sum(axis=0)[9:]
    np.testing.assert_allclose(total, nodes.estimates[-1] - nodes.estimates[0], rtol=1e-9,
                               atol=1e-18)
    # every node with a used Kalman block has a correction
    records = nav.records
    used = records[(records[:, 2] == STATUS_USED) & (records[:, 1] != KIND_MAG_MAGNITUDE), 0]
    assert np.count_nonzero(np.any(nodes.dx != 0.0, axis=1)) == np.unique(used).size >= len(mag)
    # run_batch smooths these very nodes
    dxs, Ps = smoother.rts_backward(nodes.P_plus, nodes.Phi, nodes.P_minus, nodes.dx)
    for k in (0, 333, len(imu) // 2):
        j = node_of_row[k]
        state, estimates = feedback(nodes.nav[j], nodes.estimates[j], dxs[j])
        assert np.array_equal(out["smoothed"]["std"][k], np.sqrt(np.diag(Ps[j])))
        assert out["smoothed"]["nav"][k, 1] == state.lat_rad
        assert np.array_equal(out["smoothed"]["bias"][k], estimates[:6])
        assert np.array_equal(out["smoothed"]["extra"][k], estimates[6:])


def test_hard_iron_fit_is_recorded_as_a_correction():
    """§10 dx: while the hard iron is learned (§5a step 0) the sphere fit sets bm_hat; that
    change enters dx[kMagBias] as the feedback that would have made it. While learning nothing
    else touches the block (the fix's gain on it is zero: no cross-covariance), so the nodes with
    a kMagBias correction before the end of the phase are the fit's, with no other correction,
    each equal to the change of bm_hat there; the smoothed covariances are below the filtered
    ones; the smoothed rows are finite."""
    layout = Layout(True, True, False)
    hard_iron = np.array([3e-6, -2e-6, 1.5e-6])
    params = make_params(layout, mag_fusion=MAG_FUSION_AUTO, mag_bias_sigma_T=4e-6)
    init = make_init(layout, params, dyaw_rad=np.radians(2.0))
    imu, gnss, mag = _inputs(seed=8, hard_iron_T=hard_iron)     # learned after 9.5 s
    nav, _ = _drive(params, init, imu, gnss, mag)
    records = nav.records
    t_learning = records[records[:, 1] == KIND_MAG_MAGNITUDE, 0]
    assert t_learning.size >= 10                               # a learning phase ran
    nodes = nav.smoother_nodes()
    mb = slice(15, 18)
    fits = [j for j in np.flatnonzero(np.any(nodes.dx[:, mb] != 0.0, axis=1))
            if nodes.t_s[j] <= t_learning.max()]
    assert len(fits) >= 3
    for j in fits:
        assert np.all(nodes.dx[j, :15] == 0.0) and np.all(nodes.dx[j, 18:] == 0.0)
        assert nodes.t_s[j] in t_learning
        # the change of bm_hat from node j to the next (no propagation changes an estimate)
        change = nodes.estimates[j + 1][mb.start - 9:mb.stop - 9] - \
            nodes.estimates[j][mb.start - 9:mb.stop - 9]
        assert np.array_equal(change, np.zeros(3))      # node j's state is after the fit ...
        before = nodes.estimates[j - 1][mb.start - 9:mb.stop - 9]
        after = nodes.estimates[j][mb.start - 9:mb.stop - 9]
        np.testing.assert_allclose(nodes.dx[j, mb], after - before, rtol=1e-12, atol=1e-24)
    # the learning ended and the 3-axis updates went on: the phase did not fill the run
    assert np.any(records[:, 1] == KIND_MAG)
    np.testing.assert_allclose(nodes.dx.sum(axis=0)[mb],
                               nodes.estimates[-1][mb.start - 9:mb.stop - 9]
                               - nodes.estimates[0][mb.start - 9:mb.stop - 9], rtol=1e-9,
                               atol=1e-20)
    # the fit's P[kMagBias] (its cross-covariances zero: they are, while learning) is below the
    # propagated one, and the smoothed covariances below the filtered ones
    _, Ps = smoother.rts_backward(nodes.P_plus, nodes.Phi, nodes.P_minus, nodes.dx)
    assert _normalized_min_eig(nodes.P_minus - nodes.P_plus[1:], nodes.P_minus).min() >= -1e-9
    assert _normalized_min_eig(nodes.P_plus - Ps, nodes.P_plus).min() >= -1e-9
    out = run_batch(params, init, imu, gnss, mag, smooth=True)
    assert all(np.all(np.isfinite(v)) for v in out["smoothed"].values())


def test_smooth_off_by_default_and_filter_unchanged(smoothed_runs):
    """Without smooth no 'smoothed' key and no nodes; with it the filter's outputs are the same
    numbers; a navigator that does not record refuses to give nodes."""
    imu, gnss, mag, runs = smoothed_runs
    params, init, out = runs["n15"]
    plain = run_batch(params, init, imu, gnss, mag)
    assert "smoothed" not in plain
    for key, value in plain.items():
        assert np.array_equal(value, out[key], equal_nan=True), key
    s = out["smoothed"]
    n = len(imu)
    assert set(s) == {"nav", "std", "cov_blocks", "bias", "extra", "heading_hold_released"}
    assert s["heading_hold_released"] is False
    for key in set(s) - {"heading_hold_released"}:
        assert s[key].shape == out[key].shape, key
    assert s["nav"].shape == (n, 10)
    nav = Navigator(params, init, t0_s=imu[0, 0])
    with pytest.raises(RuntimeError, match="record_nodes"):
        nav.smoother_nodes()


def test_single_imu_row_and_increment_var():
    """One IMU row: one node, the smoothed row the filter's. An increment variance enters
    P- (the smoothed sigmas follow the filter's larger ones)."""
    params, init = _case("n15")
    imu, gnss, mag = _inputs()
    out = run_batch(params, init, imu[:1], gnss, mag, smooth=True)
    for key in ("std", "cov_blocks", "bias", "extra"):
        assert np.array_equal(out["smoothed"][key], out[key])
    n = 301
    var = np.zeros((n, 2))
    var[1:] = [1e-7, 1e-5]
    a = run_batch(params, init, imu[:n], gnss, mag, smooth=True)
    b = run_batch(params, init, imu[:n], gnss, mag, imu_increment_var=var, smooth=True)
    assert np.all(b["smoothed"]["std"][n // 2, 3:9] > a["smoothed"]["std"][n // 2, 3:9])
    assert np.all(b["smoothed"]["std"] <= b["std"] * (1 + 1e-12))


def test_feedback_with_zero_is_the_state():
    """The smoothed state is node state with the §7 feedback of x = dxs: x = 0 leaves
    position, velocity and estimates exactly, the attitude to the renormalization."""
    params, init = _case("n21_mag_blocks")
    nav = Navigator(params, init, t0_s=T0)
    est = np.arange(12.0)
    s, e = feedback(nav.state, est, np.zeros(21))
    assert (s.lat_rad, s.lon_rad, s.height_m) == (LAT, LON, H)
    assert np.array_equal(e, est) and np.array_equal(s.v_n, np.zeros(3))
    np.testing.assert_allclose(s.q_nb, nav.q_nb, rtol=0, atol=2e-16)
    x = np.zeros(21)
    x[15:18] = [1e-7, 2e-7, 3e-7]
    x[6:9] = [0.0, 0.0, 0.01]
    s, e = feedback(nav.state, est, x)
    np.testing.assert_allclose(e[6:9], est[6:9] + x[15:18], rtol=0, atol=1e-21)
    assert np.array_equal(e[9:], est[9:])
    # phi about down: C_nb_hat = exp(-[phi x]) C_nb, the correction turns the yaw by +phi
    yaw_before = np.arctan2(nav.C_nb[1, 0], nav.C_nb[0, 0])
    yaw_after = np.arctan2(s.C_nb[1, 0], s.C_nb[0, 0])
    assert yaw_after == pytest.approx(yaw_before + 0.01, abs=1e-12)
