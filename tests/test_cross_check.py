"""Cross-check of the compiled C++ core (insfusion._core) against the NumPy reference
(insfusion.reference); both implement docs/algorithm.md.

1. Function by function (§1-§6) over random but physically sensible states: latitudes at and
   near 0 and at +-80 deg, speeds 0-40 m/s, arbitrary attitudes, lever arms and body rates.
   Tolerance 1e-12 relative.
2. Whole runs (§7-§9): run_batch of both engines on a synthetic manoeuvring vehicle (100 Hz IMU
   with biases and noise, 1 Hz GNSS off the IMU samples with a lever arm, some fixes without
   velocity, a stale fix before the first IMU sample, a magnetometer at every IMU epoch with one
   sample outside the magnitude gate). Plain, second-order Phi, NIS gates on, magnetometer
   off, and an increment variance (§8 imu_increment_var, nonzero on the split steps).
   Tolerance 1e-9 relative, with a scale for each physical quantity.
3. The streaming C++ Navigator against the C++ batch driver: bit-for-bit identical; and, with
   an increment variance, against the streaming reference Navigator.
4. Bad inputs to _core.run_batch: ValueError naming the array, never a crash.

How differences are measured: |a - b| <= rtol * scale, where the scale is the largest |b| of
the quantity being compared (one 3x3 block of a Jacobian, one column of the std output, one
kind of innovation record, ...), so a small block is not hidden behind a large one. A zero
scale demands exact equality. NaN must sit at the same places in both.

Set INSFUSION_XCHECK_REPORT=/some/file.json to write the largest measured relative difference
per compared quantity.
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from insfusion.params import (KIND_GNSS_POSITION, KIND_GNSS_VELOCITY, KIND_MAG, KIND_MAG_HEADING,
                              KIND_MAG_MAGNITUDE, MAG_FUSION_AUTO, MAG_FUSION_HEADING, STATUS_GATED,
                              STATUS_GATED_DIP, STATUS_GATED_MAGNITUDE, STATUS_RESET, STATUS_STALE,
                              STATUS_USED, FilterParams, InitialState)
from insfusion.reference import earth as ref_earth
from insfusion.reference import error_model as ref_em
from insfusion.reference import kalman as ref_kalman
from insfusion.reference import magnetometer as ref_mag
from insfusion.reference import measurements as ref_meas
from insfusion.reference.layout import ALL_LAYOUTS, LAYOUT_15, layout_of
from insfusion.reference import rotation as ref_rot
from insfusion.reference import Navigator as RefNavigator
from insfusion.reference import run_batch as ref_run_batch
from insfusion.reference.mechanization import NavState, strapdown_step

from insfusion import _core as core  # noqa: E402  (the compiled core is part of the package: no skip)

FUNC_RTOL = 1e-12   # function by function
RUN_RTOL = 1e-9     # whole runs

# ---- measuring and asserting ------------------------------------------------------------------

MEASURED: dict[str, float] = {}


def _note(name: str, rel: float) -> None:
    MEASURED[name] = max(MEASURED.get(name, 0.0), float(rel))


@pytest.fixture(scope="module", autouse=True)
def _write_report():
    yield
    path = os.environ.get("INSFUSION_XCHECK_REPORT")
    if path:
        Path(path).write_text(json.dumps(dict(sorted(MEASURED.items())), indent=1))


def check(name: str, a, b, rtol: float, scale: float | None = None, key: str | None = None) -> float:
    """Assert |a - b| <= rtol * scale (scale: max |b| unless given), NaN at the same places.
    Returns the measured max |a - b| / scale and notes it under `key` (default: name)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{name}: shape {a.shape} (C++) != {b.shape} (reference)"
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    assert np.array_equal(nan_a, nan_b), (
        f"{name}: NaN at different places, C++ {np.argwhere(nan_a)[:5].tolist()} "
        f"reference {np.argwhere(nan_b)[:5].tolist()}")
    diff = np.abs(np.where(nan_b, 0.0, a - b))
    if scale is None:
        scale = float(np.max(np.abs(np.where(nan_b, 0.0, b)), initial=0.0))
    worst = float(diff.max(initial=0.0))
    if scale > 0.0:
        rel = worst / scale
    else:
        rel = 0.0 if worst == 0.0 else np.inf
    _note(key or name, rel)
    if not rel <= rtol:
        at = np.unravel_index(np.argmax(diff), diff.shape) if diff.size else ()
        raise AssertionError(
            f"{name}: max |C++ - reference| = {worst:.3e} at {tuple(int(i) for i in at)} "
            f"(C++ {a[at]!r}, reference {b[at]!r}), scale {scale:.3e}: relative {rel:.3e} > {rtol:g}")
    return rel


def check_blocks(name: str, a, b, rtol: float, key: str | None = None) -> None:
    """check() each 3x3 block of a matrix whose sides are multiples of 3 (F, G, H), each block
    with its own scale: the blocks carry different units."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{name}: shape {a.shape} (C++) != {b.shape} (reference)"
    for i in range(0, b.shape[0], 3):
        for j in range(0, b.shape[1], 3):
            check(f"{name}[{i}:{i + 3}, {j}:{j + 3}]", a[i:i + 3, j:j + 3], b[i:i + 3, j:j + 3],
                  rtol, key=key or name)


def check_covariance(name: str, a, b, rtol: float, key: str | None = None) -> None:
    """Covariance-like matrices: (a_ij - b_ij) / sqrt(b_ii b_jj), unit-free (the states range
    from metres to rad/s)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    d = np.sqrt(np.diag(b))
    norm = np.outer(d, d)
    assert np.all(norm > 0.0), f"{name}: reference diagonal not positive"
    check(name, a / norm, b / norm, rtol, scale=1.0, key=key)


def check_state_vector(name: str, a, b, rtol: float, key: str | None = None) -> None:
    """A 15-vector, each of the five 3-state groups with its own scale."""
    for g, label in enumerate(("pos", "vel", "att", "bg", "ba")):
        check(f"{name}.{label}", a[3 * g:3 * g + 3], b[3 * g:3 * g + 3], rtol, key=key or name)


# ---- 1. function by function ------------------------------------------------------------------

LAT_DEG = (0.0, 3e-7, -0.4, 27.3, 51.5, -33.9, 80.0, -80.0, 64.2, -12.0)
SPEED_M_S = (0.0, 40.0, 12.3, 0.0, 25.0, 3.1, 38.0, 7.7, 40.0, 19.0)
MAG_FIELD_N_T = np.array([21e-6, 0.6e-6, 43e-6])


@dataclasses.dataclass
class Case:
    lat: float
    lon: float
    h: float
    v_n: np.ndarray
    q_nb: np.ndarray
    lever_b: np.ndarray
    omega_ib_b: np.ndarray
    f_b: np.ndarray
    dt: float
    dtheta_prev: np.ndarray
    dvel_prev: np.ndarray
    m_n: np.ndarray
    m_b: np.ndarray
    fix_lat: float
    fix_lon: float
    fix_h: float
    fix_v_n: np.ndarray
    std_pos: np.ndarray
    std_vel: np.ndarray

    @property
    def C_nb(self) -> np.ndarray:
        return ref_rot.dcm_from_quat(self.q_nb)

    @property
    def nav(self) -> NavState:
        return NavState(self.lat, self.lon, self.h, self.v_n.copy(), self.q_nb.copy())

    def core_state(self):
        return self.lat, self.lon, self.h, self.v_n, self.q_nb


def make_case(i: int) -> Case:
    rng = np.random.default_rng(1000 + i)
    lat = np.radians(LAT_DEG[i])
    lon = rng.uniform(-np.pi, np.pi)
    h = rng.uniform(-50.0, 3000.0)
    heading = rng.uniform(-np.pi, np.pi)
    direction = np.array([np.cos(heading), np.sin(heading), rng.uniform(-0.15, 0.15)])
    v_n = SPEED_M_S[i] * direction / np.linalg.norm(direction)
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)                           # arbitrary attitude, either sign of w
    C_nb = ref_rot.dcm_from_quat(q)
    lever_b = np.zeros(3) if i == 3 else rng.uniform(-2.0, 2.0, 3)
    omega_in_n = ref_earth.omega_in_n(lat, h, v_n)
    omega_ib_b = rng.uniform(-1.0, 1.0, 3) + C_nb.T @ omega_in_n
    f_b = C_nb.T @ -ref_earth.gravity_n(lat, h) + rng.uniform(-4.0, 4.0, 3)
    dt = 0.01 if i % 2 == 0 else 0.0037              # a full IMU step or a split part of one
    if i % 3 == 0:                                   # first step: no previous increments
        dtheta_prev, dvel_prev = np.zeros(3), np.zeros(3)
    else:
        dtheta_prev = (omega_ib_b + rng.uniform(-0.05, 0.05, 3)) * 0.01
        dvel_prev = (f_b + rng.uniform(-0.3, 0.3, 3)) * 0.01
    m_n = MAG_FIELD_N_T * rng.uniform(0.8, 1.2, 3)
    m_b = C_nb.T @ m_n + 0.3e-6 * rng.standard_normal(3)
    M, N = ref_earth.radii(lat)
    d_ned = rng.normal(0.0, 4.0, 3)
    return Case(lat=lat, lon=lon, h=h, v_n=v_n, q_nb=q, lever_b=lever_b, omega_ib_b=omega_ib_b,
                f_b=f_b, dt=dt, dtheta_prev=dtheta_prev, dvel_prev=dvel_prev, m_n=m_n, m_b=m_b,
                fix_lat=lat + d_ned[0] / (M + h), fix_lon=lon + d_ned[1] / ((N + h) * np.cos(lat)),
                fix_h=h - d_ned[2], fix_v_n=v_n + rng.normal(0.0, 0.2, 3),
                std_pos=np.array([1.5, 1.7, 3.2]), std_vel=np.array([0.1, 0.12, 0.2]))


CASES = [make_case(i) for i in range(len(LAT_DEG))]
CASE_IDS = [f"lat{LAT_DEG[i]:+g}_v{SPEED_M_S[i]:g}" for i in range(len(LAT_DEG))]
case_param = pytest.mark.parametrize("case", CASES, ids=CASE_IDS)

FUNC_PARAMS = FilterParams(gyro_white_rad_s=2e-3, accel_white_m_s2=2e-2,
                           gyro_markov_sigma_rad_s=5e-4, gyro_markov_time_s=500.0,
                           accel_markov_sigma_m_s2=0.1, accel_markov_time_s=300.0)


@case_param
def test_earth(case):
    for h in (case.h, 0.0, -40.0, 8848.0):
        M, N = ref_earth.radii(case.lat)
        check("earth.meridian_radius_m", core.meridian_radius_m(case.lat), M, FUNC_RTOL)
        check("earth.prime_vertical_radius_m", core.prime_vertical_radius_m(case.lat), N, FUNC_RTOL)
        check("earth.normal_gravity_m_s2", core.normal_gravity_m_s2(case.lat, h),
              ref_earth.gravity(case.lat, h), FUNC_RTOL)
        check("earth.omega_en_n", core.omega_en_n(case.lat, h, case.v_n),
              ref_earth.omega_en_n(case.lat, h, case.v_n), FUNC_RTOL)
    check("earth.omega_ie_n", core.omega_ie_n(case.lat), ref_earth.omega_ie_n(case.lat), FUNC_RTOL)


