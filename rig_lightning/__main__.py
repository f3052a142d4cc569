"""`rig-lightning`: train, validate, test and predict with LightningCLI (see rig_lightning.cli)."""
from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from rig_lightning.cli import cli_main

    cli_main(sys.argv[1:] if argv is None else argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
