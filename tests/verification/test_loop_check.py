"""``fsigc verify`` against the loop re-derived from the controller and scenario it names.

Each forgery below rewrites ``certificate.json`` and ``summary.json`` consistently (every
digest recomputed, every sum re-derived by ``lmi``), so ``fsigc-lmi check`` and the summary
copies alone pass it; the re-derived loop is what refuses it.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import lmi
from fsigc.cli import main
from lmi.certificate import content_digest
from lmi.cli import main as lmi_main
from verification.linear import lifted_loop
from verification.loop_check import LoopMismatchError, check_linearity, check_loop, rederive
from verification.summary_check import check_summary_files

ETA = "estimation error bound (assumed)"


def _load(d):
    summary = json.loads((d / "summary.json").read_text())
    certs = json.loads((d / "certificate.json").read_text())["certificates"]
    return summary, certs


def _write(d, summary, certs):
    """Embed the summary's copies in every certificate and redo every digest, in file order
    (a sum records its components' digests, so those come first)."""
    for c in certs:
        emb = c["parameters"].get("fsigc")
        if isinstance(emb, dict):
            for key in ("inputs", "disturbance", "assumptions"):
                emb[key] = summary[key]
        for t in c["parameters"].get("terms", []) if c["kind"] == "sum" else []:
            t["digest"] = certs[t["index"]]["digest"]
        c["digest"] = content_digest(c)
    (d / "certificate.json").write_text(json.dumps({"certificates": certs}))
    (d / "summary.json").write_text(json.dumps(summary))


def _resum(certs, i, keep=lambda term: True):
    """Re-derive sum ``i`` by lmi from the terms ``keep`` accepts (the new bounds)."""
    p = certs[i]["parameters"]
    terms = [lmi.SumTerm(t["index"], t["bound"], t["weight"], t["per_unit"], t["label"])
             for t in p["terms"] if keep(t)]  # fmt: skip
    offsets = {o["label"]: o["value"] for o in p["offsets"]}
    new = lmi.bound_sum(certs[:i], terms, offsets=offsets, name=p["name"]).to_dict()
    p["terms"] = new["parameters"]["terms"]
    certs[i]["bounds"] = new["bounds"]


def _restate_bounds(summary, certs):
    """The summary's bounds = the (re-derived) totals of the sums it names."""
    bounds = summary["disturbance"]["bounds"]
    for kind in ("split", "peak"):
        b = bounds[kind]
        b["ultimate_bound_m"] = certs[b["certificate_index"]]["bounds"]["total"]
        b["axis_bounds_m"] = [certs[i]["bounds"]["total"] for i in b["axis_certificate_indices"]]
    used = bounds[summary["disturbance"]["bound_used"]]
    summary["ultimate_bound_m"] = used["ultimate_bound_m"]
    summary["axis_bounds_m"] = used["axis_bounds_m"]


def _sums(summary):
    out = []
    for b in (summary["disturbance"]["bounds"][k] for k in ("split", "peak")):
        out += [b["certificate_index"], *b["axis_certificate_indices"]]
    return out


def test_a_good_directory_matches_its_rederived_loop(certified, capsys):
    """The reference: the recorded models are the linearisation of the controller as built,
    and the sums' channels are the lifted loop's own input matrices E_w and E_eta."""
    summary, certs = _load(certified)
    rd = rederive(summary["inputs"])
    worst = lifted_loop(rd.models[-1])
    # independent of the checker: the eta channel's peak gain has the loop's impulse response
    pg = next(c for c in certs if c["kind"] == "peak-gain" and c["parameters"]["channel"] == "eta")
    A, E, C = (np.array(pg["system"][k]) for k in ("A", "E", "outputs"))
    for _ in range(40):
        ref = worst.C @ np.linalg.matrix_power(worst.F, _) @ worst.Eeta
        assert np.allclose(C @ np.linalg.matrix_power(A, _) @ E, ref, atol=1e-10)
    lines = check_loop(summary, certs)
    assert any("cover every input channel" in line for line in lines)
    assert main(["verify", str(certified)]) == 0
    out = capsys.readouterr().out
    assert "inputs.models = the loop re-derived from igc-mpc on sinusoid" in out


def test_a_headline_without_the_estimation_error_term_is_refused(certified, tmp_path, capsys):
    """The consistent rewrite: every headline sum loses its eta term, lmi re-derives the
    smaller totals, the summary states them, every digest is redone."""
    d = tmp_path / "no-eta"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    before = summary["ultimate_bound_m"]
    for i in _sums(summary):
        _resum(certs, i, keep=lambda t: t["label"] != ETA)
    _restate_bounds(summary, certs)
    for kind in ("split", "peak"):
        summary["disturbance"]["bounds"][kind]["eta_part_m"] = 0.0
    _write(d, summary, certs)
    after = json.loads((d / "summary.json").read_text())["ultimate_bound_m"]
    assert after < 0.8 * before  # the eta part was ~30 % of this loop's bound
    # lmi alone cannot see it: the file is internally consistent
    assert lmi_main(["check", str(d / "certificate.json")]) == 0
    # nor the summary's copies: they are the certificates' totals
    assert check_summary_files(d, rederive=False).complete
    capsys.readouterr()
    with pytest.raises(LoopMismatchError, match=r"leaves out the estimation error \(E_eta\)"):
        check_summary_files(d)
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert "LoopMismatchError" in err and "estimation error (E_eta) channel" in err
    assert "split.ultimate_bound_m" in err


def test_a_smaller_input_matrix_is_refused(certified, tmp_path, capsys):
    """The eta channel's peak gain re-solved by lmi for half the input matrix: a valid
    certificate of another loop, and the sums re-derived over it (bound smaller)."""
    d = tmp_path / "half-E"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    j = next(i for i, c in enumerate(certs)
             if c["kind"] == "peak-gain" and c["parameters"]["channel"] == "eta")  # fmt: skip
    old = certs[j]
    A, E, C = (np.array(old["system"][k]) for k in ("A", "E", "outputs"))
    new = lmi.peak_gain(A, 0.5 * E, C, name=old["system"]["name"]).to_dict()
    new["parameters"] = {**new["parameters"], **{k: v for k, v in old["parameters"].items()
                                                 if k not in new["parameters"]}}  # fmt: skip
    assert new["bounds"]["gain"] < 0.51 * old["bounds"]["gain"]
    certs[j] = new
    _write(d, summary, certs)  # the component's digest first, then the sums over it
    for i in _sums(summary):
        _resum(certs, i)
    _restate_bounds(summary, certs)
    _write(d, summary, certs)
    good = json.loads((certified / "summary.json").read_text())["ultimate_bound_m"]
    assert json.loads((d / "summary.json").read_text())["ultimate_bound_m"] < good
    assert lmi_main(["check", str(d / "certificate.json")]) == 0
    assert check_summary_files(d, rederive=False).complete
    capsys.readouterr()
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert f"[{j}] (peak-gain) is no input channel of the loop re-derived" in err
    assert "impulse response differs" in err


def test_a_recorded_model_with_another_gain_is_refused(certified, tmp_path, capsys):
    """inputs.models[1] with a smaller gain, its stability LMI re-solved by lmi for that loop:
    a valid certificate, of a loop the controller does not make."""
    d = tmp_path / "other-K"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    rd = rederive(summary["inputs"])
    m = rd.models[1].with_gain(0.8 * rd.models[1].K)
    summary["inputs"]["models"][1] = m.to_dict()
    F = lifted_loop(m).F
    stab = lmi.certify(lmi.DelaySystem(A=F, name=certs[1]["system"]["name"]),
                       "delay-independent", 0).to_dict()  # fmt: skip
    assert stab["verdict"] == "CERTIFIED"
    stab["parameters"]["fsigc"] = certs[1]["parameters"]["fsigc"]
    certs[1] = stab
    _write(d, summary, certs)
    assert lmi_main(["check", str(d / "certificate.json")]) == 0
    capsys.readouterr()
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert "inputs.models[1].K: differs by up to" in err and "igc-mpc on sinusoid" in err


def test_options_that_change_the_loop_are_refused(certified, tmp_path, capsys):
    """The recorded options are those the loop was built with: naming others (here the
    disturbance observer on) makes another loop, whose first difference is named."""
    d = tmp_path / "options"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    summary["inputs"]["options"] = {"disturbance_observer": 3.0}
    _write(d, summary, certs)
    capsys.readouterr()
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert "inputs.models[0]" in err and "not the loop re-derived" in err


def _linearity(summary, **edit):
    s = json.loads(json.dumps(summary))
    s["assumptions"]["linearity"].update(edit)
    return s


def test_linearity_counts_are_cross_checked(certified, tmp_path, capsys):
    summary, _ = _load(certified)
    lin = summary["assumptions"]["linearity"]
    # one step per control period of the one 10 s run at 0.01 s
    assert lin["steps"] == 1000
    assert check_linearity(summary)
    bad = [
        (dict(fraction_linear=1.0, constraints_inactive=900), "fraction_linear: 1.0, but 900"),
        (dict(steps=500, constraints_inactive=500), "steps: 500, but 1 runs of 10 s"),
        (dict(solver_failures=3), "1000 linear steps and 3 solver failures in 1000"),
        (dict(steps=-1), "steps: expected a count"),
    ]
    for edit, msg in bad:
        with pytest.raises(LoopMismatchError, match=msg):
            check_linearity(_linearity(summary, **edit))
    # stated in the summary only: the certificates' own copy (under their digests) differs
    d = tmp_path / "lin"
    shutil.copytree(certified, d)
    (d / "summary.json").write_text(json.dumps(_linearity(summary, constraints_inactive=990,
                                                          fraction_linear=0.99)))  # fmt: skip
    capsys.readouterr()
    assert main(["verify", str(d)]) == 2
    assert "assumptions: differs from certificate [0]'s own copy" in capsys.readouterr().err
    # rewritten consistently, certificates too: the cross-check still names it
    forged = _linearity(summary, steps=1200, constraints_inactive=1200)
    _, certs = _load(d)
    _write(d, forged, certs)
    assert main(["verify", str(d)]) == 2
    assert "assumptions.linearity.steps: 1200" in capsys.readouterr().err


def test_a_missing_input_cannot_rederive_and_is_refused(certified, tmp_path, capsys):
    d = tmp_path / "noduration"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    del summary["inputs"]["data"]["duration"]
    _write(d, summary, certs)
    capsys.readouterr()
    assert main(["verify", str(d)]) == 2
    assert "inputs.data.duration: missing" in capsys.readouterr().err


def _mlp(scale):
    from fsigc.nn.model import DEFAULT_FEATURES, MLPModel

    rng = np.random.default_rng(0)
    nf = len(DEFAULT_FEATURES)
    return MLPModel(
        weights=[scale * rng.standard_normal((4, nf)), scale * rng.standard_normal((3, 4))],
        biases=[np.zeros(4), np.zeros(3)], in_mean=np.zeros(nf), in_std=np.ones(nf),
        out_mean=np.zeros(3), out_std=np.ones(3),
        box_lo=-1e3 * np.ones(nf), box_hi=1e3 * np.ones(nf),
    )  # fmt: skip


def test_the_nn_loop_is_rebuilt_from_the_weights_it_was_certified_with(
    tmp_path, capsys, monkeypatch
):
    """The IGC-NNMPC's loop depends on the weights file: certify records its SHA-256, verify
    rebuilds the loop from the file with that digest and refuses another file or none."""
    import hashlib

    from fsigc.nn.weights import save

    path = save(_mlp(0.01), tmp_path / "w.npz")
    monkeypatch.setenv("FSIGC_NN_WEIGHTS", str(path))
    out = tmp_path / "nn"
    args = ["certify", "--controller", "igc-nnmpc", "--scenario", "sinusoid", "--out", str(out),
            "--delay", "0.02", "--option", "disturbance_observer=0", "--runs", "1",
            "--stride", "3", "--duration", "4", "--epsilon", "0.05", "--beta", "0.01",
            "--no-delay-range", "--no-trace"]  # fmt: skip
    assert main(args) == 0
    summary, _ = _load(out)
    assert summary["inputs"]["weights"] == {
        "path": str(path.resolve()), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()
    }  # fmt: skip
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    assert "the loop re-derived from igc-nnmpc on sinusoid" in capsys.readouterr().out
    # other weights at the same path: another loop
    save(_mlp(0.02), path)
    assert main(["verify", str(out)]) == 2
    err = capsys.readouterr().err
    assert "inputs.weights.sha256: the loop was certified with weights" in err and str(path) in err
    path.unlink()
    assert main(["verify", str(out)]) == 2
    assert "inputs.weights: no weights file with SHA-256" in capsys.readouterr().err


def test_rerun_rederives_the_data_bounds_a_consistent_rewrite_lowers(certified, tmp_path, capsys):
    """A smaller eta_bar, stated everywhere (summary, every certificate's copy, the weights of
    every sum, re-derived by lmi): only re-running the data runs shows it is not theirs."""
    assert main(["verify", "--rerun", str(certified)]) == 0
    out = capsys.readouterr().out
    summary, certs = _load(certified)
    eta = summary["disturbance"]["estimation_error"]
    assert f"disturbance.estimation_error.value = {eta['value']:.6g} from {eta['n']}" in out
    d = tmp_path / "small-eta"
    shutil.copytree(certified, d)
    summary, certs = _load(d)
    dist = summary["disturbance"]
    dist["eta_bar"] = dist["estimation_error"]["value"] = 0.5 * dist["eta_bar"]
    for i in _sums(summary):
        for t in certs[i]["parameters"]["terms"]:
            if t["label"] == ETA:
                t["weight"] = dist["eta_bar"]
        _resum(certs, i)
    _restate_bounds(summary, certs)
    _write(d, summary, certs)
    assert summary["ultimate_bound_m"] < json.loads((certified / "summary.json").read_text())[
        "ultimate_bound_m"]  # fmt: skip
    assert main(["verify", str(d)]) == 0  # every copy and channel consistent
    capsys.readouterr()
    assert main(["verify", "--rerun", str(d)]) == 2
    err = capsys.readouterr().err
    assert "disturbance.estimation_error.value" in err and "the re-run data give" in err
