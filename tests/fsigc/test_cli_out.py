"""``--out`` that is an existing file: a named error (exit 2) before any work, every command."""

from __future__ import annotations

import pytest

from fsigc.cli import main

COMMANDS = {
    "simulate": ["simulate", "--path", "line", "--controller", "pid", "--duration", "1"],
    "compare": ["compare", "--scenario", "sinusoid", "--seeds", "1", "--duration", "1"],
    "train": ["train", "--paths", "line", "--seeds", "1", "--duration", "1"],
    "certify": ["certify", "--controller", "pid", "--scenario", "sinusoid"],
    "fmu build": ["fmu", "build", "--fmi", "2"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
@pytest.mark.parametrize("under", [False, True], ids=["the-file", "under-the-file"])
def test_out_on_an_existing_file_exits_2(tmp_path, capsys, name, under):
    taken = tmp_path / "taken"
    taken.write_text("keep me")
    out = taken / "sub" if under else taken
    assert main([*COMMANDS[name], "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and str(taken) in err and "Traceback" not in err
    assert taken.read_text() == "keep me"
