"""Every safetensors file is read and written here (no pickle anywhere, one-line errors).

A truncated or corrupt file (or another format renamed to ``.safetensors``) is reported as
``<file>: corrupt or truncated safetensors (...)``; a missing key as ``<file>: no '<key>'``.
Writes are atomic (:func:`spectralmesh.io.files.atomic_write_with`).
"""
from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from ..errors import SpectralMeshError
from .files import atomic_write_with


def _corrupt(path: Path, e: BaseException) -> SpectralMeshError:
    return SpectralMeshError(f"{path}: corrupt or truncated safetensors ({type(e).__name__}: "
                             f"{str(e).splitlines()[0] if str(e) else 'unreadable'})")


def _check_file(path: Path) -> None:
    if path.is_dir():
        raise SpectralMeshError(f"{path}: is a directory, expected a .safetensors file")
    if not path.is_file():
        raise SpectralMeshError(f"{path}: missing")


class TensorFile:
    """An open safetensors file: ``keys()``, ``metadata``, ``get(key)`` (checked), ``json_meta(key)``."""

    def __init__(self, handle, path: Path):
        self._f = handle
        self.path = path

    def keys(self) -> list[str]:
        return list(self._f.keys())

    @property
    def metadata(self) -> dict[str, str]:
        return dict(self._f.metadata() or {})

    def json_meta(self, key: str) -> Any:
        meta = self.metadata
        if key not in meta:
            raise SpectralMeshError(f"{self.path}: metadata has no '{key}'")
        try:
            return json.loads(meta[key])
        except ValueError:
            raise SpectralMeshError(f"{self.path}: metadata '{key}' is not valid JSON") from None

    def get(self, key: str):
        if key not in self._f.keys():
            raise SpectralMeshError(f"{self.path}: no '{key}'")
        try:
            return self._f.get_tensor(key)
        except Exception as e:  # truncated data section
            raise _corrupt(self.path, e) from None


@contextmanager
def open_tensors(path: str | Path, framework: str = "numpy", device: str = "cpu") -> Iterator[TensorFile]:
    """Open a safetensors file lazily (``framework`` "numpy" or "pt")."""
    from safetensors import safe_open

    path = Path(path)
    _check_file(path)
    try:
        handle = safe_open(str(path), framework=framework, device=device) if framework == "pt" \
            else safe_open(str(path), framework=framework)
    except Exception as e:
        raise _corrupt(path, e) from None
    with handle as f:
        yield TensorFile(f, path)


def read_tensors(path: str | Path, framework: str = "numpy", device: str = "cpu",
                 required: tuple[str, ...] = ()) -> dict[str, Any]:
    """All tensors of a file as a dict; ``required`` keys must be present."""
    with open_tensors(path, framework, device) as f:
        keys = f.keys()
        for k in required:
            if k not in keys:
                raise SpectralMeshError(f"{f.path}: no '{k}'")
        return {k: f.get(k) for k in keys}


def check_finite(arrays: Mapping[str, Any], path: str | Path) -> None:
    """Every floating array finite; else ``<file>: '<key>' holds NaN or Inf``."""
    for k, v in arrays.items():
        a = v.detach().cpu().numpy() if hasattr(v, "detach") else np.asarray(v)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise SpectralMeshError(f"{path}: '{k}' holds NaN or Inf")


def save_numpy(path: str | Path, arrays: Mapping[str, np.ndarray], metadata: dict[str, str] | None = None) -> Path:
    """Write numpy arrays (C-contiguous copies) atomically."""
    from safetensors.numpy import save_file

    data = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    return atomic_write_with(path, lambda tmp: save_file(data, str(tmp), metadata=metadata))


def save_torch(path: str | Path, tensors: Mapping[str, Any], metadata: dict[str, str] | None = None) -> Path:
    """Write torch tensors (detached, contiguous, on the CPU) atomically."""
    from safetensors.torch import save_file

    data = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    return atomic_write_with(path, lambda tmp: save_file(data, str(tmp), metadata=metadata))


# ----------------------------------------------------------------------------- streaming and mapping