@case_param
def test_skew(case):
    for v in (case.v_n, case.lever_b, case.omega_ib_b, case.m_n):
        check("rotation.skew", core.skew(v), ref_rot.skew(v), 0.0)  # no arithmetic: exact


@case_param
def test_euler(case):
    C = case.C_nb
    rpy_ref = ref_rot.euler_from_dcm(C)
    check("rotation.euler_from_dcm", core.euler_from_dcm(C), rpy_ref, FUNC_RTOL)
    check("rotation.dcm_from_euler", core.dcm_from_euler(rpy_ref), ref_rot.dcm_from_euler(*rpy_ref),
          FUNC_RTOL)


def _dcm_with_minus_zero_c21():
    # heading due south: C_nb = diag(-1, -1, 1) with C21 = -0.0 (what dcm_from_quat gives for
    # q = [-0., -0., 0., 1.]); atan2(-0., -1.) = -pi
    C = np.diag([-1.0, -1.0, 1.0])
    C[1, 0] = -0.0
    C[0, 1] = 0.0
    return C


@pytest.mark.parametrize("C", [
    ref_rot.dcm_from_euler(0.3, np.radians(89.9999), -2.0),        # near gimbal lock
    ref_rot.dcm_from_euler(-0.3, np.radians(-89.9999), 2.0),
    np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),  # pitch +90 exactly
    np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0 + 1e-15, 0.0, 0.0]]),  # C31 > 1: clamped
    np.diag([-1.0, -1.0, 1.0]),                                      # yaw = +pi, C21 = +0.0
    _dcm_with_minus_zero_c21(),                                      # yaw = -pi -> +pi (§0)
], ids=["pitch+89.9999", "pitch-89.9999", "pitch+90", "C31>1", "yaw+pi", "yaw-pi"])
def test_euler_edge_cases(C):
    """§0, §2: pitch from the clamped C31; yaw in (-pi, pi], so a yaw of exactly -pi is +pi."""
    rpy_ref = ref_rot.euler_from_dcm(C)
    assert -np.pi < rpy_ref[2] <= np.pi
    check("rotation.euler_from_dcm(edge)", core.euler_from_dcm(C), rpy_ref, FUNC_RTOL)


ROTVEC_ANGLES = (0.0, 1e-12, 5e-9, 9.9e-9, 1.01e-8, 1e-5, 0.01, 0.7, 2.0, 3.1, np.pi - 1e-6, 4.0,
                 2 * np.pi - 0.1, 7.5)


@pytest.mark.parametrize("angle", ROTVEC_ANGLES)
def test_quat_from_rotvec(angle):
    rng = np.random.default_rng(int(angle * 1e3) + 7)
    for _ in range(5):
        axis = rng.standard_normal(3)
        r = angle * axis / np.linalg.norm(axis)
        check("rotation.quat_from_rotvec", core.quat_from_rotvec(r), ref_rot.quat_from_rotvec(r),
              FUNC_RTOL, scale=1.0)


@pytest.mark.parametrize("angle", [a for a in ROTVEC_ANGLES if 0.0 < a < np.pi])
def test_rotvec_from_dcm(angle):
    rng = np.random.default_rng(int(angle * 1e3) + 11)
    for _ in range(5):
        axis = rng.standard_normal(3)
        r = angle * axis / np.linalg.norm(axis)
        C = ref_rot.dcm_from_quat(ref_rot.quat_from_rotvec(r))
        # relative to the rotation angle, so that tiny rotations are compared to their own size
        check("rotation.rotvec_from_dcm", core.rotvec_from_dcm(C), ref_rot.rotvec_from_dcm(C),
              FUNC_RTOL, scale=angle)


def _rotation_by_pi(axis):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return ref_rot.dcm_from_quat(np.r_[0.0, axis])


@pytest.mark.parametrize("C", [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
                               np.diag([-1.0, -1.0, 1.0]), _rotation_by_pi([0.2, -0.5, 0.8]),
                               _rotation_by_pi([-0.7, 0.1, 0.3])],
                         ids=["identity", "pi-x", "pi-y", "pi-z", "pi-axis1", "pi-axis2"])
def test_rotvec_from_dcm_identity_and_half_turns(C):
    """At exactly pi both r and -r are valid: the engines must still pick the same one."""
    check("rotation.rotvec_from_dcm(edge)", core.rotvec_from_dcm(C), ref_rot.rotvec_from_dcm(C),
          FUNC_RTOL, scale=np.pi)


@case_param
def test_mechanize(case):
    dtheta = case.omega_ib_b * case.dt
    dvel = case.f_b * case.dt
    ref = strapdown_step(case.nav, dtheta, dvel, case.dtheta_prev, case.dvel_prev, case.dt)
    lat, lon, h, v_n, q = core.mechanize(*case.core_state(), dtheta, dvel, case.dtheta_prev,
                                         case.dvel_prev, case.dt)
    # Each output against the largest magnitude that enters it: the new value and the old one
    # (lat = 3e-7 deg would otherwise be compared to its own tiny size).
    check("mechanize.lat", lat, ref.lat_rad, FUNC_RTOL, scale=max(abs(ref.lat_rad), abs(case.lat)))
    check("mechanize.lon", lon, ref.lon_rad, FUNC_RTOL, scale=max(abs(ref.lon_rad), abs(case.lon)))
    check("mechanize.height", h, ref.height_m, FUNC_RTOL, scale=max(abs(ref.height_m), abs(case.h)))
    v_scale = max(np.abs(ref.v_n).max(), np.abs(case.v_n).max(), np.abs(dvel).max(),
                  ref_earth.gravity(case.lat, case.h) * case.dt)
    check("mechanize.vel_n", v_n, ref.v_n, FUNC_RTOL, scale=v_scale)
    check("mechanize.q_nb", q, ref.q_nb, FUNC_RTOL, scale=1.0)
    # the step did something: not a vacuous comparison
    assert not np.allclose(ref.q_nb, case.q_nb, rtol=0, atol=1e-6)


def _with_layout(params: FilterParams, layout) -> FilterParams:
    """params with the layout's flags, and a nonzero Gauss-Markov model for every optional block."""
    return dataclasses.replace(params, mag_bias_states=layout.mag_bias_states,
                               field_error_states=layout.field_error_states,
                               scale_factor_states=layout.scale_factor_states, gyro_scale_sigma=3e-4,
                               accel_scale_sigma=5e-4, scale_time_s=2700.0, mag_bias_time_s=4e4,
                               field_error_time_s=900.0)


LAYOUT_IDS = ["n%d%s%s%s" % (l.n, "_mb" * l.mag_bias_states, "_fe" * l.field_error_states,
                             "_sf" * l.scale_factor_states) for l in ALL_LAYOUTS]
layout_param = pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=LAYOUT_IDS)


@case_param
@layout_param
def test_error_model_jacobians(case, layout):
    params = _with_layout(FUNC_PARAMS, layout)
    F, G = core.error_model_jacobians(*case.core_state(), case.f_b, case.omega_ib_b, params)
    F_ref = ref_em.system_matrix_for(params, layout, case.lat, case.h, case.v_n, case.C_nb, case.f_b,
                                     case.omega_ib_b)
    check_blocks("error_model.F", F, F_ref, FUNC_RTOL)
    check_blocks("error_model.G", G, ref_em.noise_input_matrix(case.C_nb, layout), FUNC_RTOL)


def test_layouts_agree():
    """Both engines lay every flag combination out the same way (docs/algorithm.md §0.1)."""
    for layout in ALL_LAYOUTS:
        c = core.layout(_with_layout(FilterParams(), layout))
        assert c == {"size": layout.n, **{name: layout.offset(name) for name in layout.blocks}}


@pytest.mark.parametrize("params", [
    FUNC_PARAMS,
    FilterParams(imu_rate_hz=400.0, gyro_white_rad_s=1.7e-4, accel_white_m_s2=3.1e-3,
                 gyro_markov_sigma_rad_s=2e-6, gyro_markov_time_s=3600.0,
                 accel_markov_sigma_m_s2=5e-4, accel_markov_time_s=1800.0),
    FilterParams(),
], ids=["consumer", "tactical", "defaults"])
@layout_param
def test_noise_densities(params, layout):
    params = _with_layout(params, layout)
    check("error_model.noise_densities", core.noise_densities(params),
          np.diag(ref_em.noise_density(params, layout)), FUNC_RTOL)


@case_param
@pytest.mark.parametrize("second_order", [False, True], ids=["phi1", "phi2"])
def test_transition_matrix(case, second_order):
    F = ref_em.system_matrix(case.lat, case.h, case.v_n, case.C_nb, case.f_b, 500.0, 300.0)
    check_blocks(f"error_model.transition_matrix(second_order={second_order})",
                 core.transition_matrix(F, case.dt, second_order),
                 ref_em.transition_matrix(F, case.dt, second_order), FUNC_RTOL)


@case_param
@pytest.mark.parametrize("layout", [LAYOUT_15, ALL_LAYOUTS[-1]], ids=["n15", "n27"])
def test_discrete_process_noise(case, layout):
    params = _with_layout(FUNC_PARAMS, layout)
    F = ref_em.system_matrix_for(params, layout, case.lat, case.h, case.v_n, case.C_nb, case.f_b, case.omega_ib_b)
    Phi = ref_em.transition_matrix(F, case.dt, True)
    G = ref_em.noise_input_matrix(case.C_nb, layout)
    Qc = ref_em.noise_density(params, layout)
    check_covariance("error_model.discrete_process_noise",
                     core.discrete_process_noise(Phi, G, np.diag(Qc), case.dt),
                     ref_em.discrete_noise(Phi, G, Qc, case.dt), FUNC_RTOL)


@case_param
@layout_param
def test_gnss_position_block(case, layout):
    z, H, r = core.gnss_position_block(*case.core_state(), case.lever_b, case.fix_lat, case.fix_lon,
                                       case.fix_h, case.std_pos, _with_layout(FUNC_PARAMS, layout))
    z_ref, H_ref, R_ref = ref_meas.gnss_position(case.nav, case.lever_b, case.fix_lat, case.fix_lon,
                                                 case.fix_h, case.std_pos, layout)
    # z is a difference of positions plus the lever arm: scaled by the larger of the two
    check("measurements.gnss_position.z", z, z_ref, FUNC_RTOL,
          scale=max(np.abs(z_ref).max(), np.linalg.norm(case.lever_b)))
    check_blocks("measurements.gnss_position.H", H, H_ref, FUNC_RTOL)
    check("measurements.gnss_position.r", r, np.diag(R_ref), FUNC_RTOL)


@case_param
@layout_param
def test_gnss_velocity_block(case, layout):
    z, H, r = core.gnss_velocity_block(*case.core_state(), case.lever_b, case.omega_ib_b,
                                       case.fix_v_n, case.std_vel, _with_layout(FUNC_PARAMS, layout))
    z_ref, H_ref, R_ref = ref_meas.gnss_velocity(case.nav, case.lever_b, case.omega_ib_b,
                                                 case.fix_v_n, case.std_vel, layout)
    lever_rate = np.linalg.norm(case.omega_ib_b) * np.linalg.norm(case.lever_b)
    check("measurements.gnss_velocity.z", z, z_ref, FUNC_RTOL,
          scale=max(np.abs(z_ref).max(), np.abs(case.v_n).max(), lever_rate))
    check_blocks("measurements.gnss_velocity.H", H, H_ref, FUNC_RTOL)
    check("measurements.gnss_velocity.r", r, np.diag(R_ref), FUNC_RTOL)


