"""Where cached artefacts (spectral bases, mesh hierarchies, graph tables) live, and how they are written.

``$SPECTRALMESH_CACHE``, else ``$XDG_CACHE_HOME/spectralmesh``, else ``~/.cache/spectralmesh``.
Each kind of artefact has its own subfolder, keyed by content hashes.

Writes go through :func:`store`: atomically (a temporary name in the entry's folder, then
``os.replace``: a reader never sees half an entry), and inside :func:`deferred_writes` only when
the command succeeds: a command that fails (bad input found after an artefact was built, an
interrupt) leaves the cache exactly as it was. ``deferred_writes(commit=False)`` (``--no-cache``)
writes nothing at all.
"""
from __future__ import annotations

import os
import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, TypeVar

T = TypeVar("T")

#: open transactions (innermost last): the entries stored while they are open, (path, writer)
_PENDING: list[list[tuple[Path, Callable[[Path], object]]]] = []
_LOCK = threading.Lock()


def cache_root() -> Path:
    env = os.environ.get("SPECTRALMESH_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "spectralmesh"


def _write(path: Path, writer: Callable[[Path], object]) -> bool:
    """``writer(tmp)`` then ``os.replace(tmp, path)``; False (nothing left) if the cache cannot be written."""
    from .io.files import atomic_write_with

    try:
        atomic_write_with(path, writer)
    except OSError:  # read-only or full: the artefact is still used, just not kept
        return False
    return True


def store(path: str | Path, writer: Callable[[Path], object]) -> bool:
    """Put a cache entry at ``path``: ``writer(p)`` writes the artefact to the file ``p``.

    Written atomically now, or, inside :func:`deferred_writes`, when the outermost block ends
    without an exception. Returns whether it was written now."""
    path = Path(path)
    with _LOCK:
        if _PENDING:
            _PENDING[-1].append((path, writer))
            return False
    return _write(path, writer)


@contextmanager
def deferred_writes(commit: bool = True) -> Iterator[None]:
    """Hold back every :func:`store` inside the block until it ends without an exception
    (``commit=False``: drop them even then). Blocks nest: an inner one hands its entries to the
    outer one."""
    with _LOCK:
        _PENDING.append([])
        depth = len(_PENDING)
    ok = False
    try:
        yield
        ok = True
    finally:
        with _LOCK:
            assert len(_PENDING) == depth, "deferred_writes blocks closed out of order"
            items = _PENDING.pop()
            outer = _PENDING[-1] if _PENDING else None
            if ok and commit and outer is not None:
                outer.extend(items)
                items = []
        if ok and commit:
            for path, writer in items:
                _write(path, writer)


def _unreadable() -> tuple[type[BaseException], ...]:
    """What a loader raises for an entry that cannot be read (truncated, corrupt, another format):
    the package's one-line errors, OS errors, malformed JSON or a missing field, and the
    safetensors library's own error. Anything else is a fault of the loader and propagates."""
    from safetensors import SafetensorError

    from .errors import SpectralMeshError

    return SpectralMeshError, OSError, ValueError, KeyError, SafetensorError


def _say(msg: str) -> None:
    print(f"spectralmesh: warning: {msg}", file=sys.stderr, flush=True)


def cached(path: Path, build: Callable[[], T], load: Callable[[Path], T], save: Callable[[T, Path], None],
           valid: Callable[[T], bool] = lambda _: True, use_cache: bool = True,
           say: Callable[[str], None] = _say) -> T:
    """The artefact at ``path`` if it loads and is ``valid``, else ``build()`` stored there (:func:`store`).

    A corrupt or mismatching entry is rebuilt (and replaced), saying so in one line that names the
    entry and why (``say``: a warning on stderr); a loader error that is not about the file
    (:func:`_unreadable`) propagates. A cache that cannot be written (read-only, full) still returns
    the built artefact. ``use_cache=False`` builds and touches nothing.
    """
    if use_cache and path.is_file():
        try:
            art = load(path)
        except _unreadable() as e:
            say(f"cache entry {path} cannot be read ({str(e).splitlines()[0] if str(e) else type(e).__name__}); "
                "rebuilding it")
        else:
            if valid(art):
                return art
            say(f"cache entry {path} was made from other inputs; rebuilding it")
    art = build()
    if use_cache:
        store(path, lambda p: save(art, p))
    return art
