"""Model files: what an exported model folder holds, and reading, loading and writing them.

An exported model folder (`rig-lightning export`) holds:

- `model.safetensors`: the network's weights (`RigAnything.state_dict()`, float32 or float16).
  When the run used Lightning's `EMAWeightAveraging`, the checkpoint's `state_dict` already holds
  the averaged weights (the callback moves the live ones to `current_model_state`), and those are
  the ones exported.
- `config.json`: `dataclasses.asdict(RigAnythingConfig)`, all that rebuilds the network.
- `generation.json`: how validation sampled skeletons during training (`GenerationSettings`:
  the diffusion noise's and the joint pointer's temperatures, the skeletons per shape), which
  `rig`, `evaluate` and `rig_mesh` then use unless told otherwise. A folder without it (exported
  before it existed) samples at temperature 1.0 for both.
- `README.md`: a model card (`export.model_card`).

`load_model` reads such a folder (with `rig_lightning.model` and `safetensors` only) or a
`.ckpt` directly (its generation settings are the run's hyper-parameters) and sets the network's
`generation`; `shipped_model_dir` is the model inside the installed package.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import torch

from rig_lightning.model import RigAnything, RigAnythingConfig

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
GENERATION_FILE = "generation.json"
NETWORK_PREFIX = "network."  # RigLightningModule keeps the network as `self.network`
DTYPES = {"float32": torch.float32, "float16": torch.float16}


class ModelError(ValueError):
    """A model path that cannot be loaded or exported; the message names the path."""


@dataclass(frozen=True)
class GenerationSettings:
    """How skeletons are sampled from a model: its run's validation settings (RigLightningModule's
    `temperature`, `pointer_temperature`, `num_samples`), so that a command rigs as validation
    scored. The defaults are a model's without any: temperature 1.0 for both, and `num_samples`
    None, the command's own count (rig 4, evaluate 1)."""

    temperature: float = 1.0  # scale of the joint diffusion sampler's noise
    pointer_temperature: float | None = None  # divisor of the joint pointer's logits; None: temperature
    num_samples: int | None = None  # candidate skeletons per shape, the best-scored kept

    @classmethod
    def from_dict(cls, values: dict, path: str | Path) -> GenerationSettings:
        """The settings of `values` (keys not given keep their defaults); raises ModelError
        naming `path` for an unknown key or a value of the wrong kind."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - fields)
        if unknown:
            raise ModelError(f"{path}: unknown generation settings {unknown}; known: {sorted(fields)}")
        settings = cls(**values)
        temperatures = (settings.temperature, settings.pointer_temperature)
        valid = (
            isinstance(settings.temperature, (int, float))
            and all(t is None or isinstance(t, (int, float)) and t >= 0 for t in temperatures)
            and (
                settings.num_samples is None
                or isinstance(settings.num_samples, int)
                and settings.num_samples >= 1
            )
        )
        if not valid:
            raise ModelError(
                f"{path}: generation settings need temperatures >= 0 and num_samples >= 1 "
                f"(or null), got {values}"
            )
        return settings

    def overridden(
        self,
        temperature: float | None,
        pointer_temperature: float | None,
        num_samples: int | None,
        default_samples: int,
    ) -> GenerationSettings:
        """These settings with each argument that is not None in its place, and `default_samples`
        where neither names a count."""
        if num_samples is None:
            num_samples = default_samples if self.num_samples is None else self.num_samples
        return GenerationSettings(
            self.temperature if temperature is None else temperature,
            self.pointer_temperature if pointer_temperature is None else pointer_temperature,
            num_samples,
        )


def generation_of(model: RigAnything) -> GenerationSettings:
    """The generation settings `load_model` gave `model`; the defaults for a network built in code."""
    return getattr(model, "generation", GenerationSettings())


def checkpoint_generation(checkpoint: dict, path: str | Path) -> GenerationSettings:
    """The generation settings among a checkpoint's hyper-parameters (those it has)."""
    hparams = checkpoint.get("hyper_parameters") or {}
    keys = [f.name for f in dataclasses.fields(GenerationSettings)]
    return GenerationSettings.from_dict({k: plain_value(hparams[k]) for k in keys if k in hparams}, path)


def shipped_model_dir() -> Path | None:
    """The model shipped inside the package (`rig_lightning/assets/model/`), or None when this
    install has none."""
    folder = resources.files("rig_lightning") / "assets" / "model"
    if not (folder / CONFIG_FILE).is_file() or not (folder / WEIGHTS_FILE).is_file():
        return None
    return Path(str(folder))


def resolve_model_path(model: str | Path | None) -> Path:
    """`model` as a path, or the shipped model when None; raises ModelError if there is none."""
    if model is not None:
        return Path(model)
    shipped = shipped_model_dir()
    if shipped is None:
        raise ModelError("no shipped model in this install; pass --model DIR or a .ckpt")
    return shipped


# ---------------------------------------------------------------------------------------------
# Reading checkpoints


