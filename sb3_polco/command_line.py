"""Pieces shared by the ``polco`` command line and the sub-packages' own ``python -m`` entry points.

Kept apart from :mod:`sb3_polco.cli`, which imports the sub-packages' ``register`` functions: importing it from
them would be circular.
"""

from __future__ import annotations

import argparse
import sys

#: errors a command reports as ``polco CMD: error: ...`` with exit status 2, instead of a traceback
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError)


def int_at_least(minimum: int, expected: str):
    """An argparse type: an integer >= ``minimum``; a bad value is reported as ``"<expected>, got <value>"``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expected}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{expected}, got {value}")
        return value

    return parse


#: argparse type: an integer >= 1
positive_int = int_at_least(1, "expected a positive integer")


def run(args: argparse.Namespace) -> int:
    """Run the parsed command ``args.func(args)``; a bad input becomes one line on stderr and exit status 2."""
    try:
        return args.func(args)
    except USER_ERRORS as error:
        print(f"polco {args.command}: error: {error}", file=sys.stderr)
        return 2
