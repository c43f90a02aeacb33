"""Coordinates and parameters too large to fly, unreadable waypoint files: named errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fsigc.cli import main
from fsigc.paths import PathError, get_reference, load_waypoints, waypoint_reference
from fsigc.paths.base import MAX_PARAMETER
from fsigc.paths.waypoints import MAX_COORDINATE


@pytest.mark.parametrize("value", [1e300, -1e300, 2 * MAX_COORDINATE, math.nan, math.inf])
def test_waypoint_coordinates_out_of_range_are_refused_in_every_form(tmp_path, value):
    rows = [[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [200.0, value, 10.0]]
    with pytest.raises(PathError, match="waypoint 2: waypoint coordinates must be"):
        waypoint_reference(rows)
    csv = tmp_path / "wp.csv"
    csv.write_text("\n".join(",".join(repr(x) for x in r) for r in rows) + "\n")
    with pytest.raises(PathError, match=r"(line 3|wp\.csv:3): waypoint coordinates must be"):
        load_waypoints(csv)
    if math.isfinite(value):  # JSON has no NaN or inf
        js = tmp_path / "wp.json"
        js.write_text(json.dumps({"waypoints": rows}))
        with pytest.raises(PathError, match=r"waypoints\[2\]: waypoint coordinates must be"):
            load_waypoints(js)


def test_the_largest_coordinate_still_builds_a_finite_path():
    m = MAX_COORDINATE
    ref = waypoint_reference([[-m, -m, 0.0], [0.0, 0.0, 0.0], [m, -m, 0.0]], speed=50.0)
    s = ref.sample(0.5 * ref.duration)
    assert np.all(np.isfinite(s.p)) and np.isfinite(s.kappa)
    np.testing.assert_allclose(ref.sample(0.0).p, [-m, -m, 0.0], rtol=0, atol=1e-6 * m)


def test_speed_out_of_range_is_refused():
    with pytest.raises(PathError, match="speed must be at most"):
        waypoint_reference([[0, 0, 0], [10, 0, 0]], speed=1e300)


@pytest.mark.parametrize(
    ("name", "key"), [("sinusoid", "A"), ("line", "x0"), ("helix", "radius"), ("figure8", "size")]
)
def test_reference_parameters_beyond_the_cap_are_refused(name, key):
    with pytest.raises(PathError, match=f"{name}: {key} must be at most"):
        get_reference(name, **{key: 1e300})
    with pytest.raises(PathError, match=key):
        get_reference(name, **{key: -2 * MAX_PARAMETER})


def test_unreadable_waypoint_files_are_named(tmp_path):
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    with pytest.raises(PathError, match="a directory"):
        load_waypoints(folder)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00\x00garbage")
    with pytest.raises(PathError, match="not a text file"):
        load_waypoints(binary)
    with pytest.raises(PathError, match="no such waypoint file"):
        load_waypoints(tmp_path / "missing.csv")


@pytest.mark.parametrize(
    "argv",
    [
        ["paths", "sinusoid", "A=1e300"],
        ["paths", "helix", "radius=nan"],
        ["paths", "nowhere"],
        ["paths", "line", "-n", "0"],
    ],
)
def test_cli_paths_exits_2_on_a_bad_spec(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("fsigc paths: ") and len(err.strip().splitlines()) == 1


def test_cli_paths_exits_2_on_a_bad_waypoint_file(tmp_path, capsys):
    path = tmp_path / "wp.csv"
    path.write_text("0,0,10\n1e300,0,10\n")
    assert main(["paths", str(path)]) == 2
    assert "at most 1e+06 m" in capsys.readouterr().err
