r"""Square-root Kalman filter with Sage–Husa R adaptation and a χ² innovation test.

The filter knows nothing of UAVs: it takes discrete matrices ``A, B, H, Q, R``.  The state
covariance is carried as a factor ``S`` (``P = S Sᵀ``) and the measurement noise of each
measurement group as a factor ``Sr_g`` (``R_g = Sr_g Sr_gᵀ``).  Every update is an orthogonal
triangularisation of a pre-array (:func:`fsigc.estimation.linalg.triangularize_inplace`); no
covariance is ever formed and subtracted, so ``P`` and ``R`` stay positive semidefinite by
construction.

Updates
-------
Time update (``predict``) with the control input ``u``:

.. math::

    x^- = A x + B u, \qquad
    \begin{bmatrix} A S & S_Q \end{bmatrix} \Theta = \begin{bmatrix} S^- & 0 \end{bmatrix}.

Measurement update (``update``), one group ``g`` of measurements at a time (valid because
``R`` is block-diagonal over the groups), with only the finite entries ``f`` of ``z_g``:

.. math::

    \begin{bmatrix} S_{r,g}[f,:] & H_f S^- \\ 0 & S^- \end{bmatrix} \Theta =
    \begin{bmatrix} S_e & 0 \\ \bar K & S^+ \end{bmatrix}, \qquad
    e = S_e^{-1} (z_f - H_f x^-), \qquad x^+ = x^- + \bar K e,

with ``S_e S_eᵀ`` the innovation covariance, ``K = \bar K S_e^{-1}`` the Kalman gain and
``d² = eᵀe`` the squared Mahalanobis distance of the innovation.

Robust adjustment
-----------------
If ``d² > χ²_{1-α}(n_f)`` the group's measurement is flagged as an outlier.  With
``robust="inflate"`` (default when robust) the update is redone with ``R_g`` scaled by
``λ = d² / χ²_{1-α}`` (a bounded-influence, Huber-like down-weighting); with ``"reject"`` the group
is not used at all.  A flagged measurement never feeds the adaptation.  After
``max_consecutive_outliers`` flagged samples of one group in a row the filter concludes that its
state, not the sensor, is wrong (a jump of the truth, a re-acquired fix, a diverged estimate):
it inflates the whole covariance by ``λ = d² / χ²_{1-α}`` (``S ← √λ S``), accepts the sample
with ``R_g`` as it is, and does not adapt ``R`` from it.  The sample's ``d²`` against the inflated
prior, ``νᵀ (λ H P Hᵀ + R_g)⁻¹ ν``, lies between ``χ²_{1-α}`` (reached when ``H P Hᵀ ≫ R_g``)
and ``d²`` (when ``H P Hᵀ ≪ R_g``): the sample is not made consistent, but the gain now trusts it
(``make_uav_filter(0.02)`` converged, its position fix jumping by 8 m: ``λ ≈ 1400``, the sample
stays at about 40 times the threshold and the position gain is about 0.96).  Without this the
filter would lock the sensor out for ever (the tests show both).  With independent outliers of
probability 5 % a run of 10 happens with probability 1e-13 per sample.

Sage–Husa adaptation
--------------------
For each group that was complete (no NaN) and accepted, with forgetting factor ``b``,

.. math::

    d_k = \frac{1-b}{1-b^{k+1}}, \qquad
    R_{g,k} = (1-d_k) R_{g,k-1}
              + d_k \left( \varepsilon \varepsilon^\top + H_g P^+ H_g^\top \right),

where ``ε = z_g − H_g x⁺`` is the post-fit residual and ``k`` counts that group's adaptations
from 0.  This is the residual form of the Sage–Husa moment estimate: for a consistent filter
``E[εεᵀ] = R − H P⁺ Hᵀ``, so the bracket is an unbiased sample of ``R`` — and it is a sum of
positive semidefinite terms.  ``R_g`` is therefore carried as a factor and updated by one
triangularisation of ``[√(1−d) Sr_g, √d ε, √d H_g S⁺]``; it never needs a projection onto the
positive-definite cone (the textbook innovation form ``ννᵀ − H P⁻ Hᵀ`` subtracts and does).
A floor ``F = r_floor · R_g,0`` is added to every sample (one more block ``√d S_F`` in the
pre-array), so ``R_g ⪰ F`` from the first adaptation on, at the cost of a known bias ``+F``
(1e-6 of the initial ``R`` by default).  Without it a noise-free sensor drives ``R`` towards
zero (``εεᵀ + H P⁺ Hᵀ`` then stays below ``R``).

Two properties of this estimator to keep in mind:

* ``d_0 = 1``: the first complete, accepted sample of a group replaces the initial ``R_g``;
  the initial value only shapes the first gain and the innovation tests before it.  A 10×
  wrong initial ``R`` is therefore corrected at once; the harder case, a 10× change of the
  sensor's noise in a converged filter, is tracked with a time constant of ``1/(1−b)``
  samples (both are tested).
* The sample is unbiased only when the filter's ``P`` is right, i.e. when ``Q`` is right.  A
  ``Q`` that is too large (the filter expects more unmodelled motion than there is) biases the
  adapted ``R`` low, most on the channel whose prior uncertainty is largest relative to ``R``.

``Q`` is not adapted: adapting ``Q`` and ``R`` together from the same innovations is not
identifiable in general, and the disturbance state already absorbs slow model errors.

Failures
--------
``P = S Sᵀ`` and every ``R_g`` are positive semidefinite by construction, so "losing
definiteness" can only mean a non-finite or singular factor.  A non-finite state or factor
(a diverging model, an overflowing input) raises ``FloatingPointError`` at the step that
produced it; a singular innovation factor (an adapted ``R`` that collapsed with a singular
``H P Hᵀ``) raises ``FloatingPointError`` naming ``R``.  Input errors raise ``ValueError``
naming the argument and leave the filter unchanged.

References
----------
A. P. Sage and G. W. Husa, "Adaptive filtering with unknown prior statistics", Proc. Joint
Automatic Control Conference, 1969.
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.stats

from fsigc.estimation.linalg import (
    as_matrix,
    as_vector,
    covariance_factor,
    lower_part,
    triangularize_raw,
)

__all__ = ["ROBUST_MODES", "SquareRootKalmanFilter", "UpdateResult"]

ROBUST_MODES = ("inflate", "reject")
KERNELS = ("auto", "compiled", "numpy")

#: Whether ``kernel="auto"`` uses the compiled all-groups step (:mod:`.srkf_compiled`).
_AUTO_COMPILED = True
_warned_build = False

_TRTRS = scipy.linalg.get_lapack_funcs("trtrs", dtype=np.float64)
_GEQRF = scipy.linalg.get_lapack_funcs("geqrf", dtype=np.float64)


@dataclass(frozen=True)
class UpdateResult:
    """Outcome of one measurement update.

    Attributes
    ----------
    used : numpy.ndarray
        Boolean, shape (m,): entries that entered the state (finite and not rejected;
        an inflated outlier counts as used).
    outlier : numpy.ndarray
        Boolean, shape (m,): entries of groups flagged by the innovation test.
    nis : numpy.ndarray
        Normalised innovation squared ``d²`` per group, shape (n_groups,); NaN for a group
        without a finite entry.
    reset : numpy.ndarray
        Boolean (n_groups,): the group ended a run of ``max_consecutive_outliers`` flagged
        samples and its sample was accepted after inflating ``P`` (module notes).
    """

    used: np.ndarray
    outlier: np.ndarray
    nis: np.ndarray
    reset: np.ndarray


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous increasing range (views instead of copies)."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


class _Group:
    """One block of measurements sharing a noise factor, a χ² test and an adaptation counter."""

    __slots__ = (
        "H",
        "bpow",
        "consecutive",
        "idx",
        "m",
        "n_adapted",
        "pre",
        "pre_adapt",
        "rows",
        "sel",
        "sr",
        "sr_floor",
        "threshold",
    )

    def __init__(self, idx: np.ndarray, H: np.ndarray, sr: np.ndarray, n: int, alpha: float):
        m = idx.size
        self.m = m
        self.idx = idx
        self.sel = _as_slice(idx)  # where the group sits in z
        self.H = np.ascontiguousarray(H[idx])
        # when H_g only picks states (rows of the identity), H_g M is a row selection of M
        self.rows = _picked_states(self.H)
        self.sr = sr
        self.pre = np.empty((m + n, m + n))
        self.pre_adapt = np.empty((m, m + 1 + n + m))
        self.sr_floor = np.zeros((m, m))
        # threshold[j]: χ² quantile for j finite entries (index 0 unused)
        self.threshold = np.concatenate(
            ([np.inf], scipy.stats.chi2.ppf(1.0 - alpha, np.arange(1, m + 1)))
        )
        self.n_adapted = 0
        self.bpow = 1.0
        self.consecutive = 0


class _JointPlan:
    """Buffers of the one-shot predict + update for one set of complete groups."""

    __slots__ = ("groups", "hp", "hsq", "keys", "m", "offsets", "pre", "rows", "template", "zsel")

    def __init__(self, groups: list[_Group], kf: SquareRootKalmanFilter):
        self.groups = groups
        self.keys = [kf._groups.index(g) for g in groups]
        sizes = [g.m for g in groups]
        self.offsets = list(np.cumsum([0, *sizes[:-1]]))
        self.m = sum(sizes)
        idx = np.concatenate([g.idx for g in groups])
        self.zsel = _as_slice(idx)
        self.hp = np.ascontiguousarray(kf._H[idx])
        self.rows = _picked_states(self.hp)
        self.hsq = self.hp @ kf._sq
        n, nq = kf._n, kf._sq.shape[1]
        mp = self.m
        self.pre = np.empty((mp + n, mp + n + nq))
        # constant parts of the pre-array (zeros, S_Q, H_p S_Q), copied in one operation
        self.template = np.zeros_like(self.pre)
        self.template[mp:, mp + n :] = kf._sq
        self.template[:mp, mp + n :] = self.hsq


class _FullStep:
    """Constant blocks and buffers of the all-groups step (:func:`_full_step_function`).

    Used when every group is present, the groups are contiguous ranges of ``z`` in order and
    ``H`` picks a contiguous range of states (``H x = x[rows]``), the closed loop's case.  Both
    pre-arrays keep their constant blocks (zeros, ``H S_Q``, ``S_Q``, the adaptation floor)
    between steps: ``dgeqrf`` works on a copy (``overwrite_a=0``; the C-contiguous pre-array's
    transpose is Fortran-ordered, so the copy is a plain memcpy).  Matrix-vector products use
    ``np.dot``, which for these sizes costs about half of ``np.matmul``.
    """

    __slots__ = (
        "a_sr",
        "ab",
        "blocks",
        "bounds",
        "c_rows",
        "eps_blocks",
        "h_s_blocks",
        "hs_blocks",
        "hx_blocks",
        "kx",
        "la",
        "lwork",
        "lwork_adapt",
        "pre",
        "pre_adapt",
        "pre_adapt_t",
        "pre_as",
        "pre_sr",
        "pre_t",
        "rows",
        "sd_rows",
        "thresholds",
        "tri_m",
        "tri_n",
        "xm",
    )

    def __init__(self, kf: SquareRootKalmanFilter, rows: slice):
        m, n, nq = kf._m, kf._n, kf._sq.shape[1]
        groups = kf._groups
        ng = len(groups)
        self.rows = rows
        a = kf._A
        self.la = np.ascontiguousarray(np.vstack((a[rows], a)))  # [H A; A]
        self.ab = a if kf._B is None else np.ascontiguousarray(np.hstack((a, kf._B)))
        # joint pre-array [[Sr, H A S, H S_Q], [0, A S, S_Q]]
        self.pre = np.zeros((m + n, m + n + nq))
        self.pre[:m, m + n :] = kf._sq[rows]
        self.pre[m:, m + n :] = kf._sq
        self.pre_t = self.pre.T  # Fortran-ordered, as dgeqrf takes it
        self.lwork = 3 * (m + n)  # scipy's default workspace for dgeqrf
        self.pre_sr = self.pre[:m, :m]
        self.pre_as = self.pre[:, m : m + n]
        self.xm = np.empty(n)  # predicted state
        self.kx = np.empty(n)  # K̄ e
        self.tri_m, self.tri_n = np.tri(m), np.tri(n)
        self.thresholds = [float(g.threshold[g.m]) for g in groups]
        self.bounds = [(g.sel.start, g.sel.stop) for g in groups]
        # adaptation pre-array [c Sr, ε (one column per group), H_g S (block-diagonal), S_F];
        # blocks: per group (its ε column, its z slice, H_g x, its H_g S block, H_g S) as views
        width = m + ng + ng * n + m
        self.pre_adapt = np.zeros((m, width))
        self.blocks = []
        first = rows.start
        for j, g in enumerate(groups):
            picked = slice(first + g.sel.start, first + g.sel.stop)
            self.pre_adapt[g.sel, m + ng + ng * n :][:, g.sel] = g.sr_floor
            self.blocks.append(
                (
                    self.pre_adapt[g.sel, m + j],
                    g.sel,
                    kf._x[picked],
                    self.pre_adapt[g.sel, m + ng + j * n : m + ng + (j + 1) * n],
                    kf._S[picked],
                )
            )
        self.pre_adapt_t = self.pre_adapt.T
        self.lwork_adapt = 3 * m
        # with equal group sizes g_m, the ε entries (row i, column m + i // g_m) and the H_g S
        # blocks of pre_adapt are regular strided views: one operation fills each
        self.eps_blocks = self.hx_blocks = self.hs_blocks = self.h_s_blocks = None
        gm = groups[0].m
        if all(g.m == gm for g in groups):
            step, item = self.pre_adapt.strides[0], self.pre_adapt.itemsize
            self.eps_blocks = np.lib.stride_tricks.as_strided(
                self.pre_adapt[0, m:], shape=(ng, gm), strides=(gm * step + item, step)
            )
            self.hs_blocks = np.lib.stride_tricks.as_strided(
                self.pre_adapt[0, m + ng :],
                shape=(ng, gm, n),
                strides=(gm * step + n * item, step, item),
            )
            self.hx_blocks = kf._x[rows].reshape(ng, gm)
            self.h_s_blocks = kf._S[rows].reshape(ng, gm, n)
            if not (
                np.shares_memory(self.hx_blocks, kf._x) and np.shares_memory(self.h_s_blocks, kf._S)
            ):
                self.eps_blocks = None  # reshape copied: use the per-group loop
        self.a_sr = self.pre_adapt[:, :m]
        self.c_rows = np.empty((m, 1))  # per-row scales when the groups' counters differ
        self.sd_rows = np.empty((m, 1))


def _full_step_function(
    kf: SquareRootKalmanFilter, fs: _FullStep
) -> Callable[[np.ndarray, np.ndarray | None], list[float] | None]:
    """Build ``step(z, u)``: predict + update + adaptation of every group (see :class:`_FullStep`).

    ``step`` returns the per-group ``d²``, or ``None`` (state untouched) when the innovation
    test flags a group.  It equals :meth:`SquareRootKalmanFilter._joint_step` followed by
    :meth:`SquareRootKalmanFilter._adapt` of each group, the adaptation done in one QR of the
    block-diagonal pre-array (the triangular factor of a block-diagonal pre-array is
    block-diagonal: Householder reflections of one block's columns are zero on the other
    blocks' rows).  The filter's arrays are updated in place, never rebound, so the closure
    holds them (and the numpy functions) as cell variables: the step runs about 60 attribute
    look-ups fewer.  LAPACK and ``out`` arguments go by position (keywords cost about 0.3 µs a
    call here).
    """
    dot, add, multiply, subtract, matmul = np.dot, np.add, np.multiply, np.subtract, np.matmul
    sqrt, isfinite, mul = math.sqrt, math.isfinite, operator.mul
    m, n = kf._m, kf._n
    x, xu, u_in, S, sr_all = kf._x, kf._xu, kf._u, kf._S, kf._sr_all
    groups, robust, adaptive, b = kf._groups, kf._robust is not None, kf._adaptive, kf._b
    ab, la, rows, xm_out, kx = fs.ab, fs.la, fs.rows, fs.xm, fs.kx
    pre_sr, pre_as, pre_t, lwork = fs.pre_sr, fs.pre_as, fs.pre_t, fs.lwork
    bounds, thresholds, tri_m, tri_n = fs.bounds, fs.thresholds, fs.tri_m, fs.tri_n
    a_sr, pre_adapt_t, lwork_adapt = fs.a_sr, fs.pre_adapt_t, fs.lwork_adapt
    eps_blocks, hx_blocks, hs_blocks, h_s_blocks = (
        fs.eps_blocks,
        fs.hx_blocks,
        fs.hs_blocks,
        fs.h_s_blocks,
    )
    blocks, c_rows, sd_rows = fs.blocks, fs.c_rows, fs.sd_rows
    first = groups[0]
    eps_shape = None if eps_blocks is None else eps_blocks.shape
    singular = "innovation covariance factor is singular: R has lost definiteness"

    def step(z: np.ndarray, u: np.ndarray | None) -> list[float] | None:
        if u is not None:
            u_in[:] = u
        xm = dot(ab, xu, xm_out)  # x⁻ = A x + B u
        innovation = z - xm[rows]
        pre_sr[...] = sr_all
        matmul(la, S, out=pre_as)  # [H A S; A S]
        # on a copy (overwrite_a=0): the constant blocks of the pre-array stay
        qr, _tau, _work, info = _GEQRF(pre_t, lwork, 0)
        if info:
            raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
        raw = qr.T
        e, info = _TRTRS(raw[:m, :m], innovation, 1)
        if info:
            raise FloatingPointError(singular)
        el = e.tolist()
        nis = []
        for lo, hi in bounds:
            seg = el[lo:hi]
            nis.append(sum(map(mul, seg, seg)))
        if robust:
            for d2, threshold in zip(nis, thresholds, strict=True):
                if d2 > threshold:
                    return None
        add(xm, dot(raw[m:, :m], e, kx), x)
        multiply(raw[m:, m : m + n], tri_n, S)
        for g in groups:
            g.consecutive = 0
        if adaptive:
            bpow = first.bpow * b
            same = True
            for g in groups:
                g.bpow *= b
                g.n_adapted += 1
                same = same and g.bpow == bpow
            if same:  # every group adapted equally often: scalar scales
                d = (1.0 - b) / (1.0 - bpow)
                c: float | np.ndarray = sqrt((1.0 - d) / d)
                sd: float | np.ndarray = sqrt(d)
            else:
                c, sd = c_rows, sd_rows
                for g in groups:
                    d = (1.0 - b) / (1.0 - g.bpow)
                    c_rows[g.sel] = sqrt((1.0 - d) / d)
                    sd_rows[g.sel] = sqrt(d)
            # tria([√(1−d) Sr, √d ε, √d H S, √d S_F]) = √d · tria([√((1−d)/d) Sr, ε, H S, S_F])
            multiply(sr_all, c, a_sr)
            # the group blocks of ε and H_g S (their zero blocks stay, like the floor)
            if eps_blocks is not None:  # groups of one size: strided views of all blocks
                subtract(z.reshape(eps_shape), hx_blocks, eps_blocks)
                hs_blocks[...] = h_s_blocks
            else:
                for eps, zsel, hx, hs, h_s in blocks:
                    subtract(z[zsel], hx, eps)
                    hs[...] = h_s
            qr, _tau, _work, info = _GEQRF(pre_adapt_t, lwork_adapt, 0)
            if info:
                raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
            multiply(qr.T[:, :m], tri_m, sr_all)
            multiply(sr_all, sd, sr_all)
        if not (isfinite(S[-1, -1]) and isfinite(sum(x.tolist()))):  # as _check_finite
            kf._check_finite()
        return nis

    return step


def _picked_states(h: np.ndarray) -> slice | np.ndarray | None:
    """States picked by ``h`` when its rows are rows of the identity (``h x = x[rows]``)."""
    cols = np.flatnonzero(h.any(axis=0))
    if cols.size == h.shape[0] and np.array_equal(h[:, cols], np.eye(h.shape[0])):
        return _as_slice(cols)
    return None


class SquareRootKalmanFilter:
    """Linear Kalman filter in square-root (Cholesky-factor) form.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete state transition.
    B : array_like, shape (n, p) or None
        Discrete input matrix (``None``: no input).
    H : array_like, shape (m, n)
        Measurement matrix.
    Q : array_like, shape (n, n)
        Discrete process-noise covariance, symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Measurement-noise covariance, symmetric positive definite, block-diagonal over
        ``groups``.  With ``adaptive=True`` this is the initial guess.
    x0 : array_like, shape (n,)
        Initial state estimate.
    P0 : array_like, shape (n, n)
        Initial covariance, symmetric positive definite.
    groups : sequence of sequence of int, optional
        Partition of ``range(m)`` into measurement groups (e.g. one per sensor).  Each group has
        its own χ² test and adaptation counter; a group is adapted only when all its entries
        are present.  Default: one group holding all measurements.
    adaptive : bool, optional
        Adapt ``R`` by the Sage–Husa rule (module notes).  Default ``False``.
    forgetting : float, optional
        Sage–Husa forgetting factor ``b``, ``0 < b < 1``; the memory is about ``1/(1−b)``
        samples of a group.  Default 0.99.
    robust : {None, "inflate", "reject"}, optional
        Innovation-test action for outliers (module notes).  Default ``None`` (no test).
    significance : float, optional
        False-alarm probability ``α`` of the χ² test per group sample, ``0 < α < 1``.
        Default 1e-3.
    max_consecutive_outliers : int or None, optional
        After this many flagged samples of a group in a row the next one is accepted after
        inflating ``P`` (module notes).  ``None``: never.  Default 10.
    r_floor : float, optional
        Lower bound of the adapted ``R`` as a fraction of the initial one, ``0 ≤ r_floor < 1``
        (module notes).  Default 1e-6.
    kernel : {"auto", "compiled", "numpy"}, optional
        Implementation of the all-groups step (every group present, groups consecutive
        ranges of ``z``, ``H`` picking a range of states): ``"compiled"`` the C step of
        :mod:`fsigc.estimation.srkf_compiled` (an error if it does not apply or cannot be
        built), ``"numpy"`` the numpy step, ``"auto"`` the compiled one where it applies and
        builds (a warning, once, if the build fails), else numpy.  Both give the same
        results to rounding.  Default ``"auto"``.

    Notes
    -----
    ``step(z, u)`` = ``predict(u)`` then ``update(z)``: ``u`` is the input applied over the
    period that ends at the time of ``z``.  NaN entries of ``z`` are missing measurements.
    """

    def __init__(
        self,
        A: object,
        B: object | None,
        H: object,
        Q: object,
        R: object,
        x0: object,
        P0: object,
        *,
        groups: Sequence[Sequence[int]] | None = None,
        adaptive: bool = False,
        forgetting: float = 0.99,
        robust: str | None = None,
        significance: float = 1e-3,
        max_consecutive_outliers: int | None = 10,
        r_floor: float = 1e-6,
        kernel: str = "auto",
    ) -> None:
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        self._A = as_matrix(A, "A", (None, None))
        n = self._A.shape[0]
        if self._A.shape != (n, n):
            raise ValueError(f"A must be square, got shape {self._A.shape}")
        self._B = None if B is None else as_matrix(B, "B", (n, None))
        self._H = as_matrix(H, "H", (None, n))
        m = self._H.shape[0]
        if m == 0:
            raise ValueError("H must have at least one row")
        self._sq = covariance_factor(Q, "Q", n, semidefinite=True)
        r_full = as_matrix(R, "R", (None, None))
        if r_full.shape != (m, m):
            raise ValueError(f"R must have shape ({m}, {m}) to match H, got {r_full.shape}")
        if not 0.0 < forgetting < 1.0:
            raise ValueError(f"forgetting must lie in (0, 1), got {forgetting}")
        if not 0.0 < significance < 1.0:
            raise ValueError(f"significance must lie in (0, 1), got {significance}")
        if robust is not None and robust not in ROBUST_MODES:
            raise ValueError(f"robust must be None or one of {ROBUST_MODES}, got {robust!r}")
        if max_consecutive_outliers is not None and (
            int(max_consecutive_outliers) != max_consecutive_outliers
            or max_consecutive_outliers < 1
        ):
            raise ValueError(
                f"max_consecutive_outliers must be a positive integer or None, "
                f"got {max_consecutive_outliers}"
            )
        self._groups = self._make_groups(groups, self._H, m, n, r_full, significance)
        self._adaptive = bool(adaptive)
        self._b = float(forgetting)
        self._robust = robust
        self._max_consecutive = max_consecutive_outliers
        if not (math.isfinite(r_floor) and 0.0 <= r_floor < 1.0):
            raise ValueError(f"r_floor must lie in [0, 1), got {r_floor}")
        for g in self._groups:
            g.sr_floor = math.sqrt(r_floor) * g.sr
        # the factors of contiguous groups live in one block-diagonal array (views), so that
        # a step with every group present fills and adapts them with single operations
        self._n, self._m = n, m
        self._sr_all = np.zeros((m, m))
        for g in self._groups:
            if isinstance(g.sel, slice):
                self._sr_all[g.sel, g.sel] = g.sr
                g.sr = self._sr_all[g.sel, g.sel]
        # every group's factor is a block of _sr_all (the groups are ranges of z)
        self._sr_all_complete = all(isinstance(g.sel, slice) for g in self._groups)
        self._S = np.zeros((n, n))
        self._pre_time = np.empty((n, n + self._sq.shape[1]))
        # the state and the input side by side: x⁻ = [A B] [x; u] is one product
        self._xu = np.zeros(n + (0 if self._B is None else self._B.shape[1]))
        self._x = self._xu[:n]
        self._u = self._xu[n:]
        self._all_groups = tuple(range(len(self._groups)))
        self._all_used = np.ones(m, dtype=bool)
        self._z_shape = (m,)
        self._u_shape = None if self._B is None else (self._B.shape[1],)
        self._no_reset = np.zeros(len(self._groups), dtype=bool)
        self._plans: dict[tuple[int, ...], _JointPlan] = {}
        self._full_step = self._make_full_step()
        self._kernel = "numpy"
        self._numpy_full_step = self._full_step
        self.reset(x0, P0)
        self._select_kernel(kernel)

    def _select_kernel(self, kernel: str) -> None:
        """Put the compiled all-groups step in place of the numpy one (``kernel`` option)."""
        global _warned_build
        if kernel == "numpy" or (kernel == "auto" and not _AUTO_COMPILED):
            return
        if self._full_step is None:
            if kernel == "compiled":
                raise ValueError(
                    "kernel='compiled' needs groups that are consecutive ranges of z in order "
                    "and an H that picks a range of states"
                )
            return
        from fsigc.estimation.srkf_compiled import CompiledStepError, compiled_full_step

        try:
            self._full_step = compiled_full_step(self, self._numpy_full_step)
        except CompiledStepError as exc:
            if kernel == "compiled":
                raise
            if not _warned_build:
                _warned_build = True
                warnings.warn(
                    f"the compiled filter step is unavailable, using numpy: {exc}",
                    RuntimeWarning,
                    stacklevel=3,
                )
            return
        self._kernel = "compiled"

    @property
    def kernel(self) -> str:
        """Implementation of the all-groups step in use: ``"compiled"`` or ``"numpy"``."""
        return self._kernel

    def _make_full_step(
        self,
    ) -> Callable[[np.ndarray, np.ndarray | None], list[float] | None] | None:
        """The fast all-groups step (:func:`_full_step_function`), or ``None`` (not applicable)."""
        idx = np.concatenate([g.idx for g in self._groups])
        rows = _picked_states(self._H)
        contiguous = np.array_equal(idx, np.arange(self._m)) and all(
            isinstance(g.sel, slice) for g in self._groups
        )
        if not (contiguous and isinstance(rows, slice)):  # H must pick a range of states
            return None
        return _full_step_function(self, _FullStep(self, rows))

    @staticmethod
    def _make_groups(
        groups: Sequence[Sequence[int]] | None,
        H: np.ndarray,
        m: int,
        n: int,
        r_full: np.ndarray,
        alpha: float,
    ) -> list[_Group]:
        if groups is None:
            index_sets = [np.arange(m)]
        else:
            index_sets = [np.asarray(g, dtype=int).ravel() for g in groups]
            flat = np.concatenate(index_sets) if index_sets else np.array([], dtype=int)
            if any(g.size == 0 for g in index_sets) or np.sort(flat).tolist() != list(range(m)):
                raise ValueError(f"groups must partition range({m}) into non-empty groups")
        owner = np.empty(m, dtype=int)
        for j, g in enumerate(index_sets):
            owner[g] = j
        scale = max(float(np.max(np.abs(r_full))), np.finfo(float).tiny)
        if np.any(np.abs(r_full[owner[:, None] != owner[None, :]]) > 1e-12 * scale):
            raise ValueError("R must be block-diagonal over groups (no cross-group covariance)")
        out = []
        for j, g in enumerate(index_sets):
            sr = covariance_factor(r_full[np.ix_(g, g)], f"R (group {j})", g.size)
            out.append(_Group(g, H, sr, n, alpha))
        return out

    # ------------------------------------------------------------------ state access
    def __deepcopy__(self, memo: dict) -> SquareRootKalmanFilter:
        # the fast step (numpy closure or compiled) is bound to this filter's own arrays: a
        # copy would step the original's state, so copying is refused with the way out
        raise TypeError(
            "SquareRootKalmanFilter cannot be copied (its step is bound to its own arrays): "
            "build a new filter with the same arguments and reset() it"
        )

    def __reduce__(self) -> Any:
        raise TypeError(
            "SquareRootKalmanFilter cannot be pickled (its step is bound to its own arrays): "
            "build a new filter with the same arguments in the other process"
        )

    def reset(self, x0: object, P0: object) -> None:
        """Restart from ``x0``, ``P0`` (keeps the adapted ``R`` and its counters).

        Parameters
        ----------
        x0 : array_like, shape (n,)
            State estimate.
        P0 : array_like, shape (n, n)
            Covariance, symmetric positive definite.
        """
        x = as_vector(x0, "x0", self._n)
        factor = covariance_factor(P0, "P0", self._n)
        self._x[:] = x
        self._S[:] = factor

    @property
    def n(self) -> int:
        """State dimension."""
        return self._n

    @property
    def m(self) -> int:
        """Measurement dimension."""
        return self._m

    @property
    def x(self) -> np.ndarray:
        """Current state estimate (copy), shape (n,)."""
        return self._x.copy()

    @property
    def S(self) -> np.ndarray:
        """Lower-triangular covariance factor (copy), ``P = S Sᵀ``."""
        return self._S.copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance ``S Sᵀ``, shape (n, n)."""
        return self._S @ self._S.T

    def covariance_diagonal(self) -> np.ndarray:
        """Diagonal of ``P`` (row norms of ``S``), shape (n,)."""
        return np.einsum("ij,ij->i", self._S, self._S)

    @property
    def R(self) -> np.ndarray:
        """Current (adapted) measurement-noise covariance, shape (m, m)."""
        out = np.zeros((self._m, self._m))
        for g in self._groups:
            out[np.ix_(g.idx, g.idx)] = g.sr @ g.sr.T
        return out

    def r_diagonal(self) -> np.ndarray:
        """Diagonal of the current ``R`` (row norms of its factor), shape (m,)."""
        if self._sr_all_complete:
            return np.einsum("ij,ij->i", self._sr_all, self._sr_all)
        out = np.empty(self._m)
        for g in self._groups:
            out[g.sel] = np.einsum("ij,ij->i", g.sr, g.sr)
        return out

    # ------------------------------------------------------------------ updates
    def predict(self, u: object | None = None) -> None:
        """Time update ``x ← A x + B u``, ``S ← tria([A S, S_Q])``.

        Parameters
        ----------
        u : array_like, shape (p,), optional
            Input applied over the coming period; required iff ``B`` was given.
        """
        self._predict(self._check_u(u))

    def update(self, z: object) -> UpdateResult:
        """Measurement update with ``z`` (NaN entries are missing).

        Groups are processed one after the other (valid because ``R`` is block-diagonal over
        them); ``R`` is adapted once all groups are done.

        Parameters
        ----------
        z : array_like, shape (m,)
            Measurement; NaN marks a missing entry, ``±inf`` is an error.

        Returns
        -------
        UpdateResult
            Which entries were used and flagged, and the per-group ``d²``.
        """
        z, finite, all_finite = self._check_z(z)
        return UpdateResult(*self._sequential_update(z, finite, all_finite))

    def step(self, z: object, u: object | None = None) -> UpdateResult:
        """``predict(u)`` then ``update(z)`` (same result, computed faster).

        When every group of ``z`` is either complete or absent, prediction and update are one
        triangularisation of ``[[Sr_p, H_p A S, H_p S_Q], [0, A S, S_Q]]`` for the present
        groups ``p``.  If the innovation test flags any group, that result is discarded and the
        step is redone as ``predict`` + ``update``, so the two ways always agree.  When every
        group is present, the groups are ranges of ``z`` in order and ``H`` picks a range of
        states (the UAV filter), the step, its adaptation of ``R`` (one QR for all groups) and
        the input checks run on preallocated arrays whose constant blocks are written once
        (:func:`_full_step_function`); a non-finite ``z`` or ``u`` is detected by one sum and
        then takes the checked path.

        Parameters
        ----------
        z : array_like, shape (m,)
            Measurement; NaN entries are missing.
        u : array_like, shape (p,), optional
            Input applied over the period that ends at the time of ``z``.

        Returns
        -------
        UpdateResult
            As :meth:`update`.
        """
        return UpdateResult(*self._step(z, u))

    def _step(
        self, z: object, u: object | None, diagnostics: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """:meth:`step` returning the fields of :class:`UpdateResult` as a tuple.

        With ``diagnostics=False`` the fast path skips building them and returns ``None``.
        """
        # one sum tells "all finite" (an overflowing sum just takes the long way)
        if u is not None:
            u = np.asarray(u, dtype=float)
        if u is None or u.shape != self._u_shape or not math.isfinite(sum(u.tolist())):
            u = self._check_u(u)
        z = np.asarray(z, dtype=float)
        if z.shape != self._z_shape:
            raise ValueError(f"z must have shape ({self._m},), got {z.shape}")
        if math.isfinite(sum(z.tolist())):
            finite, all_finite = None, True
        else:
            z, finite, all_finite = self._check_z(z)
        if all_finite:
            key: tuple[int, ...] | None = self._all_groups
        else:
            key = ()
            for j, g in enumerate(self._groups):
                nf = int(np.count_nonzero(finite[g.sel]))
                if nf == g.m:
                    key += (j,)
                elif nf:
                    key = None  # a partly present group: take the general path
                    break
        if key == self._all_groups and self._full_step is not None:
            nis = self._full_step(z, u)
            if nis is not None:
                if not diagnostics:
                    return None
                m = self._m
                return (
                    self._all_used.copy(),
                    np.zeros(m, dtype=bool),
                    np.array(nis),
                    self._no_reset.copy(),
                )
        elif key:
            result = self._joint_step(z, u, key)
            if result is not None:
                return result
        self._predict(u)
        return self._sequential_update(z, finite, all_finite)

    def _check_u(self, u: object | None) -> np.ndarray | None:
        if self._B is None:
            if u is not None:
                raise ValueError("u must be None: the filter has no input matrix B")
            return None
        if u is None:
            raise ValueError("u is required: the filter has an input matrix B")
        u = np.asarray(u, dtype=float)
        if u.shape != (self._B.shape[1],):
            raise ValueError(f"u must have shape ({self._B.shape[1]},), got {u.shape}")
        if not math.isfinite(sum(u.tolist())) and not np.isfinite(u).all():
            raise ValueError(f"u must be finite, got {u}")
        return u

    def _check_z(self, z: object) -> tuple[np.ndarray, np.ndarray, bool]:
        z = np.asarray(z, dtype=float)
        if z.shape != (self._m,):
            raise ValueError(f"z must have shape ({self._m},), got {z.shape}")
        finite = np.isfinite(z)
        all_finite = bool(finite.all())
        if not all_finite and np.isinf(z).any():
            raise ValueError(f"z must be finite or NaN (missing), got {z}")
        return z, finite, all_finite

    def _predict(self, u: np.ndarray | None) -> None:
        x = self._A @ self._x
        if u is not None:
            x += self._B @ u
        n = self._n
        pre = self._pre_time
        np.matmul(self._A, self._S, out=pre[:, :n])
        pre[:, n:] = self._sq
        lower_part(triangularize_raw(pre), out=self._S)
        self._x[:] = x
        self._check_finite()

    def _sequential_update(
        self, z: np.ndarray, finite: np.ndarray, all_finite: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        used = np.zeros(self._m, dtype=bool)
        outlier = np.zeros(self._m, dtype=bool)
        nis = np.full(len(self._groups), np.nan)
        reset = np.zeros(len(self._groups), dtype=bool)
        learn = []
        for j, g in enumerate(self._groups):
            if all_finite:
                fin, nf = None, g.m
            else:
                fin = finite[g.sel]
                nf = int(np.count_nonzero(fin))
                if nf == 0:
                    continue
                if nf == g.m:
                    fin = None
            zg = z[g.sel]
            raw, e, d2 = self._group_update(g, zg, fin, nf, 1.0)
            nis[j] = d2
            threshold = g.threshold[nf]
            clean = True
            where = g.sel if fin is None else g.idx[fin]
            if self._robust is not None and d2 > threshold:
                clean = False
                if self._max_consecutive is None or g.consecutive < self._max_consecutive:
                    g.consecutive += 1
                    outlier[where] = True
                    if self._robust == "reject":
                        continue
                    raw, e, _ = self._group_update(g, zg, fin, nf, d2 / threshold)
                else:
                    # a run of "outliers": the state is wrong, not the sensor (module notes)
                    self._S *= math.sqrt(d2 / threshold)
                    raw, e, _ = self._group_update(g, zg, fin, nf, 1.0)
                    g.consecutive = 0
                    reset[j] = True
            else:
                g.consecutive = 0
            used[where] = True
            self._x += raw[nf:, :nf] @ e
            lower_part(raw[nf:, nf:], out=self._S)
            if self._adaptive and clean and fin is None:
                learn.append((g, zg))
        for g, zg in learn:
            self._adapt(g, zg)
        self._check_finite()
        return used, outlier, nis, reset

    def _joint_step(
        self, z: np.ndarray, u: np.ndarray | None, key: tuple[int, ...]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Predict + update of the complete groups ``key`` in one triangularisation.

        Returns ``None`` (state untouched) when the innovation test flags a group.
        """
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = _JointPlan([self._groups[j] for j in key], self)
        n, mp = self._n, plan.m
        pre = plan.pre
        np.copyto(pre, plan.template)
        a_s = pre[mp:, mp : mp + n]
        np.matmul(self._A, self._S, out=a_s)
        for g, off in zip(plan.groups, plan.offsets, strict=True):
            pre[off : off + g.m, off : off + g.m] = g.sr
        pre[:mp, mp : mp + n] = a_s[plan.rows] if plan.rows is not None else plan.hp @ a_s
        x = self._A @ self._x
        if u is not None:
            x += self._B @ u
        hx = x[plan.rows] if plan.rows is not None else plan.hp @ x
        innovation = z[plan.zsel] - hx
        raw = triangularize_raw(pre)
        e, info = _TRTRS(raw[:mp, :mp], innovation, lower=1)
        if info != 0:
            raise FloatingPointError(
                "innovation covariance factor is singular: R has lost definiteness"
            )
        nis = np.full(len(self._groups), np.nan)
        for j, g, off in zip(plan.keys, plan.groups, plan.offsets, strict=True):
            seg = e[off : off + g.m]
            d2 = float(seg @ seg)
            if self._robust is not None and d2 > g.threshold[g.m]:
                return None
            nis[j] = d2
        x += raw[mp:, :mp] @ e
        self._x[:] = x
        lower_part(raw[mp:, mp:], out=self._S)
        for g in plan.groups:
            g.consecutive = 0
        if self._adaptive:
            for g in plan.groups:
                self._adapt(g, z[g.sel])
        self._check_finite()
        used = np.zeros(self._m, dtype=bool)
        used[plan.zsel] = True
        return used, np.zeros(self._m, dtype=bool), nis, np.zeros(len(self._groups), dtype=bool)

    # ------------------------------------------------------------------ internals
    def _h_times(self, g: _Group, mat: np.ndarray, fin: np.ndarray | None = None) -> np.ndarray:
        """``H_g[fin] @ mat`` (a row selection when ``H_g`` only picks states)."""
        if g.rows is not None:
            picked = mat[g.rows]
            return picked if fin is None else picked[fin]
        return g.H @ mat if fin is None else g.H[fin] @ mat

    def _group_update(
        self,
        g: _Group,
        zg: np.ndarray,
        fin: np.ndarray | None,
        nf: int,
        inflation: float,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Triangularise the group's pre-array; return (raw post-array, whitened innov., d²).

        ``fin`` selects the finite entries (``None``: all).  The raw post-array holds ``S_e``
        in ``[:nf, :nf]`` (lower triangle), ``K̄`` in ``[nf:, :nf]`` and ``S⁺`` in the lower
        triangle of ``[nf:, nf:]``.
        """
        n, mg = self._n, g.m
        if fin is None:
            pre, sr = g.pre, g.sr
        else:
            pre, sr = np.empty((nf + n, mg + n)), g.sr[fin]
        if inflation == 1.0:
            pre[:nf, :mg] = sr
        else:
            np.multiply(sr, math.sqrt(inflation), out=pre[:nf, :mg])
        pre[:nf, mg:] = self._h_times(g, self._S, fin)
        pre[nf:, :mg] = 0.0
        pre[nf:, mg:] = self._S
        innovation = (zg if fin is None else zg[fin]) - self._h_times(g, self._x, fin)
        raw = triangularize_raw(pre)
        e, info = _TRTRS(raw[:nf, :nf], innovation, lower=1)
        if info != 0:
            raise FloatingPointError(
                "innovation covariance factor is singular: R has lost definiteness"
            )
        return raw, e, float(e @ e)

    def _adapt(self, g: _Group, zg: np.ndarray) -> None:
        """Sage–Husa residual-form update of the group's noise factor (module notes)."""
        g.bpow *= self._b
        d = (1.0 - self._b) / (1.0 - g.bpow)
        g.n_adapted += 1
        mg, n = g.m, self._n
        pre = g.pre_adapt
        # tria([√(1−d) Sr, √d ε, √d H S, √d S_F]) = √d · tria([√((1−d)/d) Sr, ε, H S, S_F])
        np.multiply(g.sr, math.sqrt((1.0 - d) / d), out=pre[:, :mg])
        np.subtract(zg, self._h_times(g, self._x), out=pre[:, mg])
        pre[:, mg + 1 : mg + 1 + n] = self._h_times(g, self._S)
        pre[:, mg + 1 + n :] = g.sr_floor
        lower_part(triangularize_raw(pre), out=g.sr)
        g.sr *= math.sqrt(d)

    def _check_finite(self) -> None:
        # A NaN/inf anywhere in a pre-array reaches the last diagonal entry of its QR factor.
        if not (math.isfinite(self._S[-1, -1]) and math.isfinite(sum(self._x.tolist()))):
            raise FloatingPointError(
                "state or covariance factor became non-finite (diverging model or input)"
            )
