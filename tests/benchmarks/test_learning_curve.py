"""benchmarks/learning_curve.py: a run's kept checkpoints, validated again, redraw its curve."""

from __future__ import annotations

import csv

import pytest
import torch

from tests.scripts import script_module

learning_curve = script_module("benchmarks", "learning_curve")


def test_rescoring_the_kept_checkpoints_under_the_runs_settings_gives_its_rows(tmp_path, tiny_fit_args):
    args = tiny_fit_args(tmp_path / "run", 1)  # run() lifts the step limit: the clock stops it
    curve, kept = tmp_path / "curve.csv", tmp_path / "kept"
    learning_curve.run(curve, minutes=10, every=2, keep=kept, cli_args=args, steps=4)
    learning_curve.rescore(kept, curve, tmp_path / "again.csv", args)

    trained, again = learning_curve.read_curve(curve), learning_curve.read_curve(tmp_path / "again.csv")
    assert [r["step"] for r in trained] == [r["step"] for r in again] == [2, 4]
    # the two checkpoints score differently, so each row needs its own checkpoint's weights
    assert trained[0]["val/skin_points_avg_l1"] != trained[1]["val/skin_points_avg_l1"]
    for first, second in zip(trained, again):
        assert second["minutes"] == first["minutes"] and second["samples"] == first["samples"]
        # generation is seeded; the teacher-forced losses draw diffusion noise from the global
        # generator, so they are not compared
        for name in (
            "val/cd_j2j",
            "val/iou",
            "val/joint_count_error",
            "val/skin_points_avg_l1",
            "val/connectivity_accuracy",
        ):
            assert second[name] == pytest.approx(first[name], rel=1e-5, abs=1e-6), name


@pytest.mark.parametrize("anneal", [False, True])
def test_the_rate_stays_at_its_peak_unless_annealed_over_the_steps(tmp_path, tiny_fit_args, anneal):
    args = tiny_fit_args(tmp_path / "run", 1)  # warmup of 2 steps
    curve = tmp_path / "curve.csv"
    learning_curve.run(curve, minutes=10, every=2, cli_args=args, steps=4, anneal=anneal)
    after_warmup, last = (row["lr"] for row in learning_curve.read_curve(curve))
    # the cosine of warmup 2 and length 4 ends at min_lr_ratio (0.1) x its peak at step 4
    assert last == pytest.approx(after_warmup * (0.1 if anneal else 1.0))


def test_a_resumed_curve_goes_on_from_its_checkpoint_and_appends_its_rows(tmp_path, tiny_fit_args):
    args = tiny_fit_args(tmp_path / "run", 1)
    curve = tmp_path / "curve.csv"
    learning_curve.run(curve, minutes=None, every=2, cli_args=args, steps=2)  # the steps alone end it
    last, packed = tmp_path / "run" / "checkpoints" / "last.ckpt", tmp_path / "packed.ckpt"
    learning_curve.pack(last, packed)  # what a campaign commits between stretches
    moments = torch.load(packed, weights_only=False)["optimizer_states"][0]["state"][0]
    assert moments["exp_avg"].dtype == moments["exp_avg_sq"].dtype == torch.bfloat16
    assert packed.stat().st_size < last.stat().st_size
    # the first stretch as a run before the rename wrote it: validation's skin scores as val/skin_*
    header, *body = curve.read_text().splitlines()
    assert "val/skin_points_avg_l1" in header
    curve.write_text("\n".join([header.replace("val/skin_points_", "val/skin_"), *body]) + "\n")
    first_l1 = float(next(csv.DictReader(curve.open()))["val/skin_avg_l1"])
    learning_curve.run(curve, minutes=10, every=2, cli_args=args, steps=4, resume=packed)
    columns = next(csv.reader(curve.open()))  # rewritten whole, under today's names only
    assert "val/skin_avg_l1" not in columns and columns.count("val/skin_points_avg_l1") == 1
    rows = learning_curve.read_curve(curve)
    assert rows[0]["val/skin_points_avg_l1"] == first_l1 and "val/skin_points_avg_l1" in rows[1]
    assert [r["step"] for r in rows] == [2, 4]  # the resumed run starts at the checkpoint's step
    assert [r["stretch"] for r in rows] == [0, 1]
    assert rows[1]["minutes"] > rows[0]["minutes"]  # its clock goes on from the first stretch's
    assert all(r["load"] >= 0 and r["cpu_per_second"] > 0 for r in rows)


def test_anneal_needs_the_steps_to_decay_over(tmp_path, tiny_fit_args):
    with pytest.raises(ValueError, match="steps"):
        learning_curve.run(tmp_path / "c.csv", minutes=1, every=2, cli_args=[], anneal=True)


def test_a_run_needs_a_budget_of_minutes_or_steps(tmp_path, capsys):
    with pytest.raises(SystemExit):
        learning_curve.main(["run", "--out", str(tmp_path / "c.csv")])
    assert "--minutes, --steps or both" in capsys.readouterr().err


def test_the_trend_compares_the_means_of_the_last_rows_with_those_before():
    rows = [
        {"val/cd_j2j": cd, "val/iou": iou}
        for cd, iou in ((0.9, 0.0), (0.08, 0.1), (0.06, 0.2), (0.05, 0.3), (0.03, 0.5))
    ]
    means = learning_curve.trend(rows, 2)
    assert means["val/cd_j2j"] == pytest.approx((0.07, 0.04)) and means["val/iou"] == pytest.approx(
        (0.15, 0.4)
    )
    with pytest.raises(ValueError, match="at least 6 rows"):
        learning_curve.trend(rows, 3)


def test_the_table_reads_curves_with_the_old_and_the_new_skin_column_names(tmp_path, capsys):
    old, new = tmp_path / "old.csv", tmp_path / "new.csv"
    old.write_text("minutes,samples,step,val/cd_j2j,val/skin_avg_l1,val/skin_max_l1\n1.0,8,2,0.5,0.625,1.5\n")
    new.write_text("minutes,samples,step,val/cd_j2j,val/skin_points_avg_l1\n2.0,16,4,0.25,0.375\n")
    assert learning_curve.read_curve(old) == [
        {
            "minutes": 1.0,
            "samples": 8.0,
            "step": 2.0,
            "val/cd_j2j": 0.5,
            "val/skin_points_avg_l1": 0.625,
            "val/skin_points_max_l1": 1.5,
        }
    ]
    for curve, l1 in ((old, "0.625"), (new, "0.375")):
        learning_curve.table(curve, every_row=1)
        header, _, row = capsys.readouterr().out.splitlines()[:3]
        columns = [cell.strip() for cell in header.strip("|").split("|")]
        assert [cell.strip() for cell in row.strip("|").split("|")][columns.index("skin_points_avg_l1")] == l1
