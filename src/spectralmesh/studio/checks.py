"""Every value that comes from the studio's page goes through these checks.

Numbers must be real (not bool), finite and in range, integers integers, names known, strings
short; anything else is ignored with one logged line (logger ``spectralmesh.studio``) and the
check returns None (an action then returns False, :func:`reject`'s result). Nothing raised by
bad input reaches the server.
"""
from __future__ import annotations

import logging
import math
from typing import Any, Sequence

import numpy as np

log = logging.getLogger("spectralmesh.studio")

#: longest string accepted from the page (mesh ids, export names)
MAX_TEXT = 200


def _short(value: Any, n: int = 60) -> str:
    """repr of a page value, cut to ``n`` characters (a huge string is never logged whole)."""
    try:
        r = repr(value) if not isinstance(value, str) or len(value) <= n else repr(value[:n])
    except Exception:  # a hostile __repr__
        r = f"<{type(value).__name__}>"
    return r if len(r) <= n + 2 else r[:n] + "..."


def reject(what: str, value: Any, why: str) -> bool:
    """Log one line for an ignored page value; returns False (the action's result)."""
    log.warning("studio: ignored %s = %s: %s", what, _short(value), why)
    return False


def check_number(value: Any, lo: float, hi: float, what: str) -> float | None:
    """A real, finite number in [lo, hi] as float, else None (logged)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        reject(what, value, f"not a number ({type(value).__name__})")
        return None
    v = float(value)
    if not math.isfinite(v):
        reject(what, value, "not finite")
        return None
    if not lo <= v <= hi:
        reject(what, value, f"outside [{lo:g}, {hi:g}]")
        return None
    return v


def check_int(value: Any, lo: int, hi: int, what: str) -> int | None:
    """An integer (not bool) in lo..hi, else None (logged)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        reject(what, value, f"not an integer ({type(value).__name__})")
        return None
    if not lo <= int(value) <= hi:
        reject(what, value, f"outside {lo}..{hi}")
        return None
    return int(value)


def check_text(value: Any, what: str) -> str | None:
    """A string of at most :data:`MAX_TEXT` characters, else None (logged)."""
    if not isinstance(value, str):
        reject(what, value, f"not a string ({type(value).__name__})")
        return None
    if len(value) > MAX_TEXT:
        reject(what, value, f"longer than {MAX_TEXT} characters ({len(value)})")
        return None
    return value


def check_choice(value: Any, options: Sequence[str], what: str) -> str | None:
    """One of ``options`` (a short string), else None (logged)."""
    v = check_text(value, what)
    if v is None:
        return None
    if v not in options:
        reject(what, value, "unknown")
        return None
    return v


def check_bool(value: Any, what: str) -> bool | None:
    """A bool (a checkbox's value), else None (logged)."""
    if not isinstance(value, bool):
        reject(what, value, "not a boolean")
        return None
    return value