# §5b: the Jacobian's attitude 7 deg from the state's (about an arbitrary axis), or the state's own
JACOBIAN_TURN = ref_rot.quat_from_rotvec(np.radians(7.0) * np.array([0.36, -0.48, 0.8]))
jacobian_param = pytest.mark.parametrize("anchored", [False, True], ids=["at_state", "anchored"])


def _jacobian_attitude(case, anchored):
    """(the q_jacobian_nb argument of the core, the C_nb_jacobian of the reference)"""
    if not anchored:
        return None, None
    q = ref_rot.quat_multiply(JACOBIAN_TURN, case.q_nb)
    return q, ref_rot.dcm_from_quat(q)


@case_param
@layout_param
@jacobian_param
def test_magnetometer_block(case, layout, anchored):
    params = dataclasses.replace(_with_layout(FUNC_PARAMS, layout), mag_white_T=0.3e-6)
    q_j, C_j = _jacobian_attitude(case, anchored)
    z, H, r = core.magnetometer_block(*case.core_state(), case.m_b, case.m_n, params, q_j)
    z_ref, H_ref, R_ref = ref_meas.magnetometer_vector(case.nav, case.m_b, case.m_n, params.mag_white_T, layout,
                                                       C_j)
    if anchored:   # the anchor moves H, never z
        z_state, H_state, _ = ref_meas.magnetometer_vector(case.nav, case.m_b, case.m_n, params.mag_white_T, layout)
        assert np.array_equal(z_state, z_ref) and np.abs(H_state[:, 6:9] - H_ref[:, 6:9]).max() > 1e-8
    # z = C_bn m_n - m_b is a difference of nearly equal fields: scaled by the field
    check("measurements.magnetometer.z", z, z_ref, FUNC_RTOL, scale=np.linalg.norm(case.m_n))
    check_blocks("measurements.magnetometer.H", H, H_ref, FUNC_RTOL)
    check("measurements.magnetometer.r", r, np.diag(R_ref), FUNC_RTOL)


@case_param
@layout_param
@jacobian_param
def test_magnetometer_heading_block(case, layout, anchored):
    params = dataclasses.replace(_with_layout(FUNC_PARAMS, layout), mag_white_T=0.3e-6)
    q_j, C_j = _jacobian_attitude(case, anchored)
    z, H, r = core.magnetometer_heading_block(*case.core_state(), case.m_b, case.m_n, params, q_j)
    z_ref, H_ref, R_ref = ref_meas.magnetometer_heading(case.nav, case.m_b, case.m_n, params.mag_white_T,
                                                        params.field_error_sigma_T, layout, C_j)
    check("measurements.magnetometer_heading.z", z, z_ref, FUNC_RTOL, scale=np.pi)
    for name, cols in (("att", slice(6, 9)), *((b, layout[b]) for b in ("mag_bias", "field_error") if layout.has(b))):
        check(f"measurements.magnetometer_heading.H.{name}", H[:, cols], H_ref[:, cols], FUNC_RTOL)
    assert np.count_nonzero(H) == np.count_nonzero(H_ref)
    check("measurements.magnetometer_heading.r", r, np.diag(R_ref), FUNC_RTOL)


@case_param
@layout_param
def test_magnetometer_magnitude_block(case, layout):
    """With the norms' second-order terms on a covariance of microtesla (§5)."""
    case_index = next(i for i, c in enumerate(CASES) if c is case)
    P = _covariance(np.random.default_rng([11, case_index]), layout.n)
    params = dataclasses.replace(_with_layout(FUNC_PARAMS, layout), mag_white_T=0.3e-6)
    z, H, r = core.magnetometer_magnitude_block(case.m_b, case.m_n, P, params)
    z_ref, H_ref, R_ref = ref_meas.magnetometer_field_strength(case.m_b, case.m_n, params.mag_white_T, layout, P)
    check("measurements.magnetometer_magnitude.z", z, z_ref, FUNC_RTOL, scale=np.linalg.norm(case.m_n))
    check("measurements.magnetometer_magnitude.H", H, H_ref, FUNC_RTOL, scale=1.0)
    check("measurements.magnetometer_magnitude.r", r, np.diag(R_ref), FUNC_RTOL)


@case_param
@layout_param
def test_magnetometer_checks(case, layout):
    """The magnitude check with its 3-sigma widening (§5a.1) near its edge, and the dip check."""
    case_index = next(i for i, c in enumerate(CASES) if c is case)
    rng = np.random.default_rng([7, case_index])
    P = _covariance(rng, layout.n)
    params = _with_layout(dataclasses.replace(FUNC_PARAMS, mag_gate_fraction=0.10), layout)
    mc = ref_mag.magnitude_check(case.m_b, case.m_n, P, layout, 0.10)
    for shrink in (1.0, 0.9 - mc.sd_T / np.linalg.norm(case.m_n) * 3.0 - 1e-9, 0.85):
        m_b = case.m_b * shrink
        expected = ref_mag.magnitude_check(m_b, case.m_n, P, layout, 0.10).passes
        assert core.magnitude_check_passes(P, m_b, case.m_n, params) == expected
    u_n = case.C_nb @ case.m_b
    for gate in (0.0, 0.01, 0.2):
        assert core.dip_check_passes(u_n, case.m_n, gate) == ref_mag.dip_check(u_n, case.m_n, gate)


def _covariance(rng, n: int = 15) -> np.ndarray:
    """A correlated, physically scaled n x n covariance (m, m/s, rad, rad/s, m/s^2, then the
    optional blocks: T for the magnetometer ones, 1 for the scale factors)."""
    sig = np.array([3.0, 3.0, 5.0, 0.2, 0.2, 0.3, 0.01, 0.01, 0.05, 2e-4, 2e-4, 2e-4,
                    0.05, 0.05, 0.05] + [2e-6] * (n - 15))
    A = rng.standard_normal((n, n))
    corr = A @ A.T + 5.0 * np.eye(n)
    d = np.sqrt(np.diag(corr))
    return (corr / np.outer(d, d)) * np.outer(sig, sig)


KALMAN_KINDS = ("gnss_position", "gnss_velocity", "magnetometer", "magnetometer_heading")


@case_param
@pytest.mark.parametrize("kind", KALMAN_KINDS)
def test_kalman_update(case, kind):
    case_index = next(i for i, c in enumerate(CASES) if c is case)
    rng = np.random.default_rng([KALMAN_KINDS.index(kind), case_index])
    P = _covariance(rng)
    if kind == "gnss_position":
        z, H, R = ref_meas.gnss_position(case.nav, case.lever_b, case.fix_lat, case.fix_lon,
                                         case.fix_h, case.std_pos)
    elif kind == "gnss_velocity":
        z, H, R = ref_meas.gnss_velocity(case.nav, case.lever_b, case.omega_ib_b, case.fix_v_n,
                                         case.std_vel)
    elif kind == "magnetometer":
        z, H, R = ref_meas.magnetometer(case.nav, case.m_b, case.m_n, 0.3e-6)
    else:   # one row, the gain held at zero on the tilt (§5, §6)
        z, H, R = ref_meas.magnetometer_heading(case.nav, case.m_b, case.m_n, 0.3e-6, np.full(3, 1e-7))
    mask = np.ones(15)
    if kind == "magnetometer_heading":
        mask[6:8] = 0.0
    x, P_new, nis = core.kalman_update(np.zeros(15), P, z, H, np.diag(R), mask)
    S_ref, nis_ref = ref_kalman.innovation_statistics(P, z, H, R)
    x_ref, P_ref = ref_kalman.sequential_update(P, z, H, R, mask == 0.0)
    check("kalman.nis", nis, nis_ref, FUNC_RTOL)
    check_state_vector("kalman.x", x, x_ref, FUNC_RTOL, key="kalman.x")
    check_covariance("kalman.P", P_new, P_ref, FUNC_RTOL)
    assert np.all(np.diag(P_ref) <= np.diag(P) * (1 + 1e-12))   # an update happened
    assert np.abs(x_ref).max() > 0


# ---- 2. whole runs ----------------------------------------------------------------------------

T0_S = 250.0
IMU_DT_S = 0.01
N_IMU = 4001                 # 40 s at 100 Hz
LEVER_B_M = np.array([0.8, -0.3, -1.2])
GYRO_BIAS_TRUE = np.array([3e-4, -2e-4, 4e-4])      # rad/s (about 60-80 deg/h)
ACCEL_BIAS_TRUE = np.array([0.08, -0.05, 0.12])     # m/s^2
GYRO_WHITE, ACCEL_WHITE = 2e-3, 2e-2                # per-sample sigma at 100 Hz
GATED_MAG_INDEX = 1500                              # this magnetometer sample is 30 % too strong
MAG_TURNED = range(2500, 2505)                      # right size, turned 25 deg (for the NIS gate)
POS_OUTLIER_FIX, VEL_OUTLIER_FIX = 15, 22           # fixes with a gross error (for the NIS gates)
FIX_ON_IMU_SAMPLE, FIX_WITHIN_TOL = 10, 11          # two fixes at (or within tol of) an IMU time
DUPLICATED_FIX = 25                                 # a second fix at the same time (no velocity)
MAG_NEAR_FIX = 5                                    # a magnetometer sample 0.5 us after this fix


def _truth_and_increments(rng):
    """A manoeuvring vehicle: speed 5-23 m/s, turning through south (yaw crosses +-pi), rolling
    and pitching by several degrees, height held. The increments are built in closed loop from
    the current state (body rates relative to NED plus the n-frame rate; specific force from a
    velocity-tracking acceleration, gravity and Coriolis), the truth is the reference
    mechanization run on them."""
    t = T0_S + IMU_DT_S * np.arange(N_IMU)
    t[1:] += rng.uniform(-2e-5, 2e-5, N_IMU - 1)           # timing jitter
    lat0, lon0, h0 = np.radians(47.3), np.radians(8.5), 420.0
    s = NavState(lat0, lon0, h0, np.array([-8.0, 2.5, 0.0]),
                 ref_rot.quat_from_dcm(ref_rot.dcm_from_euler(0.01, -0.02, np.radians(160.0))))
    nav = np.zeros((N_IMU, 7))          # t, lat, lon, h, vN, vE, vD
    quat = np.zeros((N_IMU, 4))
    inc = np.zeros((N_IMU, 6))          # true dtheta, dvel over (t_{k-1}, t_k]
    nav[0] = [t[0], s.lat_rad, s.lon_rad, s.height_m, *s.v_n]
    quat[0] = s.q_nb
    prev = np.zeros(6)
    for k in range(1, N_IMU):
        dt, tau = t[k] - t[k - 1], t[k - 1] - T0_S
        C = s.C_nb
        yaw = np.arctan2(C[1, 0], C[0, 0])
        speed = 14.0 + 9.0 * np.sin(2 * np.pi * tau / 23.0)
        v_des = np.array([speed * np.cos(yaw), speed * np.sin(yaw), 0.3 * (s.height_m - h0)])
        a_n = 0.8 * (v_des - s.v_n)
        w_ie = ref_earth.omega_ie_n(s.lat_rad)
        w_en = ref_earth.omega_en_n(s.lat_rad, s.height_m, s.v_n)
        f_n = a_n - ref_earth.gravity_n(s.lat_rad, s.height_m) + ref_rot.cross(2 * w_ie + w_en, s.v_n)
        omega_nb_b = np.array([0.12 * np.sin(2 * np.pi * tau / 4.1),
                               0.08 * np.cos(2 * np.pi * tau / 6.3),
                               0.06 + 0.22 * np.sin(2 * np.pi * tau / 17.0)
                               + 0.12 * np.sin(2 * np.pi * tau / 5.3)])
        cur = np.concatenate([(omega_nb_b + C.T @ (w_ie + w_en)) * dt, C.T @ f_n * dt])
        s = strapdown_step(s, cur[:3], cur[3:], prev[:3], prev[3:], dt)
        prev = cur
        inc[k] = cur
        nav[k] = [t[k], s.lat_rad, s.lon_rad, s.height_m, *s.v_n]
        quat[k] = s.q_nb
    return nav, quat, inc


