"""Checked matrices and the two square-root primitives the filters are built from.

* :func:`covariance_factor` turns a covariance given by the user into a lower-triangular factor
  (``scipy.linalg.cholesky``; a semidefinite process noise is factored through ``eigh``).
* :func:`triangularize` returns a lower-triangular ``L`` with ``L Lᵀ = M Mᵀ`` for a wide
  "pre-array" ``M``: the orthogonal (QR) step of every square-root time, measurement and
  adaptation update.  No covariance is ever formed and subtracted.

The per-step code calls LAPACK's ``dgeqrf`` through :func:`scipy.linalg.get_lapack_funcs`, the
routine :func:`scipy.linalg.qr` wraps, because the wrapper's argument handling costs about 15 µs
per call against 2 µs for the routine itself on a 9-state problem.  The tests check that both
give the same factor.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = [
    "as_matrix",
    "as_vector",
    "covariance_factor",
    "lower_part",
    "triangularize",
    "triangularize_inplace",
    "triangularize_raw",
]

_GEQRF = scipy.linalg.get_lapack_funcs("geqrf", dtype=np.float64)
_LOWER_MASKS: dict[int, np.ndarray] = {}


def as_vector(value: object, name: str, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array, or raise ``ValueError`` naming ``name``.

    Parameters
    ----------
    value : array_like
        Input vector.
    name : str
        Argument name used in the error message.
    size : int, optional
        Required length.

    Returns
    -------
    numpy.ndarray
        A new float array of shape ``(size,)``.
    """
    arr = np.array(value, dtype=float)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"({size},)" if size is not None else "1-D"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def as_matrix(value: object, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array of the given shape.

    Parameters
    ----------
    value : array_like
        Input matrix.
    name : str
        Argument name used in the error message.
    shape : tuple of (int or None)
        Required shape; ``None`` leaves that dimension free.

    Returns
    -------
    numpy.ndarray
        A new C-contiguous float array.

    Raises
    ------
    ValueError
        If the array is not 2-D, has the wrong shape or a non-finite entry.
    """
    arr = np.array(value, dtype=float)
    wrong = arr.ndim != 2 or any(
        w is not None and w != s for w, s in zip(shape, arr.shape, strict=True)
    )
    if wrong:
        want = tuple("any" if w is None else w for w in shape)
        raise ValueError(f"{name} must be a 2-D array of shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return np.ascontiguousarray(arr)


def covariance_factor(
    cov: object, name: str, size: int, *, semidefinite: bool = False, rtol: float = 1e-10
) -> np.ndarray:
    """Return a lower-triangular ``L`` with ``L Lᵀ = cov`` after checking ``cov``.

    Parameters
    ----------
    cov : array_like
        Symmetric covariance of shape ``(size, size)``.
    name : str
        Argument name used in error messages.
    size : int
        Required dimension.
    semidefinite : bool, optional
        Accept a singular positive-semidefinite matrix (process noise with noise-free states).
        The factor is then ``V diag(√w)`` from ``scipy.linalg.eigh`` (square, not triangular),
        with eigenvalues in ``[-rtol·max(w), 0)`` treated as round-off and set to zero.
    rtol : float, optional
        Relative tolerance for the symmetry check and for round-off eigenvalues.

    Returns
    -------
    numpy.ndarray
        Factor of shape ``(size, size)``.

    Raises
    ------
    ValueError
        If ``cov`` is not square of the right size, not symmetric, not finite, or not positive
        definite (semidefinite when ``semidefinite=True``).
    """
    mat = as_matrix(cov, name, (size, size))
    scale = max(float(np.max(np.abs(mat))), np.finfo(float).tiny)
    if not np.allclose(mat, mat.T, rtol=0.0, atol=rtol * scale):
        raise ValueError(f"{name} must be symmetric")
    mat = 0.5 * (mat + mat.T)
    try:
        return scipy.linalg.cholesky(mat, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        if not semidefinite:
            raise ValueError(f"{name} must be positive definite") from None
    w, v = scipy.linalg.eigh(mat, check_finite=False)
    if w[0] < -rtol * max(w[-1], 0.0) or w[-1] <= 0.0:
        raise ValueError(
            f"{name} must be positive semidefinite and nonzero (eigenvalue {w[0]:.3g})"
        )
    return np.ascontiguousarray(v * np.sqrt(np.clip(w, 0.0, None)))


def triangularize(pre: np.ndarray) -> np.ndarray:
    """Return lower-triangular ``L`` (p×p) with ``L Lᵀ = pre preᵀ`` for ``pre`` of shape (p, q).

    Uses :func:`scipy.linalg.qr` on ``preᵀ`` (``preᵀ = Q R`` gives ``L = Rᵀ``); ``q ≥ p``.
    The diagonal of ``L`` may carry either sign.

    Parameters
    ----------
    pre : numpy.ndarray
        Pre-array of shape (p, q) with q ≥ p.

    Returns
    -------
    numpy.ndarray
        Lower-triangular array of shape (p, p).
    """
    p, q = pre.shape
    if q < p:
        raise ValueError(f"pre must have at least as many columns as rows, got {pre.shape}")
    r = scipy.linalg.qr(pre.T, mode="r", check_finite=False)[0]
    return np.ascontiguousarray(r[:p, :p].T)


def triangularize_raw(pre: np.ndarray) -> np.ndarray:
    """Triangularise ``pre`` (shape (p, q), q ≥ p) in place; return the raw p×p result.

    ``pre.T`` of a C-contiguous ``pre`` is Fortran-contiguous, so LAPACK ``dgeqrf`` works in
    ``pre``'s memory without a copy.  The returned view ``W`` holds ``L`` (``L Lᵀ = pre preᵀ``)
    in its lower triangle and diagonal; its strict upper triangle holds LAPACK's Householder
    vectors, so take :func:`lower_part` of any block that touches the diagonal.

    Parameters
    ----------
    pre : numpy.ndarray
        Float64 pre-array, overwritten when C-contiguous.

    Returns
    -------
    numpy.ndarray
        View of shape (p, p).
    """
    qr, _tau, _work, info = _GEQRF(pre.T, overwrite_a=1)
    if info != 0:
        raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
    return qr.T[:, : pre.shape[0]]


def lower_part(block: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Lower triangle of a square ``block`` (``np.tril`` costs ~5 µs here, this ~1 µs).

    Parameters
    ----------
    block : numpy.ndarray
        Square array.
    out : numpy.ndarray, optional
        Destination of the same shape.

    Returns
    -------
    numpy.ndarray
        ``out`` or a new array.
    """
    p = block.shape[0]
    mask = _LOWER_MASKS.get(p)
    if mask is None:
        mask = _LOWER_MASKS.setdefault(p, np.tri(p))
    return np.multiply(block, mask, out=out)


def triangularize_inplace(pre: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Fast :func:`triangularize` that destroys ``pre`` (see :func:`triangularize_raw`).

    Parameters
    ----------
    pre : numpy.ndarray
        Float64 pre-array of shape (p, q), q ≥ p, overwritten.
    out : numpy.ndarray, optional
        Destination of shape (p, p).

    Returns
    -------
    numpy.ndarray
        Lower-triangular array of shape (p, p).
    """
    return lower_part(triangularize_raw(pre), out)
