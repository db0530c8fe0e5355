"""The Euler-angle 1-sigma in solution.csv: the Jacobian from phi to (roll, pitch, yaw) that
_core.euler_std (euler_covariance.hpp) and its NumPy reference use, against a numerical one from
scipy's rotations (independent of ours); and the C++ against the reference on the strided views
the Solution hands it."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from insfusion import _core
from insfusion.reference.euler_covariance import euler_std as euler_std_reference


def _euler_from_dcm(C_nb: np.ndarray) -> np.ndarray:
    yaw, pitch, roll = Rotation.from_matrix(C_nb).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


def _numerical_jacobian(euler_rad: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """d(euler)/d(phi) for C_hat = exp(-[phi x]) C_nb, by central differences."""
    C_nb = Rotation.from_euler("ZYX", euler_rad[::-1]).as_matrix()
    J = np.zeros((3, 3))
    for k in range(3):
        phi = np.zeros(3)
        phi[k] = h
        plus = _euler_from_dcm(Rotation.from_rotvec(-phi).as_matrix() @ C_nb)
        minus = _euler_from_dcm(Rotation.from_rotvec(phi).as_matrix() @ C_nb)
        J[:, k] = (plus - minus + np.pi) % (2 * np.pi) - np.pi
    return J / (2 * h)


def _random_attitudes(rng, n):
    euler = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.4, 1.4, n), rng.uniform(-np.pi, np.pi, n)])
    A = rng.normal(size=(n, 3, 3))
    return euler, A @ np.transpose(A, (0, 2, 1)) * 1e-4


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("euler_std", [_core.euler_std, euler_std_reference], ids=["cpp", "reference"])
def test_euler_covariance_matches_numerical_jacobian(seed, euler_std):
    euler, P_att = _random_attitudes(np.random.default_rng(seed), 8)
    got = euler_std(euler, P_att)
    for i in range(8):
        J = _numerical_jacobian(euler[i])
        np.testing.assert_allclose(got[i], np.sqrt(np.diag(J @ P_att[i] @ J.T)), rtol=1e-6, atol=1e-12)


def test_cpp_matches_the_reference_on_strided_views():
    """The Solution passes nav[:, 7:10] and cov_blocks[:, 2]: views, not copies. An asymmetric P
    counts by its symmetric part alone; a negative variance (an indefinite P) gives 0."""
    rng = np.random.default_rng(11)
    n = 5000
    euler, P_att = _random_attitudes(rng, n)
    nav = np.zeros((n, 10))
    nav[:, 7:10] = euler
    cov_blocks = rng.normal(size=(n, 3, 3, 3))
    K = rng.normal(scale=1e-3, size=(n, 3, 3))
    cov_blocks[:, 2] = P_att + (K - np.transpose(K, (0, 2, 1)))   # its symmetric part is P_att
    cov_blocks[:7, 2] = -np.eye(3)                                 # indefinite: variance 0
    got = _core.euler_std(nav[:, 7:10], cov_blocks[:, 2])
    np.testing.assert_allclose(got, euler_std_reference(nav[:, 7:10], cov_blocks[:, 2]), rtol=1e-12, atol=0.0)
    P_att[:7] = -np.eye(3)
    np.testing.assert_allclose(got, euler_std_reference(euler, P_att), rtol=1e-12, atol=0.0)
    assert np.all(got[:7] == 0.0) and np.all(got[7:] > 0.0)


def test_cpp_names_a_wrong_shape():
    euler, P_att = _random_attitudes(np.random.default_rng(0), 4)
    with pytest.raises(ValueError, match=r"euler_rad: expected \(N, 3\)"):
        _core.euler_std(euler[:, :2], P_att)
    with pytest.raises(ValueError, match=r"P_att: expected \(4, 3, 3\)"):
        _core.euler_std(euler, P_att[:3])


def test_cpp_takes_empty_and_non_float64_rows_as_the_reference_does():
    assert _core.euler_std(np.zeros((0, 3)), np.zeros((0, 3, 3))).shape == (0, 3)
    euler, P_att = _random_attitudes(np.random.default_rng(3), 6)
    np.testing.assert_allclose(_core.euler_std(euler.astype(np.float32), P_att.astype(np.float32)),
                               euler_std_reference(euler.astype(np.float32).astype(float),
                                                   P_att.astype(np.float32).astype(float)), rtol=1e-12)
    zero = _core.euler_std(np.zeros((1, 3)), -0.0 * np.ones((1, 3, 3)))
    assert np.all(zero == 0.0) and not np.any(np.signbit(zero))     # a -0.0 variance is 0, not -0
    nan = _core.euler_std(np.zeros((1, 3)), np.full((1, 3, 3), np.nan))
    assert np.all(np.isnan(nan)) and np.all(np.isnan(euler_std_reference(np.zeros((1, 3)), np.full((1, 3, 3), np.nan))))
