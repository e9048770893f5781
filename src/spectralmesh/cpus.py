"""The CPU cores this process may use: the one count behind every thread pool of the package.

The cores are the process's affinity mask (``os.sched_getaffinity``: what ``taskset``, a cgroup
cpuset or a batch scheduler leaves it), or every core of the machine where the OS keeps no
affinity masks (not Linux). Read by the lowest layer that sizes a pool, the eigen solvers'
workers (:func:`spectralmesh.spectral.solvers.rational_solver`), and above it by ``prepare``'s
chunk workers (:func:`spectralmesh.prepare.prepare`) and the trainings' share of the cores
(:mod:`spectralmesh.train.cores`, :func:`spectralmesh.train.distributed.cores_for_process`).
"""
from __future__ import annotations

import os


def usable_cores() -> set[int]:
    """Ids of the cores this process may run on (its affinity mask; all cores without one)."""
    try:
        return set(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return set(range(os.cpu_count() or 1))


def core_count() -> int:
    """How many cores this process may run on (:func:`usable_cores`; at least 1)."""
    return max(1, len(usable_cores()))
