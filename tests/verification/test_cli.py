"""``fsigc certify``: exit codes, named errors, re-verification and tampering."""

from __future__ import annotations

import json

import numpy as np

from fsigc.cli import main
from fsigc.nn.model import DEFAULT_FEATURES, MLPModel
from fsigc.nn.weights import save
from lmi.cli import main as lmi_main

FAST = ["--delay", "0.02", "--option", "disturbance_observer=0", "--runs", "1", "--stride", "5",
        "--duration", "10", "--epsilon", "0.05", "--beta", "0.01"]  # fmt: skip


def _certify(tmp_path, *extra):
    return main(["certify", "--scenario", "sinusoid", "--out", str(tmp_path / "out"), *extra])


def test_certified_loop_rechecks_and_tampering_is_rejected(tmp_path, capsys):
    # (from 1.5 m off, this 0.02 s-delay loop leaves the linear regime and reaches 9 m)
    code = _certify(tmp_path, "--controller", "igc-mpc", *FAST, "--no-delay-range",
                    "--trace-duration", "6", "--trace-offset", "1.0")  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    assert "CERTIFIED" in out and "ultimate bound" in out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    lyap = summary["lyapunov"]
    # the claim: the error stays in the bound at least as often as the stated probability
    p_step = summary["disturbance"]["per_step_probability"]
    assert lyap["steps_outside"] > 0  # the trace run starts 1 m off, outside V <= 1
    assert lyap["fraction_error_inside_bound_after_entry"] >= p_step
    assert (tmp_path / "out" / "lyapunov.png").stat().st_size > 0
    cert_path = tmp_path / "out" / "certificate.json"
    assert lmi_main(["check", str(cert_path)]) == 0
    doc = json.loads(cert_path.read_text())
    # an edited bound input: the digest no longer matches
    bad = json.loads(json.dumps(doc))
    bad["certificates"][-1]["parameters"]["fsigc"]["disturbance"]["w_bar_acc"] = 0.01
    (tmp_path / "bad1.json").write_text(json.dumps(bad))
    assert lmi_main(["check", str(tmp_path / "bad1.json")]) == 2
    # edited matrices with a recomputed digest: the LMI re-check fails
    from lmi.certificate import content_digest

    kinds = [c["kind"] for c in doc["certificates"]]
    assert "gaussian" in kinds and kinds.count("ellipsoid") == 2
    assert kinds.count("peak-gain") == 2
    _check_headline_sums(doc, summary, tmp_path)
    _check_summary_is_the_sums(doc, summary, out)
    _check_axis_sums(doc, summary, tmp_path)
    # the trace run's linearity counts: one step per period of its 6 s
    assert summary["lyapunov"]["linearity"]["steps"] == 600
    capsys.readouterr()
    assert main(["verify", str(tmp_path / "out")]) == 0
    assert "lyapunov.linearity: " in capsys.readouterr().out
    for kind, key, factor in (("ellipsoid", "P", 0.01), ("gaussian", "Sigma", 0.5)):
        bad = json.loads(json.dumps(doc))
        c = bad["certificates"][kinds.index(kind)]
        c["matrices"][key] = (factor * np.array(c["matrices"][key])).tolist()
        c["digest"] = content_digest(c)
        (tmp_path / "bad2.json").write_text(json.dumps(bad))
        assert lmi_main(["check", str(tmp_path / "bad2.json")]) == 2, kind


