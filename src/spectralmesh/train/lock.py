"""One process per run directory: an OS file lock (``fcntl.flock``) on ``<run>/.lock``.

The kernel releases the lock when the holding process ends, however it ends (kill -9 included),
so a stale lock of a dead process never blocks a later run: the file stays, the lock does not.
The holder writes its PID into the file so the refused caller can name it.

:meth:`RunLock.refuse_if_held` asks before anything else is said about a folder: a live run there
is named with its PID, whatever the command line (plain, ``--overwrite``, ``--resume``), instead of
advice ("pass --overwrite", "use --resume") that the lock would then refuse anyway.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from ..errors import SpectralMeshError

LOCK_NAME = ".lock"
#: a refused flock is retried this often, ``_RETRY_S`` apart: a :meth:`RunLock.holder` probe holds
#: the lock for microseconds, a live run for its whole life
_RETRIES, _RETRY_S = 3, 0.02


def _in_use(run: Path, holder: str) -> SpectralMeshError:
    return SpectralMeshError(f"{run}: in use by another training run (PID {holder}); "
                             "wait for it or choose another --out")


class RunLock:
    """``with RunLock(run):`` holds the directory; a second holder gets a :class:`SpectralMeshError`."""

    def __init__(self, run: str | Path):
        self.run = Path(run)
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        import fcntl

        if self.run.exists() and not self.run.is_dir():
            raise SpectralMeshError(f"--out {self.run}: exists and is not a directory")
        self.run.mkdir(parents=True, exist_ok=True)
        path = self.run / LOCK_NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        for attempt in range(_RETRIES):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt + 1 < _RETRIES:
                    time.sleep(_RETRY_S)
                    continue
                try:
                    holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                finally:
                    os.close(fd)
                raise _in_use(self.run, holder) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    @staticmethod
    def holder(run: str | Path) -> str | None:
        """The PID (as written) of the live process holding ``run``'s lock, else None. Creates
        nothing: a folder without a lock file has no holder."""
        import fcntl

        path = Path(run) / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        finally:
            os.close(fd)

    @classmethod
    def refuse_if_held(cls, run: str | Path) -> None:
        """Refuse a folder a live training run holds, naming its PID."""
        pid = cls.holder(run)
        if pid is not None:
            raise _in_use(Path(run), pid)

    def release(self) -> None:
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
