"""Small dense linear algebra through LAPACK directly.

numpy.linalg spends ~4 µs of wrapper per call on 6×6 problems, more than the arithmetic and more than the
Pinocchio calls around it; scipy's raw LAPACK wrappers cost ~1 µs. Used on the hot paths only.
"""

from __future__ import annotations

import math
import os

import numpy as np
from scipy.linalg.lapack import dgesdd, dgesv, dgetrs, dpotrf, dpotrs

SINGLE_THREAD_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The environment that makes BLAS and LAPACK run on the calling thread only (read when they load)."""


def single_threaded_blas() -> bool:
    """BLAS and LAPACK on the calling thread, in this process (already loaded: through threadpoolctl) and in
    the processes it starts (the environment); nothing changed where the user set OPENBLAS_NUM_THREADS.
    Returns whether it limited anything.

    For the nodes, whose matrices are 6x6 to 6x13: OpenBLAS's threaded LAPACK (its dgetrs wakes a thread
    for a 6x13 solve) costs more in waking threads than in arithmetic, 19-24 µs a solve against 3.5-7.6 µs
    single-threaded beside two busy processes on 2 cores, and 0.9 ms a call in ff_teleop during the soak.
    """
    if "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    from threadpoolctl import threadpool_limits

    os.environ.update(SINGLE_THREAD_BLAS)
    threadpool_limits(1)
    return True


def solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with matrix @ x = rhs (LU with partial pivoting); ValueError if the matrix is singular."""
    _, _, solution, info = dgesv(matrix, rhs)
    if info != 0:
        raise ValueError(
            "singular matrix in a momentum solve" if info > 0 else f"dgesv argument {-info} invalid"
        )
    return solution


