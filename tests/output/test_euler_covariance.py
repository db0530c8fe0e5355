"""The Euler-angle 1-sigma in solution.csv: the Jacobian from phi to (roll, pitch, yaw) that
euler_std uses, against a numerical one from scipy's rotations (independent of ours)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from insfusion.solution import euler_std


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


@pytest.mark.parametrize("seed", range(5))
def test_euler_covariance_matches_numerical_jacobian(seed):
    rng = np.random.default_rng(seed)
    euler = np.column_stack([rng.uniform(-np.pi, np.pi, 8), rng.uniform(-1.4, 1.4, 8),
                             rng.uniform(-np.pi, np.pi, 8)])
    A = rng.normal(size=(8, 3, 3))
    P_att = A @ np.transpose(A, (0, 2, 1)) * 1e-4
    got = euler_std(euler, P_att)
    for i in range(8):
        J = _numerical_jacobian(euler[i])
        np.testing.assert_allclose(got[i], np.sqrt(np.diag(J @ P_att[i] @ J.T)), rtol=1e-6, atol=1e-12)
