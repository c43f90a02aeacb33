"""``fsigc compare`` output directory: runs written as they finish, no stale files, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from fsigc.cli import main

COMMON = ["compare", "--scenario", "sinusoid", "--duration", "1", "--quiet"]


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def test_a_second_campaign_leaves_nothing_of_the_first(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main([*COMMON, "--seeds", "2", "--controllers", "pid,pid-fs", "--out", str(out)]) == 0
    first = _files(out)
    assert {"runs/pid-fs_seed1.json", "logs/pid-fs_seed0.csv", "errors.png"} <= first
    capsys.readouterr()
    argv = [*COMMON, "--seeds", "1", "--controllers", "pid", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    assert f"removed {len(first)} files of an earlier campaign" in capsys.readouterr().err
    assert _files(out) == {
        "table.csv", "table.json", "runs.json", "runs.csv", "runs/pid_seed0.json",
        "logs/pid_seed0.csv",
    }  # fmt: skip
    saved = json.loads((out / "runs.json").read_text())
    assert [(r["controller"], r["seed"]) for r in saved] == [("pid", 0)]
    one = json.loads((out / "runs" / "pid_seed0.json").read_text())
    assert one == saved[0]


def test_a_directory_with_other_files_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "cmp"
    (out / "logs").mkdir(parents=True)
    (out / "table.csv").write_text("old")
    (out / "logs" / "notes.txt").write_text("mine")
    argv = [*COMMON, "--seeds", "1", "--controllers", "pid", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err and "not an output of fsigc compare" in err
    assert (out / "table.csv").read_text() == "old"
    assert (out / "logs" / "notes.txt").read_text() == "mine"


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert main([*COMMON, "--seeds", "1", "--controllers", "pid", "--out", str(taken)]) == 2
    assert "existing file" in capsys.readouterr().err
    assert taken.read_text() == "x"


def test_skip_beyond_the_last_logged_step_is_refused_before_flying(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [*COMMON, "--seeds", "1", "--controllers", "pid", "--skip", "1", "--out", str(out)]
    assert main(argv) == 2
    assert "skip" in capsys.readouterr().err
    assert not out.exists()


def test_ctrl_c_keeps_the_finished_runs_and_exits_130(tmp_path):
    out = tmp_path / "cmp"
    # 40 runs of 2 s: far more than can finish between the first one and the interrupt
    argv = ["compare", "--scenario", "sinusoid", "--seeds", "40", "--duration", "2",
            "--controllers", "pid", "--out", str(out), "--quiet", "--jobs", "1"]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "fsigc.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "Traceback" not in stderr
    kept = sorted(p.name for p in (out / "runs").glob("*.json"))
    assert 1 <= len(kept) < 40
    assert f"kept the {len(kept)} finished runs of 40" in stderr
    saved = json.loads((out / "runs.json").read_text())
    assert sorted(f"{r['controller']}_seed{r['seed']}.json" for r in saved) == kept
    for r in saved:
        own = json.loads((out / "runs" / f"{r['controller']}_seed{r['seed']}.json").read_text())
        assert own == r
        assert r["metrics"]["samples"] == 200
    assert (out / "logs" / "pid_seed0.csv").is_file()
    assert not (out / "table.csv").exists() and not list(out.glob("*.png"))
    assert not list(out.rglob("*.tmp"))


def test_run_campaign_reports_each_run_as_it_finishes_after_on_start():
    import pytest

    from fsigc.experiments import run_campaign

    events: list = []
    res = run_campaign(
        "sinusoid", ["pid"], seeds=2, duration=0.5,
        on_start=lambda n: events.append(("start", n)), on_run=events.append,
    )  # fmt: skip
    assert events[0] == ("start", 2)
    assert events[1:] == res.runs

    def refuse(_n):
        raise ValueError("no room")

    flown: list = []
    with pytest.raises(ValueError, match="no room"):
        run_campaign(
            "sinusoid", ["pid"], seeds=1, duration=0.5, on_start=refuse, on_run=flown.append
        )
    assert flown == []
