"""Unreadable FMU files are named errors: ``fsigc fmu info`` exits 2, PlantFMU raises ValueError."""

from __future__ import annotations

import shutil
import zipfile

import pytest

from fsigc.cli import main
from fsigc.fmu import fmu_path
from fsigc.fmu.plant import PlantFMU


def _bad_fmus(tmp_path):
    missing = tmp_path / "missing.fmu"
    directory = tmp_path / "dir.fmu"
    directory.mkdir()
    not_zip = tmp_path / "text.fmu"
    not_zip.write_text("this is not a zip archive\n")
    truncated = tmp_path / "truncated.fmu"
    truncated.write_bytes(fmu_path(2).read_bytes()[:4000])
    bad_xml = tmp_path / "badxml.fmu"
    with zipfile.ZipFile(bad_xml, "w") as z:
        z.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="2.0"><oops')
    no_md = tmp_path / "nomd.fmu"
    with zipfile.ZipFile(no_md, "w") as z:
        z.writestr("readme.txt", "no model description here")
    return {
        "missing": missing,
        "directory": directory,
        "not-zip": not_zip,
        "truncated": truncated,
        "bad-xml": bad_xml,
        "no-model-description": no_md,
    }


KINDS = ["missing", "directory", "not-zip", "truncated", "bad-xml", "no-model-description"]


@pytest.mark.parametrize("kind", KINDS)
def test_fmu_info_on_a_bad_file_exits_2_naming_it(tmp_path, capsys, kind):
    path = _bad_fmus(tmp_path)[kind]
    assert main(["fmu", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fsigc fmu info: path: ") and str(path) in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", KINDS)
def test_plant_fmu_on_a_bad_file_is_a_value_error(tmp_path, kind):
    path = _bad_fmus(tmp_path)[kind]
    with pytest.raises(ValueError, match="fmu path") as info:
        PlantFMU(path, fmi_version=2)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("kind", ["not-zip", "missing"])
def test_fmu_reference_with_a_bad_fmu_exits_2(tmp_path, capsys, kind):
    path = _bad_fmus(tmp_path)[kind]
    out = tmp_path / "ref.csv"
    assert main(["fmu", "reference", "--fmu", str(path), "--out", str(out)]) == 2
    assert str(path) in capsys.readouterr().err
    assert not out.exists()


def test_fmu_reference_into_a_directory_and_build_into_a_file_exit_2(tmp_path, capsys):
    assert main(["fmu", "reference", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert main(["fmu", "build", "--fmi", "2", "--out", str(taken)]) == 2
    assert "existing file" in capsys.readouterr().err
    assert taken.read_text() == "x"


def test_a_good_copy_still_reads(tmp_path, capsys):
    copy = tmp_path / "copy.fmu"
    shutil.copy(fmu_path(2), copy)
    assert main(["fmu", "info", str(copy)]) == 0
    assert "Model name:   Quadrotor" in capsys.readouterr().out