def _gnss_row(t_fix, nav, quat, rng, with_velocity=True, std_vel_nan=False):
    """Antenna fix at t_fix from the truth interpolated between IMU samples, plus noise."""
    k = int(np.clip(np.searchsorted(nav[:, 0], t_fix), 1, len(nav) - 1))
    a = (t_fix - nav[k - 1, 0]) / (nav[k, 0] - nav[k - 1, 0])
    x = (1.0 - a) * nav[k - 1] + a * nav[k]
    lever_n = ref_rot.dcm_from_quat(quat[k]) @ LEVER_B_M
    M, N = ref_earth.radii(x[1])
    d = lever_n + np.array([1.2, 1.2, 2.5]) * rng.standard_normal(3)
    row = [t_fix, x[1] + d[0] / (M + x[3]), x[2] + d[1] / ((N + x[3]) * np.cos(x[1])), x[3] - d[2]]
    if with_velocity:
        row += list(x[4:7] + 0.08 * rng.standard_normal(3))
    else:
        row += [np.nan] * 3
    row += [1.5, 1.5, 3.0]
    row += [np.nan] * 3 if std_vel_nan else [0.1, 0.1, 0.15]
    return row


@pytest.fixture(scope="module")
def scenario():
    rng = np.random.default_rng(20240601)
    nav, quat, inc = _truth_and_increments(rng)
    t = nav[:, 0]
    n = len(t)

    imu = np.zeros((n, 7))
    imu[:, 0] = t
    dt = np.diff(t)[:, None]
    imu[1:, 1:4] = inc[1:, :3] + GYRO_BIAS_TRUE * dt + GYRO_WHITE * dt * rng.standard_normal((n - 1, 3))
    imu[1:, 4:7] = inc[1:, 3:] + ACCEL_BIAS_TRUE * dt + ACCEL_WHITE * dt * rng.standard_normal((n - 1, 3))
    imu[0, 1:] = [1.0, -2.0, 3.0, 4.0, 5.0, 6.0]   # row 0's increments are ignored (§9)

    rows = [_gnss_row(t[0] - 0.25, nav, quat, rng)]                 # stale: before the first sample
    rows.append(_gnss_row(t[0], nav, quat, rng))                     # at t_0: applied to row 0
    n_fix = int((t[-1] - t[0]) // 1.0) + 1
    for j in range(n_fix):
        t_fix = t[0] + j + 0.0037                                    # 3.7 ms after an IMU sample
        if j == FIX_ON_IMU_SAMPLE:
            t_fix = t[100 * j]                                       # exactly on a sample (ties mag)
        elif j == FIX_WITHIN_TOL:
            t_fix = t[100 * j] + 0.6e-6                              # after a sample, within tol
        if t_fix > t[-1]:
            break
        row = _gnss_row(t_fix, nav, quat, rng, with_velocity=(j % 3 != 2), std_vel_nan=(j % 6 == 2))
        if j == POS_OUTLIER_FIX:
            row[1] += 40.0 / 6.37e6                                  # 40 m north
        if j == VEL_OUTLIER_FIX:
            row[5] += 2.5                                            # 2.5 m/s east
        rows.append(row)
        if j == DUPLICATED_FIX:                                      # same time: array order
            rows.append(_gnss_row(t_fix, nav, quat, rng, with_velocity=False))
    rows.append(_gnss_row(t[-1] - 0.5, nav, quat, rng))              # a regular late fix
    after_end = _gnss_row(t[-1], nav, quat, rng)
    after_end[0] = t[-1] + 0.3                                       # after the end: not processed
    rows.append(after_end)
    gnss = np.array(rows)
    assert np.all(np.diff(gnss[:, 0]) >= 0)

    mag = np.zeros((n + 3, 7))
    m_n = MAG_FIELD_N_T
    mag[0, 0] = t[0] - 0.1                                           # stale magnetometer sample
    mag[1:n + 1, 0] = t
    mag[2:n + 1:2, 0] += rng.uniform(-0.9e-6, 0.9e-6, len(mag[2:n + 1:2]))  # within tol of t_k
    for k in range(n):
        mag[k + 1, 1:4] = ref_rot.dcm_from_quat(quat[k]).T @ m_n + 0.15e-6 * rng.standard_normal(3)
    mag[0, 1:4] = mag[1, 1:4]
    mag[1 + GATED_MAG_INDEX, 1:4] *= 1.3                             # outside the +-10 % gate
    t_gated_mag = mag[1 + GATED_MAG_INDEX, 0]
    turn = ref_rot.dcm_from_euler(0.0, 0.0, np.radians(25.0))
    for k in MAG_TURNED:
        mag[1 + k, 1:4] = turn @ mag[1 + k, 1:4]
    mag[n + 1, 0], mag[n + 2, 0] = t[-1] + 0.5e-6, t[-1] + 0.005    # at the end / after the end
    mag[n + 1:, 1:4] = mag[n, 1:4]
    mag[:, 4:7] = m_n
    # within tol after a fix that splits an IMU step: applied right after it, no second split
    t_near = t[0] + MAG_NEAR_FIX + 0.0037 + 0.5e-6
    k_near = int(np.searchsorted(mag[:, 0], t_near))
    mag = np.insert(mag, k_near, np.r_[t_near, mag[k_near, 1:]], axis=0)
    assert np.all(np.diff(mag[:, 0]) >= 0)

    q_err = ref_rot.quat_from_rotvec(np.array([0.01, -0.015, 0.05]))     # 3 deg of yaw error
    M0, _ = ref_earth.radii(nav[0, 1])
    init = InitialState(
        lat_rad=nav[0, 1] + 3.0 / (M0 + nav[0, 3]), lon_rad=nav[0, 2], height_m=nav[0, 3] + 4.0,
        vel_n_m_s=nav[0, 4:7] + np.array([0.3, -0.2, 0.1]),
        q_nb=ref_rot.quat_multiply(q_err, quat[0]),
        P0=np.diag(np.r_[[25.0, 25.0, 64.0], [0.25] * 3, [0.03**2, 0.03**2, 0.1**2],
                         [1e-6] * 3, [0.04] * 3]),
        gyro_bias_rad_s=np.array([1e-4, 0.0, 0.0]), accel_bias_m_s2=np.zeros(3))
    params = FilterParams(gyro_white_rad_s=GYRO_WHITE, accel_white_m_s2=ACCEL_WHITE,
                          gyro_markov_sigma_rad_s=5e-4, gyro_markov_time_s=500.0,
                          accel_markov_sigma_m_s2=0.1, accel_markov_time_s=500.0,
                          mag_white_T=0.3e-6, lever_arm_b_m=LEVER_B_M.copy())
    split_rows = _split_rows(t, np.r_[gnss[:, 0], mag[:, 0]], params.time_tolerance_s)
    return {"params": params, "init": init, "imu": imu, "gnss": gnss, "mag": mag, "truth": nav,
            "t_gated_mag": t_gated_mag, "split_rows": split_rows,
            "imu_increment_var": _increment_var(n, split_rows)}


def _split_rows(t, t_meas, tol):
    """IMU rows k whose step (t_{k-1}, t_k] a measurement splits (more than tol from both ends)."""
    k = np.searchsorted(t, t_meas)
    inside = (k >= 1) & (k < len(t))
    k, t_meas = k[inside], t_meas[inside]
    return np.unique(k[(t[k] - t_meas > tol) & (t_meas - t[k - 1] > tol)])


def _increment_var(n, split_rows):
    """imu_increment_var (§8) for the scenario: random, 250 times the white noise of a step on
    average (like a few dropped samples), zero on about 40 % of the rows but nonzero on every
    split step; row 0 (ignored) is large."""
    rng = np.random.default_rng(77)
    var = np.column_stack([rng.exponential(1e-7, n), rng.exponential(1e-5, n)])  # rad^2, (m/s)^2
    var[rng.random(n) < 0.4] = 0.0
    var[rng.random(n) < 0.1, 0] = 0.0                       # attitude only / velocity only
    var[rng.random(n) < 0.1, 1] = 0.0
    var[split_rows] = [2e-7, 3e-5]
    var[0] = [0.5, 3.0]
    return var


VARIANTS = {
    "plain": {},
    "second_order_phi": {"second_order_phi": True},
    # chi-square(3) at 99 %: rejects the outlier fixes (and possibly a few more)
    "nis_gates": {"gnss_pos_nis_gate": 11.34, "gnss_vel_nis_gate": 11.34},
    "mag_off": {"use_mag": False},
}
VARIANTS["nis_gates"]["mag_nis_gate"] = 11.34

# The optional blocks (§0.1) and the magnetometer's modes (§5a): variant -> params changes, with
# the scenario's P0 extended by the block sigmas below and nonzero initial estimates.
_MAG_CHECKS = {"mag_dip_gate_rad": np.radians(10.0), "mag_nis_gate": 11.34, "mag_heading_nis_gate": 6.63}
LAYOUT_VARIANTS = {
    "mag_blocks_vector": {"mag_bias_states": True, "field_error_states": True, **_MAG_CHECKS},
    "mag_blocks_learning": {"mag_bias_states": True, "field_error_states": True, "mag_fusion": MAG_FUSION_AUTO,
                            **_MAG_CHECKS},
    "mag_heading": {"mag_bias_states": True, "field_error_states": True, "mag_fusion": MAG_FUSION_HEADING,
                    **_MAG_CHECKS},
    "mag_auto": {"mag_bias_states": True, "field_error_states": True, "mag_fusion": MAG_FUSION_AUTO,
                 "mag_auto_window_s": 0.02, **_MAG_CHECKS},
    # §5b: the Jacobian at an anchored attitude while "still", here by thresholds the moving
    # scenario (5-23 m/s, body rates to 0.4 rad/s) crosses both ways (vector), or is always inside
    # (heading: only the 5 deg turn re-anchors)
    "mag_anchor_vector": {"mag_bias_states": True, "field_error_states": True, **_MAG_CHECKS,
                          "mag_anchor_turn_rad": np.radians(5.0), "mag_anchor_still_speed_m_s": 15.0,
                          "mag_anchor_still_rate_rad_s": 0.3},
    "mag_anchor_heading": {"mag_bias_states": True, "field_error_states": True, "mag_fusion": MAG_FUSION_HEADING,
                           **_MAG_CHECKS, "mag_anchor_turn_rad": np.radians(5.0), "mag_anchor_still_speed_m_s": 100.0,
                           "mag_anchor_still_rate_rad_s": 10.0},
    "field_error_only": {"field_error_states": True},
    "heading_15": {"mag_fusion": MAG_FUSION_HEADING, "mag_heading_nis_gate": 6.63},
    "scale_factors": {"scale_factor_states": True, "gyro_scale_sigma": 1e-3, "accel_scale_sigma": 2e-3},
    "all_27": {"mag_bias_states": True, "field_error_states": True, "scale_factor_states": True,
               "mag_fusion": MAG_FUSION_AUTO, "gyro_scale_sigma": 1e-3, "accel_scale_sigma": 2e-3, **_MAG_CHECKS},
}
VARIANTS.update(LAYOUT_VARIANTS)
# The covariance interval (§8c), with the 15 states and gates, and with the magnetometer blocks
# learning the hard iron; the scenario starts with 5.7 deg of yaw 1-sigma, so its first
# magnetometer samples are fused one by one and the later ones as interval means.
INTERVAL_VARIANTS = {
    "covariance_interval": {"covariance_interval_s": 0.1, **VARIANTS["nis_gates"]},
    "covariance_interval_learning": {**LAYOUT_VARIANTS["mag_blocks_learning"], "covariance_interval_s": 0.1},
}
VARIANTS.update(INTERVAL_VARIANTS)
# GNSS recovery (§8a): the gates of "nis_gates", a 3 s reset time, and faults in the fixes
# (_gnss_faults) that only a reset gets past.
VARIANTS["gnss_reset"] = {**VARIANTS["nis_gates"], "gnss_reset_after_s": 3.0}
# the same with position-only fixes: the position reset also widens the velocity (§8a)
VARIANTS["gnss_reset_position_only"] = VARIANTS["gnss_reset"]
RESET_VARIANTS = ("gnss_reset", "gnss_reset_position_only")
GNSS_JUMP_AFTER_S, GNSS_JUMP_M = 20.0, 20.0                      # the antenna really moved north
GNSS_VEL_FAULT_S, GNSS_VEL_FAULT_M_S = (30.0, 36.0), 2.0         # a velocity offset east for 6 s
# prior 1-sigma of the optional blocks (the hard iron large enough to be learned in "learning")
BLOCK_SIGMA = {"mag_bias": 0.5e-6, "field_error": 0.14e-6, "gyro_scale": 1e-3, "accel_scale": 2e-3}
LEARNING_HARD_IRON_SIGMA_T = 4e-6


# Variants that give run_batch an optional input array of the scenario instead of changing a
# parameter: variant -> keyword (and scenario key)
INPUT_VARIANTS = {"increment_var": "imu_increment_var"}


def _initial_for_layout(init: InitialState, layout, learning: bool) -> InitialState:
    """The scenario's initial state with P0 extended by the optional blocks' priors (block
    diagonal) and nonzero initial estimates for them (a calibration's, say)."""
    P0 = np.zeros((layout.n, layout.n))
    P0[:15, :15] = init.P0
    for name in layout.extra_blocks:
        s_ = LEARNING_HARD_IRON_SIGMA_T if (learning and name == "mag_bias") else BLOCK_SIGMA[name]
        P0[layout[name], layout[name]] = np.eye(3) * s_**2
    return dataclasses.replace(init, P0=P0, mag_bias_T=np.array([0.2e-6, -0.3e-6, 0.1e-6]),
                               field_error_T=np.array([30e-9, -20e-9, 50e-9]),
                               gyro_scale=np.array([1e-3, -2e-3, 5e-4]), accel_scale=np.array([-1e-3, 2e-3, 1e-3]))


def _gnss_faults(gnss, t0):
    """The fixes of variant gnss_reset: moved north from GNSS_JUMP_AFTER_S on, and a velocity offset
    in GNSS_VEL_FAULT_S (relative to t0)."""
    g = gnss.copy()
    t = g[:, 0] - t0
    moved = t > GNSS_JUMP_AFTER_S
    M = np.array([ref_earth.radii(lat)[0] for lat in g[moved, 1]])
    g[moved, 1] += GNSS_JUMP_M / (M + g[moved, 3])
    g[(t > GNSS_VEL_FAULT_S[0]) & (t < GNSS_VEL_FAULT_S[1]), 5] += GNSS_VEL_FAULT_M_S
    return g


def _variant_args(scenario, name):
    """(params, positional run_batch arguments, keyword arguments) of a variant."""
    params = dataclasses.replace(scenario["params"], **VARIANTS.get(name, {}))
    init = scenario["init"]
    layout = layout_of(params)
    if layout.n > 15:
        init = _initial_for_layout(init, layout, learning=name.endswith("learning"))
    gnss = _gnss_faults(scenario["gnss"], scenario["imu"][0, 0]) if name in RESET_VARIANTS else scenario["gnss"]
    if name == "gnss_reset_position_only":
        gnss[:, 4:7] = np.nan
    args = (params, init, scenario["imu"], gnss, scenario["mag"])
    keyword = INPUT_VARIANTS.get(name)
    kwargs = {keyword: scenario[keyword]} if keyword else {}
    return params, args, kwargs


@pytest.fixture(scope="module")
def _run_cache():
    return {}


def _run(scenario, cache, name):
    """(variant, params, C++ result, reference result), each variant run once per module."""
    if name not in cache:
        params, args, kwargs = _variant_args(scenario, name)
        cache[name] = (name, params, core.run_batch(*args, **kwargs), ref_run_batch(*args, **kwargs))
    return cache[name]


@pytest.fixture(scope="module", params=list(VARIANTS) + list(INPUT_VARIANTS))
def runs(request, scenario, _run_cache):
    return _run(scenario, _run_cache, request.param)


STATE_15_VARIANTS = [v for v in list(VARIANTS) + list(INPUT_VARIANTS)
                     if v not in LAYOUT_VARIANTS and v not in INTERVAL_VARIANTS and v not in RESET_VARIANTS]


def _ned_m(nav_a, nav_b):
    """Position difference a - b in NED metres, and b's position relative to its first row."""
    e2, a_m = ref_earth.WGS84_E2, ref_earth.WGS84_A_M
    lat, h = nav_b[:, 1], nav_b[:, 3]
    w2 = 1.0 - e2 * np.sin(lat) ** 2
    Rm, Rn = a_m * (1.0 - e2) / w2**1.5 + h, a_m / np.sqrt(w2) + h
    diff = np.column_stack([(nav_a[:, 1] - lat) * Rm, (nav_a[:, 2] - nav_b[:, 2]) * Rn * np.cos(lat),
                            -(nav_a[:, 3] - h)])
    rel = np.column_stack([(lat - lat[0]) * Rm, (nav_b[:, 2] - nav_b[0, 2]) * Rn * np.cos(lat),
                           -(h - h[0])])
    return diff, rel


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_run_nav(runs):
    name, _, c, r = runs
    a, b = c["nav"], r["nav"]
    assert a.shape == b.shape
    assert np.array_equal(a[:, 0], b[:, 0]), "nav: time column differs"
    diff_m, rel_m = _ned_m(a, b)
    # positions as metres, against the size of the trajectory (~430 m)
    extent = max(float(np.abs(rel_m).max()), 1.0)
    check(f"run[{name}].nav.position_m", diff_m, np.zeros_like(diff_m), RUN_RTOL, scale=extent,
          key=f"run.nav.position_m[{name}]")
    check(f"run[{name}].nav.vel_n", a[:, 4:7], b[:, 4:7], RUN_RTOL, key=f"run.nav.vel_n[{name}]")
    for j, label in ((7, "roll"), (8, "pitch"), (9, "yaw")):
        d = _wrap(a[:, j] - b[:, j])        # yaw crosses +-pi in this scenario
        check(f"run[{name}].nav.{label}", d, np.zeros_like(d), RUN_RTOL,
              scale=float(np.abs(b[:, j]).max()), key=f"run.nav.{label}[{name}]")


STATE_LABELS = ("dN", "dE", "dD", "dvN", "dvE", "dvD", "phiN", "phiE", "phiD",
                "bgx", "bgy", "bgz", "bax", "bay", "baz")


def _state_labels(n: int) -> list[str]:
    return list(STATE_LABELS) + [f"x{j}" for j in range(15, n)]


def test_run_std(runs):
    name, _, c, r = runs
    assert c["std"].shape == r["std"].shape
    for j, label in enumerate(_state_labels(r["std"].shape[1])):      # one scale per state: they carry units
        check(f"run[{name}].std.{label}", c["std"][:, j], r["std"][:, j], RUN_RTOL,
              key=f"run.std[{name}]")


def test_run_extra(runs):
    """The optional blocks' estimates (§8 `extra`), each block with its own scale."""
    name, _, c, r = runs
    assert c["extra"].shape == r["extra"].shape == (N_IMU, r["std"].shape[1] - 15)
    for j in range(0, r["extra"].shape[1], 3):
        check(f"run[{name}].extra[{j}:{j + 3}]", c["extra"][:, j:j + 3], r["extra"][:, j:j + 3], RUN_RTOL,
              key=f"run.extra[{name}]")


def test_run_cov_blocks(runs):
    name, _, c, r = runs
    assert c["cov_blocks"].shape == r["cov_blocks"].shape == (N_IMU, 3, 3, 3)
    for blk, label in enumerate(("position", "velocity", "attitude")):
        check(f"run[{name}].cov_blocks.{label}", c["cov_blocks"][:, blk], r["cov_blocks"][:, blk],
              RUN_RTOL, key=f"run.cov_blocks[{name}]")


def test_run_bias(runs):
    name, _, c, r = runs
    assert c["bias"].shape == r["bias"].shape
    for j, label in enumerate(("bgx", "bgy", "bgz", "bax", "bay", "baz")):
        check(f"run[{name}].bias.{label}", c["bias"][:, j], r["bias"][:, j], RUN_RTOL,
              key=f"run.bias[{name}]")


def test_run_innovations(runs):
    name, _, c, r = runs
    compare_innovations(name, c["innovations"], r["innovations"])


def test_run_covariance_repairs(runs):
    """Both engines count the same covariance repairs (§8b); on these well-posed runs, none."""
    name, _, c, r = runs
    assert c["covariance_repairs"] == r["covariance_repairs"] == 0, name


def compare_innovations(name: str, a: np.ndarray, b: np.ndarray) -> None:
    """Records: same count, times, kinds, statuses and NaN places; z, diag S and nis to RUN_RTOL
    with a scale per kind and status (a rejected outlier must not set the scale of the rest)."""
    assert a.shape == b.shape, f"record count: C++ {a.shape[0]}, reference {b.shape[0]}"
    assert np.array_equal(a[:, 0], b[:, 0]), "record times differ"
    assert np.array_equal(a[:, 1], b[:, 1]), "record kinds differ"
    bad = np.flatnonzero(a[:, 2] != b[:, 2])
    assert bad.size == 0, (f"record statuses differ at {bad[:10].tolist()}: "
                           f"C++ {a[bad[:10], 2].tolist()}, reference {b[bad[:10], 2].tolist()}")
    assert np.array_equal(np.isnan(a), np.isnan(b)), "NaN at different places in the records"
    for kind, label in ((KIND_GNSS_POSITION, "gnss_position"), (KIND_GNSS_VELOCITY, "gnss_velocity"),
                        (KIND_MAG, "mag"), (KIND_MAG_HEADING, "mag_heading"), (KIND_MAG_MAGNITUDE, "mag_magnitude")):
        for status in (STATUS_USED, STATUS_GATED, STATUS_GATED_MAGNITUDE, STATUS_GATED_DIP, STATUS_RESET):
            rows = (b[:, 1] == kind) & (b[:, 2] == status)
            if not rows.any():
                continue
            for cols, what in ((slice(3, 6), "z"), (slice(6, 9), "S_diag"), (slice(9, 10), "nis")):
                check(f"run[{name}].innovations.{label}[status {status}].{what}",
                      a[rows, cols], b[rows, cols], RUN_RTOL,
                      key=f"run.innovations.{label}.{what}[{name}]")


@pytest.mark.parametrize("variant", STATE_15_VARIANTS)
def test_run_scenario_exercises_the_rules(variant, scenario, _run_cache):
    """The inputs do what the cross-check relies on (checked on the reference; the C++ has
    been shown equal above): otherwise the comparisons could pass vacuously."""
    name, params, c, r = _run(scenario, _run_cache, variant)
    rec = r["innovations"]
    t, gnss, mag = scenario["imu"][:, 0], scenario["gnss"], scenario["mag"]
    kind, status = rec[:, 1], rec[:, 2]
    stale = status == STATUS_STALE
    # the stale fix (with velocity) leaves a position and a velocity record, NaN z/S/nis
    assert np.sum(stale & (kind == KIND_GNSS_POSITION)) == 1
    assert np.sum(stale & (kind == KIND_GNSS_VELOCITY)) == 1
    assert np.all(np.isnan(rec[stale, 3:]))
    assert np.all(rec[stale, 0] < t[0])
    # nothing after the last IMU sample + tol
    assert rec[:, 0].max() <= t[-1] + params.time_tolerance_s
    processed = gnss[:, 0] <= t[-1] + params.time_tolerance_s
    has_vel = np.isfinite(gnss[:, 4])
    assert np.sum(kind == KIND_GNSS_POSITION) == np.sum(processed)
    assert np.sum(kind == KIND_GNSS_VELOCITY) == np.sum(processed & has_vel)
    assert np.sum(processed & ~has_vel) >= 10
    if params.use_mag:
        mag_rec = rec[kind == KIND_MAG]
        assert len(mag_rec) == np.sum(mag[:, 0] <= t[-1] + params.time_tolerance_s)
        by_magnitude = mag_rec[mag_rec[:, 2] == STATUS_GATED_MAGNITUDE]   # §5a check 1, status 2
        assert np.all(np.isfinite(by_magnitude[:, 3:]))
        np.testing.assert_array_equal(by_magnitude[:, 0], [scenario["t_gated_mag"]])
        gated = mag_rec[mag_rec[:, 2] == STATUS_GATED]
        assert np.all(np.isfinite(gated[:, 3:]))
        if getattr(params, "mag_nis_gate", 0.0) > 0.0:      # and the NIS gate rejects a few more
            assert 1 <= len(gated) <= 0.25 * len(mag_rec), f"{len(gated)} magnetometer samples gated"
        else:
            assert len(gated) == 0
    else:
        assert not np.any(kind == KIND_MAG)
    if params.gnss_pos_nis_gate > 0:
        for k in (KIND_GNSS_POSITION, KIND_GNSS_VELOCITY):
            live = (kind == k) & ~stale
            n_gated = np.sum(live & (status == STATUS_GATED))
            assert 1 <= n_gated <= 0.25 * np.sum(live), f"kind {k}: {n_gated} gated"
    else:
        assert not np.any((kind != KIND_MAG) & (status == STATUS_GATED))
    # the filter does work: the bias estimates move towards the true biases
    bias_end = r["bias"][-1]
    assert np.linalg.norm(bias_end[3:]) > 0.05
    if params.use_mag:   # without the magnetometer yaw, and so the accel bias, is weakly observable
        assert np.linalg.norm(bias_end[3:] - ACCEL_BIAS_TRUE) < np.linalg.norm(ACCEL_BIAS_TRUE)
    # row 0 is the initial state after the measurements at t_0 (position updated by the t_0 fix)
    assert r["nav"][0, 1] != scenario["init"].lat_rad
    assert np.all(c["std"][0] < np.sqrt(np.diag(scenario["init"].P0)) + 1e-15)


def test_run_gnss_reset_exercises_its_rules(scenario, _run_cache):
    """Variant gnss_reset resets position after the jump and velocity at each end of its fault
    (on the reference; C++ equal above), and without resets the jump is never followed."""
    name, params, c, r = _run(scenario, _run_cache, "gnss_reset")
    rec = r["innovations"]
    t0 = scenario["imu"][0, 0]
    for kind, after in ((KIND_GNSS_POSITION, GNSS_JUMP_AFTER_S), (KIND_GNSS_VELOCITY, GNSS_VEL_FAULT_S[0])):
        resets = rec[(rec[:, 1] == kind) & (rec[:, 2] == STATUS_RESET), 0] - t0
        assert resets.size >= 1 and after + 2.5 < resets[0] < after + 4.5, (kind, resets)
    vel_resets = rec[(rec[:, 1] == KIND_GNSS_VELOCITY) & (rec[:, 2] == STATUS_RESET), 0] - t0
    assert np.any(vel_resets > GNSS_VEL_FAULT_S[1]), vel_resets     # and back when the fault ends
    no_reset = dataclasses.replace(params, gnss_reset_after_s=0.0)
    _, args, _ = _variant_args(scenario, "gnss_reset")
    locked = ref_run_batch(no_reset, *args[1:])["innovations"]
    late = (locked[:, 1] == KIND_GNSS_POSITION) & (locked[:, 0] - t0 > GNSS_JUMP_AFTER_S + 5.0)
    assert np.all(locked[late, 2] == STATUS_GATED)


def test_run_position_only_reset_widens_the_velocity(scenario, _run_cache):
    """Variant gnss_reset_position_only: the jump resets the position, and with no velocity in the
    fixes the reset also widens the velocity and accelerometer bias by the innovation's growth over
    the run of rejections (§8a). A jump grows little of it, but enough here for the C++/reference
    comparison above to cover the widening: (2 dz / T)^2 is a visible part of the velocity
    variance at the reset (reference; C++ equal above)."""
    name, params, c, r = _run(scenario, _run_cache, "gnss_reset_position_only")
    rec = r["innovations"]
    t0 = scenario["imu"][0, 0]
    assert not np.any(rec[:, 1] == KIND_GNSS_VELOCITY)
    pos = rec[rec[:, 1] == KIND_GNSS_POSITION]
    k = int(np.flatnonzero(pos[:, 2] == STATUS_RESET)[0])
    first = k
    while first > 0 and pos[first - 1, 2] == STATUS_GATED:
        first -= 1
    assert first < k and GNSS_JUMP_AFTER_S < pos[first, 0] - t0 < GNSS_JUMP_AFTER_S + 1.5
    dz, T = pos[k, 3:6] - pos[first, 3:6], pos[k, 0] - pos[first, 0]
    row = int(np.searchsorted(r["nav"][:, 0], pos[k, 0]))
    widening = (2.0 * dz / T) ** 2
    assert np.max(widening / r["std"][row - 1, 3:6] ** 2) > 1e-3


@pytest.mark.parametrize("variant", list(LAYOUT_VARIANTS))
def test_run_layout_variants_exercise_their_rules(variant, scenario, _run_cache):
    """Each layout variant does what it is there for (on the reference; C++ equal above)."""
    name, params, c, r = _run(scenario, _run_cache, variant)
    rec = r["innovations"]
    kind, status = rec[:, 1], rec[:, 2]
    kinds = set(np.unique(kind).astype(int))
    if name == "mag_blocks_learning":       # field strength while the hard iron is learned, then 3-axis
        assert KIND_MAG_MAGNITUDE in kinds and KIND_MAG in kinds
        assert rec[kind == KIND_MAG_MAGNITUDE, 0].max() < rec[kind == KIND_MAG, 0].min()
    if name in ("mag_heading", "heading_15"):
        assert KIND_MAG_HEADING in kinds and KIND_MAG not in kinds
        assert (KIND_MAG_MAGNITUDE in kinds) == (name == "mag_heading")   # two records per sample with blocks
    if name == "mag_auto":                  # the turned samples send it to heading and it comes back
        heading_t = rec[kind == KIND_MAG_HEADING, 0]
        assert heading_t.size > 0 and rec[kind == KIND_MAG, 0].max() > heading_t.max()
    if params.mag_dip_gate_rad > 0:
        assert np.any(status == STATUS_GATED_MAGNITUDE)             # the 30 % too strong sample
    if name.startswith("mag_anchor_"):      # the anchor changes the run (a vacuous variant would not)
        plain = _run(scenario, _run_cache, name.replace("mag_anchor_", "mag_blocks_" if "vector" in name else "mag_"))[3]
        assert np.abs(r["nav"][:, 7:10] - plain["nav"][:, 7:10]).max() > 1e-9
    if name == "scale_factors":
        assert r["extra"].shape[1] == 6 and np.abs(r["extra"][-1] - r["extra"][0]).max() > 0
    # every optional block moved away from its initial estimate: the comparison is not vacuous
    assert np.all(np.abs(r["extra"][-1] - r["extra"][0]).reshape(-1, 3).max(axis=1) > 0)


@pytest.mark.parametrize("variant", list(INTERVAL_VARIANTS))
def test_run_interval_variants_exercise_their_rules(variant, scenario, _run_cache):
    """§8c on the reference (C++ equal above): single samples while the attitude is not known
    to 1 deg, then one mean per 0.1 s interval; and the result is not the per-step filter's."""
    name, params, c, r = _run(scenario, _run_cache, variant)
    rec = r["innovations"]
    t = scenario["imu"][:, 0]
    is_mag = np.isin(rec[:, 1], [KIND_MAG, KIND_MAG_HEADING, KIND_MAG_MAGNITUDE]) & (rec[:, 2] != STATUS_STALE)
    mag_t = np.unique(rec[is_mag, 0])
    samples = np.sum((scenario["mag"][:, 0] >= t[0]) & (scenario["mag"][:, 0] <= t[-1] + params.time_tolerance_s))
    assert mag_t.size < 0.5 * samples
    gaps = np.diff(mag_t)
    assert np.sum(gaps < 0.05) >= 10, "no single samples at the start"
    assert np.sum(np.abs(gaps - 0.1) < 0.011) >= 0.25 * (t[-1] - t[0]) / 0.1, "too few interval means"
    assert np.all(gaps[:10] < 0.015), "the first samples are not fused one by one"
    assert abs(np.median(gaps[-50:]) - 0.1) < 0.011, "the last ones are not interval means"
    per_step = _variant_args(scenario, name)
    per_step_params = dataclasses.replace(per_step[0], covariance_interval_s=0.0)
    plain = ref_run_batch(per_step_params, *per_step[1][1:], **per_step[2])
    assert not np.allclose(plain["std"][-1], r["std"][-1], rtol=1e-6)


def test_run_second_order_phi_changes_the_result(scenario):
    """Both engines read second_order_phi (else that variant would compare the plain run)."""
    p2 = dataclasses.replace(scenario["params"], second_order_phi=True)
    imu = scenario["imu"][:600]
    args = (scenario["init"], imu, scenario["gnss"], scenario["mag"])
    c1, c2 = core.run_batch(scenario["params"], *args), core.run_batch(p2, *args)
    r1, r2 = ref_run_batch(scenario["params"], *args), ref_run_batch(p2, *args)
    assert not np.array_equal(c1["std"], c2["std"])
    assert not np.array_equal(r1["std"], r2["std"])
    check("run[short,second_order_phi].std", c2["std"], r2["std"], RUN_RTOL,
          key="run.std[short second_order_phi]")


def test_run_increment_var_changes_the_result(scenario):
    """Both engines read imu_increment_var (else that variant would compare the plain run), on
    the split steps too; all zeros is exactly no array."""
    n = 600
    args = (scenario["params"], scenario["init"], scenario["imu"][:n], scenario["gnss"],
            scenario["mag"])
    var = scenario["imu_increment_var"][:n]
    split = scenario["split_rows"][scenario["split_rows"] < n]
    assert len(split) >= 5 and np.all(var[split] > 0.0)
    assert np.sum(np.all(var[1:] == 0.0, axis=1)) >= 0.3 * n
    only_split = np.zeros_like(var)
    only_split[split] = var[split]
    for engine in (core.run_batch, ref_run_batch):
        none = engine(*args)
        zeros = engine(*args, imu_increment_var=np.zeros((n, 2)))
        np.testing.assert_equal(zeros, none, err_msg=str(engine))   # every key; NaN equal to NaN
        with_var = engine(*args, imu_increment_var=var)
        assert np.all(with_var["std"][-1, 3:9] > none["std"][-1, 3:9]), engine
        # the variance of a split step is added (not only that of the whole steps)
        split_var = engine(*args, imu_increment_var=only_split)
        assert np.all(split_var["std"][split[0], 3:9] > none["std"][split[0], 3:9]), engine
    c = core.run_batch(*args, imu_increment_var=only_split)
    r = ref_run_batch(*args, imu_increment_var=only_split)
    check("run[short,split rows only].std", c["std"], r["std"], RUN_RTOL,
          key="run.std[short increment_var split rows only]")


def test_run_single_imu_row(scenario):
    """One IMU row: only the initial state, after the measurements within tol of t_0."""
    imu = scenario["imu"][:1].copy()
    args = (scenario["params"], scenario["init"], imu, scenario["gnss"], scenario["mag"])
    c, r = core.run_batch(*args), ref_run_batch(*args)
    for key in ("nav", "std", "cov_blocks", "bias"):
        assert c[key].shape == r[key].shape == (1,) + r[key].shape[1:], key
        check(f"run[single row].{key}", c[key], r[key], RUN_RTOL, key="run.single_row")
    compare_innovations("single row", c["innovations"], r["innovations"])
    # stale fix (position + velocity), fix at t_0 (position + velocity), stale mag, mag at t_0
    assert r["innovations"][:, 2].tolist() == ([STATUS_STALE] * 2 + [STATUS_USED] * 2
                                               + [STATUS_STALE, STATUS_USED])


@pytest.mark.parametrize("with_var", [False, True], ids=["no-var", "increment_var"])
def test_run_imu_step_shorter_than_tolerance(scenario, with_var):
    """One IMU step of 0.4 us (< time_tolerance_s = 1 us): §8 says its increments are not
    mechanized ("skipped if t_k - t <= tol"), and the state time still becomes t_k. Both engines
    drop them and move on to t_k, so the next step covers exactly its own increments.
    With an increment variance, the skipped step's (large) variance is dropped too (§8)."""
    n = 301
    imu = np.insert(scenario["imu"][:n], 151, scenario["imu"][150], axis=0)
    imu[151, 0] = imu[150, 0] + 0.4e-6
    imu[151, 1:] *= 0.4e-6 / IMU_DT_S
    gnss = scenario["gnss"][scenario["gnss"][:, 0] <= imu[-1, 0]]
    mag = scenario["mag"][scenario["mag"][:, 0] <= imu[-1, 0]]
    args = (scenario["params"], scenario["init"], imu, gnss, mag)
    kwargs = {}
    if with_var:
        var = np.insert(scenario["imu_increment_var"][:n], 151, [1e-2, 1.0], axis=0)
        kwargs = {"imu_increment_var": var}
        skipped = core.run_batch(*args, imu_increment_var=_set(var, 151, 0.0))
        assert np.array_equal(core.run_batch(*args, **kwargs)["std"], skipped["std"])
    c, r = core.run_batch(*args, **kwargs), ref_run_batch(*args, **kwargs)
    problems = []
    for label, a, b, scale in (("nav.t", c["nav"][:, 0], r["nav"][:, 0], 1.0),
                               ("nav.vel_n", c["nav"][:, 4:7], r["nav"][:, 4:7], None),
                               ("std", c["std"], r["std"], None),
                               ("innovations", c["innovations"][:, 3:6], r["innovations"][:, 3:6], None)):
        try:
            check(f"run[short step].{label}", a, b, RUN_RTOL, scale=scale, key="run.short_imu_step")
        except AssertionError as e:
            problems.append(str(e))
    assert not problems, "\n".join(problems)


# ---- 3. streaming C++ Navigator = C++ batch ----------------------------------------------------

def _stream(params, init, imu, gnss, mag, imu_increment_var=None):
    """Drive _core.Navigator exactly as the batch driver does (§8): before IMU sample k, every
    fix with t <= t_k + tol, then every magnetometer sample with t <= t_k + tol, then push_imu
    (with row k of imu_increment_var, when given, as var_att, var_vel). Fixes without velocity
    are pushed alternately with vel=None and with the NaN arrays."""
    tol = params.time_tolerance_s
    nav = core.Navigator(params, init, float(imu[0, 0]))
    n = len(imu)
    n_states = nav.layout["size"]
    out = {"nav": np.empty((n, 10)), "std": np.empty((n, n_states)), "cov_blocks": np.empty((n, 3, 3, 3)),
           "bias": np.empty((n, 6)), "extra": np.empty((n, n_states - 15))}
    records = []
    ig = im = 0
    no_vel_seen = 0

    def push_due(t_limit):
        nonlocal ig, im, no_vel_seen
        while ig < len(gnss) and gnss[ig, 0] <= t_limit:
            g = gnss[ig]
            if np.all(np.isfinite(g[4:7])):
                nav.push_gnss(g[0], g[1], g[2], g[3], g[7:10], g[4:7], g[10:13])
            else:
                no_vel_seen += 1
                if no_vel_seen % 2:
                    nav.push_gnss(g[0], g[1], g[2], g[3], g[7:10])
                else:
                    nav.push_gnss(g[0], g[1], g[2], g[3], g[7:10], g[4:7], g[10:13])
            records.append(nav.last_innovations())
            ig += 1
        while params.use_mag and im < len(mag) and mag[im, 0] <= t_limit:
            nav.push_mag(mag[im, 0], mag[im, 1:4], mag[im, 4:7])
            records.append(nav.last_innovations())
            im += 1

    def store(k):
        P = nav.covariance
        out["nav"][k] = [nav.time_s, nav.lat_rad, nav.lon_rad, nav.height_m, *nav.vel_n_m_s,
                         *nav.euler_rad]
        out["std"][k] = np.sqrt(np.diag(P))
        for b in range(3):
            out["cov_blocks"][k, b] = P[3 * b:3 * b + 3, 3 * b:3 * b + 3]
        out["bias"][k] = np.r_[nav.gyro_bias_rad_s, nav.accel_bias_m_s2]
        extra = {"mag_bias": nav.mag_bias_T, "field_error": nav.field_error_T, "gyro_scale": nav.gyro_scale,
                 "accel_scale": nav.accel_scale}
        out["extra"][k] = np.concatenate([extra[b] for b in ("mag_bias", "field_error", "gyro_scale", "accel_scale")
                                          if b in nav.layout]) if n_states > 15 else []

    push_due(imu[0, 0] + tol)
    store(0)
    for k in range(1, n):
        push_due(imu[k, 0] + tol)
        if imu_increment_var is None:
            nav.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7])
        else:
            nav.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7], var_att=imu_increment_var[k, 0],
                         var_vel=imu_increment_var[k, 1])
        records.append(nav.last_innovations())
        store(k)
    out["innovations"] = np.concatenate(records) if records else np.empty((0, 10))
    return out


