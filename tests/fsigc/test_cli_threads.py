"""The ``fsigc`` command limits BLAS to one thread unless the environment says otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_PROBE = (
    "import fsigc.cli, numpy, os; "
    "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])"
)


def _probe(env: dict[str, str]) -> str:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


def _clean_env() -> dict[str, str]:
    drop = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    return {k: v for k, v in os.environ.items() if k not in drop}


def test_default_is_one_thread():
    assert _probe(_clean_env()) == "1 1"


@pytest.mark.parametrize("value", ["2", "4"])
def test_explicit_setting_wins(value):
    env = {**_clean_env(), "OPENBLAS_NUM_THREADS": value}
    assert _probe(env) == f"{value} 1"
