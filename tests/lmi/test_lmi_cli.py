"""The fsigc-lmi command line on the example files."""

import json
import os
import subprocess
import sys
from pathlib import Path

from lmi.certificate import content_digest
from lmi.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "lmi"


def test_certify_check_and_tamper(tmp_path, capsys):
    out = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "sampled_loop.json"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "CERTIFIED" in text and "ultimate bound" in text
    assert main(["check", str(out)]) == 0
    assert "re-checked" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert [c["kind"] for c in doc["certificates"]] == ["stability", "ellipsoid"]
    # tampered delay (digest recomputed so that only the mathematics can catch it)
    cert = doc["certificates"][0]
    cert["delay"] = {"value": 9}
    cert["digest"] = content_digest(cert)
    out.write_text(json.dumps(doc))
    assert main(["check", str(out)]) == 2
    assert "CertificateError" in capsys.readouterr().err


def test_not_certified_exits_1(tmp_path, capsys):
    doc = json.loads((EXAMPLES / "seuret2013_constant.json").read_text())
    doc["delay"] = 6.5  # above the exact margin 6.17258
    path = tmp_path / "sys.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "cert.json"
    assert main(["certify", str(path), "--out", str(out)]) == 1
    assert "CERTIFIED" in capsys.readouterr().out
    assert main(["check", str(out)]) == 1  # well-formed, claims nothing


def test_max_delay_prints_admissible_delay(capsys):
    assert main(["max-delay", str(EXAMPLES / "sampled_loop.json")]) == 0
    text = capsys.readouterr().out
    # lifted matrix: stable for d <= 6, not 7
    assert "certified for every integer delay in [0, 6]" in text
    assert main(["max-delay", str(EXAMPLES / "pure_delay.json"), "--criterion", "jensen"]) == 0
    assert "1.414" in capsys.readouterr().out


def test_every_example_certifies(capsys):
    for path in sorted(EXAMPLES.glob("*.json")):
        assert main(["certify", str(path)]) == 0, path.name
    capsys.readouterr()


def test_python_dash_m_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "lmi", "certify", str(EXAMPLES / "pure_delay.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "CERTIFIED" in proc.stdout


def test_a_closed_pipe_ends_quietly(tmp_path):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "sampled_loop.json"), "--out", str(cert)]) == 0
    # the reader is gone before anything is written (``fsigc-lmi check CERT | head -0``),
    # with stdout written at once and block-buffered (flushed only at the end)
    for unbuffered in ("1", ""):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
        if unbuffered:
            env["PYTHONUNBUFFERED"] = unbuffered
        proc = subprocess.Popen(
            [sys.executable, "-m", "lmi", "check", str(cert)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        proc.stdout.close()
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=60) == 1, err
        assert "Traceback" not in err and "BrokenPipeError" not in err, err