_ST_DTYPES = {np.dtype("float64"): "F64", np.dtype("float32"): "F32", np.dtype("int64"): "I64",
              np.dtype("int32"): "I32", np.dtype("uint8"): "U8", np.dtype("float16"): "F16", np.dtype("bool"): "BOOL"}
_NP_DTYPES = {v: k for k, v in _ST_DTYPES.items()}


class StreamingTensorFile:
    """A safetensors file written piece by piece: every tensor is a writable memory map.

    ``specs``: name -> (dtype, shape). The header is written first and the file sized; each
    ``self[name]`` is an ``np.memmap`` of that tensor's bytes, filled in any order (so a data set
    of any size is written with bounded memory). :meth:`close` flushes and moves the file into
    place atomically; the result is an ordinary safetensors file.
    """

    def __init__(self, path: str | Path, specs: Mapping[str, tuple[Any, tuple[int, ...]]],
                 metadata: dict[str, str] | None = None):
        import os

        from .files import TMP_PREFIX

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f"{TMP_PREFIX}{os.getpid()}-{self.path.name}")
        # 8-byte dtypes first keeps every tensor aligned to its element size
        items = sorted(((k, np.dtype(d), tuple(int(x) for x in s)) for k, (d, s) in specs.items()),
                       key=lambda t: (-t[1].itemsize, t[0]))
        header: dict[str, Any] = {"__metadata__": dict(metadata)} if metadata else {}
        pos, self._layout = 0, {}
        for name, dt, shape in items:
            if dt not in _ST_DTYPES:
                raise SpectralMeshError(f"{path}: dtype {dt} cannot be stored in safetensors")
            nbytes = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
            header[name] = {"dtype": _ST_DTYPES[dt], "shape": list(shape), "data_offsets": [pos, pos + nbytes]}
            self._layout[name] = (dt, shape, pos)
            pos += nbytes
        raw = json.dumps(header, separators=(",", ":")).encode()
        raw += b" " * (-len(raw) % 8)
        self._data_start = 8 + len(raw)
        with open(self._tmp, "wb") as f:
            f.write(len(raw).to_bytes(8, "little"))
            f.write(raw)
            f.truncate(self._data_start + pos)
        self._maps: dict[str, np.memmap] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._maps:
            dt, shape, pos = self._layout[name]
            if int(np.prod(shape, dtype=np.int64)) == 0:
                self._maps[name] = np.zeros(shape, dt)
            else:
                self._maps[name] = np.memmap(self._tmp, dtype=dt, mode="r+", offset=self._data_start + pos, shape=shape)
        return self._maps[name]

    def close(self) -> Path:
        import os

        for m in self._maps.values():
            if isinstance(m, np.memmap):
                m.flush()
        self._maps.clear()
        with open(self._tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(self._tmp, self.path)
        return self.path

def map_tensors(path: str | Path) -> dict[str, np.ndarray]:
    """Every tensor of a safetensors file as a copy-on-write memory map (no data is read until used;
    pages stay file-backed, so a file larger than memory can be trained on)."""
    path = Path(path)
    _check_file(path)
    size = path.stat().st_size
    try:
        with open(path, "rb") as f:
            n = int.from_bytes(f.read(8), "little")
            if n <= 0 or 8 + n > size:
                raise ValueError("header length out of range")
            header = json.loads(f.read(n))
    except (ValueError, UnicodeDecodeError) as e:
        raise _corrupt(path, e) from None
    start = 8 + n
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        try:
            dt = _NP_DTYPES[info["dtype"]]
            shape = tuple(int(x) for x in info["shape"])
            b, e = (int(x) for x in info["data_offsets"])
        except (KeyError, TypeError, ValueError) as err:
            raise _corrupt(path, err) from None
        if start + e > size or e - b != int(np.prod(shape, dtype=np.int64)) * dt.itemsize:
            raise SpectralMeshError(f"{path}: corrupt or truncated safetensors (tensor '{name}' beyond the file)")
        out[name] = np.zeros(shape, dt) if e == b else np.memmap(path, dtype=dt, mode="c", offset=start + b,
                                                                   shape=shape)
    return out
