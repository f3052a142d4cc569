"""The tiny preset learns one synthetic rig by heart: skeleton, connectivity and skinning."""

from __future__ import annotations

import pytest
import torch

from rig_lightning.model import RigAnything

from .model_helpers import stick_rig


@pytest.mark.parametrize("joint_pointer", [False, True])
def test_tiny_model_reproduces_an_overfitted_rig(joint_pointer):
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", diffusion_batch_mul=16, joint_pointer=joint_pointer)
    rig = stick_rig(model.config.num_points)
    k, batch_size, steps, max_joints = 6, 4, 250, model.config.max_joints
    joints = torch.zeros(batch_size, max_joints, 3)
    joints[:, :k] = rig["joints"]
    parents = torch.full((batch_size, max_joints), -1)
    parents[:, :k] = rig["parents"]
    skin = torch.zeros(batch_size, len(rig["points"]), max_joints)
    skin[:, :, :k] = rig["skin"]
    batch = dict(
        points=rig["points"].expand(batch_size, -1, -1),
        normals=rig["normals"].expand(batch_size, -1, -1),
        joints=joints,
        parents=parents,
        num_joints=torch.full((batch_size,), k),
        skin_targets=skin,
    )

    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=3e-3, total_steps=steps, pct_start=0.1)
    for _ in range(steps):
        loss = model(**batch)["loss"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()

    model.eval()
    points, normals = rig["points"][None].expand(3, -1, -1), rig["normals"][None].expand(3, -1, -1)
    generator = torch.Generator().manual_seed(0)
    skeletons = model.generate(points, normals, temperature=0.1, generator=generator)
    for skeleton in skeletons:
        assert len(skeleton.joints) == k
        assert skeleton.parents.tolist() == rig["parents"].tolist()
        assert (skeleton.joints - rig["joints"]).norm(dim=-1).max() < 0.02

    (weights,) = model.skin_weights(points[:1], normals[:1], skeletons[:1])
    agree = (weights.argmax(-1) == rig["skin"].argmax(-1)).float().mean()
    assert agree > 0.9
