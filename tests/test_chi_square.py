"""The chi-square tail and its gates (chi_square.py, from the incomplete gamma function) against scipy."""
import math

import pytest
from scipy import stats

from insfusion.chi_square import gate_for_probability, same_tail_gate, tail_probability


@pytest.mark.parametrize("dof", [1, 2, 3, 2.5, 7, 30, 150, 3000])
@pytest.mark.parametrize("quantile", [1e-4, 0.025, 0.5, 0.975, 1 - 1e-6])
def test_tail_probability_matches_scipy(dof, quantile):
    # at x from scipy's own quantiles, so that both branches (series below a + 1, continued
    # fraction above) are met at every dof, far into both tails
    x = stats.chi2.ppf(quantile, dof)
    assert tail_probability(x, dof) == pytest.approx(stats.chi2.sf(x, dof), rel=1e-10)


@pytest.mark.parametrize("dof", [1, 2, 3, 30, 300])
@pytest.mark.parametrize("p", [0.975, 0.5, 0.05, 0.025, 1e-3, 1.4e-6])
def test_gate_for_probability_matches_scipy(dof, p):
    assert gate_for_probability(p, dof) == pytest.approx(stats.chi2.isf(p, dof), rel=1e-9)


def test_tail_probability_closed_forms():
    # independent of scipy: Q1 = erfc(sqrt(x/2)), Q2 = exp(-x/2), Q3 = Q1 + sqrt(2x/pi) exp(-x/2)
    for x in (0.01, 0.7, 3.0, 11.34, 60.0):
        q1 = math.erfc(math.sqrt(x / 2))
        assert tail_probability(x, 1) == pytest.approx(q1, rel=1e-12)
        assert tail_probability(x, 2) == pytest.approx(math.exp(-x / 2), rel=1e-12)
        assert tail_probability(x, 3) == pytest.approx(q1 + math.sqrt(2 * x / math.pi) * math.exp(-x / 2), rel=1e-12)


def test_same_tail_gate_carries_a_3_dof_gate_to_1_dof():
    assert same_tail_gate(30.0, 3, 1) == pytest.approx(stats.chi2.isf(stats.chi2.sf(30.0, 3), 1), rel=1e-9)
    assert same_tail_gate(0.0, 3, 1) == 0.0          # off stays off
    with pytest.raises(ValueError, match="dof must be positive"):
        tail_probability(1.0, 0)
