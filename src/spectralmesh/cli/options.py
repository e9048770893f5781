"""Checked option types and the one-line error parser shared by every command.

An invalid option value ends the command with one line naming the option, the value and the
allowed range (exit code 2), e.g. ``spectralmesh: error: argument --batch-size: must be an
integer >= 1, got '0'``.
"""
from __future__ import annotations

import argparse
import math
import re
import sys

#: a value that starts like a negative number (``-5,50``, ``-0.5``, ``-1e3``): argparse takes only a plain
#: negative number for a value, anything else beginning with ``-`` for an option (and then "expected one argument")
_NEGATIVE_VALUE = re.compile(r"-\d[\w.,:+=-]*")


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (plus the hint to ``--help``), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"spectralmesh: error: {message} (see `{self.prog} --help`)\n")

    def _parse_optional(self, arg_string):  # argparse API: None means "a value, not an option"
        """``--bands -5,50`` hands ``-5,50`` to ``--bands`` (whose check names the problem), as
        ``--bands=-5,50`` does, instead of taking it for an unknown option."""
        if _NEGATIVE_VALUE.fullmatch(arg_string) and not self._has_negative_number_optionals:
            return None
        return super()._parse_optional(arg_string)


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


def add_threads(p: argparse.ArgumentParser, help: str, default: int | None = None) -> None:
    """``--threads N`` (an integer >= 1; ``default`` None: the command's own choice), one rule for every command."""
    p.add_argument("--threads", type=positive_int, default=default, help=help)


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
