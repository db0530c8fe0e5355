"""Magnetometer checks, auto mode and status (docs/algorithm.md §5a), on constructed cases."""
import dataclasses

import numpy as np
import pytest

from insfusion.params import (MAG_FUSION_AUTO, MAG_FUSION_HEADING, MAG_FUSION_VECTOR,
                              STATUS_GATED_DIP, STATUS_GATED_MAGNITUDE, FilterParams)
from insfusion.reference import magnetometer as mag
from insfusion.reference import measurements as meas
from insfusion.reference.layout import ALL_LAYOUTS, LAYOUT_15, Layout
from insfusion.reference.rotation import dcm_from_euler

M_N = np.array([19.0e-6, 1.5e-6, 46.0e-6])          # |m| = 49.8 uT
C_NB = dcm_from_euler(0.3, 0.2, 0.1)
FULL = ALL_LAYOUTS[-1]


def layout_id(layout):
    return "+".join(layout.extra_blocks) or "15"


# ---- 1. magnitude --------------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1.0, 1.099, 0.901, 1.101, 0.899])
@pytest.mark.parametrize("layout", [lay for lay in ALL_LAYOUTS
                                    if not (lay.mag_bias_states or lay.field_error_states)],
                         ids=layout_id)
def test_without_magnetometer_blocks_the_check_is_the_report_gate(scale, layout):
    """sd = 0 without the magnetometer blocks: exactly | |m_b| - |m_n| | <= gate |m_n| (§5a.1),
    whatever P holds for the other blocks."""
    m_b = scale * C_NB.T @ M_N
    P = np.eye(layout.n)
    check = mag.magnitude_check(m_b, M_N, P, layout, 0.10)
    assert check.sd_T == 0.0
    assert check.passes is meas.magnitude_gate_passes(m_b, M_N, 0.10) is (abs(scale - 1) < 0.1)
    assert check.d_T == pytest.approx((scale - 1) * np.linalg.norm(M_N), rel=1e-12)


def block_covariance(layout, rng):
    """A random covariance, strongly correlated, with magnetometer blocks of about 1 uT."""
    A = rng.normal(size=(layout.n, layout.n))
    P = A @ A.T / layout.n
    scale = np.ones(layout.n)
    for name in ("mag_bias", "field_error"):
        if layout.has(name):
            scale[layout[name]] = 1e-6
    return P * np.outer(scale, scale)


@pytest.mark.parametrize("layout", [lay for lay in ALL_LAYOUTS
                                    if lay.mag_bias_states or lay.field_error_states],
                         ids=layout_id)
def test_magnitude_sigma_from_P(layout):
    """sd^2 = a P a^T with a[kMagBias] = m_used / |m_used|, a[kFieldError] = m_n_hat / |m_n_hat|
    (§5a.1), written out here block by block, cross terms included."""
    rng = np.random.default_rng(4)
    P = block_covariance(layout, rng)
    m_used = 1.03 * C_NB.T @ M_N + np.array([0.5e-6, -0.2e-6, 0.1e-6])
    sd2 = 0.0
    parts = {}
    if layout.has("mag_bias"):
        parts["mag_bias"] = m_used / np.linalg.norm(m_used)
    if layout.has("field_error"):
        parts["field_error"] = M_N / np.linalg.norm(M_N)
    for i, a_i in parts.items():
        for j, a_j in parts.items():
            sd2 += a_i @ P[layout[i], layout[j]] @ a_j
    check = mag.magnitude_check(m_used, M_N, P, layout, 0.10)
    assert check.sd_T == pytest.approx(np.sqrt(sd2), rel=1e-12)
    assert 0.1e-6 < check.sd_T < 10e-6


