"""The export formats behind a registry, one file per format (``gltf.py``, ``usd.py``).

A writer is a subclass of :class:`RigWriter` decorated ``@register_format("name")``: its file
``suffixes`` (the first is the default), :meth:`RigWriter.check_available` (a missing optional
library is one line saying how to install it) and :meth:`RigWriter.write` (the whole file,
atomically, through ``io.files``).
"""
from __future__ import annotations

from pathlib import Path

from ...errors import SpectralMeshError
from ...registry import Registry

EXPORT_FORMATS: Registry = Registry("export format")
register_format = EXPORT_FORMATS.register


class RigWriter:
    """One file format for a :class:`~spectralmesh.apps.export.rig.Rig`."""

    name = "?"
    suffixes: tuple[str, ...] = ()

    @classmethod
    def check_available(cls) -> None:
        """Raise a one-line :class:`SpectralMeshError` when the library the writer needs is missing."""

    @classmethod
    def check_path(cls, path: str | Path) -> Path:
        path = Path(path)
        if path.suffix.lower() not in cls.suffixes:
            raise SpectralMeshError(f"--out {path}: a {cls.name} rig is written as {' or '.join(cls.suffixes)} "
                                    f"({cls.suffixes[0]} by default); name the file so")
        return path

    def write(self, rig, path: Path, metadata: dict) -> Path:  # pragma: no cover - interface
        raise NotImplementedError


def get_writer(name: str) -> type[RigWriter]:
    return EXPORT_FORMATS.get(name)


def format_of(path: str | Path) -> str:
    """The registered format whose suffix ``path`` has (``--format`` left out)."""
    suffix = Path(path).suffix.lower()
    for n in EXPORT_FORMATS.names():
        if suffix in EXPORT_FORMATS.get(n).suffixes:
            return n
    known = ", ".join(s for n in EXPORT_FORMATS.names() for s in EXPORT_FORMATS.get(n).suffixes)
    raise SpectralMeshError(f"--out {path}: no export format writes {suffix or 'files without a suffix'} "
                            f"(known: {known}); give --format or name the file so")
