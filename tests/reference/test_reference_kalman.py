"""Kalman block update (docs/algorithm.md §6)."""
import numpy as np
import pytest

from insfusion.reference import kalman

rng = np.random.default_rng(7)


def random_problem(m):
    A = rng.normal(size=(15, 15))
    P = A @ A.T / 15 + 0.1 * np.eye(15)
    H = rng.normal(size=(m, 15))
    R = np.diag(rng.uniform(0.2, 2.0, m))
    z = rng.normal(size=m)
    return P, z, H, R


@pytest.mark.parametrize("m", [1, 3, 6])
def test_sequential_joseph_equals_vector_update(m):
    P, z, H, R = random_problem(m)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    x_vec = K @ z
    I_KH = np.eye(15) - K @ H
    P_vec = I_KH @ P @ I_KH.T + K @ R @ K.T
    x_seq, P_seq = kalman.sequential_update(P, z, H, R)
    np.testing.assert_allclose(x_seq, x_vec, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P_seq, P_vec, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(P_seq, P_seq.T)


def test_sequential_update_rejects_full_R():
    P, z, H, R = random_problem(3)
    R[0, 1] = R[1, 0] = 0.1
    with pytest.raises(ValueError):
        kalman.sequential_update(P, z, H, R)


def test_nis_and_gate():
    P, z, H, R = random_problem(3)
    S = H @ P @ H.T + R
    nis = z @ np.linalg.inv(S) @ z
    open_gate = kalman.update_block(P, z, H, R, nis_gate=0.0)
    assert open_gate.accepted
    assert open_gate.nis == pytest.approx(nis, rel=1e-12)
    np.testing.assert_allclose(open_gate.S_diag, np.diag(S), rtol=1e-14)

    passed = kalman.update_block(P, z, H, R, nis_gate=nis * 1.001)
    assert passed.accepted
    np.testing.assert_array_equal(passed.x, open_gate.x)

    rejected = kalman.update_block(P, z, H, R, nis_gate=nis * 0.999)
    assert not rejected.accepted
    np.testing.assert_array_equal(rejected.x, np.zeros(15))
    np.testing.assert_array_equal(rejected.P, P)
    assert rejected.nis == open_gate.nis
    np.testing.assert_array_equal(rejected.S_diag, open_gate.S_diag)


# ---- gain rows forced to zero (the heading block, §5 and §6.2) -------------------------------
@pytest.mark.parametrize("n", [15, 27])
def test_zeroed_gain_rows_are_the_joseph_covariance_of_that_gain(n):
    """K[rows] = 0 after K = a / s: x has zeros there, and P is the Joseph covariance
    (I - K h) P (I - K h)^T + r K K^T of the gain actually used (§6.2), for any gain."""
    A = rng.normal(size=(n, n))
    P = A @ A.T / n + 0.1 * np.eye(n)
    h = rng.normal(size=n)
    r = 0.7
    z = np.array([1.3])
    rows = (6, 7)
    x, P_new = kalman.sequential_update(P, z, h[None, :], np.array([[r]]), zero_gain_rows=rows)
    K = P @ h / (h @ P @ h + r)
    K[list(rows)] = 0.0
    np.testing.assert_array_equal(x[list(rows)], 0.0)
    np.testing.assert_allclose(x, K * z[0], rtol=0, atol=1e-13)
    I_Kh = np.eye(n) - np.outer(K, h)
    np.testing.assert_allclose(P_new, I_Kh @ P @ I_Kh.T + r * np.outer(K, K), rtol=0, atol=1e-12)
    # rows with no gain keep their covariance exactly (row i of I - K h is e_i)
    np.testing.assert_array_equal(P_new[6:8, 6:8], P[6:8, 6:8])
    np.testing.assert_array_equal(P_new, P_new.T)
    assert np.min(np.linalg.eigvalsh(P_new)) > 0
    # a gain that is not the optimal one leaves more variance than the optimal update
    _, P_opt = kalman.sequential_update(P, z, h[None, :], np.array([[r]]))
    assert np.min(np.linalg.eigvalsh(P_new - P_opt)) > -1e-12
    assert np.trace(P_new) > np.trace(P_opt)


def test_zeroed_gain_rows_in_update_block():
    P, z, H, R = random_problem(1)
    plain = kalman.update_block(P, z, H, R, nis_gate=0.0)
    zeroed = kalman.update_block(P, z, H, R, nis_gate=0.0, zero_gain_rows=(6, 7))
    assert zeroed.accepted and zeroed.nis == plain.nis         # statistics unchanged
    np.testing.assert_array_equal(zeroed.S_diag, plain.S_diag)
    np.testing.assert_array_equal(zeroed.x[6:8], 0.0)
    assert np.all(plain.x[6:8] != 0.0)
    keep = np.r_[0:6, 8:15]
    # the other rows get the same gain: K = P h^T / s is formed before the rows are zeroed
    np.testing.assert_allclose(zeroed.x[keep], plain.x[keep], rtol=1e-14)
    rejected = kalman.update_block(P, z, H, R, nis_gate=zeroed.nis * 0.5, zero_gain_rows=(6, 7))
    assert not rejected.accepted and np.all(rejected.x == 0)


# ---- any set of rows (the mechanism is general; the navigator zeroes the heading block's tilt) --
def test_gain_on_a_few_blocks_only():
    """A 3-row block whose gain is zeroed on every row but 15..20 (any set of rows: here the
    last two blocks of a 21-state layout): in each of the sequential scalar updates K = a / s
    is formed, then zeroed outside; x is zero outside, P equals the Joseph covariance of that
    gain row after row, and the covariance among the rows outside is kept exactly (rows e_i of
    I - K h)."""
    n = 21
    A = rng.normal(size=(n, n))
    P = A @ A.T / n + 0.1 * np.eye(n)
    H = rng.normal(size=(3, n))
    R = np.diag([0.5, 0.8, 1.1])
    z = rng.normal(size=3)
    keep = np.arange(15, 21)
    outside = np.setdiff1d(np.arange(n), keep)
    x, P_new = kalman.sequential_update(P, z, H, R, zero_gain_rows=tuple(outside))
    x_exp, P_exp = np.zeros(n), P.copy()
    for h, z_i, r in zip(H, z, np.diag(R)):
        K = P_exp @ h / (h @ P_exp @ h + r)
        K[outside] = 0.0
        x_exp = x_exp + K * (z_i - h @ x_exp)
        I_Kh = np.eye(n) - np.outer(K, h)
        P_exp = I_Kh @ P_exp @ I_Kh.T + r * np.outer(K, K)
        P_exp = 0.5 * (P_exp + P_exp.T)
    np.testing.assert_array_equal(x[outside], 0.0)
    assert np.all(x[keep] != 0.0)
    np.testing.assert_allclose(x, x_exp, rtol=0, atol=1e-13)
    np.testing.assert_allclose(P_new, P_exp, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(P_new[np.ix_(outside, outside)], P[np.ix_(outside, outside)])
    assert np.all(np.diag(P_new)[keep] < np.diag(P)[keep])
    np.testing.assert_array_equal(P_new, P_new.T)


def test_zero_gain_rows_as_indices_or_a_mask():
    """The same set given as a tuple, a list, an integer array (repeats allowed) or a boolean
    mask gives the same numbers; an empty set is the plain update."""
    P, z, H, R = random_problem(3)
    rows = (0, 1, 2, 9, 14)
    mask = np.zeros(15, dtype=bool)
    mask[list(rows)] = True
    ref = kalman.sequential_update(P, z, H, R, zero_gain_rows=rows)
    for form in (list(rows), np.array(rows), np.array(rows + (9, 0)), mask):
        got = kalman.sequential_update(P, z, H, R, zero_gain_rows=form)
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
    plain = kalman.sequential_update(P, z, H, R)
    for empty in ((), [], np.zeros(0, dtype=int), np.zeros(15, dtype=bool)):
        got = kalman.sequential_update(P, z, H, R, zero_gain_rows=empty)
        np.testing.assert_array_equal(got[0], plain[0])
        np.testing.assert_array_equal(got[1], plain[1])
    np.testing.assert_array_equal(kalman.zero_gain_mask(15, rows), mask)
    # update_block passes them on; its statistics do not depend on them
    block = kalman.update_block(P, z, H, R, nis_gate=0.0, zero_gain_rows=mask)
    np.testing.assert_array_equal(block.x, ref[0])
    assert block.nis == kalman.update_block(P, z, H, R, nis_gate=0.0).nis


@pytest.mark.parametrize("bad", [(-1,), (15,), (0, 20), np.array([1.0, 2.0]),
                                 np.ones(14, dtype=bool), np.ones((15, 1), dtype=bool)],
                         ids=["negative", "n", "past_n", "float", "short_mask", "2d_mask"])
def test_zero_gain_rows_errors(bad):
    """A negative index would wrap onto another row; an index past n, a float, a mask of
    another shape: errors, not a silent choice of rows."""
    P, z, H, R = random_problem(1)
    with pytest.raises(ValueError, match="zero_gain_rows"):
        kalman.sequential_update(P, z, H, R, zero_gain_rows=bad)
