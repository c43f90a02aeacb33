"""The ``fsigc`` dispatcher imports only the command asked for; listings stay light."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fsigc.cli import build_parser, main
from fsigc.fmu.locate import fmu_path

HEAVY = ("control", "cvxpy", "torch", "casadi", "matplotlib", "scipy.signal", "verification")

_PROBE = """
import contextlib, io, json, sys
from fsigc.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    code = main({argv!r})
print(json.dumps({{"code": code, "out": out.getvalue(), "modules": sorted(sys.modules)}}))
"""


def _probe(argv: list[str]) -> dict:
    """Run ``main(argv)`` in a fresh interpreter; its exit code, output and loaded modules."""
    done = subprocess.run(
        [sys.executable, "-c", _PROBE.format(argv=argv)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize(
    "argv",
    [["paths"], ["paths", "figure8", "size=20", "-n", "3"]],
    ids=["listing", "analytic-table"],
)
def test_paths_loads_no_heavy_module(argv):
    res = _probe(argv)
    assert res["code"] == 0
    assert "figure8" in res["out"]
    loaded = [m for m in HEAVY if m in res["modules"]]
    assert loaded == []
    # nor any other command's module
    assert [m for m in res["modules"] if m.startswith("fsigc.cli.")] == ["fsigc.cli.paths"]


def test_paths_listing_does_not_load_scipy_interpolate():
    assert "scipy.interpolate" not in _probe(["paths"])["modules"]


def test_fmu_info_loads_no_heavy_module():
    res = _probe(["fmu", "info", str(fmu_path(2))])
    assert res["code"] == 0 and "Model name:   Quadrotor" in res["out"]
    assert [m for m in HEAVY if m in res["modules"]] == []
    assert "fsigc.fmu.build" not in res["modules"]


def test_full_parser_still_lists_every_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for name in ("certify", "compare", "fmu", "paths", "simulate", "train", "verify"):
        assert name in text
    assert set(build_parser()._subparsers._group_actions[0].choices) >= {"paths", "simulate"}


def test_top_level_help_before_a_command_lists_every_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["-h", "paths"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "simulate" in text and "compare" in text


def test_unknown_command_is_an_argparse_error_listing_the_commands(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["simulat"])
    assert stop.value.code == 2
    assert "simulate" in capsys.readouterr().err


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out
