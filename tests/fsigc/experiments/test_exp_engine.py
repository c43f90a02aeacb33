"""The campaign engine on Dask: the same rows serially, on 1 and 2 local workers and on a real
``dask scheduler`` + ``dask worker`` pair; a killed worker and Ctrl-C lose no finished run and
``--resume`` completes the campaign to the uninterrupted result.

Every campaign runs through ``python -m fsigc.cli`` in a subprocess, so each process runs the
numerical libraries single-threaded as the command line sets them (a multi-threaded BLAS may
round differently than the workers' single-threaded one). The Dask processes listen on
127.0.0.1 only and are always torn down.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fsigc.experiments.engine import Engine, EngineError, run_batch

ROOT = Path(__file__).resolve().parents[3]
BIN = Path(sys.executable).parent
ENV = {
    k: v
    for k, v in os.environ.items()
    if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
}
ENV["PYTHONPATH"] = os.pathsep.join([str(ROOT), *sys.path])
# a worker without a nanny does not get Dask's single-threaded BLAS settings: give them
WORKER_ENV = {**ENV, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

SPEC = {
    "scenario": "sinusoid",
    "controllers": ["pid", "igc-mpc"],
    "runs": 4,
    "duration": 1.0,
    "seed": 7,
    "dispersions": {
        "mass": {"dist": "uniform", "low": 2.2, "high": 2.8},
        "inertia_scale": {"dist": "choice", "values": [0.8, 1.0, 1.25]},
        "tau_act": {"dist": "normal", "mean": 0.015, "std": 0.005, "low": 0.0},
        "wind_speed": {"dist": "uniform", "low": 0.0, "high": 4.0},
        "wind_direction": {"dist": "uniform", "low": 0.0, "high": 360.0},
        "delay_steps": {"dist": "integers", "low": 3, "high": 7},
        "pos_std": {"dist": "lognormal", "median": 0.1, "sigma": 0.3},
        "offset_x": {"dist": "normal", "mean": 0.0, "std": 0.3},
    },
    "bound": {"bound_m": 0.3, "per_step_probability": 0.999},
}


def _campaign(spec_path: Path, out: Path, *extra: str, timeout: float = 240) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", "fsigc.cli", "campaign", str(spec_path), "--out", str(out),
         "--quiet", "--no-plots", *extra],
        capture_output=True, text=True, env=ENV, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _rows(out: Path) -> dict[tuple[int, str], dict]:
    rows = {}
    for line in (out / "runs.jsonl").read_text().splitlines():
        row = json.loads(line)
        row.pop("wall_time", None)  # the only field that depends on the machine
        rows[(row["draw"], row["controller"])] = row
    return rows


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


def _worker(address: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny", "--host",
         "127.0.0.1", "--no-dashboard"],
        env=WORKER_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def _wait_for_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(n, timeout=90)


@pytest.fixture(scope="module")
def cluster():
    """A real ``dask scheduler`` and one ``dask worker`` on 127.0.0.1 (torn down after)."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    procs = [
        subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                port,
                "--no-dashboard",
            ],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        procs.append(_worker(address))
        _wait_for_workers(address, 1)
        yield address, procs
    finally:
        _stop(procs)


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "spec.json"
    path.write_text(json.dumps(SPEC))
    return path


