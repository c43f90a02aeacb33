"""Shared fixtures: one short IGC-MPC certification per test session."""

from __future__ import annotations

import pytest

from fsigc.cli import main

#: A short certification (one 10 s data run, loose scenario levels, no delay LMI, no trace):
#: the full pipeline in a few seconds.
FAST = ["--delay", "0.02", "--option", "disturbance_observer=0", "--runs", "1", "--stride", "5",
        "--duration", "10", "--epsilon", "0.05", "--beta", "0.01", "--no-delay-range",
        "--no-trace"]  # fmt: skip


@pytest.fixture(scope="session")
def certified(tmp_path_factory):
    """A ``fsigc certify`` directory of the IGC-MPC on the sinusoid (CERTIFIED); read only."""
    out = tmp_path_factory.mktemp("cert") / "igc-mpc"
    args = ["certify", "--controller", "igc-mpc", "--scenario", "sinusoid", "--out", str(out)]
    assert main([*args, *FAST]) == 0
    return out
