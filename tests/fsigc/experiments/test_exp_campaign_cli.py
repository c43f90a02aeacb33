"""``fsigc campaign``'s input checks: a named one-line error, exit 2, nothing flown or written."""

from __future__ import annotations

import json

import pytest

from fsigc.cli import main

BASE = {"scenario": "sinusoid", "controllers": ["pid"], "runs": 2, "duration": 0.5}


def _spec(tmp_path, name="spec.json", **changes):
    path = tmp_path / name
    path.write_text(json.dumps({**BASE, **changes}))
    return str(path)


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"dispersions": {"weight": {"dist": "fixed", "value": 1}}}, "unknown dispersion"),
        ({"dispersions": {"mass": {"dist": "beta", "a": 1}}}, "unknown distribution 'beta'"),
        ({"dispersions": {"mass": {"dist": "uniform", "low": -1, "high": 1}}}, "must be > 0"),
        ({"dispersions": {"delay_steps": {"dist": "fixed", "value": 80}}}, "exceeds the duration"),
        ({"runs": 0}, "runs must be a positive integer"),
        ({"controllers": ["pid", "nope"]}, "unknown controller 'nope'"),
        ({"scenario": "moon"}, "unknown scenario 'moon'"),
    ],
)  # fmt: skip
def test_bad_spec_exits_2_before_anything_is_written(tmp_path, capsys, changes, needle):
    out = tmp_path / "c"
    assert main(["campaign", _spec(tmp_path, **changes), "--out", str(out), "--jobs", "0"]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.startswith("fsigc campaign: error:") and err.count("\n") == 1
    assert not out.exists()


def test_spec_file_and_required_options_are_checked(tmp_path, capsys):
    out = str(tmp_path / "c")
    assert main(["campaign", str(tmp_path / "missing.json"), "--out", out]) == 2
    assert "missing.json" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["campaign", str(tmp_path / "bad.json"), "--out", out]) == 2
    assert "is not JSON" in capsys.readouterr().err
    assert main(["campaign", "--scenario", "sinusoid", "--out", out]) == 2
    assert "--controllers --runs" in capsys.readouterr().err
    assert main(["campaign", "--scenario", "sinusoid", "--controllers", "pid", "--runs", "1",
                 "--certificate", str(tmp_path), "--out", out]) == 2  # fmt: skip
    assert "not a readable fsigc certify summary" in capsys.readouterr().err


def test_out_with_a_campaign_needs_resume_and_the_same_spec(tmp_path, capsys):
    out = tmp_path / "c"
    spec = _spec(tmp_path)
    assert main(["campaign", spec, "--out", str(out), "--jobs", "0", "--quiet", "--no-plots"]) == 0
    rows = (out / "runs.jsonl").read_text()
    assert len(rows.splitlines()) == 2
    capsys.readouterr()
    assert main(["campaign", spec, "--out", str(out), "--jobs", "0"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    other = _spec(tmp_path, "other.json", seed=5)
    assert main(["campaign", other, "--out", str(out), "--jobs", "0", "--resume"]) == 2
    assert "another spec (seed differ)" in capsys.readouterr().err
    # resuming a complete campaign flies nothing and leaves the rows as they were
    assert main(["campaign", spec, "--out", str(out), "--jobs", "0", "--resume", "--quiet",
                 "--no-plots"]) == 0  # fmt: skip
    assert "0 runs flown" in capsys.readouterr().out
    assert (out / "runs.jsonl").read_text() == rows
    # more draws with --resume: only the new ones fly
    assert main(["campaign", spec, "--out", str(out), "--jobs", "0", "--resume", "--runs", "3",
                 "--quiet", "--no-plots"]) == 0  # fmt: skip
    assert "1 runs flown" in capsys.readouterr().out
    assert (out / "runs.jsonl").read_text().startswith(rows)