def factor_and_solve(matrix: np.ndarray, rhs: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """As :func:`solve`, also returning the LU factor, which :func:`solve_factored` reuses for more
    right-hand sides (bitwise the same answers as :func:`solve`: dgesv is dgetrf then dgetrs)."""
    factor, pivots, solution, info = dgesv(matrix, rhs)
    if info != 0:
        raise ValueError(
            "singular matrix in a momentum solve" if info > 0 else f"dgesv argument {-info} invalid"
        )
    return (factor, pivots), solution


def solve_factored(factor: tuple[np.ndarray, np.ndarray], rhs: np.ndarray, transposed: bool = False):
    """x with matrix @ x = rhs (or matrix.T @ x = rhs) from the LU factor of :func:`factor_and_solve`."""
    solution, info = dgetrs(factor[0], factor[1], rhs, trans=1 if transposed else 0)
    if info != 0:
        raise ValueError(f"dgetrs argument {-info} invalid")
    return solution


def svd(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin singular value decomposition ``(U, s, V^T)``, s descending; ValueError if it does not converge.

    The divide-and-conquer LAPACK routine numpy.linalg.svd calls (dgesdd), without numpy's wrapper.
    """
    left, values, right, info = dgesdd(matrix, full_matrices=0)
    if info != 0:
        raise ValueError(
            "singular value decomposition did not converge"
            if info > 0
            else f"dgesdd argument {-info} invalid"
        )
    return left, values, right


CHOLESKY_SPREAD = 1e-4
"""Smallest ratio of a Cholesky factor's diagonal (smallest over largest; about the ratio of the extreme
singular values) at which the factor is used. Below it a factor loses accuracy, and whether one exists at
all for an exactly singular matrix depends on rounding (it succeeds on one CPU's BLAS kernels and fails on
another's): there the callers take the SVD, so no verdict hangs on rounding."""

RANK_TOLERANCE = 1e-7
"""A singular value below ``RANK_TOLERANCE`` times the largest counts as zero: the matrix has lost rank.
Far above rounding (1e-16) and the 1e-9 to which section 4's singular configurations are solved, and
far below the singular values the suite works at (the planner stops at a manipulability of 1e-3, a
ratio of about 1e-3 for tecsas), so the same matrices are singular on every machine."""


def sqrt_gram_determinant(matrix: np.ndarray) -> float:
    """sqrt(det(A A^T)): the product of the Cholesky diagonal of A A^T (of the singular values near rank loss)."""
    return gram_cholesky(matrix)[1]


def gram_cholesky(matrix: np.ndarray) -> tuple[np.ndarray | None, float]:
    """(Cholesky factor of A A^T, or None near or at rank loss; sqrt(det(A A^T))).

    The factor (upper, ``U^T U = A A^T``) solves with A A^T in :func:`cholesky_solve`; the determinant's
    root is the product of its diagonal. Where A A^T is not positive definite or the factor's diagonal
    spreads more than :data:`CHOLESKY_SPREAD`, no factor, and the root is the product of A's singular values.

    >>> factor, value = gram_cholesky(np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]]))
    >>> factor.diagonal().tolist(), value
    ([2.0, 3.0], 6.0)
    >>> factor, value = gram_cholesky(np.array([[1.0, 0.0], [1.0, 0.0]]))  # rank 1: no factor, on every machine
    >>> factor is None, abs(value) < 1e-12
    (True, True)
    """
    factor = cholesky(matrix @ matrix.T)
    if factor is not None:
        value = math.prod(factor.diagonal().tolist())  # ndarray.prod costs 1 µs more on 6 numbers
    elif np.isfinite(matrix).all():
        value = math.prod(svd(matrix)[1].tolist())
    else:
        value = math.nan
    if not math.isfinite(value):
        raise ValueError("matrix must be finite")
    return factor, value


def cholesky_solve(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with (U^T U) x = rhs from an upper Cholesky factor U (:func:`gram_cholesky`, or dpotrf's)."""
    solution, info = dpotrs(factor, rhs)
    if info != 0:
        raise ValueError(f"dpotrs argument {-info} invalid")
    return solution


def cholesky(matrix: np.ndarray) -> np.ndarray | None:
    """Upper Cholesky factor of a symmetric matrix; None if it is not positive definite or too close to
    singular for the factor to be accurate (diagonal spread below :data:`CHOLESKY_SPREAD`)."""
    factor, info = dpotrf(matrix)
    if info != 0:
        return None
    diagonal = factor.diagonal().tolist()
    return factor if min(diagonal) >= CHOLESKY_SPREAD * max(diagonal) else None


def least_squares_min_norm(matrix: np.ndarray, rhs: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """A^T (A A^T + λ² E)^-1 rhs by the SVD A = U diag(s) V^T, which always exists:
    A^T U diag(1 / (s² + λ²)) U^T rhs, where at λ = 0 singular values below :data:`RANK_TOLERANCE` times
    the largest count as zero (the minimum-norm least-squares solution: A's Moore-Penrose pseudo-inverse
    applied to rhs). Formed through A^T, as the Cholesky solution is, so a zero column of A gives exactly 0.

    >>> least_squares_min_norm(np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0])).round(12).tolist()
    [1.0, 0.0]
    """
    left, values, _ = svd(matrix)
    squares = values * values + damping * damping
    kept = squares > 0.0 if damping != 0.0 else values > RANK_TOLERANCE * values[:1].max(initial=0.0)
    gains = np.divide(1.0, squares, out=np.zeros_like(values), where=kept)
    projected = left.T @ rhs
    return matrix.T @ (left @ (gains[:, None] * projected if projected.ndim == 2 else gains * projected))


def rank_deficient(matrix: np.ndarray) -> bool:
    """Whether a wide matrix has lost row rank: its smallest singular value below :data:`RANK_TOLERANCE`
    times its largest (or it is all zero).

    >>> rank_deficient(np.array([[1.0, 0.0], [0.0, 1e-12]])), rank_deficient(np.eye(2))
    (True, False)
    """
    values = svd(matrix)[1].tolist()
    return not values[0] > 0.0 or values[-1] < RANK_TOLERANCE * values[0]
