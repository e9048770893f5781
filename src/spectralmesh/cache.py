"""Where cached artefacts (spectral bases, mesh hierarchies) live.

``$SPECTRALMESH_CACHE``, else ``$XDG_CACHE_HOME/spectralmesh``, else ``~/.cache/spectralmesh``.
Each kind of artefact has its own subfolder, keyed by content hashes.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")


def cache_root() -> Path:
    env = os.environ.get("SPECTRALMESH_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "spectralmesh"


def cached(path: Path, build: Callable[[], T], load: Callable[[Path], T], save: Callable[[T, Path], None],
           valid: Callable[[T], bool] = lambda _: True, use_cache: bool = True) -> T:
    """The artefact at ``path`` if it loads and is ``valid``, else ``build()`` saved there.

    A corrupt or mismatching entry is rebuilt (and replaced); a cache that cannot be written
    (read-only, full) still returns the built artefact. ``use_cache=False`` builds and touches
    nothing.
    """
    if use_cache and path.is_file():
        try:
            art = load(path)
            if valid(art):
                return art
        except Exception:  # corrupt entry: rebuilt below
            pass
    art = build()
    if use_cache:
        try:
            save(art, path)
        except OSError:
            pass
    return art
