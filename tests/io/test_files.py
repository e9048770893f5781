"""Stale temporaries (io/files.remove_stale_temporaries): what a killed writer leaves is removed,
a live writer's file and the user's own files are kept."""
from __future__ import annotations

import os

from spectralmesh.io.files import TMP_PREFIX, remove_stale_temporaries

DEAD = 2 ** 22 + 4321  # above Linux's default pid_max: never a live process


def _touch(folder, *names):
    for n in names:
        (folder / n).write_bytes(b"x")


def test_dead_writers_go_live_ones_and_user_files_stay(tmp_path):
    mine = f"{TMP_PREFIX}{os.getpid()}-weights.safetensors"
    dead = [f"{TMP_PREFIX}{DEAD}-weights.safetensors", f".hierarchy.safetensors.tmp{DEAD}"]
    keep = [mine, ".tmpAb3dE9", ".tmp-notes.txt", "data.tmp123", "weights.safetensors", ".tmpAb3dE9x"]
    _touch(tmp_path, *dead, *keep)
    removed = sorted(p.name for p in remove_stale_temporaries(tmp_path))
    assert removed == sorted(dead)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(keep)


def test_the_safetensors_temporaries_go_only_under_the_lock(tmp_path):
    _touch(tmp_path, ".tmpAb3dE9", ".tmpZZZZZZ", ".tmp-notes.txt", ".tmpAb3dE9x", "weights.safetensors")
    removed = sorted(p.name for p in remove_stale_temporaries(tmp_path, locked=True))
    assert removed == [".tmpAb3dE9", ".tmpZZZZZZ"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".tmp-notes.txt", ".tmpAb3dE9x", "weights.safetensors"]
