"""The FMUs' descriptions and binaries against the FMI standard and our own contract."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fsigc.fmu.build import fmi_headers, source_dir
from fsigc.fmu.reference import simulate, standard_manoeuvre

VERSIONS = (2, 3)
SRC = source_dir()

# The names other parts of fsigc build the co-simulation against.
INPUTS = ["thrust_cmd", "torque_cmd_x", "torque_cmd_y", "torque_cmd_z"]
INPUTS += ["a_ext_x", "a_ext_y", "a_ext_z"]
PARAMETERS = {
    "mass": (2.5, "kg"), "Jxx": (0.1, "kg.m2"), "Jyy": (0.1, "kg.m2"), "Jzz": (0.2, "kg.m2"),
    "g": (9.81, "m/s2"), "drag_lin": (0.05, "N.s/m"), "drag_quad": (0.01, "N.s2/m2"),
    "tau_act": (0.015, "s"), "thrust_min": (0.0, "N"), "thrust_max": (60.0, "N"),
    "torque_max": (2.0, "N.m"), "h_max": (0.001, "s"),
    "x0": (0.0, "m"), "y0": (0.0, "m"), "z0": (0.0, "m"),
    "vx0": (0.0, "m/s"), "vy0": (0.0, "m/s"), "vz0": (0.0, "m/s"),
    "qw0": (1.0, None), "qx0": (0.0, None), "qy0": (0.0, None), "qz0": (0.0, None),
    "wx0": (0.0, "rad/s"), "wy0": (0.0, "rad/s"), "wz0": (0.0, "rad/s"), "thrust0": (0.0, "N"),
}  # fmt: skip
OUTPUTS = "x y z vx vy vz qw qx qy qz roll pitch yaw wx wy wz thrust torque_x torque_y torque_z"
OUTPUTS = OUTPUTS.split()


def variables(fmi: int, fmus) -> dict:
    return {v.name: v for v in read_model_description(str(fmus[fmi])).modelVariables}


@pytest.mark.parametrize("fmi", VERSIONS)
def test_fmpy_validation_finds_no_problem(fmus, fmi):
    assert validate_fmu(str(fmus[fmi])) == []


@pytest.mark.parametrize("fmi", VERSIONS)
def test_model_description_is_the_checked_in_xml(fmus, fmi):
    with zipfile.ZipFile(fmus[fmi]) as zf:
        shipped = zf.read("modelDescription.xml")
        names = set(zf.namelist())
    assert shipped == (SRC / "quadrotor" / f"FMI{fmi}.xml").read_bytes()
    binary = "binaries/linux64/Quadrotor.so" if fmi == 2 else "binaries/x86_64-linux/Quadrotor.so"
    expected = {binary, f"sources/fmi{fmi}Functions.c", "sources/model.c", "sources/config.h"}
    expected |= {"documentation/index.html", "documentation/readme.md"}
    if fmi == 3:
        expected.add("sources/buildDescription.xml")
    assert expected <= names


@pytest.mark.parametrize("fmi", VERSIONS)
def test_variables_are_the_agreed_contract(fmus, fmi):
    v = variables(fmi, fmus)
    expected = set(INPUTS) | set(PARAMETERS) | set(OUTPUTS) | ({"time"} if fmi == 3 else set())
    assert set(v) == expected
    for name in INPUTS:
        assert (v[name].causality, v[name].variability, float(v[name].start)) == (
            "input",
            "continuous",
            0.0,
        )
    for name, (start, unit) in PARAMETERS.items():
        assert (v[name].causality, v[name].variability) == ("parameter", "fixed")
        assert float(v[name].start) == start, name
        assert v[name].unit == unit, name
    for name in OUTPUTS:
        assert (v[name].causality, v[name].variability, v[name].initial) == (
            "output",
            "continuous",
            "calculated",
        )
    assert all(var.description for var in v.values())


def test_fmi2_and_fmi3_descriptions_agree(fmus):
    v2, v3 = variables(2, fmus), variables(3, fmus)
    assert set(v3) - set(v2) == {"time"}
    for name, a in v2.items():
        b = v3[name]
        fields = ("valueReference", "causality", "variability", "initial", "start", "unit")
        for field in (*fields, "description"):
            assert getattr(a, field) == getattr(b, field), (name, field)


def test_value_references_match_config_h(fmus):
    enum = dict(
        (m[0], int(m[1]))
        for m in re.findall(
            r"^\s*vr_(\w+)\s*=\s*(\d+)", (SRC / "quadrotor" / "config.h").read_text(), re.M
        )
    )
    for fmi in VERSIONS:
        v = variables(fmi, fmus)
        assert {name: var.valueReference for name, var in v.items()} == {
            name: enum[name] for name in v
        }
    assert set(enum) == set(variables(3, fmus))


def declared_functions(fmi: int) -> list[str]:
    header = fmi_headers(fmi)[f"fmi{fmi}Functions.h"].read_text()  # the standard's header
    return re.findall(rf"^\s*FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+);", header, re.M)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_binary_exports_every_standard_function_and_hides_the_rest(fmus, fmi, tmp_path):
    declared = declared_functions(fmi)
    assert len(declared) == (44 if fmi == 2 else 75)  # all of the standard's functions
    with zipfile.ZipFile(fmus[fmi]) as zf:
        member = next(n for n in zf.namelist() if n.endswith(".so"))
        zf.extract(member, tmp_path)
    lib = ctypes.CDLL(str(tmp_path / member))
    for name in declared:
        assert hasattr(lib, name), name
    for internal in ("createInstance", "doStep", "stepModel", "setStartValues", "logError"):
        assert not hasattr(lib, internal), internal
    get_version = getattr(lib, f"fmi{fmi}GetVersion")
    get_version.restype = ctypes.c_char_p
    assert get_version() == (b"2.0" if fmi == 2 else b"3.0")


def fmutool(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("fmutool")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, check=False)


@pytest.mark.parametrize("fmi", VERSIONS)
def test_fmutool_check_passes(fmus, fmi):
    done = fmutool("-input", str(fmus[fmi]), "-check")
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    assert f"compliant with FMI-{fmi}.0" in log
    assert f"No semantic error against the FMI-{fmi} standard" in log


def test_fmutool_check_fails_on_a_broken_description(fmus, tmp_path):
    """The checker can fail: drop one output from ModelStructure/Outputs."""
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmus[2]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'<Unknown index="34" dependencies=""/>', b"", 1)
            dst.writestr(item, data)
    done = fmutool("-input", str(broken), "-check")
    assert done.returncode != 0
    assert validate_fmu(str(broken)) != []


@pytest.mark.parametrize("fmi", VERSIONS)
def test_source_fmu_builds_with_fmpy_and_gives_the_same_result(fmus, fmi, tmp_path, monkeypatch):
    """fmpy's own CMake build of sources/ (buildDescription.xml for FMI 3, SourceFiles for
    FMI 2), independent of fsigc's build, simulates the same trajectory."""
    import os

    from fmpy import extract
    from fmpy.build import build_platform_binary

    # fmpy runs `cmake` from PATH; its wheel's cmake sits beside the interpreter
    bindir = str(Path(sys.executable).parent)
    monkeypatch.setenv("PATH", bindir + os.pathsep + os.environ.get("PATH", ""))

    unzipdir = Path(extract(str(fmus[fmi]), unzipdir=str(tmp_path / "fmu")))
    shutil.rmtree(unzipdir / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipdir.resolve(), build_dir=tmp_path / "cmake")
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipdir)
    shutil.move(str(rebuilt.with_suffix(".zip")), rebuilt)
    m = standard_manoeuvre()
    np.testing.assert_allclose(simulate(rebuilt, m), simulate(fmus[fmi], m), rtol=1e-11, atol=1e-11)
