"""studies/joint_count_spread.py: the summary of candidate joint counts, computed by hand."""

from __future__ import annotations

from tests.scripts import script_module

joint_count_spread = script_module("studies", "joint_count_spread")


def test_the_summary_of_two_shapes():
    rows = [
        {"key": "a", "gt": 5, "candidates": [(5, -1.0), (9, -0.5)], "kept": 1},  # kept 9; 5 was nearest
        {
            "key": "b",
            "gt": 10,
            "candidates": [(12, -0.2), (20, -0.9), (7, -1.5)],
            "kept": 0,
        },  # kept 12, nearest 12
    ]
    got = joint_count_spread.summary(rows)
    assert got == {
        "shapes": 2,
        "gt_joints": 7.5,
        "kept_joints": 10.5,
        "spread": (4 + 13) / 2,
        "kept_is_nearest": 0.5,
        "kept_count_error": (4 + 2) / 2,
        "nearest_count_error": (0 + 2) / 2,
    }
