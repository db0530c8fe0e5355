"""Chi-square tail probabilities for 1, 2 and 3 degrees of freedom, in closed form, and the gate
with the same tail probability at another number of degrees of freedom (the measurement blocks
are 1-row heading, 3-row vector; a gate set for one carries to the other):
    Q1(x) = erfc(sqrt(x/2)),  Q2(x) = exp(-x/2),  Q3(x) = erfc(sqrt(x/2)) + sqrt(2x/pi) exp(-x/2)."""
from __future__ import annotations

import math


def tail_probability(x: float, dof: int) -> float:
    """P(X > x) for X chi-square with dof degrees of freedom (1, 2 or 3)."""
    if x <= 0.0:
        return 1.0
    if dof == 1:
        return math.erfc(math.sqrt(x / 2.0))
    if dof == 2:
        return math.exp(-x / 2.0)
    if dof == 3:
        return math.erfc(math.sqrt(x / 2.0)) + math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
    raise ValueError(f"tail_probability: dof must be 1, 2 or 3, got {dof}")


def gate_for_probability(p: float, dof: int) -> float:
    """The x with P(X > x) = p (0 < p < 1), by bisection on the monotone tail."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"gate_for_probability: p must be in (0, 1), got {p}")
    lo, hi = 0.0, 1.0
    while tail_probability(hi, dof) > p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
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
