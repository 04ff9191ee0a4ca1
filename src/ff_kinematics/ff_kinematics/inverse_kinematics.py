"""The redundancy resolution of the paper's section 2: right pseudo-inverse and null-space projector."""

from __future__ import annotations

import math

import numpy as np

from ff_kinematics.fast_linalg import cholesky_solve, rank_deficient, svd


def _as_wide_jacobian(jacobian) -> np.ndarray:
    jacobian = np.asarray(jacobian, dtype=float)
    if jacobian.ndim != 2 or jacobian.shape[0] > jacobian.shape[1]:
        raise ValueError(
            f"jacobian must be a 2-D array with no more rows than columns, got shape {jacobian.shape}"
        )
    return jacobian


def pseudo_inverse(jacobian) -> np.ndarray:
    """Right pseudo-inverse J† = J^T (J J^T)^-1, paper eq. (2).

    Exists only where J has full row rank; at a singularity (a singular value below ``RANK_TOLERANCE``
    times the largest) raise ValueError (use damped least squares).

    >>> pseudo_inverse(np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])).round(3).tolist()
    [[1.0, 0.0], [0.0, 0.5], [0.0, 0.0]]
    """
    jacobian = _as_wide_jacobian(jacobian)
    if not np.isfinite(jacobian).all():
        raise ValueError("jacobian must be finite for eq. (2)")
    if rank_deficient(jacobian):  # at RANK_TOLERANCE, not at rounding: the same verdict on every machine
        raise ValueError("J J^T is singular: the pseudo-inverse of eq. (2) does not exist here")
    # solve((J J^T), J)^T = J^T (J J^T)^-T and J J^T is symmetric.
    return np.linalg.solve(jacobian @ jacobian.T, jacobian).T


def null_space_projector(jacobian) -> np.ndarray:
    """Projector E - J† J onto the null space of J, paper eq. (3) (the operator applied to phi).

    >>> null_space_projector(np.array([[1.0, 0.0]])).tolist()
    [[0.0, 0.0], [0.0, 1.0]]
    """
    jacobian = _as_wide_jacobian(jacobian)
    return np.eye(jacobian.shape[1]) - pseudo_inverse(jacobian) @ jacobian


def null_space_basis(jacobian: np.ndarray, gram_factor: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis (n, n - 6) of the null space of a full-row-rank J (6, n): the directions the
    null-space term of (3) moves along. One direction for a 7-joint arm: a column of the projector
    E - J^T (J J^T)^-1 J (``gram_factor``: the Cholesky factor of J J^T if the caller has it), the one of
    largest norm, normalised; several: the SVD's last right singular vectors.

    >>> null_space_basis(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])).ravel().tolist()
    [0.0, 0.0, 1.0]
    """
    rows, columns = jacobian.shape
    rank_deficit = columns - rows
    if rank_deficit == 1 and gram_factor is not None:
        row_space = jacobian.T @ cholesky_solve(gram_factor, jacobian)  # J† J = E - projector
        diagonal = [1.0 - value for value in row_space.diagonal().tolist()]  # the projector's
        largest = diagonal.index(max(diagonal))
        column = -row_space[:, largest]
        column[largest] += 1.0
        return (column / math.sqrt(diagonal[largest]))[:, None]
    if rank_deficit <= 0:
        return np.zeros((columns, 0))
    _, _, right = svd(np.vstack((jacobian, np.zeros((rank_deficit, columns)))))
    return right[rows:].T
