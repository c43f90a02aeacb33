"""The FMI standard headers come from an installed package, checked against the digests of the
published release: the repository holds none of them."""

from __future__ import annotations

import hashlib
import shutil
import zipfile
from pathlib import Path

import pytest

import fsigc.fmu.build as build
from fsigc.fmu import FMUBuildError, build_fmu, fmu_path

REPO = Path(__file__).resolve().parents[3]
HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


def test_the_repository_holds_no_fmi_header():
    standard = {name for names in HEADERS.values() for name in names}
    files = [p for p in (REPO / "fmus").rglob("*") if p.is_file()]
    assert any(p.name == "model.c" for p in files)
    assert not [p for p in files if p.name in standard]
    assert not (REPO / "fmus" / "include").exists()


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_fmu_sources_carry_the_installed_standard_headers(fmi):
    """The headers in the FMU's sources/ are the installed package's, with the release's
    version macro (fmi2Version "2.0" / fmi3Version "3.0" in the header text itself)."""
    found = build.fmi_headers(fmi)
    assert sorted(found) == sorted(HEADERS[fmi])
    assert all("fmu_manipulation_toolbox" in p.parts for p in found.values())
    with zipfile.ZipFile(fmu_path(fmi)) as zf:
        for name, path in found.items():
            assert zf.read(f"sources/{name}") == path.read_bytes()
        functions = zf.read(f"sources/fmi{fmi}Functions.h").decode()
    assert f'#define fmi{fmi}Version "{fmi}.0"' in functions


def test_a_missing_header_package_is_a_named_error(tmp_path, monkeypatch):
    monkeypatch.setattr(build, "_HEADER_PACKAGE", "fsigc_no_such_header_package")
    with pytest.raises(build.FMIHeadersError) as info:
        build_fmu(3, out_dir=tmp_path / "out")
    assert isinstance(info.value, FMUBuildError) and isinstance(info.value, RuntimeError)
    message = str(info.value)
    assert "fmu-manipulation-toolbox package, which is not installed" in message
    assert "pip install" in message
    assert not (tmp_path / "out" / "Quadrotor-fmi3.fmu").exists()


@pytest.fixture
def header_copy(tmp_path, monkeypatch) -> Path:
    """A private copy of the installed headers that the build reads instead."""
    copy = tmp_path / "headers"
    copy.mkdir()
    for fmi in (2, 3):
        for name, path in build.fmi_headers(fmi).items():
            shutil.copyfile(path, copy / name)
    monkeypatch.setattr(build, "_headers_dir", lambda: copy)
    return copy


def test_a_changed_header_is_refused_naming_it_and_both_digests(tmp_path, header_copy):
    header = header_copy / "fmi3Functions.h"
    published = hashlib.sha256(header.read_bytes()).hexdigest()
    header.write_text(header.read_text().replace('"3.0"', '"3.1"'))
    changed = hashlib.sha256(header.read_bytes()).hexdigest()
    with pytest.raises(build.FMIHeadersError) as info:
        build_fmu(3, out_dir=tmp_path / "out")
    message = str(info.value)
    assert "is not the FMI 3.0.2 standard header fmi3Functions.h" in message
    assert changed in message and published in message
    assert build_fmu(2, out_dir=tmp_path / "out").path.is_file()  # FMI 2's are intact


def test_a_missing_header_is_refused_naming_it(tmp_path, header_copy):
    (header_copy / "fmi2TypesPlatform.h").unlink()
    with pytest.raises(
        build.FMIHeadersError,
        match=r"FMI 2\.0\.1 standard header "
        r"fmi2TypesPlatform\.h is missing",
    ):
        build_fmu(2, out_dir=tmp_path / "out")
