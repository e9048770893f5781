"""Checked option types and the one-line error parser shared by every command.

An invalid option value ends the command with one line naming the option, the value and the
allowed range (exit code 2), e.g. ``spectralmesh: error: argument --batch-size: must be an
integer >= 1, got '0'``.
"""
from __future__ import annotations

import argparse
import math
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (plus the hint to ``--help``), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"spectralmesh: error: {message} (see `{self.prog} --help`)\n")


def _int(text: str, lo: int | None, what: str) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if lo is not None and v < lo:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return v


def positive_int(text: str) -> int:
    return _int(text, 1, "an integer >= 1")


def nonneg_int(text: str) -> int:
    return _int(text, 0, "an integer >= 0")


def any_int(text: str) -> int:
    return _int(text, None, "an integer")


def _float(text: str, ok, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if not math.isfinite(v) or not ok(v):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return v


def finite_float(text: str) -> float:
    return _float(text, lambda v: True, "a finite number")


def positive_float(text: str) -> float:
    return _float(text, lambda v: v > 0, "a finite number > 0")


def nonneg_float(text: str) -> float:
    return _float(text, lambda v: v >= 0, "a finite number >= 0")


def unit_float(text: str) -> float:
    return _float(text, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def signed_unit_float(text: str) -> float:
    return _float(text, lambda v: -1.0 <= v <= 1.0, "a number in [-1, 1]")


def at_least_two(text: str) -> int:
    return _int(text, 2, "an integer >= 2")


def add_overwrite(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overwrite", action="store_true", help="replace existing output files (default: refuse)")


def add_threads(p: argparse.ArgumentParser, default=None) -> None:
    p.add_argument("--threads", type=positive_int, default=default, help="CPU threads for BLAS and torch")


def warn(msg: str) -> None:
    print(f"spectralmesh: warning: {msg}", file=sys.stderr)


def name_value_pairs(text: str, convert, value_word: str) -> dict:
    """``NAME=VALUE`` pairs separated by commas (``--band-repr``, ``--weights``): a dict of
    ``convert(VALUE)`` per name; a malformed pair, an empty part or a name given twice is an
    argparse error (one line naming the option)."""
    out: dict = {}
    for item in (t.strip() for t in text.split(",")):
        name, eq, value = (x.strip() for x in item.partition("="))
        if not eq or not name or not value:
            raise argparse.ArgumentTypeError(f"must be NAME={value_word} pairs separated by commas, got {item!r}")
        if name in out:
            raise argparse.ArgumentTypeError(f"band {name!r} named twice")
        try:
            out[name] = convert(value)
        except argparse.ArgumentTypeError as e:
            raise argparse.ArgumentTypeError(f"{name}: {e}") from None
    return out
