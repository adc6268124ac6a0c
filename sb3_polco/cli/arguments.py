"""Pieces shared by the ``polco`` command line and the sub-packages' own ``python -m`` entry points.

Kept apart from :mod:`sb3_polco.cli.main`, which imports the sub-packages' ``register`` functions: importing it from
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
#: argparse type: a seed (numpy's generators take integers >= 0)
seed_int = int_at_least(0, "expected a seed, an integer >= 0")


def run(args: argparse.Namespace) -> int:
    """Run the parsed command ``args.func(args)``; a bad input becomes one line on stderr and exit status 2, Ctrl-C
    one line and exit status 130 (no traceback)."""
    try:
        return args.func(args)
    except USER_ERRORS as error:
        print(f"polco {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Files are written atomically, so nothing half-written is left; a second Ctrl-C during this print is moot.
        print(f"\npolco {args.command}: interrupted", file=sys.stderr)
        return 130
