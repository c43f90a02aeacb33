"""Bad input becomes a named error (exit 2, no traceback) before any work is done."""

import json
from pathlib import Path

import numpy as np
import pytest

from lmi import DelaySystem, LmiInputError, ProblemTooLargeError, certify, ultimate_bound
from lmi.certificate import content_digest
from lmi.cli import main
from lmi.continuous import wirtinger_interval
from lmi.size import DEFAULT_MEMORY_LIMIT, check_size, estimate_size

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "lmi"
GOOD = {"domain": "continuous", "A": [[-2.0, 0.0], [0.0, -0.9]],
        "Ad": [[-1.0, 0.0], [-1.0, -1.0]], "E": [[1.0], [0.0]], "delay": 1.0,
        "criterion": "jensen"}  # fmt: skip
BIG_INT = "1" + "0" * 399  # 400 digits: beyond double range as an integer
BIG_FLOAT = "1" * 400 + ".5"  # 400 digits: json would read inf


def _certify(tmp_path, capsys, text, *extra):
    path = tmp_path / "sys.json"
    path.write_text(text)
    code = main(["certify", str(path), *extra])
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, out


def _with(change: dict, raw: dict | None = None) -> str:
    """GOOD with ``change``, and with raw JSON text substituted for the values in ``raw``."""
    doc = GOOD | change
    text = json.dumps(doc)
    for token, literal in (raw or {}).items():
        text = text.replace(json.dumps(token), literal)
    return text


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (_with({"delay": 1e300}), "delay"),
        (_with({"delay": "@"}, {"@": BIG_INT}), "delay"),
        (_with({"delay": "@"}, {"@": BIG_FLOAT}), "json"),
        (_with({"delay": {"min": 0.0, "max": 1e300}}), "delay.max"),
        (_with({"A": [[-1e308, 0.0], [0.0, -1.0]]}), "A"),
        (_with({"Ad": [["@", 0.0], [0.0, 0.0]]}, {"@": BIG_INT}), "Ad"),
        (_with({"A": [["@", 0.0], [0.0, -1.0]]}, {"@": BIG_FLOAT}), "json"),
        (_with({"disturbance_bound": 1e308}), "disturbance_bound"),
        (_with({"disturbance_bound": 1e-308}), "disturbance_bound"),
        (_with({"disturbance_bound": "@"}, {"@": BIG_INT}), "disturbance_bound"),
        (_with({"margin": 1e-13}), "margin"),
        (_with({"margin": 0.0}), "margin"),
        (_with({"delay": {"min": 0.5, "max": 1.0, "rate": -1.0}}), "delay.rate"),
        (_with({"delay": {"value": 1.0, "rate": 0.5}}), "delay.rate"),
        (_with({}).replace('"domain"', '"A": [[1.0]], "domain"', 1), "json"),  # duplicate A
    ],
)
def test_bad_system_file_exits_2(tmp_path, capsys, text, field):
    code, out = _certify(tmp_path, capsys, text)
    assert code == 2
    assert f": {field}:" in out.err, out.err
    assert out.err.count("\n") == 1  # one line
    assert "CERTIFIED" not in out.out  # refused before solving


def test_duplicate_key_message_names_the_key(tmp_path, capsys):
    code, out = _certify(tmp_path, capsys, _with({}).replace('"domain"', '"A": 1, "domain"', 1))
    assert code == 2 and "duplicate key 'A'" in out.err


def test_limits_at_the_python_api():
    sys = DelaySystem(A=[[-1.0]], Ad=[[0.5]], E=[[1.0]], domain="continuous")
    for bad in (1e300, 10**400):
        with pytest.raises(LmiInputError) as err:
            certify(sys, "jensen", bad)
        assert err.value.field == "delay"
    with pytest.raises(LmiInputError) as err:
        DelaySystem(A=[[10**400]], domain="continuous")
    assert err.value.field == "A"
    with pytest.raises(LmiInputError) as err:
        certify(sys, "jensen", 1.0, margin=1e-13)
    assert err.value.field == "margin"
    for w in (1e308, 1e-308, float("nan")):
        with pytest.raises(LmiInputError) as err:
            ultimate_bound(sys, w, 1.0)
        assert err.value.field == "disturbance_bound"
    # a w_bar ||E|| the checker's exact rescaling could not represent
    tiny = DelaySystem(A=[[-1.0]], E=[[1e-200]], domain="continuous")
    with pytest.raises(LmiInputError) as err:
        ultimate_bound(tiny, 1.0)
    assert err.value.field == "disturbance_bound"


@pytest.mark.parametrize("where", ["dir", "missing-parent", "file-as-parent"])
def test_bad_out_exits_2_before_solving(tmp_path, capsys, where):
    target = {"dir": tmp_path, "missing-parent": tmp_path / "no" / "cert.json",
              "file-as-parent": tmp_path / "sys.json" / "cert.json"}[where]  # fmt: skip
    code, out = _certify(tmp_path, capsys, json.dumps(GOOD), "--out", str(target))
    assert code == 2 and ": out:" in out.err
    assert out.out == ""  # at once: nothing was solved, nothing lost


