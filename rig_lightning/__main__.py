"""`rig-lightning`: one console script with subcommands.

- `fit`, `validate`, `test`, `predict`: LightningCLI (`rig_lightning.cli`);
- `export`, `rig`, `evaluate`, `addon`: typed functions (`export.export`, `rig_command.rig`,
  `evaluate.evaluate`, `blender_addon.build.addon`) read by jsonargparse, as LightningCLI reads
  its classes: a parameter `max_joints: int = 64` is `--max_joints N`, the help text comes from the docstring's `Args:`
  section, `--help` prints each default, and `--config file.yaml` sets any of them (the command
  line wins). `rig`'s `inputs` are positional; a `bool` is a flag pair (`--overwrite`,
  `--no_overwrite`).

A bad input or setting ends the command with one line on stderr naming it (exit code 2).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys
import typing

COMMANDS = {  # subcommand -> one line of `rig-lightning --help`
    "fit": "train a model (LightningCLI; docs/training.md)",
    "validate": "the validation metrics of a checkpoint",
    "test": "the test metrics of a checkpoint",
    "predict": "rig the test shards: a GLB and a RigNet txt per asset (callbacks.RigWriter)",
    "export": "a training checkpoint -> a plain model folder",
    "rig": "meshes in, rigged GLB/FBX, RigNet txt and previews out",
    "evaluate": "the rigging metrics of a model on a set of shards",
    "addon": "the Blender add-on's installable zip (docs/blender_addon.md)",
}
TYPED = {  # the subcommands that are typed functions: (module, function)
    "export": ("rig_lightning.export", "export"),
    "rig": ("rig_lightning.rig_command", "rig"),
    "evaluate": ("rig_lightning.evaluate", "evaluate"),
    "addon": ("rig_lightning.blender_addon.build", "addon"),
}
POSITIONAL = {"rig": "inputs"}  # the parameter typed without a flag, where there is one
USAGE_ERROR = 2


def overview() -> str:
    """`rig-lightning --help`: the subcommands, one line each."""
    parser = argparse.ArgumentParser(
        prog="rig-lightning",
        description="Template-free auto-rigging "
        "(RigAnything, DOI 10.1145/3731149). `rig-lightning SUBCOMMAND --help` "
        "lists a subcommand's options.",
    )
    commands = parser.add_subparsers(title="subcommands", metavar="SUBCOMMAND")
    for name, summary in COMMANDS.items():
        commands.add_parser(name, help=summary)
    return parser.format_help()


def command_parser(name: str, function):
    """The jsonargparse parser of a typed subcommand: its signature, `--config`, help from the docstring."""
    from docstring_parser import parse
    from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentParser

    doc = parse(inspect.getdoc(function) or "")
    helps = {param.arg_name: param.description for param in doc.params}
    hints = typing.get_type_hints(function)
    flags = {
        param.name: param
        for param in inspect.signature(function).parameters.values()
        if hints[param.name] is bool
    }  # a flag without a value, as users type it
    positional = POSITIONAL.get(name)
    parser = ArgumentParser(
        prog=f"rig-lightning {name}", description=doc.short_description, exit_on_error=False
    )
    parser.add_argument("--config", action=ActionConfigFile, help="a YAML file of these options")
    parser.add_function_arguments(function, skip={*flags, positional} - {None}, fail_untyped=True)
    for flag, param in flags.items():
        parser.add_argument(f"--{flag}", action=ActionYesNo, default=param.default, help=helps.get(flag))
    if positional:
        parser.add_argument(positional, nargs="+", type=str, help=helps.get(positional))
    return parser


def run_command(name: str, argv: list[str]) -> int:
    """Parse `argv` for typed subcommand `name`, run it, and turn a bad input into one line (exit 2)."""
    from jsonargparse import ArgumentError

    from rig_lightning.data import DataError
    from rig_lightning.model_files import ModelError

    module, attribute = TYPED[name]
    function = getattr(importlib.import_module(module), attribute)
    try:
        values = command_parser(name, function).parse_args(argv).as_dict()
        values.pop("config", None)
        return function(**values)
    except ArgumentError as error:  # a bad option or config file: jsonargparse's words, on one line
        message = " ".join(line.strip() for line in str(error).splitlines())
        print(f"rig-lightning {name}: {message} (see rig-lightning {name} --help)", file=sys.stderr)
    except (ModelError, DataError, OSError) as error:  # bad paths, unreadable or unwritable files
        print(f"rig-lightning {name}: {error}", file=sys.stderr)
    return USAGE_ERROR


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(overview(), end="", file=sys.stdout if argv else sys.stderr)
        return 0 if argv else USAGE_ERROR
    if argv[0] in TYPED:
        return run_command(argv[0], argv[1:])
    if argv[0] not in COMMANDS and not argv[0].startswith("-"):
        print(f"rig-lightning: no subcommand {argv[0]!r}; one of {', '.join(COMMANDS)}", file=sys.stderr)
        return USAGE_ERROR
    from rig_lightning.cli import cli_main

    cli_main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
