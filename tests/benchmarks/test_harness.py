"""benchmarks/harness.py: a preset with replaced fields names the network to time."""

from __future__ import annotations

from dataclasses import replace

import pytest

from rig_lightning.model import PRESETS
from tests.scripts import script_module

harness = script_module("benchmarks", "harness")


def test_a_bare_preset_name_is_the_preset():
    assert harness.network_config("small") == PRESETS["small"]


def test_replaced_fields_take_their_types_from_the_text():
    config = harness.network_config("small:width=256,joint_scale=4.0,joint_pointer=false,joint_head=l2")
    assert config == replace(
        PRESETS["small"], width=256, joint_scale=4.0, joint_pointer=False, joint_head="l2"
    )
    assert isinstance(config.width, int) and isinstance(config.joint_scale, float)


def test_an_unknown_field_is_refused():
    with pytest.raises(TypeError, match="widht"):
        harness.network_config("small:widht=256")
