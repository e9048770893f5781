"""Core sharing (issues 15, 28): each process takes its part among the trainings and the cores other
busy processes leave it, stale entries vanish, and leaving puts the thread settings back."""
import os
import subprocess
import sys
import time

import pytest
import torch
from threadpoolctl import threadpool_info, threadpool_limits

from spectralmesh.train.cores import CoreShare, busy_cpu_seconds, threads_for

TICK = os.sysconf("SC_CLK_TCK")


def _write_stat(path, cores, busy_ticks, nice_ticks=0, idle_ticks=1000):
    """A /proc/stat of our cores: ``busy_ticks`` of user time spread over them, ``nice_ticks`` nice."""
    lines = ["cpu  0 0 0 0 0 0 0 0 0 0"]
    k = len(cores)
    for i, c in enumerate(sorted(cores)):
        u = busy_ticks // k + (1 if i < busy_ticks % k else 0)
        lines.append(f"cpu{c} {u} {nice_ticks // k} 0 {idle_ticks} 0 0 0 7 0 0")
    lines.append("cpu999 5000 5000 5000 0 0 0 0 0 0 0")  # not ours: never counted
    path.write_text("\n".join(lines) + "\n")


def test_threads_for_rule():
    assert threads_for(2, 1, 0.0) == 2 and threads_for(2, 1, 0.45) == 2  # alone (a shell, a daemon)
    assert threads_for(2, 1, 0.5) == 1 and threads_for(2, 1, 1.0) == 1  # one busy process: one core each
    assert threads_for(2, 2, 0.0) == 1  # another training, just started (no CPU time seen yet)
    assert threads_for(4, 1, 1.6) == 2 and threads_for(4, 2, 0.0) == 2 and threads_for(4, 1, 0.7) == 3
    assert threads_for(2, 1, 5.0) == 1 and threads_for(1, 3, 2.0) == 1  # never below one thread


def test_busy_cpu_seconds_reads_our_cores(tmp_path):
    stat = tmp_path / "stat"
    _write_stat(stat, {0, 1}, busy_ticks=3 * TICK, nice_ticks=2 * TICK)
    assert busy_cpu_seconds({0, 1}, count_nice=False, stat=stat) == pytest.approx(3.0)
    assert busy_cpu_seconds({0, 1}, count_nice=True, stat=stat) == pytest.approx(5.0)
    assert busy_cpu_seconds({0}, count_nice=False, stat=stat) == pytest.approx(1.5)
    assert busy_cpu_seconds({0, 1}, False, stat=tmp_path / "absent") is None
    assert busy_cpu_seconds({0, 1}, False) is not None or not os.path.exists("/proc/stat")


def test_a_busy_process_takes_a_thread_and_our_own_cpu_time_does_not(tmp_path, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_JOBS_DIR", str(tmp_path / "jobs"))
    stat = tmp_path / "stat"
    cores = os.sched_getaffinity(0)
    if len(cores) < 2:
        pytest.skip("needs 2 cores")
    busy = 0
    _write_stat(stat, cores, busy)
    with CoreShare(stat=stat) as me:
        assert me.threads == len(cores) and me.others == 0  # nothing else ran in the first sample
        c0 = time.process_time()
        while time.process_time() - c0 < 0.3:  # ourselves busy: our own CPU time is not the others'
            pass
        busy += round((time.process_time() - c0) * TICK)
        _write_stat(stat, cores, busy)
        t1 = time.perf_counter()
        assert me.refresh() == len(cores) and me.others < 0.2
        time.sleep(0.2)  # another process kept one core busy meanwhile
        busy += round((time.perf_counter() - t1) * TICK)
        _write_stat(stat, cores, busy)
        assert me.refresh() == len(cores) - 1 == torch.get_num_threads() and 0.5 <= me.others < 1.5
        seen = me.others
        assert me.refresh() == len(cores) - 1 and me.others == seen  # no time since: the estimate stands
        time.sleep(0.1)  # it ended: the core comes back
        assert me.refresh() == len(cores) and me.others == 0
        time.sleep(0.1)  # a niced process (we are not niced): its time is not counted against us
        if os.getpriority(os.PRIO_PROCESS, 0) == 0:
            _write_stat(stat, cores, busy, nice_ticks=TICK * 10)
            assert me.refresh() == len(cores)


def test_share_shrinks_while_another_job_runs_and_grows_back(tmp_path, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_JOBS_DIR", str(tmp_path))
    (tmp_path / "999999999").write_text("0,1")  # a job that died without cleaning up: no lock held
    quiet = tmp_path / "no-stat"  # no CPU counters: only the registered jobs count (the machine may be busy)
    n0 = torch.get_num_threads()
    with CoreShare(stat=quiet) as me:
        cores = len(me.cores)
        assert me.live_jobs() == 1 and not (tmp_path / "999999999").exists()
        other = subprocess.Popen([sys.executable, "-c", (
            "import sys, time; from spectralmesh.train.cores import CoreShare; s = CoreShare().__enter__(); "
            "print('in', flush=True); sys.stdin.readline()")], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True, env=dict(os.environ))
        assert other.stdout.readline().strip() == "in"
        assert me.live_jobs() == 2
        assert me.refresh() == max(1, cores // 2) == torch.get_num_threads()
        other.stdin.write("\n")
        other.stdin.flush()
        other.wait()
        assert me.live_jobs() == 1 and me.refresh() == cores
    assert not any(tmp_path.iterdir())  # unregistered on exit
    assert torch.get_num_threads() == n0
    with CoreShare(fixed=1) as fixed:  # --threads N: no registration, N threads
        assert fixed.refresh() == 1 and not any(tmp_path.iterdir())


def _blas_threads() -> list[int]:
    return sorted(p["num_threads"] for p in threadpool_info())


def test_leaving_restores_torch_and_blas_threads(tmp_path, monkeypatch):
    """A training inside a longer process (evaluate, the tests) leaves its thread settings as it found them."""
    monkeypatch.setenv("SPECTRALMESH_JOBS_DIR", str(tmp_path))
    n0 = torch.get_num_threads()
    before = _blas_threads()
    assert before, "no BLAS/OpenMP pool to check"
    with threadpool_limits(limits=2):  # a caller's own setting, different from what the share picks
        torch.set_num_threads(2)
        mid = _blas_threads()
        with CoreShare(fixed=1) as s:
            assert s.threads == 1 == torch.get_num_threads() and set(_blas_threads()) == {1}
            s.fixed = 2
            s.refresh()  # resized while running ...
            s.fixed = 1
            s.refresh()
        assert torch.get_num_threads() == 2 and _blas_threads() == mid  # ... and still put back
        with CoreShare(stat=tmp_path / "no-stat") as s:
            s.refresh(force=True)
        assert torch.get_num_threads() == 2 and _blas_threads() == mid
    torch.set_num_threads(n0)
    assert _blas_threads() == before