@pytest.mark.parametrize("variant", list(VARIANTS) + list(INPUT_VARIANTS))
def test_streaming_equals_batch(scenario, variant):
    _, args, kwargs = _variant_args(scenario, variant)
    batch = core.run_batch(*args, **kwargs)
    stream = _stream(*args, **kwargs)
    for key in ("nav", "std", "cov_blocks", "bias", "extra", "innovations"):
        a, b = stream[key], batch[key]
        assert a.shape == b.shape, f"{key}: streaming {a.shape}, batch {b.shape}"
        if not np.array_equal(a, b, equal_nan=True):
            bad = np.argwhere(~((a == b) | (np.isnan(a) & np.isnan(b))))
            first = tuple(bad[0])
            raise AssertionError(f"{variant}: {key} differs at {len(bad)} places, first {first}: "
                                 f"streaming {a[first]!r}, batch {b[first]!r}")


def test_streaming_increment_var_against_reference_navigator(scenario):
    """push_imu(..., var_att=, var_vel=) of both streaming navigators (§8), the fixes pushed a
    second ahead so that they wait in the queue and split the steps; P after every step."""
    n = 801
    params, init = scenario["params"], scenario["init"]
    imu, var = scenario["imu"][:n], scenario["imu_increment_var"][:n]
    gnss = scenario["gnss"]
    gnss = gnss[(gnss[:, 0] > imu[0, 0] + params.time_tolerance_s) & (gnss[:, 0] < imu[-1, 0])]
    c = core.Navigator(params, init, float(imu[0, 0]))
    r = RefNavigator(params, init, t0_s=imu[0, 0])
    P_c, P_r, records_c = np.empty((n, 15, 15)), np.empty((n, 15, 15)), []
    P_c[0], P_r[0] = c.covariance, r.P
    ig = 0
    for k in range(1, n):
        while ig < len(gnss) and gnss[ig, 0] <= imu[k, 0] + 1.0:
            g = gnss[ig]
            c.push_gnss(g[0], g[1], g[2], g[3], g[7:10], g[4:7], g[10:13])
            r.push_gnss(g[0], g[1], g[2], g[3], g[4:7], g[7:10], g[10:13])
            records_c.append(c.last_innovations())
            ig += 1
        c.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7], var_att=var[k, 0], var_vel=var[k, 1])
        r.push_imu(imu[k, 0], imu[k, 1:4], imu[k, 4:7], var_att=var[k, 0], var_vel=var[k, 1])
        records_c.append(c.last_innovations())
        P_c[k], P_r[k] = c.covariance, r.P
    assert ig == len(gnss) >= 7
    std_c, std_r = np.sqrt(np.einsum("kii->ki", P_c)), np.sqrt(np.einsum("kii->ki", P_r))
    for j, label in enumerate(STATE_LABELS):
        check(f"stream[increment_var].std.{label}", std_c[:, j], std_r[:, j], RUN_RTOL,
              key="stream.std[increment_var]")
    split = scenario["split_rows"][scenario["split_rows"] < n]
    assert len(split) >= 7
    for k in split:
        check_covariance(f"stream[increment_var].P[{k}]", P_c[k], P_r[k], RUN_RTOL,
                         key="stream.P_split_steps[increment_var]")
    check_covariance("stream[increment_var].P[end]", P_c[-1], P_r[-1], RUN_RTOL,
                     key="stream.P_end[increment_var]")
    compare_innovations("stream increment_var", np.concatenate(records_c), r.records)


