"""argparse value types shared by every ``swarmsearch`` subcommand.

Each parses a number and refuses, with argparse's one-line usage error, a value of
the wrong kind or sign.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

N = TypeVar("N", int, float)


def number(kind: Callable[[str], N], *, minimum: float, strict: bool) -> Callable[[str], N]:
    """An argparse type for ``kind`` values ``> minimum`` (strict) or ``>= minimum``."""
    noun = "an integer" if kind is int else "a number"
    rule = f"must be > {minimum:g}" if strict else f"must be >= {minimum:g}"

    def parse(text: str) -> N:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None
        if not (value > minimum if strict else value >= minimum):  # also refuses NaN
            raise argparse.ArgumentTypeError(f"{rule}: {text!r}")
        return value

    parse.__name__ = f"{'positive' if strict else 'non-negative'} {kind.__name__}"
    return parse


positive_int = number(int, minimum=0, strict=True)
nonneg_int = number(int, minimum=0, strict=False)
positive_float = number(float, minimum=0.0, strict=True)
nonneg_float = number(float, minimum=0.0, strict=False)


def port(text: str) -> int:
    """A TCP port number, 1..65535."""
    value = positive_int(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}")
    return value
