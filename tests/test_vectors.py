"""row_norms against numpy's norm, integer samples included (their squares overflow int64)."""
import numpy as np

from insfusion.vectors import row_norms


def test_row_norms_equal_numpy_norm_for_floats_and_large_integers():
    a = np.random.default_rng(3).standard_normal((1000, 3)) * 1e3
    np.testing.assert_allclose(row_norms(a), np.linalg.norm(a, axis=1), rtol=1e-15)
    big = np.array([[3_000_000_000, 4_000_000_000, 0], [-2, 3, 6]], dtype=np.int64)
    np.testing.assert_array_equal(row_norms(big), [5e9, 7.0])
