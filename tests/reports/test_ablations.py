"""reports/ablations.py: the four runs' training lines, the resume and skip rules, and the report's
ablation table from hand-made scores."""

from __future__ import annotations

from tests.scripts import script_module

ablations = script_module("reports", "ablations")


def test_each_run_is_the_recipe_with_its_one_change(tmp_path, monkeypatch):
    monkeypatch.setattr(ablations, "RUNS", tmp_path / "runs")
    lines = {name: ablations.train_command(name, 300, 100) for name in ablations.ABLATIONS}
    split = {name: line.index("--") for name, line in lines.items()}
    # the learning_curve options: the same budget, annealed over it, for every run
    for name, line in lines.items():
        assert line[2:split[name]] == [
            "run", "--out", str(ablations.LOGS / f"{name}.csv"),
            "--steps", "300", "--anneal", "--every", "100",
        ]  # fmt: skip
    changes = {
        name: set(line[split[name] + 1 :]) - set(lines["reference"][split["reference"] + 1 :])
        for name, line in lines.items()
    }
    run_folders = {f"--trainer.default_root_dir={tmp_path / 'runs' / name}" for name in lines}
    assert {
        name: change - run_folders - {f"--trainer.logger.init_args.name={name}"}
        for name, change in changes.items()
    } == {
        "reference": set(),
        "l2_head": {"--model.network.joint_head=l2"},
        "no_normals": {"--model.network.use_normals=false"},
        "no_pose_augmentation": {"--data.pose_probability=0"},
    }


def test_a_stopped_run_resumes_from_its_last_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setattr(ablations, "RUNS", tmp_path)
    assert "--resume" not in ablations.train_command("no_normals", 300, 100)
    last = tmp_path / "no_normals" / "checkpoints" / "last.ckpt"
    last.parent.mkdir(parents=True)
    last.write_bytes(b"")
    line = ablations.train_command("no_normals", 300, 100)
    assert line[line.index("--resume") + 1] == str(last)


def test_trained_steps_reads_the_curves_last_step(tmp_path):
    curve = tmp_path / "run.csv"
    assert ablations.trained_steps(curve) == 0
    curve.write_text("minutes,step,val/iou\n1.5,500,0.2\n3.0,1000,0.3\n")
    assert ablations.trained_steps(curve) == 1000


def test_the_table_bolds_each_columns_best_and_dashes_what_is_missing():
    def scored(iou, cd_j2j, skin):
        return {
            "iou": iou,
            "cd_j2j": cd_j2j,
            "cd_b2b": 0.03,
            "connectivity_accuracy": 0.9,
            "skin_avg_l1": skin,
        }

    scores = {
        "steps": 2000,
        "provenance": {"commit": "abc1234", "date": "2026-12-18 15:00 UTC"},
        "runs": {
            "reference": {"synthetic": scored(0.5, 0.04, 0.5), "posed": scored(0.4, 0.05, 0.6)},
            "l2_head": {"synthetic": scored(0.3, 0.06, 0.45)},
        },
    }
    lines = ablations.ablation_section(scores)
    assert "2,000 steps" in lines[2]
    table = [line for line in lines if line.startswith("| ")]
    assert table[0].count("synthetic: ") == 5 and table[0].count("posed: ") == 5
    reference, l2 = (row.split(" | ") for row in table[1:])
    # columns: run, change, then IoU, CD-J2J, CD-B2B, connectivity, skin per set
    assert reference[2:7] == ["**0.500**", "**0.0400**", "**0.030**", "**0.900**", "0.500"]
    assert l2[2:7] == ["0.300", "0.0600", "**0.030**", "**0.900**", "**0.450**"]
    assert l2[7:] == ["-"] * 4 + ["- |"]
    assert reference[7] == "**0.400**"  # alone on the posed set, the best there
