"""``fsigc fmu build|info|reference`` through the CLI dispatcher and the console script."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from fsigc.cli import main
from fsigc.fmu import fmu_path
from fsigc.fmu.reference import read_csv, reference_csv_path


def test_build_prints_each_fmu_and_reuses_it_the_second_time(tmp_path, capsys):
    assert main(["fmu", "build", "--fmi", "2", "--out", str(tmp_path)]) == 0
    target = tmp_path / "Quadrotor-fmi2.fmu"
    assert capsys.readouterr().out.splitlines() == [f"{target} (FMI 2, built)"]
    stamp = target.stat().st_mtime_ns
    assert main(["fmu", "build", "--fmi", "2", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{target} (FMI 2, reused)"]
    assert target.stat().st_mtime_ns == stamp
    assert main(["fmu", "build", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"{target} (FMI 2, reused)",
        f"{tmp_path / 'Quadrotor-fmi3.fmu'} (FMI 3, built)",
    ]
    assert main(["fmu", "build", "--fmi", "2", "--out", str(tmp_path), "--force"]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{target} (FMI 2, built)"]


def test_info_prints_the_variable_table(capsys, tmp_path):
    assert main(["fmu", "info", str(fmu_path(3))]) == 0
    out = capsys.readouterr().out
    assert "FMI version:  3.0" in out
    thrust = next(line for line in out.splitlines() if line.startswith("thrust_cmd "))
    assert thrust.split()[:5] == ["thrust_cmd", "input", "continuous", "N", "0"]
    assert main(["fmu", "info", str(tmp_path / "missing.fmu")]) == 2
    assert "fsigc fmu info: path: no such FMU" in capsys.readouterr().err


def test_reference_regenerates_the_checked_in_csv(tmp_path, capsys):
    out = tmp_path / "ref.csv"
    assert main(["fmu", "reference", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    new, old = read_csv(out), read_csv(reference_csv_path())
    assert list(new) == list(old)
    for name in old:
        np.testing.assert_allclose(new[name], old[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_console_script_runs_fmu_info():
    script = Path(sys.executable).with_name("fsigc")
    done = subprocess.run(
        [str(script), "fmu", "info", str(fmu_path(2))], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "Model name:   Quadrotor" in done.stdout
