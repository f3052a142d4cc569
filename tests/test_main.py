"""`rig-lightning` dispatch: typed subcommands, LightningCLI for the rest, the shipped model."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rig_lightning import __main__ as entry
from rig_lightning.model import RigAnything
from rig_lightning.model_files import save_model


def test_lightning_subcommands_go_to_lightning_cli(monkeypatch):
    seen = []
    monkeypatch.setattr("rig_lightning.cli.cli_main", seen.append)
    assert entry.main(["fit", "--config", "x.yaml"]) == 0
    assert seen == [["fit", "--config", "x.yaml"]]


def test_the_command_line_follows_the_signature(tmp_path):
    def command(
        inputs: list[str],
        out: str | Path,
        max_joints: int = 64,
        model: str | None = None,
        overwrite: bool = False,
    ) -> int:
        """Do it.

        Args:
            inputs: files,
                or folders.
            out: where.
            max_joints: most joints.
        """

    parser = entry.command_parser("rig", command)  # `rig` takes its inputs without a flag
    args = parser.parse_args(["a.obj", "b", "--out", "o", "--max_joints", "5", "--overwrite"]).as_dict()
    assert args == {
        "config": None,
        "inputs": ["a.obj", "b"],
        "out": "o",
        "max_joints": 5,
        "model": None,
        "overwrite": True,
    }
    assert parser.parse_args(["a", "--out", "o"]).max_joints == 64
    assert parser.parse_args(["a", "--out", "o", "--overwrite", "--no_overwrite"]).overwrite is False
    shown = " ".join(parser.format_help().split())
    assert "files, or folders." in shown and "most joints. (type: int, default: 64)" in shown
    (tmp_path / "rig.yaml").write_text("out: from_file\nmax_joints: 7\n")
    from_file = parser.parse_args(["a", "--config", str(tmp_path / "rig.yaml"), "--max_joints", "9"])
    assert (from_file.out, from_file.max_joints) == ("from_file", 9)  # the command line wins


def test_the_overview_lists_every_subcommand_on_one_line(capsys):
    assert entry.main(["--help"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name in ("fit", "validate", "test", "predict", "export", "rig", "evaluate", "addon"):
        [line] = [line for line in lines if line.split()[:1] == [name]]
        assert len(line.split()) > 2, line  # the name and what it does


def test_an_unknown_subcommand_is_one_line_naming_the_known_ones(capsys):
    assert entry.main(["rgi", "mesh.obj"]) == 2
    assert capsys.readouterr().err == (
        "rig-lightning: no subcommand 'rgi'; one of fit, validate, test, predict, export, rig, evaluate, addon\n"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rig", "a.obj"], "the following arguments are required: out"),
        (
            ["rig", "a.obj", "--out", "o", "--seed", "many"],
            "Parser key \"seed\": Expected a <class 'int'>",
        ),
        (["export", "--ckpt", "a.ckpt", "--out", "o", "--dtype", "float8"], 'Parser key "dtype"'),
        (
            ["evaluate", "--data", "d", "--out", "o", "--colour", "red"],
            "unrecognized arguments: --colour red",
        ),
        (
            ["evaluate", "--data", "d", "--out", "o", "--batch_size", "0"],
            "--batch_size must be at least 1, got 0",
        ),
        (["evaluate", "--data", "d", "--out", "o", "--max_joints", "0"], "need --max_joints >= 1"),
        (["rig", "a.obj", "--out", "o", "--samples", "0"], "--samples must be at least 1"),
        (
            ["rig", "a.obj", "--out", "o", "--min_joints", "9", "--max_joints", "3"],
            "0 <= --min_joints <= --max_joints",
        ),
    ],
)
def test_a_bad_option_is_one_line_naming_it(argv, message, capsys):
    assert entry.main(argv) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith(f"rig-lightning {argv[0]}: ") and message in line, line


def test_without_a_shipped_model_rig_says_so_in_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr("rig_lightning.model_files.shipped_model_dir", lambda: None)
    assert entry.main(["rig", str(tmp_path / "a.obj"), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (
        "rig-lightning rig: no shipped model in this install; pass --model DIR or a .ckpt\n"
    )


def test_the_shipped_model_is_the_default(monkeypatch, tmp_path):
    save_model(RigAnything.from_preset("tiny", sampling_steps=2), tmp_path / "shipped")
    monkeypatch.setattr("rig_lightning.model_files.shipped_model_dir", lambda: tmp_path / "shipped")
    (tmp_path / "a.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    )
    args = ["rig", str(tmp_path / "a.obj"), "--out", str(tmp_path / "out"), "--max_joints", "2"]
    assert entry.main(args) == 0
    assert (tmp_path / "out" / "a.glb").is_file()


def test_the_console_script_prints_no_traceback(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig_lightning",
            "rig",
            "x.obj",
            "--out",
            str(tmp_path),
            "--model",
            str(tmp_path / "none"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr == f"rig-lightning rig: {tmp_path / 'none'}: no such model folder or checkpoint\n"
