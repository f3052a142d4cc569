"""rig_lightning: template-free auto-rigging (RigAnything, DOI 10.1145/3731149) as a PyTorch
Lightning framework. The Python API: `load_model`, `rig_mesh` and the `MeshRig` it returns
(`rig_lightning.api`)."""

__all__ = ["MeshRig", "load_model", "rig_mesh"]


def __getattr__(name: str):
    # imported on first use, so `import rig_lightning.io...` does not pull in torch and the model
    if name in __all__:
        from rig_lightning import api

        return getattr(api, name)
    raise AttributeError(f"module 'rig_lightning' has no attribute {name!r}")