def test_magnitude_sigma_is_the_spread_of_d():
    """Monte Carlo on the §0.1 models: draw the residuals (x_mb, x_fe) from their block of P,
    form the true field m_n_hat + x_fe and the compensated sample C_bn (m_n_hat + x_fe) + x_mb;
    the spread of d = |m_used| - |m_n_hat| is sd to first order. The second-order terms are
    ~ sigma^2 / |m| = (1 uT)^2 / 50 uT, 2 % of sd; 20000 draws: 1 % statistical. 5 %."""
    rng = np.random.default_rng(12)
    layout = Layout(mag_bias_states=True, field_error_states=True)
    P = block_covariance(layout, rng)
    extra = slice(15, 21)
    draws = rng.multivariate_normal(np.zeros(6), P[extra, extra], size=20000)
    m_used_draws = (C_NB.T @ (M_N + draws[:, 3:]).T).T + draws[:, :3]
    d = np.linalg.norm(m_used_draws, axis=1) - np.linalg.norm(M_N)
    check = mag.magnitude_check(C_NB.T @ M_N, M_N, P, layout, 0.10)
    assert np.std(d) == pytest.approx(check.sd_T, rel=0.05)


@pytest.mark.parametrize("size_uT, passes", [(57.9, True), (58.1, False), (42.1, True),
                                             (41.9, False)])
def test_magnitude_gate_widens_by_three_sigma(size_uT, passes):
    """|m_n_hat| = 50 uT, gate 10 % (5 uT), mag-bias 1-sigma 1 uT along every axis: the sample
    passes for |d| <= 5 + 3 = 8 uT (§5a.1)."""
    m_n = np.array([30e-6, 0.0, 40e-6])
    layout = Layout(mag_bias_states=True)
    P = np.zeros((layout.n, layout.n))
    P[layout["mag_bias"], layout["mag_bias"]] = (1e-6)**2 * np.eye(3)
    m_used = size_uT * 1e-6 * C_NB.T @ m_n / np.linalg.norm(m_n)
    check = mag.magnitude_check(m_used, m_n, P, layout, 0.10)
    assert check.sd_T == pytest.approx(1e-6, rel=1e-12)
    assert check.passes is passes
    # the same sample without the bias block fails the 5 uT gate whatever P says
    assert not mag.magnitude_check(m_used, m_n, np.eye(15), LAYOUT_15, 0.10).passes


# ---- 2. dip --------------------------------------------------------------------------------
def field_with_dip(dip_rad, azimuth_rad=0.4, norm_T=50e-6):
    return norm_T * np.array([np.cos(dip_rad) * np.cos(azimuth_rad),
                              np.cos(dip_rad) * np.sin(azimuth_rad), np.sin(dip_rad)])


def test_dip_angle():
    assert mag.dip_rad(np.array([1.0, 0.0, 1.0])) == pytest.approx(np.pi / 4, rel=1e-15)
    assert mag.dip_rad(np.array([0.0, -2.0, -2.0])) == pytest.approx(-np.pi / 4, rel=1e-15)
    assert mag.dip_rad(field_with_dip(1.1)) == pytest.approx(1.1, rel=1e-14)


@pytest.mark.parametrize("offset, passes", [(0.9, True), (-0.9, True), (1.1, False),
                                            (-1.1, False)])
def test_dip_check(offset, passes):
    """|dip(u) - dip(m_n_hat)| <= gate (§5a.2), whatever the azimuth and size of u."""
    gate = np.radians(5.0)
    m_n = field_with_dip(np.radians(60.0))
    u = field_with_dip(np.radians(60.0) + offset * gate, azimuth_rad=2.0, norm_T=40e-6)
    assert mag.dip_check(u, m_n, gate) is passes
    assert mag.dip_check(u, m_n, 0.0) is True          # gate 0: no check


# ---- 4. auto mode --------------------------------------------------------------------------
def auto_params(**changes):
    return dataclasses.replace(FilterParams(mag_fusion=MAG_FUSION_AUTO, mag_auto_window_s=10.0),
                               **changes)


def test_initial_mode():
    for fusion, mode in ((MAG_FUSION_VECTOR, mag.MODE_VECTOR), (MAG_FUSION_HEADING,
                                                                mag.MODE_HEADING),
                         (MAG_FUSION_AUTO, mag.MODE_VECTOR)):
        state = mag.initial_mode(FilterParams(mag_fusion=fusion), 123.0)
        assert (state.mode, state.a_nis, state.t_prev_s) == (mode, 1.0, 123.0)
    with pytest.raises(ValueError, match="mag_fusion"):
        mag.initial_mode(FilterParams(mag_fusion=3), 0.0)


def run_samples(params, times, nis_values, t0=0.0):
    state = mag.initial_mode(params, t0)
    states = []
    for t, nis in zip(times, nis_values):
        state = mag.next_mode(state, params, t, nis)
        states.append(state)
    return states


