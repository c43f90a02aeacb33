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


def _bump_axis(doc):
    doc["disturbance"]["bounds"]["split"]["axis_bounds_m"][1] *= 0.5


def _weaker_assumption(doc):
    doc["disturbance"]["w_bar_det"] *= 0.5


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (_bump_headline, "ultimate_bound_m: .* is not the split bound"),
        (_bump_axis, r"disturbance: differs from certificate \[0\]'s own copy"),
        (_weaker_assumption, r"disturbance: differs from certificate \[0\]'s own copy"),
        (lambda doc: doc.update(verdict="NOT CERTIFIED"), "verdict: NOT CERTIFIED, but all"),
        (lambda doc: doc["inputs"].update(controller="pid"), "inputs: differs from certificate"),
    ],
    ids=["headline", "axis", "assumption", "verdict", "inputs"],
)
def test_an_edited_copy_is_named_and_exits_2(certified, tmp_path, capsys, edit, field):
    d = _copy(certified, tmp_path / "edited", edit)
    with pytest.raises(SummaryMismatchError, match=field):
        check_summary_files(d)
    assert main(["verify", str(d)]) == 2
    assert "SummaryMismatchError" in capsys.readouterr().err


def _forge_both(src, dst, edit):
    """Apply ``edit`` to the summary's disturbance and to every certificate's own copy, with
    the digests recomputed (the unkeyed digests do not stop this): the checks that remain."""
    from lmi.certificate import content_digest

    d = _copy(src, dst, lambda doc: edit(doc["disturbance"]))
    summary = json.loads((d / "summary.json").read_text())
    doc = json.loads((d / "certificate.json").read_text())
    certs = doc["certificates"]
    for cert in certs:
        cert["parameters"]["fsigc"]["disturbance"] = summary["disturbance"]
        for term in cert["parameters"].get("terms", []) if cert["kind"] == "sum" else []:
            term["digest"] = certs[term["index"]]["digest"]
        cert["digest"] = content_digest(cert)
    (d / "certificate.json").write_text(json.dumps(doc))
    return d


def _headline_is_an_axis(dist):
    s = dist["bounds"]["split"]
    s["ultimate_bound_m"] = s["axis_bounds_m"][0]
    s["certificate_index"] = s["axis_certificate_indices"][0]


def _swap_axes(dist):
    s = dist["bounds"]["split"]
    s["axis_bounds_m"].reverse()
    s["axis_certificate_indices"].reverse()


def _peak_is_split(dist):
    b = dist["bounds"]
    for key in ("ultimate_bound_m", "certificate_index"):
        b["peak"][key] = b["split"][key]


def _smaller_w_bar(dist):
    dist["w_bar_det"] *= 0.5


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (
            _headline_is_an_axis,
            "split.ultimate_bound_m: names certificate .*, not the 'split bound on",
        ),
        (_swap_axes, r"split.axis_bounds_m\[0\]: names certificate .*, not axis 0"),
        (_peak_is_split, "peak.ultimate_bound_m: names certificate .*, not the 'peak bound on"),
        (_smaller_w_bar, "disturbance.w_bar_det: .* but certificate .* weighs"),
    ],
    ids=["headline-is-an-axis", "axes-swapped", "peak-is-split", "weights"],
)
def test_a_forgery_of_summary_and_certificate_copies_is_still_named(
    certified, tmp_path, edit, field
):
    d = _forge_both(certified, tmp_path / "forged", edit)
    with pytest.raises(SummaryMismatchError, match=field):
        check_summary_files(d)


def test_axis_indices_dropped_everywhere_are_refused_while_axis_sums_exist(certified, tmp_path):
    def drop(dist):
        for b in ("split", "peak"):
            dist["bounds"][b].pop("axis_certificate_indices", None)

    d = _forge_both(certified, tmp_path / "noaxis", drop)
    with pytest.raises(SummaryMismatchError, match="missing, but the file holds per-axis sum"):
        check_summary_files(d)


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


def test_a_loop_not_certified_stable_exits_1_and_claims_no_bound(tmp_path, capsys):
    out = tmp_path / "unstable"
    args = ["certify", "--controller", "igc-mpc", "--scenario", "sinusoid", "--out", str(out),
            "--gain-scale", "40", *FAST]  # fmt: skip
    assert main(args) == 1
    capsys.readouterr()
    result = check_summary_files(out)
    assert "no bound claimed (the loop is not certified stable)" in result.checked
    assert not all(r.certified for r in result.reports)
    assert main(["verify", str(out)]) == 1
    # a bound claimed for it is refused
    d = _copy(out, tmp_path / "claimed", lambda doc: doc.update(ultimate_bound_m=0.5))
    with pytest.raises(SummaryMismatchError, match="ultimate_bound_m: claims a bound"):
        check_summary_files(d)
