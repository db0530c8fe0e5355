"""The chi-square distribution for any number of degrees of freedom k: the tail probability, the
gate (upper quantile) for a tail probability, and a gate carried to another k with the same tail
(the measurement blocks are 1-row heading, 3-row vector; a gate set for one carries to the other).

P(X > x) = Q(k/2, x/2), the regularized upper incomplete gamma function, computed as in Numerical
Recipes (Press et al., 3rd ed., §6.2): for y = x/2 < a + 1 the series
    P(a, y) = e^-y y^a / Gamma(a + 1) * sum_n y^n / ((a + 1) ... (a + n)),  Q = 1 - P,
otherwise the continued fraction
    Q(a, y) = e^-y y^a / Gamma(a) * 1 / (y + 1 - a - 1 (1 - a) / (y + 3 - a - 2 (2 - a) / (y + 5 - a - ...))),
evaluated by the modified Lentz method. Both converge to double precision (relative 1e-15)."""
from __future__ import annotations

import math

_EPS = 1e-16
_TINY = 1e-300


def _upper_regularized_gamma(a: float, y: float) -> float:
    """Q(a, y) for a > 0, y > 0 (the module docstring)."""
    log_front = -y + a * math.log(y) - math.lgamma(a)
    if y < a + 1.0:
        term = total = 1.0 / a
        n = a
        while abs(term) > _EPS * abs(total):
            n += 1.0
            term *= y / n
            total += term
        return 1.0 - total * math.exp(log_front)
    b = y + 1.0 - a
    c, d = 1.0 / _TINY, 1.0 / b
    h = d
    i = 0
    while True:
        i += 1
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = _TINY if abs(d) < _TINY else d
        c = b + an / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        step = d * c
        h *= step
        if abs(step - 1.0) <= _EPS:
            return h * math.exp(log_front)


def tail_probability(x: float, dof: float) -> float:
    """P(X > x) for X chi-square with dof > 0 degrees of freedom."""
    if not dof > 0.0:
        raise ValueError(f"tail_probability: dof must be positive, got {dof}")
    if x <= 0.0:
        return 1.0
    return _upper_regularized_gamma(0.5 * dof, 0.5 * x)


def gate_for_probability(p: float, dof: float) -> float:
    """The x with P(X > x) = p (0 < p < 1), by bisection on the monotone tail."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"gate_for_probability: p must be in (0, 1), got {p}")
    lo, hi = 0.0, 1.0
    while tail_probability(hi, dof) > p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):   # lo and hi adjacent doubles
            break
        if tail_probability(mid, dof) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def same_tail_gate(gate: float, dof_from: int, dof_to: int) -> float:
    """The gate at dof_to with the tail probability of `gate` at dof_from; 0 (off) stays 0."""
    if gate <= 0.0:
        return 0.0
    return gate_for_probability(tail_probability(gate, dof_from), dof_to)
