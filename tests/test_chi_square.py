"""The closed-form chi-square tails (chi_square.py) against scipy."""
import pytest
from scipy import stats

from insfusion.chi_square import gate_for_probability, same_tail_gate, tail_probability


@pytest.mark.parametrize("dof", [1, 2, 3])
@pytest.mark.parametrize("x", [0.01, 0.5, 3.0, 11.34, 30.0, 60.0])
def test_tail_probability_matches_scipy(dof, x):
    assert tail_probability(x, dof) == pytest.approx(stats.chi2.sf(x, dof), rel=1e-10)


@pytest.mark.parametrize("dof", [1, 2, 3])
@pytest.mark.parametrize("p", [0.5, 0.05, 1e-3, 1.4e-6])
def test_gate_for_probability_matches_scipy(dof, p):
    assert gate_for_probability(p, dof) == pytest.approx(stats.chi2.isf(p, dof), rel=1e-9)


def test_same_tail_gate_carries_a_3_dof_gate_to_1_dof():
    assert same_tail_gate(30.0, 3, 1) == pytest.approx(stats.chi2.isf(stats.chi2.sf(30.0, 3), 1), rel=1e-9)
    assert same_tail_gate(0.0, 3, 1) == 0.0          # off stays off
    with pytest.raises(ValueError):
        tail_probability(1.0, 4)