def test_running_mean_is_exponential_in_time():
    """Constant c at a constant spacing dt: a_nis_k = c + (1 - c) (1 - dt / W)^k (§5a.4)."""
    params = auto_params()
    dt, c = 0.1, 2.0                                    # c < 3: stays vector
    times = dt * np.arange(1, 301)
    states = run_samples(params, times, np.full(300, 3 * c))
    k = np.arange(1, 301)
    expected = c + (1 - c) * (1 - dt / 10.0) ** k
    np.testing.assert_allclose([s.a_nis for s in states], expected, rtol=1e-12)
    assert all(s.mode == mag.MODE_VECTOR for s in states)
    assert states[-1].t_prev_s == times[-1]


def test_switch_to_heading_after_about_the_window_with_a_clipped_nis():
    """A persistently large vector nis is clipped to mag_nis_gate / 3 (§5a.4): with the 99 %
    chi-square gate of 3 dof, c = 11.34 / 3 = 3.78, and a_nis reaches 3 after
    W ln((c - 1) / (c - 3)) = 1.27 W; at 10 Hz the switch is at that sample (to within one)."""
    params = auto_params(mag_nis_gate=11.34)
    dt, W = 0.1, 10.0
    times = dt * np.arange(1, 401)
    states = run_samples(params, times, np.full(400, 1e4))
    c = 11.34 / 3
    assert max(s.a_nis for s in states) <= c
    first = next(i for i, s in enumerate(states) if s.mode == mag.MODE_HEADING)
    k_expected = np.log((c - 3) / (c - 1)) / np.log(1 - dt / W)     # discrete: 126.5 samples
    assert abs((first + 1) - k_expected) <= 1
    assert times[first] == pytest.approx(W * np.log((c - 1) / (c - 3)), abs=0.2)
    assert all(s.mode == mag.MODE_HEADING for s in states[first:])


def test_hysteresis():
    """vector -> heading only above 3, heading -> vector only below 1.5 (§5a.4): a gap longer
    than the window gives alpha = 1, so a_nis = c of that sample."""
    params = auto_params()
    assert params.mag_auto_window_s < 20.0
    times = 20.0 * np.arange(1, 8)                       # every gap > W: a_nis = c
    c = [2.9, 3.1, 2.0, 1.6, 1.4, 2.9, 3.0]
    states = run_samples(params, times, 3 * np.array(c))
    np.testing.assert_allclose([s.a_nis for s in states], c, rtol=1e-15)
    assert [s.mode for s in states] == [mag.MODE_VECTOR, mag.MODE_HEADING, mag.MODE_HEADING,
                                        mag.MODE_HEADING, mag.MODE_VECTOR, mag.MODE_VECTOR,
                                        mag.MODE_VECTOR]


def test_alpha_is_the_elapsed_time_over_the_window():
    """alpha = min(1, (t - t_prev) / W) with t_prev the previous passing sample, at first the
    time of the initial state (§5a.4)."""
    params = auto_params()
    state = mag.initial_mode(params, t0_s=100.0)
    state = mag.next_mode(state, params, 102.5, 3 * 5.0)       # alpha = 0.25
    assert state.a_nis == pytest.approx(1.0 + 0.25 * (5.0 - 1.0), rel=1e-15)
    state = mag.next_mode(state, params, 103.5, 0.0)           # alpha = 0.1
    assert state.a_nis == pytest.approx(2.0 * 0.9, rel=1e-15)
    assert state.t_prev_s == 103.5


def test_fixed_modes_never_switch():
    for fusion in (MAG_FUSION_VECTOR, MAG_FUSION_HEADING):
        params = FilterParams(mag_fusion=fusion)
        states = run_samples(params, np.arange(1.0, 100.0), np.full(99, 1e3))
        assert all(s == mag.initial_mode(params, 0.0) for s in states)


# ---- 5. status -----------------------------------------------------------------------------
def test_check_status():
    assert mag.check_status(False, True) == STATUS_GATED_MAGNITUDE
    assert mag.check_status(False, False) == STATUS_GATED_MAGNITUDE      # magnitude first
    assert mag.check_status(True, False) == STATUS_GATED_DIP
    assert mag.check_status(True, True) is None