@pytest.fixture(scope="module")
def serial(spec_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "c"
    stdout = _campaign(spec_file, out, "--jobs", "0")
    return out, stdout


def test_serial_campaign_rows_follow_the_spec(serial):
    out, stdout = serial
    rows = _rows(out)
    assert sorted(rows) == [(d, c) for d in range(4) for c in ("igc-mpc", "pid")]
    for (draw, _c), row in rows.items():
        assert row["seed"] == 7 + draw and row["status"] == "ok" and row["attempts"] == 1
        assert row["steps"] == 100 and 0 <= row["steps_inside"] <= 100
        assert 2.2 <= row["params"]["mass"] < 2.8
        assert row["params"]["delay_steps"] in range(3, 8)
    # the two controllers of a draw fly the same drawn parameters
    for draw in range(4):
        assert rows[(draw, "pid")]["params"] == rows[(draw, "igc-mpc")]["params"]
    assert "IGC-MPC" in stdout and "Clopper" in stdout


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_local_workers_give_the_serial_rows_bit_for_bit(serial, spec_file, tmp_path, jobs):
    out = tmp_path / "c"
    _campaign(spec_file, out, "--jobs", jobs, "--batch-size", "1")
    assert _rows(out) == _rows(serial[0])


def test_a_real_scheduler_and_worker_give_the_serial_rows(serial, spec_file, tmp_path, cluster):
    address, _procs = cluster
    out = tmp_path / "c"
    _campaign(spec_file, out, "--scheduler", address)
    assert _rows(out) == _rows(serial[0])


def test_killed_worker_and_ctrl_c_lose_nothing_and_resume_completes(tmp_path, cluster):
    address, procs = cluster
    spec = {**SPEC, "controllers": ["pid"], "runs": 60, "duration": 3.0, "seed": 100}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    victim = _worker(address)
    procs.append(victim)  # torn down with the cluster whatever happens
    _wait_for_workers(address, 2)
    out = tmp_path / "c"
    client = subprocess.Popen(
        [sys.executable, "-m", "fsigc.cli", "campaign", str(spec_path), "--out", str(out),
         "--quiet", "--no-plots", "--scheduler", address, "--batch-size", "1"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        runs = out / "runs.jsonl"
        deadline = time.monotonic() + 120

        def n_rows() -> int:
            return len(runs.read_text().splitlines()) if runs.is_file() else 0

        while n_rows() < 3:
            assert client.poll() is None, client.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        victim.kill()  # a worker dies mid-campaign: Dask re-runs its task on the other
        victim.wait(timeout=10)
        while n_rows() < 8:
            assert client.poll() is None, client.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        before = n_rows()
        client.send_signal(signal.SIGINT)
        _stdout, stderr = client.communicate(timeout=60)
    finally:
        if client.poll() is None:
            client.kill()
    assert client.returncode == 130, stderr
    assert "Traceback" not in stderr
    kept = _rows(out)
    assert before <= len(kept) < 60
    assert f"kept the {len(kept)} finished runs" in stderr
    # --resume flies only the missing runs (here in this process) ...
    stdout = _campaign(spec_path, out, "--resume", "--jobs", "0")
    assert f"{60 - len(kept)} runs flown" in stdout
    resumed = _rows(out)
    assert len((out / "runs.jsonl").read_text().splitlines()) == 60  # nothing flown twice
    # ... and the result equals the uninterrupted campaign's
    whole = tmp_path / "whole"
    _campaign(spec_path, whole, "--jobs", "0")
    assert resumed == _rows(whole)


def _fails_first(path: str) -> str:
    marker = Path(path)
    if not marker.exists():
        marker.write_text("x")
        raise RuntimeError("first attempt fails")
    return "ok"


def _always_fails(x: int) -> int:
    raise ValueError(f"bad {x}")


def test_a_raising_run_is_retried_once_and_then_recorded(tmp_path):
    marker = tmp_path / "m"
    out = run_batch(_fails_first, [("a", str(marker)), ("b", 3)], retries=1)
    assert out[0].ok and out[0].value == "ok" and out[0].attempts == 2
    assert out[0].first_error == "RuntimeError: first attempt fails"
    # the second item's function cannot run on an int: recorded after two attempts
    assert not out[1].ok and out[1].attempts == 2 and out[1].error_type == "TypeError"
    with Engine(workers=0) as engine:
        got = engine.map(_always_fails, [(k, k) for k in range(3)])
    assert [(o.key, o.attempts, o.error) for o in got] == [
        (k, 2, f"ValueError: bad {k}") for k in range(3)
    ]


def test_bad_engine_settings_are_named_errors():
    with pytest.raises(EngineError, match="workers"):
        Engine(workers=-1)
    with pytest.raises(EngineError, match="does not answer"):
        Engine(scheduler=f"tcp://127.0.0.1:{_free_port()}", timeout=1).__enter__()


def test_ctrl_c_on_a_local_cluster_exits_130_and_keeps_the_rows(tmp_path):
    spec = {**SPEC, "controllers": ["pid"], "runs": 200, "duration": 3.0}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    out = tmp_path / "c"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fsigc.cli", "campaign", str(spec_path), "--out", str(out),
         "--quiet", "--no-plots", "--jobs", "2"],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        runs = out / "runs.jsonl"
        deadline = time.monotonic() + 120
        while not (runs.is_file() and len(runs.read_text().splitlines()) >= 3):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        _stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    kept = _rows(out)
    assert 3 <= len(kept) < 200 and f"kept the {len(kept)} finished runs" in stderr
    assert all(row["status"] == "ok" for row in kept.values())


def test_compare_on_two_local_workers_prints_the_serial_table(tmp_path):
    tables = []
    for jobs in ("1", "2"):
        proc = subprocess.run(
            [sys.executable, "-m", "fsigc.cli", "compare", "--scenario", "sinusoid", "--seeds",
             "2", "--duration", "1", "--controllers", "pid,igc-mpc", "--quiet", "--no-plots",
             "--jobs", jobs, "--out", str(tmp_path / jobs)],
            capture_output=True, text=True, env=ENV, timeout=240,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        # everything but the last line (the wall time)
        tables.append(proc.stdout.splitlines()[:-1])
        runs = json.loads((tmp_path / jobs / "runs.json").read_text())
        tables.append([(r["controller"], r["seed"], r["metrics"]) for r in runs])
    assert tables[0] == tables[2] and tables[1] == tables[3]
    assert any(line.startswith("IGC-MPC") for line in tables[0])


def test_a_lost_scheduler_keeps_the_finished_runs_and_resume_completes(tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    scheduler = subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    procs = [scheduler, _worker(address)]
    spec = {**SPEC, "controllers": ["pid"], "runs": 24, "duration": 2.0}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    out = tmp_path / "c"
    try:
        _wait_for_workers(address, 1)
        client = subprocess.Popen(
            [sys.executable, "-m", "fsigc.cli", "campaign", str(spec_path), "--out", str(out),
             "--quiet", "--no-plots", "--scheduler", address, "--batch-size", "1"],
            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        procs.append(client)
        runs = out / "runs.jsonl"
        deadline = time.monotonic() + 120
        while not (runs.is_file() and len(runs.read_text().splitlines()) >= 3):
            assert client.poll() is None, client.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        scheduler.kill()
        _stdout, stderr = client.communicate(timeout=120)
    finally:
        _stop(procs)
    assert client.returncode == 1, stderr
    assert "Traceback" not in stderr and "run again with --resume" in stderr
    kept = _rows(out)
    assert 3 <= len(kept) < 24
    _campaign(spec_path, out, "--resume", "--jobs", "0")
    whole = tmp_path / "whole"
    _campaign(spec_path, whole, "--jobs", "0")
    assert _rows(out) == _rows(whole)