def test_duplicate_key_in_certificate_file(tmp_path, capsys):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "pure_delay.json"), "--out", str(cert)]) == 0
    text = cert.read_text()
    assert main(["check", str(cert)]) == 0
    cert.write_text(text.replace('"kind": "stability"', '"kind": "stability", "kind": "x"', 1))
    capsys.readouterr()
    assert main(["check", str(cert)]) == 2
    assert "duplicate key 'kind'" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["inf", "2.0", True, [1.0], None, {"v": 1}])
def test_check_refuses_mistyped_bounds(tmp_path, capsys, value):
    cert = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "scalar_bound.json"), "--out", str(cert)]) == 0
    doc = json.loads(cert.read_text())
    ell = doc["certificates"][1]
    assert ell["kind"] == "ellipsoid"
    ell["bounds"]["state"] = value
    ell["digest"] = content_digest(ell)
    cert.write_text(json.dumps(doc))
    capsys.readouterr()
    assert main(["check", str(cert)]) == 2
    err = capsys.readouterr().err
    assert "bounds.state" in err and "Traceback" not in err


def _interval_sizes(n: int) -> tuple[int, list[int]]:
    """Closed form for wirtinger_interval with h1 > 0 and a rate < 1: P (3n), S1, R1, S2,
    R2, S3 (n, symmetric), X (2n, full), plus t; LMIs 2 x 7n and 4n, positivity blocks."""
    scalars = 1 + 3 * n * (3 * n + 1) // 2 + 5 * n * (n + 1) // 2 + 4 * n * n
    dims = sorted([3 * n] + [n] * 5 + [7 * n, 7 * n, 4 * n])
    return scalars, dims


def test_size_estimate_matches_the_closed_form():
    rng = np.random.default_rng(1)
    for n in (1, 3, 5):
        sys = DelaySystem(A=rng.normal(size=(n, n)), Ad=rng.normal(size=(n, n)),
                          domain="continuous")  # fmt: skip
        size = estimate_size(wirtinger_interval(sys, 0.5, 1.0, 0.3))
        scalars, dims = _interval_sizes(n)
        assert size.scalar_variables == scalars
        assert sorted(size.lmi_dims) == dims
        # the He(P A0) term alone: nnz(J1) * nnz(G1) coefficients, twice
        assert size.coefficients > 2 * n * (n * n)


def test_too_large_sdp_is_refused_with_its_estimate(tmp_path, capsys):
    rng = np.random.default_rng(0)
    n = 60
    A = (-np.eye(n) + 0.01 * rng.normal(size=(n, n))).round(6)
    doc = {"domain": "continuous", "A": A.tolist(), "Ad": (0.1 * np.eye(n)).tolist(),
           "delay": {"min": 0.1, "max": 0.5, "rate": 0.5}, "criterion": "wirtinger"}  # fmt: skip
    code, out = _certify(tmp_path, capsys, json.dumps(doc))
    assert code == 2
    assert "ProblemTooLargeError: memory_limit:" in out.err
    assert "scalar variables" in out.err and "GiB" in out.err
    # the same refusal from the API, and the estimate is far above the default limit
    sys = DelaySystem(A=A, Ad=0.1 * np.eye(n), domain="continuous")
    with pytest.raises(ProblemTooLargeError) as err:
        certify(sys, "wirtinger", (0.1, 0.5, 0.5))
    assert isinstance(err.value, ValueError) and err.value.field == "memory_limit"
    assert estimate_size(wirtinger_interval(sys, 0.1, 0.5, 0.5)).bytes > 10 * DEFAULT_MEMORY_LIMIT


def test_memory_limit_is_overridable(tmp_path, capsys):
    text = json.dumps(GOOD | {"criterion": "wirtinger"})
    code, out = _certify(tmp_path, capsys, text, "--memory-limit", "1e-6")
    assert code == 2 and "memory_limit" in out.err
    code, out = _certify(tmp_path, capsys, text, "--memory-limit", "0")  # no limit
    assert code == 0 and "CERTIFIED" in out.out
    code, out = _certify(tmp_path, capsys, text, "--memory-limit", "-1")
    assert code == 2 and "--memory-limit" in out.err
    sys = DelaySystem(A=GOOD["A"], Ad=GOOD["Ad"], domain="continuous")
    with pytest.raises(ProblemTooLargeError):
        check_size(wirtinger_interval(sys, 0.5, 1.0, None), memory_limit=1.0)
    assert certify(sys, "jensen", 1.0, memory_limit=None).certified


def test_too_many_states_is_refused_before_the_program_is_built():
    n = 1500
    sys = DelaySystem(A=-np.eye(n), Ad=0.1 * np.eye(n), domain="continuous")
    with pytest.raises(ProblemTooLargeError) as err:
        certify(sys, "delay-independent", 1.0)
    assert err.value.field == "memory_limit" and "n = 1500 states" in str(err.value)