def _check_headline_sums(doc, summary, tmp_path):
    """The headline is the lmi weighted sum in certificate.json; a forged one is refused."""
    from lmi.certificate import content_digest

    certs = doc["certificates"]
    bounds = summary["disturbance"]["bounds"]
    split = certs[bounds["split"]["certificate_index"]]
    peak = certs[bounds["peak"]["certificate_index"]]
    assert split["kind"] == peak["kind"] == "sum"
    assert split["bounds"]["total"] == summary["ultimate_bound_m"]
    assert peak["bounds"]["total"] == bounds["peak"]["ultimate_bound_m"]
    # weights = the stated input bounds; independent reference for the total: each
    # ellipsoid's ||e_p|| peak sqrt(lam_max(C P^-1 C^T)) from its stored P, plus the radius
    dist = summary["disturbance"]
    weights = [t["weight"] for t in split["parameters"]["terms"]]
    assert weights == [dist["w_bar_det"], dist["eta_bar"], 1.0]
    ref = 0.0
    for t in split["parameters"]["terms"]:
        c = certs[t["index"]]
        assert c["digest"] == t["digest"]
        if c["kind"] == "gaussian":
            ref += c["bounds"]["radius"]
            continue
        # a bounded channel: the smaller of its ellipsoid's peak and its peak gain, both from
        # independent references (the stored P; a long brute-force impulse-response sum)
        chan = [x for x in certs if x["parameters"].get("channel") == c["parameters"]["channel"]]
        assert sorted(x["kind"] for x in chan) == ["ellipsoid", "peak-gain"]
        units = {}
        for x in chan:
            C = np.array(x["system"]["outputs"])
            if x["kind"] == "ellipsoid":
                P = np.array(x["matrices"]["P"])
                units["ellipsoid"] = np.sqrt(np.linalg.eigvalsh(C @ np.linalg.inv(P) @ C.T).max())
            else:
                A, X, h = np.array(x["system"]["A"]), np.array(x["system"]["E"]), 0.0
                for _ in range(20_000):
                    h += np.linalg.norm(C @ X, 2)
                    X = A @ X
                units["peak-gain"] = h
        assert c["kind"] == min(units, key=units.get)
        ref += t["weight"] * units[c["kind"]]
    assert ref <= split["bounds"]["total"] <= ref * (1 + 1e-3)
    # the forged headline of the review: a smaller total, digest recomputed
    bad = json.loads(json.dumps(doc))
    forged = bad["certificates"][bounds["split"]["certificate_index"]]
    forged["bounds"]["total"] = 0.5 * forged["bounds"]["total"]
    forged["digest"] = content_digest(forged)
    (tmp_path / "bad_sum.json").write_text(json.dumps(bad))
    assert lmi_main(["check", str(tmp_path / "bad_sum.json")]) == 2


def _check_summary_is_the_sums(doc, summary, out):
    """summary.json's bounds are copies of the sum certificates' totals, bit for bit, and the
    sums sit where the summary (and the printed text) says: headline split, peak, then the
    per-axis sums split T, N, B, peak T, N, B."""
    certs = doc["certificates"]
    dist = summary["disturbance"]
    bounds = dist["bounds"]
    kinds = [k for k in ("split", "peak") if "certificate_index" in bounds[k]]
    assert kinds == ["split", "peak"]
    heads = [bounds[k]["certificate_index"] for k in kinds]
    axes = [i for k in kinds for i in bounds[k]["axis_certificate_indices"]]
    assert heads + axes == list(range(heads[0], heads[0] + 8))
    assert all(certs[i]["kind"] == "sum" for i in heads + axes)
    for k in kinds:
        b = bounds[k]
        head = certs[b["certificate_index"]]
        assert b["ultimate_bound_m"] == head["bounds"]["total"]
        assert head["parameters"]["name"].startswith(f"{k} bound on ||e_p||")
        idx = b["axis_certificate_indices"]
        assert b["axis_bounds_m"] == [certs[i]["bounds"]["total"] for i in idx]
        for ax, i in zip("TNB", idx, strict=True):
            assert certs[i]["parameters"]["name"].startswith(f"{k} bound on |e_p,{ax}|")
            # the same stated offsets as the headline (the feed-forward deficit response)
            assert certs[i]["parameters"]["offsets"] == head["parameters"]["offsets"]
        where = ", ".join(
            f"{ax} {v:.4g} m = [{i}]"
            for ax, v, i in zip("TNB", b["axis_bounds_m"], idx, strict=True)
        )
        assert f"{k} {where}" in out
    used = bounds[dist["bound_used"]]
    assert summary["ultimate_bound_m"] == used["ultimate_bound_m"]
    assert summary["axis_bounds_m"] == used["axis_bounds_m"]


def _brute_row_gain(A, E, c):
    """sum_j |c A^j E| until the terms are negligible (a lower bound of the gain either way)."""
    X, total = E.copy(), 0.0
    for _ in range(200_000):
        term = np.linalg.norm(c @ X)
        total += term
        if term < 1e-13 * total:
            break
        X = A @ X
    return total


