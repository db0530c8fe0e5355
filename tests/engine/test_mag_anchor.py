"""The magnetometer's Jacobian at the anchored attitude (docs/algorithm.md §5b), default filter
(hard-iron and field-error states), on a vehicle at rest with a calibrated magnetometer and the
model's exact field.

At rest the hard iron and the heading share one direction the magnetometer cannot see, so the
heading can be no better known than the hard iron's prior allows: to first order the only
information on the yaw is its own prior and |m_h|^2 / sigma_b^2 (a yaw error psi looks like a
horizontal hard iron of |m_h| psi across the field), i.e.

    sigma_psi >= (1 / sigma_psi0^2 + |m_h|^2 / sigma_b^2)^-1/2

(the field-error block only widens it; the GNSS lever arm adds under 2 % of that information
here). A filter whose 1-sigma falls below that bound claims information it does not have."""
import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion import Config
from insfusion.evaluation.errors import nav_errors
from insfusion.reference.rotation import dcm_from_euler

REST_S = 60.0
SEEDS = range(8)


def _config(turn_deg=None):
    c = Config.preset("paper")
    if turn_deg is not None:
        c = c.replace(filter=dataclasses.replace(c.filter, mag_anchor_turn_deg=turn_deg))
    return c


@pytest.fixture(scope="module")
def rest_runs():
    """(dataset, solution with the default, solution with the anchor off) per seed."""
    runs = []
    for seed in SEEDS:
        ds = insfusion.simulate(_config(), mode="static", seed=seed, duration_s=REST_S)
        assert ds.mag.calibrated   # the simulated field without iron: the 1 uT calibrated prior
        runs.append((ds, insfusion.run(ds, _config()), insfusion.run(ds, _config(turn_deg=0.0))))
    return runs


def _yaw_bound_rad(ds, sol):
    """The bound above: |m_h| from the samples put in NED by the true attitude, sigma_b the
    calibrated hard-iron prior, sigma_psi0 the solution's own initial yaw 1-sigma."""
    e = ds.truth.euler_rad[0]
    m_n = dcm_from_euler(*e) @ ds.mag.field_b_T.mean(axis=0)
    sigma_b = _config().mag.calibrated_bias_sigma_uT * 1e-6
    sigma0 = sol.std_euler_rad[0, 2]
    return (1.0 / sigma0**2 + (m_n[0] ** 2 + m_n[1] ** 2) / sigma_b**2) ** -0.5


def test_at_rest_the_heading_sigma_stays_at_what_the_hard_iron_prior_allows(rest_runs):
    for ds, sol, _ in rest_runs:
        bound = _yaw_bound_rad(ds, sol)
        sigma = sol.std_euler_rad[:, 2]
        # the margin: the lever arm's information (< 2 %), and the prior's own
        assert sigma.min() >= 0.95 * bound, (np.degrees(sigma.min()), np.degrees(bound))


def test_at_the_estimate_the_heading_sigma_falls_below_it(rest_runs):
    """The same runs with the Jacobian at the estimate (mag_anchor_turn_deg = 0, the plain EKF):
    the bound is broken, so the test above can fail."""
    ratios = [sol_off.std_euler_rad[-1, 2] / _yaw_bound_rad(ds, sol_off) for ds, _, sol_off in rest_runs]
    assert np.median(ratios) < 0.8, ratios


def test_at_rest_the_heading_error_is_covered_by_its_sigma(rest_runs):
    """Yaw error / 1-sigma at the end of the rest over the seeds: chi-square with len(SEEDS) dof
    for a consistent filter; its 99.5 % point bounds the sum."""
    from scipy import stats
    z = []
    for ds, sol, _ in rest_runs:
        err = nav_errors(sol.trajectory, ds.truth)
        z.append(err.euler_rad[-1, 2] / sol.std_euler_rad[-1, 2])
    assert np.sum(np.square(z)) <= stats.chi2.ppf(0.995, len(z)), z
