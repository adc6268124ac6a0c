"""Pieces shared by the ``polco`` command line and the sub-packages' own ``python -m`` entry points.

Kept apart from :mod:`sb3_polco.cli.main`, which imports the sub-packages' ``register`` functions: importing it from
them would be circular.
"""

from __future__ import annotations

import argparse
import sys

#: errors a command reports as ``polco CMD: error: ...`` with exit status 2, instead of a traceback
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError)


def int_at_least(minimum: int, expected: str, maximum: int | None = None):
    """An argparse type: an integer >= ``minimum`` (and <= ``maximum`` if given); a bad value is reported as
    ``"<expected>, got <value>"``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expected}, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"{expected}, got {value}")
        return value

    return parse


#: The largest seed: numpy's legacy generator and SB3 take seeds below 2**32, and a command derives more from its seed
#: (env i of a VecEnv plays seed + i, Stage-1 member k seed + k), so half the range is kept free.
MAX_SEED = 2**31 - 1
#: The largest seed of ``polco train``: its final evaluation plays seed 10,000 + seed (``TEST_SEED_OFFSET`` of
#: :mod:`sb3_polco.evaluation`, not imported here to keep ``polco --help`` fast), which ``polco evaluate --seed`` must
#: take to replay it.
MAX_TRAIN_SEED = MAX_SEED - 10_000

def option_name(field: str) -> str:
    """The command-line option of a settings field: ``n_envs`` -> ``--n-envs``."""
    return "--" + field.replace("_", "-")


#: argparse type: an integer >= 1
positive_int = int_at_least(1, "expected a positive integer")
#: argparse type: a seed, 0..MAX_SEED
seed_int = int_at_least(0, f"expected a seed, an integer from 0 to {MAX_SEED}", maximum=MAX_SEED)
#: argparse type: a seed of ``polco train``, 0..MAX_TRAIN_SEED
train_seed_int = int_at_least(0, f"expected a seed, an integer from 0 to {MAX_TRAIN_SEED}", maximum=MAX_TRAIN_SEED)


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