def _check_axis_sums(doc, summary, tmp_path):
    """Each per-axis sum against numpy from the stored matrices; a forged one is refused."""
    from scipy import linalg, stats

    from lmi.certificate import content_digest

    certs = doc["certificates"]
    dist = summary["disturbance"]
    bounds = dist["bounds"]
    for kind in ("split", "peak"):
        w_in = dist["w_bar_det"] if kind == "split" else dist["w_bar_acc"]
        for axis, i_sum in enumerate(bounds[kind]["axis_certificate_indices"]):
            s = certs[i_sum]
            terms = s["parameters"]["terms"]
            weights = [t["weight"] for t in terms]
            assert weights == [w_in, dist["eta_bar"]] + ([1.0] if kind == "split" else [])
            ref = sum(o["value"] for o in s["parameters"]["offsets"])
            for t in terms:
                c = certs[t["index"]]
                assert c["digest"] == t["digest"]
                name, _, k = t["bound"].partition(":")
                k = int(k)
                if c["kind"] == "gaussian":
                    assert (name, k) == ("output", axis)
                    A, E = np.array(c["system"]["A"]), np.array(c["system"]["E"])
                    C = np.array(c["system"]["outputs"])
                    sig, p = c["parameters"]["sigma"], c["parameters"]["probability"]
                    S = linalg.solve_discrete_lyapunov(A, sig**2 * E @ E.T)
                    ref += stats.norm.ppf((1 + p) / 2) * np.sqrt(C[axis] @ S @ C[axis])
                    continue
                # a bounded channel: row k of its certificates (k = the axis, or 0 on one
                # axis of an isotropic loop), the smaller of the ellipsoid's and the gain's
                assert k == (0 if c["parameters"]["one_axis_of_three"] else axis)
                same = c["parameters"]["channel"]
                chan = [x for x in certs if x["parameters"].get("channel") == same]
                units = {}
                for x in chan:
                    C = np.array(x["system"]["outputs"])
                    kx = 0 if x["parameters"]["one_axis_of_three"] else axis
                    if x["kind"] == "ellipsoid":
                        P = np.array(x["matrices"]["P"])
                        units["ellipsoid"] = np.sqrt(C[kx] @ np.linalg.solve(P, C[kx]))
                        units["ellipsoid"] /= x["parameters"]["w_bar"]
                    else:
                        A, E = np.array(x["system"]["A"]), np.array(x["system"]["E"])
                        units["peak-gain"] = _brute_row_gain(A, E, C[kx])
                assert c["kind"] == min(units, key=units.get)
                assert name == ("gain" if c["kind"] == "peak-gain" else "output")
                ref += t["weight"] * units[c["kind"]]
            assert ref <= s["bounds"]["total"] <= ref * (1 + 1e-3), (kind, axis)
            # never above the headline: one axis of e_p is at most its norm
            head = certs[bounds[kind]["certificate_index"]]["bounds"]["total"]
            assert s["bounds"]["total"] <= head * (1 + 1e-9)
    # a forged per-axis total (smaller, digest recomputed) is refused by the checker
    bad = json.loads(json.dumps(doc))
    forged = bad["certificates"][bounds["split"]["axis_certificate_indices"][1]]
    forged["bounds"]["total"] = 0.9 * forged["bounds"]["total"]
    forged["digest"] = content_digest(forged)
    (tmp_path / "bad_axis.json").write_text(json.dumps(bad))
    assert lmi_main(["check", str(tmp_path / "bad_axis.json")]) == 2


def test_a_scaled_gain_is_refused(tmp_path, capsys):
    code = _certify(tmp_path, "--controller", "igc-mpc", *FAST, "--gain-scale", "60")
    out = capsys.readouterr().out
    assert code == 1
    first = out.splitlines()[0]
    assert first.endswith(("NOT CERTIFIED", "INCONCLUSIVE")), first
    assert "not certified stable" in out


def test_a_controller_without_linear_form_is_bad_input(tmp_path, capsys):
    """The estimator's disturbance feed-forward is a setting the linear form does not model."""
    code = _certify(tmp_path, "--controller", "igc-mpc", "--option",
                    "use_disturbance_estimate=true")  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "NoLinearFormError" in err and "use_disturbance_estimate" in err


