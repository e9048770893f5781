"""Sharing the cores with the other work on the machine (issue 15: two jobs; issue 28: any busy process).

Measured on the 2-core machine (BENCHMARKS.md): one training alone makes 22-25 meshes/s (bf16, 2
threads); two at once with 2 threads each make 2.1 each (OpenMP threads spin at every barrier
while the other job holds the core: 10x slower); with ``OMP_WAIT_POLICY=PASSIVE`` they make 11-12
each but a job alone loses 30 %. So a process does not oversubscribe: it sizes its torch and BLAS
thread pools to the cores the other work leaves it, re-checked every few optimiser steps (a running
job gives up threads when other work starts and takes them back when it ends). Two signals:

* other trainings register in a small directory while they run (a file holding an OS lock, released
  when the process ends however it ends): ``cores // jobs`` (cores: the affinity mask; jobs: the live
  registered processes whose affinity overlaps ours). Seen at once, before any CPU time is spent.
* any other busy process (a test run, a CLI call, a browser; issue 28: a pure-Python busy loop beside
  a 2-thread training cost it 60 % of its speed): the CPU time of our cores since the last look
  (``/proc/stat``), less our own (:func:`time.process_time`), in cores, rounded (half a core or
  more takes one thread off). Time of processes niced below us (the ``nice`` column, when
  we run at nice 0) is not counted: the scheduler gives them the core only when we leave it.

``--threads N`` fixes the count instead. On leaving (``close`` / the ``with`` block) the thread
settings of torch and of the BLAS pools are put back as they were: a training inside a longer
process (``evaluate``, the tests) must not leave that process on fewer threads.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits

from ..cpus import usable_cores

#: optimiser steps between two looks at the other jobs
REFRESH_STEPS = 8
#: seconds of /proc/stat sampled on entering, before the first steps give a longer window
FIRST_SAMPLE_S = 0.1
#: other processes' load (cores) from which one core is left to them
BUSY_CORE = 0.5


def _jobs_dir() -> Path:
    base = os.environ.get("SPECTRALMESH_JOBS_DIR")
    if base:
        return Path(base)
    import tempfile

    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"spectralmesh-jobs-{uid}"


def busy_cpu_seconds(cores: set[int], count_nice: bool, stat: str | Path = "/proc/stat") -> float | None:
    """CPU seconds spent busy on ``cores`` since boot by every process (``/proc/stat``: user,
    system, irq, softirq; ``nice`` too when ``count_nice``; not idle, iowait or steal), or None
    where there is no /proc/stat (not Linux)."""
    try:
        with open(stat) as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    total = 0
    for line in lines:
        name, _, rest = line.partition(" ")
        if not (name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cores):
            continue
        f = [int(x) for x in rest.split()]
        user, nice, system, irq, softirq = f[0], f[1], f[2], f[5], f[6]
        total += user + system + irq + softirq + (nice if count_nice else 0)
    return total / tick


def threads_for(cores: int, jobs: int, others: float) -> int:
    """Threads for a training on ``cores`` cores beside ``jobs - 1`` other registered trainings and
    other processes keeping ``others`` cores busy: its part among the trainings, and no more than
    the cores the others leave (their load rounded: from :data:`BUSY_CORE` of a core up, one core
    is theirs); at least 1."""
    taken = int(max(0.0, others) + 1 - BUSY_CORE)
    return max(1, min(cores // max(1, jobs), cores - taken))


class CoreShare:
    """Register this process and size the thread pools to its share of the cores."""

    def __init__(self, fixed: int | None = None, stat: str | Path = "/proc/stat"):
        self.fixed = fixed
        self.stat = stat  # the kernel's CPU counters (a test passes a file of its own)
        self.cores = usable_cores()
        self._fd = None
        self._path = None
        self._saved = None  # (torch threads, threadpoolctl limits object) before we changed them
        self._sample = None  # (wall, busy CPU s on our cores, our CPU s) at the last look
        self.others = 0.0  # other processes' load on our cores at the last look (cores)
        self.threads = fixed or len(self.cores)
        try:
            self._count_nice = os.getpriority(os.PRIO_PROCESS, 0) > 0  # niced ourselves: everyone counts
        except (AttributeError, OSError):
            self._count_nice = False

    def __enter__(self) -> "CoreShare":
        if self.fixed is None:
            self._register()
            self._look()
            time.sleep(FIRST_SAMPLE_S)
        self.refresh(force=True)
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _register(self) -> None:
        import fcntl

        d = _jobs_dir()
        try:
            d.mkdir(parents=True, exist_ok=True)
            self._path = d / f"{os.getpid()}"
            fd = os.open(self._path, os.O_RDWR | os.O_CREAT, 0o644)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.ftruncate(fd, 0)
            os.pwrite(fd, ",".join(map(str, sorted(self.cores))).encode(), 0)
            self._fd = fd
        except OSError as e:  # a read-only /tmp: fall back to the whole affinity mask
            print(f"spectralmesh: cannot register in {d} ({e.strerror}); not sharing the cores with other "
                  "trainings", file=sys.stderr)
            self._fd, self._path = None, None

    def live_jobs(self) -> int:
        """Registered, running processes whose cores overlap ours (ourselves included)."""
        import fcntl

        if self._fd is None:
            return 1
        n = 1
        for p in _jobs_dir().iterdir():
            if p == self._path:
                continue
            try:
                fd = os.open(p, os.O_RDONLY)
            except OSError:
                continue
            try:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:  # held: a live job
                    cores = {int(x) for x in os.pread(fd, 4096, 0).decode(errors="ignore").split(",") if x.isdigit()}
                    if not cores or cores & self.cores:
                        n += 1
                else:  # nobody holds it: a job that ended without cleaning up
                    p.unlink(missing_ok=True)
            finally:
                os.close(fd)
        return n

    def _look(self) -> float:
        """Other processes' load on our cores (in cores) since the previous look; 0 without /proc/stat."""
        t = time.perf_counter()
        prev = self._sample
        if prev is not None and t - prev[0] < 0.9 * FIRST_SAMPLE_S:
            return self.others  # too short to count ticks (1/100 s): keep the last estimate and its start
        busy = busy_cpu_seconds(self.cores, self._count_nice, self.stat)
        now = (t, busy, time.process_time())
        self._sample = now
        if busy is None or prev is None or prev[1] is None:
            return self.others
        # our own CPU time can run slightly ahead of the ticks /proc/stat has counted: clip at 0
        self.others = max(0.0, (now[1] - prev[1]) - (now[2] - prev[2])) / (now[0] - prev[0])
        return self.others

    def share(self) -> int:
        """Threads for us now (:func:`threads_for`) from a fresh look at the machine."""
        return threads_for(len(self.cores), self.live_jobs(), self._look())

    def refresh(self, force: bool = False) -> int:
        """Resize the pools if the share changed; returns the thread count."""
        n = self.fixed or self.share()
        if force or n != self.threads:
            self.threads = n
            if self._saved is None:
                self._saved = (torch.get_num_threads(), threadpool_limits(limits=n))
            else:
                threadpool_limits(limits=n)
            torch.set_num_threads(n)
        return n

    def close(self) -> None:
        """Unregister and put torch's and the BLAS pools' thread counts back as they were."""
        if self._saved is not None:
            before, limits = self._saved
            self._saved = None
            limits.restore_original_limits()
            torch.set_num_threads(before)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
            if self._path is not None:
                self._path.unlink(missing_ok=True)
