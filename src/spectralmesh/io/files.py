"""Every file the package writes goes through here: safe names, no silent overwrite, atomic, strict JSON.

Rules (README, "What happens with bad input"):

* an output name taken from user data (a codes file, a mesh file name) is a plain file name:
  no path separators, no ``..``, not absolute, not empty, not hidden (leading ``.``), no control
  characters (:func:`safe_name`);
* nothing that exists is replaced unless the command was given ``--overwrite``
  (:class:`OutputDir`, :func:`output_file`); a batch of outputs is checked as a whole before the
  first byte is written, so a refused command leaves no partial result;
* an input is never an output: an output path that is one of the command's input files (after
  resolving symlinks and relative paths) is refused even with ``--overwrite``
  (:func:`refuse_inputs`; :class:`OutputDir` and :func:`output_file` take the inputs);
* names that collide are made unique deterministically: the first keeps its name, later ones get
  ``_2``, ``_3``, ... (:func:`unique_names`);
* files are written to a temporary name in the same folder and moved into place
  (``os.replace``), so a crash never leaves a half-written file under the final name;
* JSON is strict (RFC 8259: no ``NaN``/``Infinity`` tokens); numpy scalars and arrays are
  converted, a non-finite number is an error naming the file and the field
  (:func:`write_json`, :func:`to_jsonable`).
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..errors import SpectralMeshError

#: characters that may never appear in an output file name
_FORBIDDEN = set('/\\\0') | {chr(c) for c in range(32)} | {chr(127)}
#: prefix of temporary files (cleaned at start by :func:`remove_stale_temporaries`)
TMP_PREFIX = ".spectralmesh-tmp-"


def safe_name(name: Any, what: str = "name") -> str:
    """``name`` if it is a plain, visible file name; else a :class:`SpectralMeshError`."""
    if not isinstance(name, str):
        raise SpectralMeshError(f"{what} {name!r}: must be a string")
    bad = sorted({c for c in name if c in _FORBIDDEN})
    if not name.strip():
        raise SpectralMeshError(f"{what} {name!r}: empty")
    if bad:
        raise SpectralMeshError(f"{what} {name!r}: holds a path separator or control character")
    if name in (".", "..") or name.startswith("."):
        raise SpectralMeshError(f"{what} {name!r}: hidden or relative names are not allowed")
    if os.path.isabs(name) or Path(name).name != name:
        raise SpectralMeshError(f"{what} {name!r}: must be a file name, not a path")
    if len(name.encode("utf-8")) > 200:
        raise SpectralMeshError(f"{what} {name[:40]!r}...: longer than 200 bytes")
    return name


def unique_names(names: Sequence[str]) -> list[str]:
    """Deterministic de-duplication: ``[a, a, b, a] -> [a, a_2, b, a_3]`` (never clashing with a given name)."""
    taken = set(names)
    seen: dict[str, int] = {}
    out = []
    for n in names:
        if n not in seen:
            seen[n] = 1
            out.append(n)
            continue
        i = seen[n]
        while True:
            i += 1
            cand = f"{n}_{i}"
            if cand not in taken:
                break
        seen[n] = i
        taken.add(cand)
        out.append(cand)
    return out


def refuse_inputs(outputs: Iterable[str | Path], inputs: Iterable[str | Path | None], option: str = "--out") -> None:
    """An input is never an output: refuse (even with ``--overwrite``) any of ``outputs`` that is
    one of ``inputs`` once symlinks and relative paths are resolved (or a hard link to it), naming the file. ``None``
    inputs are skipped; an output may be a file or a directory (``prepare --out`` = its data set)."""
    def keys(p) -> list:
        k: list = [os.path.realpath(p)]
        try:  # a hard link is the same file under another name
            st = os.stat(p)
            k.append((st.st_dev, st.st_ino))
        except OSError:
            pass
        return k

    seen = {k: Path(p) for p in inputs if p is not None for k in keys(p)}
    if not seen:
        return
    for o in outputs:
        hit = next((seen[k] for k in keys(o) if k in seen), None)
        if hit is not None:
            same = "" if Path(o) == hit else f" (as {hit})"
            raise SpectralMeshError(f"{o}: is an input of this command{same}; an input is never an output, "
                                    f"even with --overwrite: choose another {option}")


def _exists_error(path: Path) -> SpectralMeshError:
    return SpectralMeshError(f"{path}: exists already (pass --overwrite to replace it)")


def output_file(path: str | Path, overwrite: bool = False, option: str = "--out",
                inputs: Iterable[str | Path | None] = ()) -> Path:
    """A single output file: its folder may be created; an existing file needs ``overwrite``; one
    of the command's ``inputs`` is refused (:func:`refuse_inputs`)."""
    path = Path(path)
    refuse_inputs([path], inputs, option)
    if path.is_dir():
        raise SpectralMeshError(f"{option} {path}: is a directory, expected a file name")
    if path.exists() and not overwrite:
        raise _exists_error(path)
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise SpectralMeshError(f"{option} {path}: {parent} is not a directory")
    return path


