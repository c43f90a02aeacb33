"""Function pointers of the LAPACK that scipy links, for the compiled C steps.

The C steps (:mod:`fsigc.estimation.srkf_compiled`, :mod:`fsigc.control.mpc_step`) call
LAPACK through the pointers :mod:`scipy.linalg.cython_lapack` exports, the routines the numpy
steps call too, so no LAPACK is linked at build time. The C code declares 32-bit integer
arguments (the LP64 interface scipy's ``cython_lapack`` has); a build whose capsule signature
says otherwise is refused, and the caller runs its numpy step instead.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Mapping
from typing import Any

__all__ = ["LapackPointerError", "lapack_pointer"]


class LapackPointerError(RuntimeError):
    """scipy's LAPACK routine is missing or not of the signature the C code declares."""


def _capsule_name_and_pointer(capsule: Any) -> tuple[bytes, int]:
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    name = get_name(capsule) or b""
    return name, int(get_pointer(capsule, name) or 0)


@functools.lru_cache(maxsize=8)
def _default(name: str, signature: str) -> int:
    from scipy.linalg import cython_lapack

    return lapack_pointer(name, signature, cython_lapack.__pyx_capi__)


def lapack_pointer(name: str, signature: str, capi: Mapping[str, Any] | None = None) -> int:
    """Address of the LAPACK routine ``name``, checked against the C code's ``signature``.

    Parameters
    ----------
    name : str
        Routine, e.g. ``"dposv"``.
    signature : str
        The start of the capsule's C signature the caller's code declares, e.g.
        ``"void (char *, int *, "`` (Fortran convention: every argument by pointer).
    capi : mapping, optional
        Capsules by routine name; default ``scipy.linalg.cython_lapack.__pyx_capi__``.

    Returns
    -------
    int
        The function's address.

    Raises
    ------
    LapackPointerError
        If the routine is missing, its signature does not start with ``signature`` (e.g. a
        LAPACK with 64-bit integers) or the capsule holds no pointer.
    """
    if capi is None:
        return _default(name, signature)
    capsule = capi.get(name)
    if capsule is None:
        raise LapackPointerError(f"scipy's LAPACK has no {name}")
    c_name, address = _capsule_name_and_pointer(capsule)
    if not c_name.startswith(signature.encode()):
        raise LapackPointerError(f"scipy's LAPACK {name} has an unexpected signature: {c_name!r}")
    if not address:
        raise LapackPointerError(f"scipy's LAPACK {name} capsule holds no function pointer")
    return address
