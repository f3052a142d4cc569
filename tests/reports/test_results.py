"""reports/results.py: the report trains the recipe as the shipped model was trained."""
from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import yaml

from rig_lightning.export import load_model, shipped_model_dir
from rig_lightning.model import PRESETS

REPO = Path(__file__).resolve().parents[2]


def load_results():
    sys.path.insert(0, str(REPO / "reports"))  # results.py imports its sibling scripts
    try:
        spec = importlib.util.spec_from_file_location("results", REPO / "reports" / "results.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(REPO / "reports"))


def test_the_recipes_overrides_give_the_shipped_network_from_the_small_preset():
    overrides = load_results().recipe_as_shipped()
    assert "--model.network.joint_pointer=false" in overrides  # the shipped model has no pointer
    fields = {}
    for override in overrides:  # parsed as the CLI parses values: YAML scalars
        key, value = override.removeprefix("--model.network.").split("=", 1)
        fields[key] = yaml.safe_load(value)
    assert replace(PRESETS["small"], **fields) == load_model(shipped_model_dir()).config


def test_kept_files_name_repository_paths_relative_to_it(tmp_path):
    results = load_results()
    kept = tmp_path / "config.yaml"
    kept.write_text(f"default_root_dir: {results.ROOT}/runs/ablations/l2_head\ncwd: {results.ROOT}\nother: /elsewhere/x\n")
    results.relative_paths(kept)
    assert kept.read_text() == "default_root_dir: runs/ablations/l2_head\ncwd: .\nother: /elsewhere/x\n"
