"""scipy's LAPACK pointers for the compiled C steps: found, and refused on another signature."""

from __future__ import annotations

import pytest

from fsigc.lapack import LapackPointerError, lapack_pointer


def test_lapack_pointer_refuses_another_signature():
    from scipy.linalg import cython_lapack

    capi = cython_lapack.__pyx_capi__
    assert lapack_pointer("dposv", "void (char *, int *, ", capi) > 0
    with pytest.raises(LapackPointerError, match="dposv has an unexpected signature"):
        lapack_pointer("dposv", "void (char *, long *, ", capi)
    with pytest.raises(LapackPointerError, match="has no fsigc_none"):
        lapack_pointer("fsigc_none", "void (", capi)


def test_the_dposv_pointer_solves_as_numpy_does():
    import ctypes

    import numpy as np

    address = lapack_pointer("dposv", "void (char *, int *, int *, ")
    p_int, p_dbl = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
    proto = ctypes.CFUNCTYPE(None, ctypes.c_char_p, p_int, p_int, p_dbl, p_int, p_dbl, p_int, p_int)
    dposv = proto(address)
    rng = np.random.default_rng(0)
    m = rng.normal(size=(5, 5))
    H = m @ m.T + 5 * np.eye(5)
    f = rng.normal(size=5)
    a = np.asfortranarray(H.copy())
    x = f.copy()
    n, nrhs, info = ctypes.c_int(5), ctypes.c_int(1), ctypes.c_int(-1)
    dposv(b"L", n, nrhs, a.ctypes.data_as(p_dbl), n, x.ctypes.data_as(p_dbl), n, ctypes.byref(info))
    assert info.value == 0
    np.testing.assert_allclose(x, np.linalg.solve(H, f), rtol=1e-12)
