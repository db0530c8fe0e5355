import numpy as np
import pytest
from scipy import stats

from insfusion.evaluation.consistency import chi2_quantile, nees, nees_bounds, nis_by_sensor, summarize_nees
from insfusion.evaluation.errors import NavErrors, attitude_phi


def _random_cov(rng, n):
    A = rng.standard_normal((n, 3, 3))
    return A @ np.transpose(A, (0, 2, 1)) + 0.1 * np.eye(3)


def test_nees_of_consistent_estimator_is_dof():
    rng = np.random.default_rng(5)
    runs, n = 20, 500
    per_run = []
    for _ in range(runs):
        P = np.stack([_random_cov(rng, n) for _ in range(3)], axis=1)       # (n, 3, 3, 3)
        e = [np.einsum("nij,nj->ni", np.linalg.cholesky(P[:, b]), rng.standard_normal((n, 3))) for b in range(3)]
        err = NavErrors(np.arange(n) * 1.0, e[0], e[1], np.zeros((n, 3)), phi_rad=e[2])
        per_run.append(nees(err, P))
    s = summarize_nees(per_run)
    lo, hi = nees_bounds(runs)
    for b in ("position", "velocity", "attitude"):
        assert s[b]["mean"] == pytest.approx(3.0, abs=0.1)
        assert 0.9 < s[b]["fraction_in_bounds"] <= 1.0
    assert lo < 3.0 < hi
    # an estimator that reports half its real sigma is caught
    err = NavErrors(np.arange(n) * 1.0, 2 * e[0], e[1], np.zeros((n, 3)), phi_rad=e[2])
    assert np.mean(nees(err, P)["position"]) == pytest.approx(12.0, rel=0.15)


def test_chi2_bounds_match_scipy():
    assert nees_bounds(10)[1] == pytest.approx(stats.chi2.ppf(0.975, 30) / 10, rel=1e-9)
    assert nees_bounds(50)[0] == pytest.approx(stats.chi2.ppf(0.025, 150) / 50, rel=1e-9)
    # exact at any p (the campaign takes the 95 % point of one epoch's NEES)
    assert chi2_quantile(0.95, 3) == pytest.approx(stats.chi2.ppf(0.95, 3), rel=1e-9)
    assert chi2_quantile(0.025, 60) == pytest.approx(stats.chi2.ppf(0.025, 60), rel=1e-9)


def test_attitude_phi_against_scipy_rotations():
    # phi = -log(C_hat C^T), with scipy's rotations (independent of ours), at random attitudes
    # and errors up to beyond 179 deg, where the rotation vector's direction is hardest to find
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(4)
    n = 400
    truth = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)])
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    angle = np.concatenate([10.0 ** rng.uniform(-9, 0, n // 2), np.pi - 10.0 ** rng.uniform(-5, 0, n // 2)])
    R_true = Rotation.from_euler("ZYX", truth[:, ::-1])
    R_hat = Rotation.from_rotvec(-axis * angle[:, None]) * R_true     # C_hat = exp(-[phi x]) C
    est = R_hat.as_euler("ZYX")[:, ::-1]
    phi = attitude_phi(est, truth)
    expected = -(Rotation.from_euler("ZYX", est[:, ::-1]) * R_true.inv()).as_rotvec()
    assert np.allclose(phi, expected, rtol=1e-7, atol=1e-12)
    assert np.allclose(phi, axis * angle[:, None], rtol=1e-6, atol=1e-12)


def test_attitude_phi_sign_and_size():
    # C_hat = exp(-[phi x]) C: a yaw error of +0.01 rad in the estimate is phi_D = -0.01
    truth = np.array([[0.1, -0.2, 1.0]])
    est = truth + [[0.0, 0.0, 0.01]]
    phi = attitude_phi(est, truth)
    assert phi[0] == pytest.approx([0.0, 0.0, -0.01], abs=1e-9)


def test_nis_by_sensor():
    rng = np.random.default_rng(1)
    rows = np.zeros((3000, 10))
    rows[:, 1] = np.repeat([0, 1, 2], 1000)
    rows[:, 2] = 1
    rows[:, 9] = rng.chisquare(3, 3000)
    out = nis_by_sensor(rows)
    assert set(out) == {"gnss_position", "gnss_velocity", "magnetometer"}
    assert out["magnetometer"]["mean"] == pytest.approx(3.0, abs=0.3)


def test_closed_form_quadratic_form_equals_a_linear_solve():
    """The 3x3 closed form (adjugate of the correlations) against numpy's LU solve, on
    covariances spanning 1e-14..1e4 in variance with correlations up to 0.999."""
    from insfusion.evaluation.consistency import quadratic_form
    rng = np.random.default_rng(11)
    n = 2000
    A = rng.normal(size=(n, 3, 3))
    C = A @ np.transpose(A, (0, 2, 1)) + 1e-3 * np.eye(3)
    s = 10.0 ** rng.uniform(-7, 2, size=(n, 3))
    P = C * s[:, :, None] * s[:, None, :]
    P[:10] = np.array([[1.0, 0.999, 0.0], [0.999, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 1e-6   # nearly singular
    e = rng.normal(size=(n, 3)) * s
    expected = np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])
    got = quadratic_form(e, P)
    np.testing.assert_allclose(got, expected, rtol=1e-8)
    # a d other than 3 takes the solve
    np.testing.assert_allclose(quadratic_form(e[:, :2], P[:, :2, :2]),
                               np.einsum("ni,ni->n", e[:, :2], np.linalg.solve(P[:, :2, :2], e[:, :2, None])[..., 0]))


def test_nees_at_every_step_th_epoch_is_the_per_epoch_nees_there():
    rng = np.random.default_rng(8)
    n = 50
    A = rng.standard_normal((n, 3, 3, 3))
    cov = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(3)
    err = NavErrors(t_s=np.arange(n) * 0.01, pos_ned_m=rng.standard_normal((n, 3)),
                    vel_ned_m_s=rng.standard_normal((n, 3)), euler_rad=rng.standard_normal((n, 3)),
                    phi_rad=rng.standard_normal((n, 3)))
    every, stepped = nees(err, cov), nees(err, cov, step=7)
    for block in ("position", "velocity", "attitude"):
        assert np.array_equal(stepped[block], every[block][::7])
    with pytest.raises(ValueError, match="49 covariances for 50"):
        nees(err, cov[:49], step=7)   # checked before the epochs are thinned