def test_streaming_rejects_time_going_backwards(scenario):
    nav = core.Navigator(scenario["params"], scenario["init"], 10.0)
    nav.push_imu(10.01, np.zeros(3), np.array([0.0, 0.0, -0.098]))
    with pytest.raises(ValueError, match="time"):
        nav.push_imu(10.005, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError):
        nav.push_imu(10.01, np.zeros(3), np.zeros(3))
    assert nav.time_s == 10.01


# ---- 4. bad inputs to _core.run_batch ---------------------------------------------------------

def _small_inputs():
    """A valid little input set: 11 IMU rows at rest, 2 fixes, 11 magnetometer samples."""
    n = 11
    imu = np.zeros((n, 7))
    imu[:, 0] = 5.0 + 0.01 * np.arange(n)
    imu[1:, 6] = -9.8 * 0.01
    gnss = np.array([[5.0237, 0.8, 0.1, 100.0, 0.0, 0.0, 0.0, 1.5, 1.5, 3.0, 0.1, 0.1, 0.1],
                     [5.0637, 0.8, 0.1, 100.0, np.nan, np.nan, np.nan, 1.5, 1.5, 3.0, np.nan, np.nan,
                      np.nan]])
    mag = np.zeros((n, 7))
    mag[:, 0] = imu[:, 0]
    mag[:, 1:4] = mag[:, 4:7] = [2e-5, 0.0, 4e-5]
    params = FilterParams()
    init = InitialState(lat_rad=0.8, lon_rad=0.1, height_m=100.0, vel_n_m_s=np.zeros(3),
                        q_nb=np.array([1.0, 0.0, 0.0, 0.0]), P0=np.eye(15))
    return params, init, imu, gnss, mag


