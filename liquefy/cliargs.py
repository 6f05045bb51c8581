"""What every subcommand's argument parser shares: one-line usage errors and checked number types.

Each subcommand module owns its parser (``add_arguments(parser)`` and ``main(args)``); ``liquefy.cli``
only dispatches, so a module never imports the CLI to parse its own arguments.
"""
from __future__ import annotations

import argparse
import math


class UsageError(Exception):
    """A command-line option the parser rejects."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (:class:`UsageError`, exit status 2 via ``liquefy``)."""

    def error(self, message):  # one line instead of usage + message, status 2 (via main)
        raise UsageError(f"{message} (see {self.prog} --help)")


def number(kind, low=None, low_open=False):
    """argparse type: an int or float (finite) at or above ``low`` (above it with ``low_open``)."""
    def conv(s):
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{s!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{s!r} is not finite")
        if low is not None and (v <= low if low_open else v < low):
            raise argparse.ArgumentTypeError(f"must be {'>' if low_open else '>='} {low}, got {s}")
        return v
    return conv


def positive(kind):
    """argparse type: an int or float above 0."""
    return number(kind, 0, low_open=True)
