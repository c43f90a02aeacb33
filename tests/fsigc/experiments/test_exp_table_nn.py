"""The NN columns of the campaign table: share of the steps outside the box, the warning."""

from __future__ import annotations

from fsigc.experiments.table import NN_WARNING, _nn_cell, nn_warnings
from fsigc.nn.controller import OUT_OF_RANGE_WARNING


def test_nn_cell_shows_the_share_of_the_steps():
    assert _nn_cell({"nn_out_of_range": 30, "nn_calls": 400}) == "30 (7.5 %)"
    assert _nn_cell({"nn_out_of_range": None, "nn_calls": None}) == "-"
    assert _nn_cell({"nn_out_of_range": 0, "nn_calls": 0}) == "0"


def test_warning_above_the_threshold_only():
    rows = [
        {"label": "IGC-NNMPC", "nn_out_of_range": 21, "nn_calls": 400},  # 5.25 %
        {"label": "other", "nn_out_of_range": 20, "nn_calls": 400},  # 5 %: no warning
        {"label": "IGC-MPC", "nn_out_of_range": None, "nn_calls": None},
    ]
    (only,) = nn_warnings(rows)
    assert only.startswith("warning: IGC-NNMPC:") and "5.2 % of the steps" in only
    assert NN_WARNING == OUT_OF_RANGE_WARNING  # the table warns where fsigc simulate does
