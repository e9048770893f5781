"""Helpers shared by test modules (importable as ``testkit``: tests/ is on sys.path via its conftest)."""
import hashlib
from pathlib import Path


def folder_digest(folder: Path) -> str:
    """SHA-256 over the names and bytes of a folder's files, in name order (byte-identical outputs)."""
    h = hashlib.sha256()
    for p in sorted(Path(folder).iterdir()):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()
