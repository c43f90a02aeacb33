"""Registry: names, parameters, defaults and errors; the CLI command and path specs."""

from __future__ import annotations

import numpy as np
import pytest

from fsigc.cli import main
from fsigc.cli.paths import parse_path_spec
from fsigc.paths import PathError, Reference, get_reference, list_references
from fsigc.paths.analytic import Sinusoid


def test_list_references_matches_the_built_references():
    entries = list_references()
    assert [e[0] for e in entries] == ["sinusoid", "figure8", "climb", "helix", "line"]
    for name, desc, spec in entries:
        assert desc
        ref = get_reference(name)
        assert isinstance(ref, Reference) and ref.name == name
        assert ref.params == {k: default for k, (default, _u, _d) in spec.items()}
        for default, unit, text in spec.values():
            assert isinstance(default, float) and isinstance(unit, str) and text


def test_paper_sinusoid_defaults():
    ref = get_reference("sinusoid")
    assert ref.params == {"A": 50.0, "omega": 0.5, "v_f": 5.0, "altitude": 10.0}
    assert ref.duration == pytest.approx(4 * np.pi)
    t = 1.7
    np.testing.assert_allclose(ref.sample(t).p, [50 * np.sin(0.5 * t), 5 * t, 10.0])


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(PathError, match=r"unknown reference 'spiral'.*sinusoid, figure8"):
        get_reference("spiral")


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("sinusoid", {"amplitude": 3}, r"sinusoid: unknown parameter 'amplitude'; valid .*A"),
        ("sinusoid", {"A": "abc"}, "sinusoid: A must be a number"),
        ("sinusoid", {"A": float("nan")}, "sinusoid: A must be finite"),
        ("sinusoid", {"A": 0}, "sinusoid: A must be > 0"),
        ("sinusoid", {"omega": -1}, "sinusoid: omega must be > 0"),
        ("sinusoid", {"v_f": -1}, "sinusoid: v_f must be >= 0"),
        ("figure8", {"period": 0}, "figure8: period must be > 0"),
        ("figure8", {"size": -2}, "figure8: size must be > 0"),
        ("climb", {"speed": 0}, "climb: speed must be > 0"),
        ("climb", {"t_transition": 0}, "climb: t_transition must be > 0"),
        ("helix", {"radius": 0}, "helix: radius must be > 0"),
        ("helix", {"omega": 0}, "helix: omega must be > 0"),
        ("line", {"speed": -5}, "line: speed must be > 0"),
        ("line", {"climb": 95}, r"line: climb must be in \[-90, 90\]"),
    ],
)
def test_bad_parameters_are_named(name, params, match):
    with pytest.raises(PathError, match=match):
        get_reference(name, **params)


@pytest.mark.parametrize("v_f", [1e-3, 0.05, 0.49])
def test_slow_sinusoid_is_rejected_with_a_pointer_to_v_f_zero(v_f):
    # defaults A = 50 m, omega = 0.5 rad/s: the bound 0.02 A omega is 0.5 m/s
    with pytest.raises(PathError, match=r"v_f must be 0 \(the back-and-forth line\) or >= 0\.02 A"):
        get_reference("sinusoid", v_f=v_f)
    with pytest.raises(PathError, match=r"= 0\.5 m/s, got"):
        Sinusoid(50.0, 0.5, v_f, 10.0)


def test_sinusoid_at_the_speed_bound_has_the_closed_form_turn_curvature():
    # the bound scales with A omega: with A = 10 m it is 0.1 m/s, so 0.3 m/s is accepted
    ref = get_reference("sinusoid", A=10.0, v_f=0.3)
    with pytest.raises(PathError, match=r"= 0\.1 m/s, got 0\.09"):
        get_reference("sinusoid", A=10.0, v_f=0.09)
    # at a turn x' = 0, x'' = -A w^2, y' = v_f: kappa = A w^2 / v_f^2 (here 25/0.09 ~ 28 /m)
    assert abs(ref.sample(np.pi).kappa) == pytest.approx(10.0 * 0.25 / 0.09, rel=1e-9)
    at_bound = get_reference("sinusoid", v_f=0.5)
    assert abs(at_bound.sample(np.pi).kappa) == pytest.approx(50.0 * 0.25 / 0.25, rel=1e-9)


def test_string_parameters_are_accepted():
    ref = get_reference("sinusoid", A="30", v_f="0")
    assert ref.params["A"] == 30.0 and ref.params["v_f"] == 0.0


def test_cli_lists_references_with_defaults_and_units(capsys):
    assert main(["paths"]) == 0
    out = capsys.readouterr().out
    for name, _desc, spec in list_references():
        assert f"{name}:" in out
        for key, (default, unit, _t) in spec.items():
            line = next(ln for ln in out.splitlines() if ln.split()[:1] == [key] and unit in ln)
            assert float(line.split()[1]) == default
    assert "waypoint files" in out


def test_cli_tabulates_a_spec_and_reports_errors(capsys):
    assert main(["paths", "sinusoid", "v_f=0", "A=30", "-n", "3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "'A': 30.0" in out[0] and len(out) == 5
    assert float(out[3].split()[2]) == pytest.approx(30 * np.sin(0.5 * 2 * np.pi), abs=1e-3)
    assert main(["paths", "helix", "r=3"]) == 2
    assert "unknown parameter 'r'" in capsys.readouterr().err


def test_parse_path_spec(tmp_path):
    ref = parse_path_spec("sinusoid", ["v_f=0", "A=30"])
    assert ref.params["A"] == 30.0 and ref.params["v_f"] == 0.0
    assert parse_path_spec("figure8").params["period"] == 30.0
    f = tmp_path / "wp.csv"
    f.write_text("0,0,10\n10,0,10\n10,10,10\n")
    ref = parse_path_spec(str(f), ["speed=2", "closed=true"])
    assert ref.params["speed"] == 2.0 and ref.params["closed"] is True
    with pytest.raises(PathError, match="must look like key=value"):
        parse_path_spec("sinusoid", ["v_f"])
    with pytest.raises(PathError, match="given twice"):
        parse_path_spec("sinusoid", ["A=1", "A=2"])
    with pytest.raises(PathError, match="unknown parameter 'A' for a waypoint file"):
        parse_path_spec(str(f), ["A=2"])
    with pytest.raises(PathError, match="closed must be true or false"):
        parse_path_spec(str(f), ["closed=maybe"])
    with pytest.raises(PathError, match="speed must be a number"):
        parse_path_spec(str(f), ["speed=fast"])
