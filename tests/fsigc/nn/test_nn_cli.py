"""``fsigc train`` end to end on a tiny budget, and its argument errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fsigc.cli import main
from fsigc.nn.weights import load_weights


def test_train_command_writes_loadable_weights_and_report(tmp_path, capsys):
    code = main(
        [
            "train",
            "--paths",
            "line,sinusoid",
            "--seeds",
            "1",
            "--test-seeds",
            "1",
            "--duration",
            "3",
            "--epochs",
            "3",
            "--lbfgs-rounds",
            "1",
            "--hidden",
            "8",
            "--out",
            str(tmp_path),
            "--save-dataset",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "validation residual rms" in out
    assert "test error removed" in out
    model = load_weights(tmp_path / "weights.npz")
    assert model.layer_sizes == (15, 8, 3)
    rep = json.loads((tmp_path / "training_report.json").read_text())
    # 2 runs of 3 s at 100 Hz, minus the first second and the two end steps
    assert rep["n_train"] + rep["n_val"] == 2 * 199
    assert rep["test"]["n"] == 2 * 199
    assert rep["collect"]["paths"] == ["line", "sinusoid"]
    assert rep["test"]["seeds"] == [1]
    assert rep == json.loads(json.dumps(model.report))
    data = np.load(tmp_path / "dataset.npz")
    assert data["features"].shape == (398, 15)
    # the printed training box is the range of the training samples' features
    (box_line,) = [line for line in out.splitlines() if line.startswith("training box")]
    lo, hi = data["features"].min(axis=0), data["features"].max(axis=0)
    assert f"v_T [{lo[0]:.3g}, {hi[0]:.3g}]" in box_line
    assert f"speed [{lo[14]:.3g}, {hi[14]:.3g}]" in box_line


def test_unknown_path_is_a_clear_error(tmp_path, capsys):
    code = main(["train", "--paths", "nowhere", "--duration", "2", "--out", str(tmp_path)])
    assert code == 2
    assert "nowhere" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--hidden", "0"],
        ["train", "--hidden", "a,b"],
        ["train", "--plant-param", "mass"],
        ["train", "--excitation", "chirp"],
    ],
)
def test_bad_arguments_exit_with_usage(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2


def _dataset(tmp_path, name, extra):
    out = tmp_path / name
    argv = ["train", "--paths", "line", "--seeds", "1", "--test-seeds", "0", "--duration", "6"]
    argv += ["--epochs", "1", "--lbfgs-rounds", "0", "--restarts", "1", "--hidden", "4"]
    code = main([*argv, "--out", str(out), "--save-dataset", *extra])
    assert code == 0
    report = json.loads((out / "training_report.json").read_text())
    return np.load(out / "dataset.npz"), report


def test_wind_option_adds_the_drag_on_the_air_speed(tmp_path, capsys):
    """The residual a_obs - a_nom of a windy run exceeds the calm run's by the drag change.

    Reference: the plant's drag law (fmus/quadrotor/readme.md: F = -c1 v_a - c2 |v_a| v_a on
    the air speed v_a = v - wind, c1 = 0.05, c2 = 0.01, m = 2.5 kg), evaluated at the windy
    run's own velocities; same seed, so the random disturbance is the same in both runs.
    """
    from fsigc.paths import get_reference

    wind = np.array([0.0, 4.0, 0.0])
    calm, _ = _dataset(tmp_path, "calm", [])
    windy, report = _dataset(tmp_path, "windy", ["--wind", "0,4,0"])
    assert report["collect"]["sim"]["wind"] == [0.0, 4.0, 0.0]
    names = list(windy["feature_names"])
    R = get_reference("line").sample(1.0).R  # the line's frame is constant
    w_fs = R.T @ wind
    v = windy["features"][:, [names.index(f"v_{ax}") for ax in "TNB"]]

    def drag(va):
        return -(0.05 * va + 0.01 * np.linalg.norm(va, axis=1, keepdims=True) * va) / 2.5

    expected = (drag(v - w_fs) - drag(v)).mean(axis=0)
    shift = (windy["a_obs"] - windy["a_nom"]).mean(axis=0) - (calm["a_obs"] - calm["a_nom"]).mean(
        axis=0
    )
    assert np.linalg.norm(expected) > 0.15  # the wind is not negligible here
    np.testing.assert_allclose(shift, expected, atol=0.02 * np.linalg.norm(expected))


def test_bad_wind_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--wind", "3,0"])
    assert exc.value.code == 2
    assert "--wind" in capsys.readouterr().err