def read_checkpoint(path: str | Path) -> dict:
    """A Lightning checkpoint as a dict (tensors on the CPU). Loads with `weights_only=True`:
    only tensors, plain containers and `RigAnythingConfig` are accepted, so no code runs."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such checkpoint file")
    try:
        with torch.serialization.safe_globals([RigAnythingConfig]):
            checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # zip, pickle and unpickling-policy errors all mean "not ours"
        raise ModelError(f"{path}: not a readable checkpoint ({type(error).__name__}: {error})") from None
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise ModelError(f"{path}: not a Lightning checkpoint (no state_dict)")
    return checkpoint


def network_config(checkpoint: dict, path: str | Path) -> RigAnythingConfig:
    """The network config saved in a checkpoint's `hyper_parameters["network"]`."""
    network = (checkpoint.get("hyper_parameters") or {}).get("network")
    if isinstance(network, RigAnythingConfig):
        return network
    if isinstance(network, dict):
        return config_from_dict(network, path)
    raise ModelError(f"{path}: the checkpoint has no hyper_parameters['network'] (not a RigLightningModule?)")


def network_state(checkpoint: dict, path: str | Path) -> dict[str, torch.Tensor]:
    """The network's weights from a checkpoint's `state_dict` (EMA weights when the run averaged)."""
    state = {
        key[len(NETWORK_PREFIX) :]: value
        for key, value in checkpoint["state_dict"].items()
        if key.startswith(NETWORK_PREFIX)
    }
    if not state:
        raise ModelError(f"{path}: the checkpoint's state_dict has no '{NETWORK_PREFIX}*' weights")
    return state


def config_from_dict(values: dict, path: str | Path) -> RigAnythingConfig:
    """`RigAnythingConfig(**values)` with a clear error for unknown or invalid fields."""
    known = {f.name for f in dataclasses.fields(RigAnythingConfig)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ModelError(f"{path}: unknown network config fields {unknown} (made by a newer rig_lightning?)")
    try:
        return RigAnythingConfig(**values)
    except (TypeError, ValueError) as error:
        raise ModelError(f"{path}: invalid network config ({error})") from None


# ---------------------------------------------------------------------------------------------
# Loading


def load_model(path: str | Path) -> RigAnything:
    """A `RigAnything` in eval mode, float32, on the CPU, from an exported folder (config.json +
    model.safetensors, float32 or float16, generation.json if there) or a `.ckpt`, with its
    `generation` (GenerationSettings) set. Raises ModelError naming the path."""
    path = Path(path)
    if path.is_dir():
        config, state, generation = _read_folder(path)
    elif path.suffix == ".ckpt":
        checkpoint = read_checkpoint(path)
        config, state = network_config(checkpoint, path), network_state(checkpoint, path)
        generation = checkpoint_generation(checkpoint, path)
    elif not path.exists():
        raise ModelError(f"{path}: no such model folder or checkpoint")
    else:
        raise ModelError(f"{path}: a model is an exported folder or a .ckpt file")
    model = RigAnything(config)
    state = {key: value.float() if value.is_floating_point() else value for key, value in state.items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise ModelError(f"{path}: the weights do not fit the config ({error})") from None
    model.generation = generation  # a plain attribute: the state_dict is unchanged
    return model.eval()


def _read_json_object(path: Path) -> dict:
    try:
        values = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ModelError(f"{path}: not readable JSON ({error})") from None
    if not isinstance(values, dict):
        raise ModelError(f"{path}: expected a JSON object")
    return values


def _read_folder(folder: Path) -> tuple[RigAnythingConfig, dict[str, torch.Tensor], GenerationSettings]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    config_path, weights_path = folder / CONFIG_FILE, folder / WEIGHTS_FILE
    for needed in (config_path, weights_path):
        if not needed.is_file():
            raise ModelError(f"{folder}: not an exported model folder (no {needed.name})")
    values = _read_json_object(config_path)
    generation_path = folder / GENERATION_FILE
    generation = (
        GenerationSettings.from_dict(_read_json_object(generation_path), generation_path)
        if generation_path.is_file()
        else GenerationSettings()
    )
    try:
        state = load_file(weights_path)
    except (OSError, SafetensorError) as error:
        raise ModelError(f"{weights_path}: not a readable safetensors file ({error})") from None
    return config_from_dict(values, config_path), state, generation


# ---------------------------------------------------------------------------------------------
# Exporting


def save_model(
    model: RigAnything,
    folder: str | Path,
    dtype: str = "float32",
    source: str = "",
    generation: GenerationSettings | None = None,
) -> dict:
    """Write `model` as `folder/model.safetensors` + `folder/config.json`, and `generation` as
    `folder/generation.json` when given (the folder is created; existing files are replaced).
    Returns the tensors written."""
    from safetensors.torch import save_file

    if dtype not in DTYPES:
        raise ModelError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {
        key: (value.to(DTYPES[dtype]) if value.is_floating_point() else value).contiguous()
        for key, value in model.state_dict().items()
    }
    save_file(tensors, folder / WEIGHTS_FILE, metadata={"format": "pt", "source": source})
    (folder / CONFIG_FILE).write_text(json.dumps(dataclasses.asdict(model.config), indent=2) + "\n")
    if generation is not None:
        (folder / GENERATION_FILE).write_text(json.dumps(dataclasses.asdict(generation), indent=2) + "\n")
    return tensors


def plain_value(value):
    """A JSON/Markdown-friendly version of a hyper-parameter value."""
    if isinstance(value, torch.Tensor):
        return value.item() if value.numel() == 1 else value.tolist()
    if dataclasses.is_dataclass(value):
        return dataclasses.asdict(value)
    return value
