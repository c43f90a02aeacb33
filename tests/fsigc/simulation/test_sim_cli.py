"""``fsigc simulate``: outputs consistent with the log, named errors on bad input."""

from __future__ import annotations

import json

import pytest

from fsigc.cli import main
from fsigc.metrics import compute_metrics
from fsigc.paths import get_reference
from fsigc.simulation import SimLog


def test_simulate_writes_metrics_log_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        ["simulate", "--path", "figure8", "--param", "size=20", "--controller", "pid-fs",
         "--duration", "2", "--seed", "3", "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    for name in ("metrics.json", "log.csv", "trajectory.png", "errors.png", "controls.png"):
        assert (out / name).is_file(), name
    log = SimLog.from_csv(out / "log.csv")
    assert len(log) == 200
    saved = json.loads((out / "metrics.json").read_text())
    again = compute_metrics(log, get_reference("figure8", size=20.0))
    assert saved["error_norm"] == pytest.approx(again["error_norm"], rel=1e-12)
    assert saved["path_distance"] == pytest.approx(again["path_distance"], rel=1e-12)
    assert saved["settings"]["controller"] == "pid-fs"
    assert saved["settings"]["seed"] == 3
    assert saved["settings"]["estimator"] == "sh-rakf"
    text = capsys.readouterr().out
    assert "|e| (timed)" in text and f"{again['error_norm']['mean']:9.4f}" in text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--controller", "nope"], "pid-fs"),  # lists the valid controllers
        (["--path", "nowhere"], "sinusoid"),  # lists the valid references
        (["--delay", "0.015"], "delay"),
        (["--duration", "0"], "duration"),
        (["--dt", "-0.01"], "dt"),
        (["--plant-param", "weight=3"], "plant_params"),
        (["--param", "A=oops"], "A"),
        (["--wind", "1,2"], "wind"),
        (["--sensor-param", "bias=1"], "sensor"),
        (["--sensor-param", "dropout_prob=2"], "dropout_prob"),
        (["--duration", "inf"], "--duration"),
        (["--duration", "nan"], "--duration"),
        (["--duration", "-1"], "--duration"),
        (["--duration", "1e12"], "--duration"),  # more than MAX_STEPS periods
        (["--duration", "0.001"], "--duration"),  # less than one period
        (["--delay", "1e9"], "delay"),  # the FIFO would hold 1e11 commands
        (["--delay", "2"], "--delay"),  # longer than the 1 s flight
        (["--delay", "nan"], "delay"),
        (["--delay", "-0.01"], "delay"),
        (["--skip", "1"], "--skip"),  # the last logged step is at 0.99 s
        (["--skip", "-1"], "--skip"),
        (["--skip", "nan"], "--skip"),
        (["--plant-param", "mass=0"], "mass"),
        (["--plant-param", "tau_act=-1"], "tau_act"),
        (["--plant-param", "mass=nan"], "mass"),
        (["--plant-param", "thrust_min=30", "--plant-param", "thrust_max=20"], "thrust_min"),
        (["--param", "A=1e300"], "A"),
    ],
)
def test_bad_input_is_a_named_error(tmp_path, capsys, args, needle):
    base = {"--path": "sinusoid", "--controller": "pid", "--duration": "1"}
    out = tmp_path / "run"
    argv = ["simulate", "--out", str(out), "--quiet"]
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    argv += args
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's own type errors
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 or "usage:" in err  # argparse adds its usage
    assert not out.exists()  # checked before anything is flown or written


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("0,0,10\n1e300,0,10\n", "at most 1e+06 m"),
        ("0,0,10\nnan,0,10\n", "must be finite"),
        ("0,0,10\n5,inf,10\n", "must be finite"),
        (b"\xff\xfe\x00\x01", "UTF-8"),
        (None, "directory"),
    ],
    ids=["1e300", "nan", "inf", "binary", "directory"],
)
def test_bad_waypoint_file_is_a_named_error(tmp_path, capsys, content, needle):
    path = tmp_path / "wp.csv"
    if content is None:
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    out = tmp_path / "run"
    argv = ["simulate", "--path", str(path), "--controller", "pid", "--duration", "1",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and str(path) in err
    assert not out.exists()


def test_out_that_is_a_file_is_refused_before_flying(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("keep me")
    for out in (target, target / "sub"):
        argv = ["simulate", "--path", "line", "--controller", "pid", "--duration", "1",
                "--out", str(out), "--quiet"]  # fmt: skip
        assert main(argv) == 2
        assert "--out" in capsys.readouterr().err
    assert target.read_text() == "keep me"


def test_skip_inside_the_run_still_writes_the_metrics(tmp_path):
    out = tmp_path / "run"
    argv = ["simulate", "--path", "line", "--controller", "pid", "--duration", "1",
            "--skip", "0.99", "--out", str(out), "--quiet", "--no-plots"]  # fmt: skip
    assert main(argv) == 0
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["samples"] == 1  # only the step at t = 0.99 s is at or after the skip


def test_fmu_failure_exits_1_and_keeps_the_log(tmp_path, capsys):
    # a valid but absurdly small inertia: the attitude loop drives the state to inf mid-flight
    code = main(
        ["simulate", "--path", "sinusoid", "--controller", "pid", "--duration", "2",
         "--out", str(tmp_path), "--plant-param", "Jxx=1e-9", "--quiet"]
    )  # fmt: skip
    assert code == 1
    err = capsys.readouterr().err
    assert "fmi2DoStep" in err and "non-finite" in err
    n = len(SimLog.from_csv(tmp_path / "log.csv"))
    assert 0 < n < 200
    assert f"the log of the {n} completed steps" in err
