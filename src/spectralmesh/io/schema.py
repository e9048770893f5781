"""Field checks for the JSON files the package reads (config, pipeline, checkpoint, split, codes, ...).

Each reader states the fields it needs with :func:`field`; a missing field or one of the wrong
type is one line naming the file and the field path, e.g.
``run/config.json: field 'model.bands[0].channels' must be an integer, got "9"``.
Numbers are checked finite; ``bool`` is not accepted where a number is expected.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from ..errors import SpectralMeshError

_MISSING = object()
_KINDS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "str": ("a string", lambda v: isinstance(v, str)),
    "int": ("an integer", lambda v: isinstance(v, int) and not isinstance(v, bool)),
    "number": ("a number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)),
    "bool": ("true or false", lambda v: isinstance(v, bool)),
    "list": ("a list", lambda v: isinstance(v, list)),
    "dict": ("an object", lambda v: isinstance(v, dict)),
    "any": ("a value", lambda v: True),
}


def _show(v: Any) -> str:
    s = repr(v) if not isinstance(v, str) else f'"{v}"'
    return s if len(s) <= 40 else s[:37] + "..."


def bad_field(path: str | Path, where: str, problem: str) -> SpectralMeshError:
    return SpectralMeshError(f"{path}: field '{where}' {problem}")


def check_kind(value: Any, kind: str | tuple[str, ...], path: str | Path, where: str, nullable: bool = False) -> Any:
    if value is None and nullable:
        return None
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    if any(_KINDS[k][1](value) for k in kinds):
        return value
    want = " or ".join(_KINDS[k][0] for k in kinds)
    raise bad_field(path, where, f"must be {want}, got {_show(value)}")


def field(doc: Any, key: str, kind: str | tuple[str, ...], path: str | Path, where: str = "",
          required: bool = True, default: Any = None, nullable: bool = False,
          check: Callable[[Any], str | None] | None = None) -> Any:
    """``doc[key]`` checked to be of ``kind``; ``check(value)`` may return a problem string."""
    name = f"{where}.{key}" if where else key
    if not isinstance(doc, dict):
        raise bad_field(path, where or "(top level)", f"must be an object, got {_show(doc)}")
    value = doc.get(key, _MISSING)
    if value is _MISSING:
        if required:
            raise bad_field(path, name, "is missing")
        return default
    check_kind(value, kind, path, name, nullable)
    if check is not None and value is not None:
        problem = check(value)
        if problem:
            raise bad_field(path, name, problem)
    return value


def list_of(doc: Any, key: str, kind: str | tuple[str, ...], path: str | Path, where: str = "",
            required: bool = True, min_len: int = 0) -> list:
    items = field(doc, key, "list", path, where, required=required, default=None)
    if items is None:
        return []
    name = f"{where}.{key}" if where else key
    if len(items) < min_len:
        raise bad_field(path, name, f"must hold at least {min_len} item(s)")
    for i, v in enumerate(items):
        check_kind(v, kind, path, f"{name}[{i}]")
    return items


def positive(v: Any) -> str | None:
    return None if v > 0 else f"must be positive, got {_show(v)}"


def one_of(*choices: Any) -> Callable[[Any], str | None]:
    def chk(v: Any) -> str | None:
        return None if v in choices else f"must be one of {', '.join(map(str, choices))}, got {_show(v)}"
    return chk
