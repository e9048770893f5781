"""A model as a blend-shape rig for the tools artists use (issue 30): glTF 2.0 and USD.

    rig = build_rig(model)                       # base + one shape per principal direction of each band's code
    write_rig(rig, "face.glb", metadata)         # the format from the suffix (or ``fmt=``)

:mod:`.rig` builds the rig (what is exact and what is a linearisation), :mod:`.writers` holds the
format registry, one file per format (:mod:`.gltf`, :mod:`.usd`). The command (and the
measurement of the rig against the model's reconstructions) is
:func:`spectralmesh.workflows.export.export_model`.
"""
from __future__ import annotations

from pathlib import Path

from . import gltf, usd  # noqa: F401  (register the formats)
from .rig import Rig, build_rig, check_bands, code_stats, rig_function
from .writers import EXPORT_FORMATS, RigWriter, format_of, get_writer, register_format

__all__ = ["Rig", "build_rig", "check_bands", "code_stats", "rig_function", "EXPORT_FORMATS", "RigWriter",
           "format_of", "get_writer", "register_format", "write_rig"]


def write_rig(rig: Rig, path: str | Path, metadata: dict | None = None, fmt: str | None = None) -> Path:
    """Write ``rig`` to ``path`` in format ``fmt`` (default: the one ``path``'s suffix names)."""
    cls = get_writer(fmt or format_of(path))
    cls.check_available()
    path = cls.check_path(path)
    return cls().write(rig, path, dict(metadata or {}))
