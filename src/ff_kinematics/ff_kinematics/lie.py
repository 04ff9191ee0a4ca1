"""Runge-Kutta-Munthe-Kaas (RKMK) steps on a Lie group times a vector space.

The group part moves with a body velocity xi (g' = g xi), written g(t) = g0 exp(theta(t)); theta obeys
theta' = dexp_{-theta}^{-1}(xi) = xi + 1/2 [theta, xi] + 1/12 [theta, [theta, xi]] + ..., which an ordinary
Runge-Kutta scheme integrates in the (flat) Lie algebra. Order p needs the series up to ad^(p-2)
(Munthe-Kaas 1998), so RK4 keeps both brackets and the second-order schemes need none.
Used for the spacecraft base on SE(3) and the target's attitude on SO(3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tableau:
    """Explicit Butcher tableau (strictly lower ``matrix`` a_ij, ``weights`` b_i), dexp^-1 terms kept."""

    matrix: np.ndarray
    weights: np.ndarray
    brackets: int

    def __post_init__(self):
        object.__setattr__(self, "_nodes", tuple(self.matrix.sum(axis=1).tolist()))
        # Each stage's nonzero a_ij as (j, a_ij): the explicit schemes here have one per stage.
        terms = tuple(
            tuple((j, a) for j, a in enumerate(row[:i]) if a != 0.0)
            for i, row in enumerate(self.matrix.tolist())
        )
        object.__setattr__(self, "_terms", terms)

    @property
    def nodes(self) -> np.ndarray:
        return np.array(self._nodes)


TABLEAUS = {
    "euler": Tableau(matrix=np.zeros((1, 1)), weights=np.array([1.0]), brackets=0),
    "midpoint": Tableau(matrix=np.array([[0.0, 0.0], [0.5, 0.0]]), weights=np.array([0.0, 1.0]), brackets=0),
    "rk4": Tableau(
        matrix=np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
        weights=np.array([1, 2, 2, 1]) / 6.0,
        brackets=2,
    ),
}


def tableau(method: str) -> Tableau:
    """The tableau of ``method`` ("euler", "midpoint" or "rk4"), or ValueError."""
    try:
        return TABLEAUS[method]
    except KeyError:
        raise ValueError(f"unknown integration method {method!r}; choose from {sorted(TABLEAUS)}") from None


Field = Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]
Bracket = Callable[[np.ndarray, np.ndarray], np.ndarray]


def rkmk_step(
    field: Field, bracket: Bracket, algebra_size: int, x0: np.ndarray, dt: float, scheme: Tableau
) -> tuple[np.ndarray, np.ndarray]:
    """One RKMK step. Returns ``(theta, x1)``: the group moves to g0 exp(theta), the vector part to x1.

    ``field(theta, x, node)`` gives the body velocity and dx/dt at the stage point g0 exp(theta), x, at
    time t0 + node * dt.
    """
    stages = scheme.weights.size
    velocities = np.empty((stages, algebra_size))  # dexp^-1-corrected body velocities
    slopes = np.empty((stages, x0.size))
    theta, x = np.zeros(algebra_size), x0
    # (Frozen tuples of the nodes and of the nonzero a_ij: indexing the matrix each stage costs; summing
    # only the nonzero products gives the same numbers as the whole row's, bit for bit.)
    for stage, (node, terms) in enumerate(zip(scheme._nodes, scheme._terms, strict=True)):
        if stage:
            theta = _combination(terms, dt, velocities)
            if x0.size:
                x = x0 + _combination(terms, dt, slopes)
        velocity, slopes[stage] = field(theta, x, node)
        velocities[stage] = _dexp_inverse(bracket, theta, velocity, scheme.brackets) if stage else velocity
    weights = dt * scheme.weights
    return weights @ velocities, (x0 + weights @ slopes) if x0.size else x0


def _combination(terms: tuple[tuple[int, float], ...], dt: float, rows: np.ndarray) -> np.ndarray:
    """sum_j (dt a_j) rows[j] over a stage's nonzero ``terms`` (zero when it has none)."""
    if not terms:
        return np.zeros(rows.shape[1])
    (j, a), *rest = terms
    total = (dt * a) * rows[j]
    for j, a in rest:
        total = total + (dt * a) * rows[j]
    return total


def _dexp_inverse(bracket: Bracket, theta: np.ndarray, velocity: np.ndarray, terms: int) -> np.ndarray:
    """dexp_{-theta}^{-1}(velocity) truncated after ``terms`` brackets (0, 1 or 2)."""
    if terms == 0:
        return velocity
    once = bracket(theta, velocity)
    if terms == 1:
        return velocity + 0.5 * once
    return velocity + 0.5 * once + bracket(theta, once) / 12.0


def so3_bracket(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Lie bracket of so(3) as 3-vectors: a × b (written out: np.cross costs ~20 µs per call)."""
    ax, ay, az = a.tolist()
    bx, by, bz = b.tolist()
    return np.array((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx))


def se3_bracket(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Lie bracket of se(3) twists [v; w]: ad_a b = [w_a × v_b + v_a × w_b; w_a × w_b] (Pinocchio's cross)."""
    vx, vy, vz, wx, wy, wz = a.tolist()
    ux, uy, uz, ox, oy, oz = b.tolist()
    return np.array(
        (
            wy * uz - wz * uy + vy * oz - vz * oy,
            wz * ux - wx * uz + vz * ox - vx * oz,
            wx * uy - wy * ux + vx * oy - vy * ox,
            wy * oz - wz * oy,
            wz * ox - wx * oz,
            wx * oy - wy * ox,
        )
    )
