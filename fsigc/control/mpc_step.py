"""The IGC-MPC's step around its compiled cost kernel, as one C call.

With a compiled kernel (:mod:`fsigc.control.mpc_kernel`, :mod:`fsigc.nn.compiled`) the
controller's step still did about twenty numpy operations on 3- and 6-vectors around it: the
delay prediction, the initial FS error, the stage feed-forward less the disturbance, the
kernel's inputs, the unconstrained optimum (LAPACK) and its check against the force
polytope, the command. ``mpc_step.c`` (shipped with the package) does them in one call and
calls the kernel through its entry point and LAPACK's ``dposv`` through scipy's pointer
(:mod:`fsigc.lapack`). It is built by the machine's compiler once, cached like the kernels.

The C code only covers the usual step: a feasible unconstrained optimum. Its return code
sends every other case back to the Python step unchanged: an active constraint or a
Hessian that is not positive definite to DAQP, NN features outside the training box or
non-finite kernel outputs to the numpy path, each with its named errors.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fsigc.ccompiler import CompilerError, build_shipped, load_library
from fsigc.lapack import LapackPointerError, lapack_pointer

__all__ = ["STEP_CFLAGS", "CompiledMPCStep", "KernelLayout", "MPCStepError"]

#: Short loops and one LAPACK call: -O2, IEEE arithmetic kept (no FMA contraction).
STEP_CFLAGS: tuple[str, ...] = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")

_SOURCE = Path(__file__).with_name("mpc_step.c")
_NAME = "fsigc_mpc_step"
_VOIDP = ctypes.c_void_p
_DPOSV_SIGNATURE = "void (char *, int *, int *, "

#: Order of the integer configuration and the pointer table of ``mpc_step.c``.
_CFG = (
    "nw np nc nf width col_r col_aff col_v col_geo off_r0 off_r1 off_e0 off_aff0 off_v "
    "off_vref off_aprev off_geo nbox nextra resid"
).split()
_PTR = "w M data aprev kin H f feats lo hi extra F hg stage work z out karg kres kiw kw par".split()

#: Status codes of the C step.
FEASIBLE, ACTIVE, NOT_DEFINITE, OUT_OF_BOX = 0, 1, 2, 3


class MPCStepError(RuntimeError):
    """The compiled step could not be built or loaded, or does not apply."""


@dataclass(frozen=True)
class KernelLayout:
    """Where a compiled kernel takes the step's quantities and what it checks.

    Offsets into the kernel's first input vector (``None`` when the kernel does not take the
    quantity): the frames ``R_0``, ``R_1`` (row-major), ``e0``, the first stage's
    feed-forward ``aff_0``, the predicted velocity, the reference velocity, the previous
    command and ``(kappa, tau, speed)``. ``box``: the features output, with the bounds to
    check them against; ``extra``: an output whose finiteness is checked with ``f``;
    ``velocity_rows``: ``extra`` holds the correction's velocity rows ``[ΔA_v | ΔB | d]``
    (3 x 7), so that the step can give the observer's residual acceleration.
    """

    r0: int | None = None
    r1: int | None = None
    e0: int | None = None
    aff0: int | None = None
    v: int | None = None
    v_ref: int | None = None
    a_prev: int | None = None
    geo: int | None = None
    box: bool = False
    velocity_rows: bool = False


def build_step_library(out_dir: str | os.PathLike[str] | None = None) -> Path:
    """Compile ``mpc_step.c``, or reuse an identical earlier build.

    Parameters
    ----------
    out_dir : path-like, optional
        Cache directory; :func:`fsigc.ccompiler.default_kernel_dir` if omitted.

    Returns
    -------
    pathlib.Path
        The shared library.

    Raises
    ------
    MPCStepError
        The C source is missing, there is no C compiler, it cannot be run, or compilation
        failed.
    """
    try:
        return build_shipped(_SOURCE, _NAME, STEP_CFLAGS, out_dir, "the compiled MPC step")
    except CompilerError as exc:
        raise MPCStepError(str(exc)) from exc


#: Entries of each quantity a kernel may take (see :class:`KernelLayout`).
_WIDTHS = {"r0": 9, "r1": 9, "e0": 6, "aff0": 3, "v": 3, "v_ref": 3, "a_prev": 3, "geo": 3}


def _check_layout(kernel: Any, lay: KernelLayout, n_in: int, n_u: int, residual: bool) -> None:
    """Refuse a layout the C code would index out of its arrays (a kernel's own error)."""
    for field, width in _WIDTHS.items():
        off = getattr(lay, field)
        if off is not None and not (0 <= off and off + width <= n_in):
            raise MPCStepError(
                f"kernel layout {field}={off} (+{width}) is outside its input of {n_in} entries"
            )
    if kernel.H.shape != (n_u, n_u) or kernel.f.shape != (n_u,):
        raise MPCStepError(
            f"the kernel's H and f have shapes {kernel.H.shape}, {kernel.f.shape}; the QP "
            f"needs ({n_u}, {n_u}), ({n_u},)"
        )
    if lay.velocity_rows and not lay.box:
        raise MPCStepError("a kernel layout with velocity_rows needs box (its extra output)")
    if residual and lay.velocity_rows and kernel.extra.size != 21:
        raise MPCStepError(
            f"the velocity rows are 3 x 7 = 21 entries, the kernel's extra has {kernel.extra.size}"
        )


def _entry(path: Path) -> Any:
    signature = ([_VOIDP, _VOIDP, ctypes.c_long, ctypes.c_int, _VOIDP, _VOIDP], ctypes.c_int)
    try:
        lib = load_library(path, {"fsigc_mpc_step": signature}, "the compiled MPC step")
    except CompilerError as exc:
        raise MPCStepError(str(exc)) from exc
    return lib.fsigc_mpc_step


class CompiledMPCStep:
    """One C call from the checked observation to the command, around a compiled kernel.

    Parameters
    ----------
    kernel : object
        The controller's kernel: ``compiled`` (its :class:`fsigc.codegen.CompiledFunction`),
        ``layout`` (:class:`KernelLayout`), ``H``, ``f`` (its output buffers) and, with a box,
        ``features``, ``box()`` (current bounds) and ``extra`` (output checked for
        finiteness).
    mpc : CondensedMPC
        The QP (force polytope, horizons).
    data : numpy.ndarray
        The stage buffer's rows (the controller's ``_StageBuffer.data``).
    columns : mapping
        Its columns ``R``, ``AFF``, ``V``, ``GEO`` (slices) and ``WIDTH``.
    residual : bool, optional
        Also compute the observer's residual acceleration of the correction (``out[19:22]``,
        needs ``layout.velocity_rows``).
    out_dir : path-like, optional
        Library cache directory.

    Raises
    ------
    MPCStepError
        If the library cannot be built or loaded, or LAPACK's ``dposv`` is not usable.
    """

    def __init__(
        self,
        kernel: Any,
        mpc: Any,
        data: np.ndarray,
        columns: dict[str, Any],
        residual: bool = False,
        out_dir: str | os.PathLike[str] | None = None,
    ) -> None:
        path = build_step_library(out_dir)
        self._fn = _entry(path)
        try:
            self._dposv = lapack_pointer("dposv", _DPOSV_SIGNATURE)
        except LapackPointerError as exc:
            raise MPCStepError(str(exc)) from exc
        cf = kernel.compiled
        self._kernel_entry = ctypes.cast(cf._entry, _VOIDP).value
        lay: KernelLayout = kernel.layout
        n_u = 3 * mpc.n_c
        _check_layout(kernel, lay, cf.inputs[0].size, n_u, residual)
        self.kernel = kernel
        self.data = data
        self.z = np.zeros(n_u)
        self.out = np.zeros(22)  # x, e0, aff0, a_des, solve seconds, residual
        self.residual = bool(residual and lay.velocity_rows)
        self._par = np.array([float(mpc.settings.dt)])
        self.a_prev = np.zeros(3)
        self._work = np.zeros((n_u, n_u))
        self._F = np.ascontiguousarray(mpc.F, dtype=float)
        self._hg = np.ascontiguousarray(mpc._hg, dtype=float)
        self._stage = np.asarray(mpc.stage_input, dtype=float)
        self.w = np.zeros(0)
        self._M: np.ndarray | None = None
        self._box: tuple[np.ndarray, np.ndarray] | None = None

        def off(v: int | None) -> int:
            return -1 if v is None else int(v)

        nbox = kernel.features.size if lay.box else 0
        nextra = kernel.extra.size if lay.box else 0
        cfg = dict(
            nw=0,
            np=mpc.n_p,
            nc=mpc.n_c,
            nf=self._F.shape[0],
            width=columns["WIDTH"],
            col_r=columns["R"].start,
            col_aff=columns["AFF"].start,
            col_v=columns["V"].start,
            col_geo=columns["GEO"].start,
            off_r0=off(lay.r0),
            off_r1=off(lay.r1),
            off_e0=off(lay.e0),
            off_aff0=off(lay.aff0),
            off_v=off(lay.v),
            off_vref=off(lay.v_ref),
            off_aprev=off(lay.a_prev),
            off_geo=off(lay.geo),
            nbox=nbox,
            nextra=nextra,
            resid=int(self.residual),
        )
        self._cfg = (ctypes.c_int * len(_CFG))(*[cfg[k] for k in _CFG])
        self._ptr = (_VOIDP * len(_PTR))()
        kin = cf.inputs[0]
        arrays = dict(
            data=data,
            aprev=self.a_prev,
            kin=kin,
            H=kernel.H,
            f=kernel.f,
            F=self._F,
            hg=self._hg,
            stage=self._stage,
            work=self._work,
            z=self.z,
            out=self.out,
            par=self._par,
        )
        if lay.box:
            arrays["feats"] = kernel.features
            arrays["extra"] = kernel.extra
        for name, a in arrays.items():
            self._check(a, name)
            self._ptr[_PTR.index(name)] = a.ctypes.data
        for name, value in zip(("karg", "kres", "kiw", "kw"), cf._args[:4], strict=True):
            self._ptr[_PTR.index(name)] = value
        self._keep = (cf, arrays)  # the C code holds these addresses

    @staticmethod
    def _check(a: np.ndarray, name: str) -> None:
        # the C code indexes every array as dense row-major float64
        if not (a.dtype == np.float64 and a.flags.c_contiguous):
            raise MPCStepError(f"the compiled MPC step needs {name} contiguous float64")

    def bind_predictor(self, M: np.ndarray) -> np.ndarray:
        """Use the predictor ``M`` (6 x n_w); return the input vector ``w`` (n_w) to fill.

        Cheap when ``M`` is the one already bound (the usual step: the same pending count).
        """
        if self._M is not M:
            self._check(M, "M")
            self._M = M
            self.w = np.zeros(M.shape[1])
            self._ptr[0] = self.w.ctypes.data
            self._ptr[1] = M.ctypes.data
            self._cfg[0] = M.shape[1]
        return self.w

    def __call__(self, first_row: int, has_d: bool) -> int:
        """Run the step on stage-buffer row ``first_row``; the status code (see the module).

        Raises
        ------
        fsigc.codegen.KernelError
            If the kernel returns a failure status.
        """
        if self.kernel.layout.box:
            lo, hi = self.kernel.box()
            box = self._box
            if box is None or box[0] is not lo or box[1] is not hi:
                for a, name in ((lo, "lo"), (hi, "hi")):
                    self._check(a, name)
                    if a.shape != self.kernel.features.shape:
                        raise MPCStepError(
                            f"the box bound {name} has shape {a.shape}, the features "
                            f"{self.kernel.features.shape}"
                        )
                    self._ptr[_PTR.index(name)] = a.ctypes.data
                self._box = (lo, hi)
        status = self._fn(
            self._ptr, self._cfg, first_row, int(has_d), self._kernel_entry, self._dposv
        )
        if status < 0:
            from fsigc.codegen import KernelError

            raise KernelError(f"the kernel {self.kernel.compiled.name!r} returned a failure status")
        return status
