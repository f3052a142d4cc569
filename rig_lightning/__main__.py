"""`rig-lightning`: one console script with subcommands.

- `fit`, `validate`, `test`, `predict`: LightningCLI (`rig_lightning.cli`);
- `export`, `rig`, `evaluate`: typed functions (`export.export`, `rigging.rig`,
  `evaluate.evaluate`) whose signatures are their configs. Their command lines are built from
  the signature: a parameter `max_joints: int = 64` is `--max-joints N`, a `bool` is a flag, a
  `list[str]` without default is positional (one or more), a `Literal` offers its words, and
  the help text comes from the docstring's `Args:` section.

A bad input or setting ends the command with one line on stderr naming it (exit code 2).
"""
from __future__ import annotations

import argparse
import importlib
import inspect
import re
import sys
import typing

APPS = {  # subcommand -> (module, function)
    "export": ("rig_lightning.export", "export"),
    "rig": ("rig_lightning.rigging", "rig"),
    "evaluate": ("rig_lightning.evaluate", "evaluate"),
}
USAGE_ERROR = 2


def _docstring_args(function) -> tuple[str, dict[str, str]]:
    """The summary and the `Args:` entries (name -> text) of a Google-style docstring."""
    doc = inspect.getdoc(function) or ""
    summary = doc.split("\n\n")[0]
    helps: dict[str, str] = {}
    section = re.search(r"^Args:\n(.*?)(?:\n\n|\Z)", doc, flags=re.S | re.M)
    if section:
        name = None
        for line in section.group(1).splitlines():
            entry = re.match(r"\s{4}(\w+): (.*)", line)
            if entry:
                name, helps[entry.group(1)] = entry.group(1), entry.group(2)
            elif name:
                helps[name] += " " + line.strip()
    return summary, helps


def _value_type(annotation):
    """The type to convert a command-line string to (`int | None` -> int)."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) is list:
        return args[0]
    if args:  # Optional[X] / X | None
        return args[0]
    return annotation


def build_parser(name: str, function) -> argparse.ArgumentParser:
    """An argparse parser for `function`'s signature (see the module docstring)."""
    summary, helps = _docstring_args(function)
    parser = argparse.ArgumentParser(prog=f"rig-lightning {name}", description=summary)
    hints = typing.get_type_hints(function)
    for param in inspect.signature(function).parameters.values():
        annotation = hints[param.name]
        help_text = helps.get(param.name, "")
        if param.default is inspect.Parameter.empty:
            if typing.get_origin(annotation) is list:
                parser.add_argument(param.name, nargs="+", type=_value_type(annotation), help=help_text)
            else:
                parser.add_argument(f"--{param.name.replace('_', '-')}", dest=param.name, required=True,
                                    type=_value_type(annotation), help=help_text)
        elif annotation is bool:
            parser.add_argument(f"--{param.name.replace('_', '-')}", dest=param.name,
                                action=argparse.BooleanOptionalAction, default=param.default, help=help_text)
        elif typing.get_origin(annotation) is typing.Literal:  # a fixed set of words
            parser.add_argument(f"--{param.name.replace('_', '-')}", dest=param.name, default=param.default,
                                choices=typing.get_args(annotation),
                                help=f"{help_text} (default: {param.default})")
        else:
            shown = "" if param.default is None else f" (default: {param.default})"
            parser.add_argument(f"--{param.name.replace('_', '-')}", dest=param.name, default=param.default,
                                type=_value_type(annotation), help=help_text + shown)
    return parser


def run_app(name: str, argv: list[str]) -> int:
    """Parse `argv` for subcommand `name`, run it, and turn a bad input into one line (exit 2)."""
    from rig_lightning.data import DataError
    from rig_lightning.export import ModelError

    module, attribute = APPS[name]
    function = getattr(importlib.import_module(module), attribute)
    args = build_parser(name, function).parse_args(argv)
    try:
        return function(**vars(args))
    except (ModelError, DataError, OSError) as error:  # bad paths, unreadable or unwritable files
        print(f"rig-lightning {name}: {error}", file=sys.stderr)
        return USAGE_ERROR


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in APPS:
        return run_app(argv[0], argv[1:])
    from rig_lightning.cli import cli_main

    cli_main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