def _set(a, index, value):
    a = a.copy()
    a[index] = value
    return a


def _bad_cases():
    """(id, name of the bad array, imu, gnss, mag)."""
    _, _, imu, gnss, mag = _small_inputs()
    wide = np.zeros((len(mag), 9))
    wide[:, 1:8] = mag
    cases = [
        ("imu-float32", "imu", imu.astype(np.float32), gnss, mag),
        ("gnss-float32", "gnss", imu, gnss.astype(np.float32), mag),
        ("mag-int64", "mag", imu, gnss, mag.astype(np.int64)),
        ("imu-6-columns", "imu", imu[:, :6].copy(), gnss, mag),
        ("imu-1d", "imu", imu[0].copy(), gnss, mag),
        ("imu-3d", "imu", imu[None].copy(), gnss, mag),
        ("imu-no-rows", "imu", np.zeros((0, 7)), gnss, mag),
        ("gnss-12-columns", "gnss", imu, gnss[:, :12].copy(), mag),
        ("gnss-1d-empty", "gnss", imu, np.zeros(0), mag),
        ("mag-8-columns", "mag", imu, gnss, np.zeros((3, 8))),
        ("imu-fortran-order", "imu", np.asfortranarray(imu), gnss, mag),
        ("gnss-fortran-order", "gnss", imu, np.asfortranarray(gnss), mag),
        ("mag-strided-rows", "mag", imu, gnss, np.repeat(mag, 2, axis=0)[::2]),
        ("mag-column-view", "mag", imu, gnss, wide[:, 1:8]),
        ("imu-nan-dtheta", "imu", _set(imu, (3, 2), np.nan), gnss, mag),
        ("imu-inf-dvel", "imu", _set(imu, (4, 5), np.inf), gnss, mag),
        ("imu-nan-time", "imu", _set(imu, (5, 0), np.nan), gnss, mag),
        ("gnss-nan-lat", "gnss", imu, _set(gnss, (0, 1), np.nan), mag),
        ("gnss-nan-time", "gnss", imu, _set(gnss, (1, 0), np.nan), mag),
        ("gnss-inf-velocity", "gnss", imu, _set(gnss, (0, 5), np.inf), mag),
        ("gnss-partial-nan-velocity", "gnss", imu, _set(gnss, (0, 4), np.nan), mag),
        ("gnss-nan-std-with-velocity", "gnss", imu, _set(gnss, (0, 11), np.nan), mag),
        ("gnss-zero-std", "gnss", imu, _set(gnss, (1, 8), 0.0), mag),
        ("mag-nan-field", "mag", imu, gnss, _set(mag, (2, 2), np.nan)),
        ("mag-inf-model", "mag", imu, gnss, _set(mag, (2, 6), -np.inf)),
        ("imu-time-backwards", "imu", _set(imu, (6, 0), imu[4, 0]), gnss, mag),
        ("imu-time-repeated", "imu", _set(imu, (6, 0), imu[5, 0]), gnss, mag),
        ("gnss-time-backwards", "gnss", imu, _set(gnss, (1, 0), 4.9), mag),
        ("mag-time-backwards", "mag", imu, gnss, _set(mag, (7, 0), mag[3, 0])),
    ]
    return cases


