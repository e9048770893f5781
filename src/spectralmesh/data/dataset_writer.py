"""Writing a generated data set into a folder: one rule for every generator (``data ict``, ``data ict-multi``).

* The folder must be empty or absent. With ``overwrite`` the files a previous run listed in its
  ``manifest.json`` (its meshes, the manifest, ``split.json``) are removed first, so no stale
  mesh of an earlier, larger run survives beside a manifest that does not list it; files the
  package did not write are left alone and refused (a folder of the user's own meshes is never
  emptied).
* Meshes are written first, then ``split.json``, then ``manifest.json`` last: a folder with a
  manifest is complete.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import SpectralMeshError
from ..io.files import OutputDir, read_json, write_json

MANIFEST = "manifest.json"
SPLIT = "split.json"


def begin_dataset(out: str | Path, overwrite: bool = False, option: str = "--out") -> OutputDir:
    """Check (and with ``overwrite`` clear) the output folder of a generator; returns it, created."""
    od = OutputDir(out, overwrite=overwrite, option=option)
    path = od.path
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            od.check_empty()
        owned = {MANIFEST, SPLIT}
        man = path / MANIFEST
        if man.is_file():
            try:
                doc = read_json(man, "manifest")
                owned.update(str(m) for m in doc.get("meshes", []) if isinstance(m, str))
            except SpectralMeshError:
                pass
        foreign = sorted(p.name for p in path.iterdir() if p.name not in owned)
        if foreign:
            raise SpectralMeshError(f"{option} {path}: holds files this package did not write "
                                    f"({foreign[0]}{f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''}); "
                                    "--overwrite only replaces a generated data set; choose an empty folder")
        for name in sorted(owned):
            p = path / name
            if p.is_file():
                p.unlink()
    od.mkdir()
    return od


def finish_dataset(od: OutputDir, manifest: dict[str, Any], split: dict[str, list[str]], seed: int) -> Path:
    """Write split.json, then manifest.json (the commit point) as strict JSON."""
    write_json(od.path / SPLIT, {"seed": seed, **split})
    write_json(od.path / MANIFEST, manifest)
    return od.path


def read_generated_manifest(folder: str | Path, fmt: str, version: int, what: str) -> dict[str, Any]:
    """The ``manifest.json`` of a generated folder, checked for its ``format`` and ``version``
    (``what`` names the generator in the one-line errors)."""
    p = Path(folder) / MANIFEST
    doc = read_json(p, "manifest")
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise SpectralMeshError(f"{p}: not an {what} manifest (format "
                                f"{doc.get('format') if isinstance(doc, dict) else None!r})")
    if doc.get("version") != version:
        raise SpectralMeshError(f"{p}: {what} manifest version {doc.get('version')}, this code reads {version}")
    return doc