def test_pid_certifies_end_to_end_and_rechecks(tmp_path, capsys):
    """PID (no feed-forward, the paper's gains) on the sinusoid: certified, and the bound holds
    on the certify run's own trace; the computed feed-forward response is part of the bound.

    The trace starts on the reference (offset 0), as the bound's statement does: it is a peak
    bound from rest and a limsup from any start. From 1.5 m off the PID saturates (about 40 %
    of the steps outside the linear law) and its transient peaks near 3.2 m before settling
    inside the 2.2 m bound, which is no claim of the certificate."""
    code = _certify(tmp_path, "--controller", "pid", "--runs", "1", "--stride", "5",
                    "--duration", "10", "--epsilon", "0.05", "--beta", "0.01",
                    "--trace-duration", "6", "--trace-offset", "0")  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    split = summary["disturbance"]["bounds"]["split"]
    peak = summary["disturbance"]["bounds"]["peak"]
    assert summary["ultimate_bound_m"] == split["ultimate_bound_m"]
    # the noise as a Gaussian gives a smaller bound than the noise at its quantile every step
    assert split["ultimate_bound_m"] < peak["ultimate_bound_m"]
    assert split["feedforward_response_m"] > 0.5  # the paper's PID lags ~1.3 m on the sinusoid
    assert summary["lyapunov"]["max_error_m"] <= summary["ultimate_bound_m"]
    assert lmi_main(["check", str(tmp_path / "out" / "certificate.json")]) == 0
    # the computed response enters the re-checked sum as a stated offset
    doc = json.loads((tmp_path / "out" / "certificate.json").read_text())
    total = doc["certificates"][split["certificate_index"]]
    assert [o["value"] for o in total["parameters"]["offsets"]] == [split["feedforward_response_m"]]
    assert total["bounds"]["total"] == summary["ultimate_bound_m"]
    _check_summary_is_the_sums(doc, summary, out)
    _check_axis_sums(doc, summary, tmp_path)  # the PID loop is isotropic: one-axis certificates
    # the one-axis certificates and the response offset are the re-derived loop's
    assert main(["verify", str(tmp_path / "out")]) == 0
    verified = capsys.readouterr().out
    assert "8 bound sums cover every input channel of the re-derived loop" in verified
    assert "feed-forward deficit of the PID re-derived: response" in verified
    # the delay interval the summary states is the delay certificate's (digest: not covered)
    lmi_steps = summary["max_delay"]["lmi_steps"]
    assert f"= the re-derived delay form, delays {lmi_steps}" in verified
    summary["max_delay"]["lmi_steps"] = [lmi_steps[0], lmi_steps[1] + 5]
    (tmp_path / "out" / "summary.json").write_text(json.dumps(summary))
    assert main(["verify", str(tmp_path / "out")]) == 2
    assert "max_delay.lmi_steps: " in capsys.readouterr().err


def test_too_few_data_says_how_many(tmp_path, capsys):
    code = _certify(tmp_path, "--controller", "igc-mpc", "--runs", "1", "--duration", "5")
    assert code == 2
    err = capsys.readouterr().err
    assert "1375" in err and "runs" in err


def test_unknown_scenario_is_bad_input(tmp_path, capsys):
    code = main(["certify", "--controller", "igc-mpc", "--scenario", "nowhere",
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 2
    assert "scenario" in capsys.readouterr().err


def test_missing_weights_name_the_file_and_fsigc_train(tmp_path, capsys, monkeypatch):
    path = tmp_path / "absent" / "weights.npz"
    monkeypatch.setenv("FSIGC_NN_WEIGHTS", str(path))
    assert _certify(tmp_path, "--controller", "igc-nnmpc", *FAST) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "fsigc train" in err


def test_operating_point_outside_the_trained_range(tmp_path, capsys, monkeypatch):
    rng = np.random.default_rng(0)
    nf = len(DEFAULT_FEATURES)
    model = MLPModel(
        weights=[0.1 * rng.standard_normal((4, nf)), 0.1 * rng.standard_normal((3, 4))],
        biases=[np.zeros(4), np.zeros(3)], in_mean=np.zeros(nf), in_std=np.ones(nf),
        out_mean=np.zeros(3), out_std=np.ones(3),
        box_lo=-0.1 * np.ones(nf), box_hi=0.1 * np.ones(nf),
    )  # fmt: skip
    path = save(model, tmp_path / "w.npz")
    monkeypatch.setenv("FSIGC_NN_WEIGHTS", str(path))
    assert _certify(tmp_path, "--controller", "igc-nnmpc", *FAST) == 2
    err = capsys.readouterr().err
    assert "OperatingPointError" in err and "trained" in err and "v_" in err


def test_a_non_isotropic_inertial_pid_labels_its_axes_x_y_z(tmp_path, capsys):
    """Per-axis gains make the inertial PID loop non-isotropic: its per-axis bounds bound the
    inertial x, y, z errors, and say so (an isotropic loop's hold along T, N, B too)."""
    code = _certify(tmp_path, "--controller", "pid", "--runs", "1", "--stride", "5",
                    "--duration", "10", "--epsilon", "0.05", "--beta", "0.01", "--no-trace",
                    "--no-delay-range", "--option", "kp=[10, 6, 3]")  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["disturbance"]["bounds"]["channels"]["axes"] == ["x", "y", "z"]
    assert "per axis x, y, z:" in out and "split x " in out
    doc = json.loads((tmp_path / "out" / "certificate.json").read_text())
    names = [c["parameters"].get("name", "") for c in doc["certificates"] if c["kind"] == "sum"]
    assert any("|e_p,x|" in n for n in names) and not any("|e_p,T|" in n for n in names)
    assert lmi_main(["check", str(tmp_path / "out" / "certificate.json")]) == 0
    assert main(["verify", str(tmp_path / "out")]) == 0  # full (not one-axis) certificates