BAD_CASES = _bad_cases()


@pytest.mark.parametrize("case_id, name, imu, gnss, mag", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_input_raises_value_error_naming_the_array(case_id, name, imu, gnss, mag):
    params, init, *_ = _small_inputs()
    with pytest.raises(ValueError) as err:
        core.run_batch(params, init, imu, gnss, mag)
    message = str(err.value)
    assert message.startswith(f"{name}:") or f" {name}:" in message, message
    for other in {"imu", "gnss", "mag"} - {name}:
        assert other not in message, f"message names {other!r} too: {message}"


def _bad_increment_var_cases():
    """(id, imu_increment_var, (row, column) of the bad value or None, also bad for the
    reference) for the inputs of _small_inputs."""
    n = len(_small_inputs()[2])
    var = np.full((n, 2), 1e-8)
    return [
        ("negative-var-att", _set(var, (3, 0), -1e-12), (3, 0), True),
        ("nan-var-vel", _set(var, (5, 1), np.nan), (5, 1), True),
        ("inf-var-att", _set(var, (10, 0), np.inf), (10, 0), True),
        ("nan-row-0", _set(var, (0, 1), np.nan), (0, 1), True),   # ignored, but still invalid
        ("one-row-short", var[:-1].copy(), None, True),
        ("3-columns", np.zeros((n, 3)), None, True),
        ("1d", np.zeros(n), None, True),
        # §9 C-contiguous float64: the reference (NumPy) converts these, the C++ rejects them
        ("float32", var.astype(np.float32), None, False),
        ("fortran-order", np.asfortranarray(var), None, False),
        ("strided-columns", np.repeat(var, 2, axis=1)[:, ::2], None, False),
    ]


BAD_INCREMENT_VAR_CASES = _bad_increment_var_cases()


@pytest.mark.parametrize("case_id, var, at, bad_for_reference", BAD_INCREMENT_VAR_CASES,
                         ids=[c[0] for c in BAD_INCREMENT_VAR_CASES])
def test_bad_increment_var_raises_value_error_naming_it(case_id, var, at, bad_for_reference):
    """§8-9: a negative or non-finite variance, or a wrong shape, is a ValueError naming
    imu_increment_var (with the row and column of a bad value) in both engines."""
    args = _small_inputs()
    engines = [core.run_batch, ref_run_batch] if bad_for_reference else [core.run_batch]
    for engine in engines:
        with pytest.raises(ValueError) as err:
            engine(*args, imu_increment_var=var)
        message = str(err.value)
        assert message.startswith("imu_increment_var:"), message
        if at is not None:
            assert message.startswith(f"imu_increment_var: row {at[0]}, column {at[1]}"), message
    if not bad_for_reference:
        ref_run_batch(*args, imu_increment_var=var)


@pytest.mark.parametrize("name, value", [("var_att", -1e-12), ("var_vel", np.nan),
                                         ("var_att", np.inf)])
def test_bad_push_imu_variance_raises_value_error_in_both_navigators(name, value):
    params, init, imu, *_ = _small_inputs()
    c = core.Navigator(params, init, float(imu[0, 0]))
    r = RefNavigator(params, init, t0_s=imu[0, 0])
    for nav in (c, r):
        with pytest.raises(ValueError, match=name):
            nav.push_imu(imu[1, 0], imu[1, 1:4], imu[1, 4:7], **{name: value})
    assert c.time_s == r.t_s == imu[0, 0]                  # nothing happened


def test_valid_small_inputs_run():
    """The base of the bad cases is itself valid (so each bad case fails for its one defect)."""
    params, init, imu, gnss, mag = _small_inputs()
    c = core.run_batch(params, init, imu, gnss, mag)
    r = ref_run_batch(params, init, imu, gnss, mag)
    assert c["innovations"].shape == r["innovations"].shape
    check("run[small].nav.vel_n", c["nav"][:, 4:7], r["nav"][:, 4:7], RUN_RTOL, key="run.small")
    var = np.full((len(imu), 2), 1e-8)           # the base of the bad increment variances
    c = core.run_batch(params, init, imu, gnss, mag, imu_increment_var=var)
    r = ref_run_batch(params, init, imu, gnss, mag, imu_increment_var=var)
    check("run[small, increment_var].std", c["std"], r["std"], RUN_RTOL, key="run.small")


def test_measurement_queue_overflow_is_an_error_in_both_engines():
    """§8: more than 64 measurements ahead of the IMU is an error (RuntimeError in both), not a
    crash and not silently dropped."""
    params, init, imu, gnss, mag = _small_inputs()
    dense = np.zeros((100, 7))
    dense[:, 0] = imu[3, 0] + 1e-3 + 1e-5 * np.arange(100)   # 100 samples inside one IMU step
    dense[:, 1:4] = dense[:, 4:7] = [2e-5, 0.0, 4e-5]
    with pytest.raises(RuntimeError, match="queue"):
        core.run_batch(params, init, imu, gnss, dense)
    with pytest.raises(RuntimeError, match="queue"):
        ref_run_batch(params, init, imu, gnss, dense)


def test_bad_inputs_never_crash_the_interpreter():
    """All the bad cases (and the queue overflow) in a fresh interpreter, then a valid run: a
    crash there is a failed test here, not a dead pytest session."""
    script = textwrap.dedent(f"""
        import importlib.util, sys
        import numpy as np
        spec = importlib.util.spec_from_file_location("xcheck", {str(Path(__file__))!r})
        x = importlib.util.module_from_spec(spec)
        sys.modules["xcheck"] = x
        spec.loader.exec_module(x)
        params, init, imu, gnss, mag = x._small_inputs()
        for case_id, name, a, b, c in x.BAD_CASES * 3:
            try:
                x.core.run_batch(params, init, a, b, c)
            except ValueError:
                continue
            sys.exit(f"{{case_id}}: no ValueError")
        for case_id, var, *_ in x.BAD_INCREMENT_VAR_CASES * 3:
            try:
                x.core.run_batch(params, init, imu, gnss, mag, imu_increment_var=var)
            except ValueError:
                continue
            sys.exit(f"{{case_id}}: no ValueError")
        dense = np.zeros((100, 7))
        dense[:, 0] = imu[3, 0] + 1e-3 + 1e-5 * np.arange(100)
        dense[:, 1:4] = dense[:, 4:7] = [2e-5, 0.0, 4e-5]
        try:
            x.core.run_batch(params, init, imu, gnss, dense)
        except RuntimeError:
            pass
        out = x.core.run_batch(params, init, imu, gnss, mag)
        assert out["nav"].shape == (len(imu), 10)
        print("ok")
    """)
    import insfusion
    package_root = str(Path(insfusion.__file__).resolve().parents[1])
    env = {**os.environ, "INSFUSION_XCHECK_REPORT": "",
           "PYTHONPATH": os.pathsep.join([package_root, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0, (f"exit {proc.returncode}\nstdout: {proc.stdout[-2000:]}\n"
                                  f"stderr: {proc.stderr[-2000:]}")
    assert proc.stdout.strip().endswith("ok")
