"""``python -m sb3_polco.plots {plot,render} ...``: the plot commands without the rest of the ``polco`` CLI."""

from __future__ import annotations

import argparse
import sys

from sb3_polco.cli.arguments import run
from sb3_polco.plots.commands import register


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sb3_polco.plots", description="sb3_polco's plots and videos")
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
