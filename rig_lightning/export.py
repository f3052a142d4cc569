"""`rig-lightning export`: a training checkpoint -> a plain model folder (`model_files`), with
its model card: where it came from, how it was trained and what validation measured.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal

from rig_lightning.model import RigAnything, RigAnythingConfig
from rig_lightning.model_files import (
    CONFIG_FILE,
    DTYPES,
    GENERATION_FILE,
    WEIGHTS_FILE,
    GenerationSettings,
    ModelError,
    checkpoint_generation,
    network_config,
    network_state,
    plain_value,
    read_checkpoint,
    save_model,
)

CARD_FILE = "README.md"


def export(
    ckpt: str | Path,
    out: str | Path,
    overwrite: bool = False,
    dtype: Literal["float32", "float16"] = "float32",
    sampling_steps: int | None = None,
) -> int:
    """Export a training checkpoint as a plain model folder, with EMA weights when the run used them.

    OUT gets model.safetensors, config.json, generation.json and README.md (the model card).

    Args:
        ckpt: the Lightning checkpoint (`.ckpt`) of a `rig-lightning fit` run.
        out: the folder to write; refused when it exists and is not empty, unless --overwrite.
        overwrite: replace the model files in a non-empty OUT.
        dtype: float32, or float16 for half the file size (loaded back as float32).
        sampling_steps: the diffusion steps the model samples each joint with (default: the run's);
            fewer is faster, a trade measured by studies/sampling_steps.py.

    Returns the exit code (0).
    """
    ckpt, out = Path(ckpt), Path(out)
    if dtype not in DTYPES:
        raise ModelError(f"--dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
    if out.exists() and not out.is_dir():
        raise ModelError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ModelError(f"{out}: the folder is not empty; pass --overwrite to replace its model files")
    checkpoint = read_checkpoint(ckpt)
    config = network_config(checkpoint, ckpt)
    if sampling_steps is not None:  # the schedule holds no weights: any count fits them
        try:  # the config checks the count
            config = dataclasses.replace(config, sampling_steps=sampling_steps)
        except ValueError as error:
            raise ModelError(
                f"--sampling_steps {sampling_steps}: {error} (this run's diffusion_steps: {config.diffusion_steps})"
            ) from None
    model = RigAnything(config)
    try:  # a mismatch fails here, before anything is written
        model.load_state_dict(network_state(checkpoint, ckpt))
    except RuntimeError as error:
        raise ModelError(f"{ckpt}: the weights do not fit the network config ({error})") from None
    generation = checkpoint_generation(checkpoint, ckpt)
    tensors = save_model(model, out, dtype, source=ckpt.name, generation=generation)
    (out / CARD_FILE).write_text(model_card(checkpoint, ckpt, config, tensors, dtype, generation))
    print(
        f"exported {ckpt} (run {run_folder(ckpt)}, step {checkpoint.get('global_step', '?')}) -> {out} "
        f"({WEIGHTS_FILE}, {CONFIG_FILE}, {GENERATION_FILE}, {CARD_FILE})"
    )
    return 0


def _is_ema(checkpoint: dict) -> bool:
    # EMAWeightAveraging.on_save_checkpoint moves the live weights to `current_model_state`
    return "current_model_state" in checkpoint


def run_folder(ckpt: Path) -> Path:
    """The run a checkpoint belongs to: its `default_root_dir` (a fit refuses to start afresh in
    a folder that holds another run's checkpoints, so it holds one run)."""
    return ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent


def run_log(ckpt: Path) -> Path | None:
    """The CSV logger's `metrics.csv` of the run a checkpoint belongs to, if there is one: in the
    folder above `checkpoints/`, or in a `version_N/` (the configs: the logger's save_dir/name is
    the run folder) or `<name>/version_N/` below it (the newest)."""
    run = run_folder(ckpt.resolve())
    logs = [run / "metrics.csv", *run.glob("version_*/metrics.csv"), *run.glob("*/version_*/metrics.csv")]
    logs = [log for log in logs if log.is_file()]
    return max(logs, key=lambda log: log.stat().st_mtime) if logs else None


def validation_metrics(checkpoint: dict, ckpt: Path) -> dict[str, float]:
    """Validation numbers known to a checkpoint: the ModelCheckpoint callback's monitored value
    and, when the run's CSV log is found (`run_log`), the last row of its `val/*` columns."""
    metrics: dict[str, float] = {}
    for name, state in (checkpoint.get("callbacks") or {}).items():
        if name.startswith("ModelCheckpoint") and isinstance(state, dict) and state.get("monitor"):
            for key in ("best_model_score", "current_score"):
                if state.get(key) is not None:
                    metrics[f"{state['monitor']} ({key.split('_')[0]})"] = float(plain_value(state[key]))
    log = run_log(ckpt)
    if log is not None:
        with log.open(newline="") as file:
            rows = [
                row for row in csv.DictReader(file) if any(row.get(k) for k in row if k.startswith("val/"))
            ]
        if rows:
            metrics[f"{log.name} step"] = int(rows[-1].get("step") or -1)
            metrics |= {k: float(v) for k, v in rows[-1].items() if k.startswith("val/") and v}
    return metrics


def model_card(
    checkpoint: dict,
    ckpt: Path,
    config: RigAnythingConfig,
    tensors: dict,
    dtype: str,
    generation: GenerationSettings,
) -> str:
    """The README.md of an exported model: where it came from and how it was trained."""
    parameters = sum(t.numel() for t in tensors.values())
    hparams = {
        k: plain_value(v)
        for k, v in (checkpoint.get("hyper_parameters") or {}).items()
        if k != "network" and not k.startswith("_")
    }
    data = {
        k: plain_value(v)
        for k, v in (checkpoint.get("datamodule_hyper_parameters") or {}).items()
        if not k.startswith("_")
    }
    lines = [
        "# RigAnything model (rig_lightning)",
        "",
        f"Exported from `{ckpt.name}` of the run in `{run_folder(ckpt)}` on "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by `rig-lightning export`.",
        f"Weights: {'EMA (EMAWeightAveraging)' if _is_ema(checkpoint) else 'live (no weight averaging in the run)'}, "
        f"stored as {dtype}, {parameters / 1e6:.2f} M parameters.",
        f"Training: {checkpoint.get('global_step', '?')} optimizer steps, epoch {checkpoint.get('epoch', '?')}, "
        f"Lightning {checkpoint.get('pytorch-lightning_version', '?')}.",
        *_sampling_steps_note(config, network_config(checkpoint, ckpt)),
        "",
        "Use: `rig-lightning rig mesh.obj --model THIS_FOLDER --out rigged/`; in Python, "
        "`rig_lightning.load_model(THIS_FOLDER)`. The network works in the model input frame "
        "(bounding box centred, longest side 1; docs/contracts.md); `rig` and `rig_mesh` move a mesh "
        "there and its rig back to the mesh's own units.",
        "",
        "## Network (config.json)",
        "",
        *_table(dataclasses.asdict(config)),
        "",
        "## Generation (generation.json)",
        "",
        "What `rig`, `evaluate` and `rig_mesh` sample with unless told otherwise: the run's validation settings "
        "(num_samples None: the command's own count).",
        "",
        *_table(dataclasses.asdict(generation)),
        "",
        "## Training settings",
        "",
        *_table(hparams),
        "",
        "## Data",
        "",
        *(_table(data) if data else ["(not recorded in the checkpoint)"]),
        "",
        "## Validation metrics",
        "",
        *(_table(validation_metrics(checkpoint, ckpt)) or ["(none recorded)"]),
        "",
    ]
    return "\n".join(lines)


def _sampling_steps_note(config: RigAnythingConfig, run: RigAnythingConfig) -> list[str]:
    """A line when export set other sampling steps than the run's (its validation used those)."""
    if config.sampling_steps == run.sampling_steps:
        return []
    return [
        f"Sampling steps: {config.sampling_steps}, set at export (`--sampling_steps`); the run sampled, "
        f"and so validated, with {run.sampling_steps}."
    ]


def _table(values: dict) -> list[str]:
    """A two-column Markdown table (empty list for no values)."""
    if not values:
        return []
    return ["| key | value |", "|---|---|", *(f"| `{k}` | {_cell(v)} |" for k, v in values.items())]


def _cell(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) and math.isfinite(value) else str(value)