class OutputDir:
    """The ``--out`` folder of one command.

    ``plan(names)`` reserves a batch of files (checks names, clashes and existing files
    before anything is written); ``check(names)`` checks without reserving. The folder is created on first
    use. With ``overwrite`` existing files may be replaced (never a directory, never one of the
    command's ``inputs``: :func:`refuse_inputs`).
    """

    def __init__(self, path: str | Path, overwrite: bool = False, option: str = "--out",
                 inputs: Iterable[str | Path | None] = ()):
        self.path = Path(path)
        self.overwrite = bool(overwrite)
        self.option = option
        self.inputs = [p for p in inputs if p is not None]
        if self.path.exists() and not self.path.is_dir():
            raise SpectralMeshError(f"{option} {self.path}: exists and is not a directory")
        self._reserved: set[str] = set()

    def check_empty(self, allowed: Iterable[str] = ()) -> None:
        """Refuse a folder that holds anything (beyond ``allowed`` names) unless ``overwrite``."""
        if not self.path.is_dir() or self.overwrite:
            return
        allowed = set(allowed)
        extra = sorted(p.name for p in self.path.iterdir() if p.name not in allowed)
        if extra:
            raise SpectralMeshError(f"{self.option} {self.path}: not empty (holds {extra[0]}"
                                    f"{f' and {len(extra) - 1} more' if len(extra) > 1 else ''}); "
                                    "pass --overwrite to replace its contents, or choose another folder")

    def mkdir(self) -> Path:
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise SpectralMeshError(f"{self.option} {self.path}: a parent is not a directory") from None
        return self.path

    def check(self, filenames: Sequence[str]) -> list[Path]:
        """What :meth:`plan` checks, without reserving (a preflight before expensive work)."""
        paths = self._checked(filenames)
        return paths

    def plan(self, filenames: Sequence[str]) -> list[Path]:
        """Reserve a batch: every name safe, no duplicates, nothing existing unless ``overwrite``."""
        paths = self._checked(filenames)
        self._reserved.update(p.name for p in paths)
        return paths

    def _checked(self, filenames: Sequence[str]) -> list[Path]:
        names = [safe_name(f, "output name") for f in filenames]
        dup = [n for n in set(names) if names.count(n) > 1] + [n for n in names if n in self._reserved]
        if dup:
            raise SpectralMeshError(f"{self.option} {self.path}: output name {sorted(dup)[0]!r} used twice")
        paths = [self.path / n for n in names]
        refuse_inputs(paths, self.inputs, self.option)
        for p in paths:
            if p.is_dir():
                raise SpectralMeshError(f"{p}: is a directory; cannot write a file there")
            if p.exists() and not self.overwrite:
                raise _exists_error(p)
        return paths


# ----------------------------------------------------------------------------- atomic writes

def _tmp_for(path: Path) -> Path:
    return path.with_name(f"{TMP_PREFIX}{os.getpid()}-{path.name}")


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write_with(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_with(path: str | Path, writer) -> Path:
    """Call ``writer(tmp_path)`` (e.g. a safetensors or PLY writer), then move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_for(path)
    try:
        writer(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


#: the safetensors library (0.8+, Rust ``tempfile`` crate) writes ``.tmp`` + 6 random letters or
#: digits beside its target and renames it; a kill mid-write leaves it, with no PID in the name
_FOREIGN_TMP = re.compile(r"\.tmp[A-Za-z0-9]{6}")


def remove_stale_temporaries(folder: str | Path, locked: bool = False) -> list[Path]:
    """Delete temporary files left by killed writers (this package's prefix, and the older
    ``.<name>.tmp<pid>`` form) whose process is gone. With ``locked`` (the caller holds the
    folder's run lock, so nobody else writes there) also the safetensors library's own
    ``.tmpXXXXXX`` files, which carry no PID. Returns what was removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for p in folder.iterdir():
        pid = None
        if locked and _FOREIGN_TMP.fullmatch(p.name) and p.is_file():
            p.unlink(missing_ok=True)
            removed.append(p)
            continue
        if p.name.startswith(TMP_PREFIX):
            head = p.name[len(TMP_PREFIX):].split("-", 1)[0]
            pid = int(head) if head.isdigit() else None
        elif p.name.startswith(".") and ".tmp" in p.name:
            tail = p.name.rsplit(".tmp", 1)[1]
            pid = int(tail) if tail.isdigit() else None
            if pid is None:
                continue
        else:
            continue
        if pid == os.getpid() or (pid is not None and _pid_alive(pid)):
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ----------------------------------------------------------------------------- strict JSON

def to_jsonable(obj: Any, where: str = "") -> Any:
    """numpy and Path values to plain JSON types; a non-finite float raises (naming ``where``)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, f"{where}.{k}" if where else str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), where)
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        if not math.isfinite(v):
            raise SpectralMeshError(f"{where or 'value'}: {v} is not a finite number; refusing to write it")
        return v
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, str):
        return obj
    raise SpectralMeshError(f"{where or 'value'}: {type(obj).__name__} is not JSON-serialisable")


def dumps_json(obj: Any, indent: int | None = 1) -> str:
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, ensure_ascii=False) + "\n"


def write_json(path: str | Path, obj: Any, indent: int | None = 1) -> Path:
    """Strict JSON, written atomically. A non-finite number is an error naming the file and field."""
    path = Path(path)
    try:
        text = dumps_json(obj, indent)
    except SpectralMeshError as e:
        raise SpectralMeshError(f"{path}: {e}") from None
    return atomic_write_text(path, text)


def _reject_constant(token: str):
    raise ValueError(f"non-standard JSON token {token}")


def read_json(path: str | Path, what: str = "JSON file") -> Any:
    """Parse a JSON file strictly (NaN/Infinity tokens rejected); one-line errors naming the file."""
    path = Path(path)
    if path.is_dir():
        raise SpectralMeshError(f"{path}: is a directory, expected a {what}")
    if not path.is_file():
        raise SpectralMeshError(f"{path}: no such {what}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise SpectralMeshError(f"{path}: not a text file (expected a {what})") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except ValueError as e:
        raise SpectralMeshError(f"{path}: not valid JSON ({str(e).splitlines()[0]})") from None
