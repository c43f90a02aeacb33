"""``summary.json`` against its certificates: faithful copies pass, every edit is named."""

from __future__ import annotations

import json
import shutil

import pytest

from fsigc.cli import main
from lmi import CertificateError
from verification.summary_check import SummaryMismatchError, check_summary_files

FAST = ["--delay", "0.02", "--option", "disturbance_observer=0", "--runs", "1", "--stride", "5",
        "--duration", "10", "--epsilon", "0.05", "--beta", "0.01", "--no-delay-range",
        "--no-trace"]  # fmt: skip


@pytest.fixture(scope="module")
def certified(tmp_path_factory):
    out = tmp_path_factory.mktemp("cert") / "igc-mpc"
    args = ["certify", "--controller", "igc-mpc", "--scenario", "sinusoid", "--out", str(out)]
    assert main([*args, *FAST]) == 0
    return out


def _copy(src, dst, edit=None):
    shutil.copytree(src, dst)
    if edit is not None:
        doc = json.loads((dst / "summary.json").read_text())
        edit(doc)
        (dst / "summary.json").write_text(json.dumps(doc))
    return dst


def test_a_faithful_summary_checks_every_copy_against_its_certificate(certified, capsys):
    result = check_summary_files(certified)
    assert result.complete and all(r.certified for r in result.reports)
    summary = json.loads((certified / "summary.json").read_text())
    split = summary["disturbance"]["bounds"]["split"]
    # the headline and each axis: the stated totals of the sum certificates they name
    certs = json.loads((certified / "certificate.json").read_text())["certificates"]
    pairs = zip(split["axis_bounds_m"], split["axis_certificate_indices"], strict=True)
    for value, i in [(split["ultimate_bound_m"], split["certificate_index"]), *pairs]:
        assert certs[i]["kind"] == "sum" and certs[i]["bounds"]["total"] == value
    assert any(f"= [{split['certificate_index']}]" in line for line in result.checked)
    assert main(["verify", str(certified)]) == 0
    out = capsys.readouterr().out
    assert "all CERTIFIED" in out and "ultimate_bound_m, axis_bounds_m = the split bound" in out


def _bump_headline(doc):
    doc["ultimate_bound_m"] *= 0.9
    doc["disturbance"]["bounds"]["split"]["ultimate_bound_m"] *= 0.9


def _bump_axis(doc):
    doc["disturbance"]["bounds"]["split"]["axis_bounds_m"][1] *= 0.5


def _other_bound(doc):
    doc["disturbance"]["bound_used"] = "peak"


def _point_elsewhere(doc):
    doc["disturbance"]["bounds"]["split"]["certificate_index"] = 0


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (_bump_headline, "disturbance.bounds.split.ultimate_bound_m"),
        (_bump_axis, r"disturbance.bounds.split.axis_bounds_m\[1\]"),
        (_other_bound, "ultimate_bound_m: .* is not the peak bound"),
        (_point_elsewhere, r"names certificate \[0\], a 'stability', not a sum"),
    ],
    ids=["headline", "axis", "bound-used", "index"],
)
def test_an_edited_copy_is_named_and_exits_2(certified, tmp_path, capsys, edit, field):
    d = _copy(certified, tmp_path / "edited", edit)
    with pytest.raises(SummaryMismatchError, match=field):
        check_summary_files(d)
    assert main(["verify", str(d)]) == 2
    assert "SummaryMismatchError" in capsys.readouterr().err


def test_a_summary_without_axis_certificates_is_reported_unchecked(certified, tmp_path, capsys):
    def drop(doc):
        for b in doc["disturbance"]["bounds"].values():
            if isinstance(b, dict):
                b.pop("axis_certificate_indices", None)

    d = _copy(certified, tmp_path / "old", drop)
    result = check_summary_files(d)
    assert not result.complete and "split.axis_bounds_m: names no certificate" in "".join(
        result.unchecked
    )
    assert main(["verify", str(d)]) == 1
    assert "NOT CHECKED" in capsys.readouterr().out


def test_a_tampered_certificate_or_a_missing_summary_fails_named(certified, tmp_path, capsys):
    d = _copy(certified, tmp_path / "tampered")
    doc = json.loads((d / "certificate.json").read_text())
    doc["certificates"][-1]["bounds"]["total"] *= 0.5  # the digest no longer matches
    (d / "certificate.json").write_text(json.dumps(doc))
    with pytest.raises(CertificateError):
        check_summary_files(d)
    assert main(["verify", str(d)]) == 2
    e = _copy(certified, tmp_path / "nosummary")
    (e / "summary.json").unlink()
    with pytest.raises(SummaryMismatchError, match=r"summary\.json: cannot read"):
        check_summary_files(e)


def test_a_verdict_without_its_bounds_is_refused(certified):
    from lmi import load_certificates
    from verification.summary_check import check_summary

    certs = load_certificates(certified / "certificate.json")
    with pytest.raises(SummaryMismatchError, match="verdict: claims a bound"):
        check_summary({"verdict": "CERTIFIED", "disturbance": {}}, certs)
    plain = check_summary({"verdict": "NOT_CERTIFIED", "disturbance": {}}, certs)
    assert plain.checked == ["no bound claimed (the loop is not certified stable)"]
