"""``spectralmesh bench`` (issue 21, items 1-3): every benchmark gets the resolved thread count,
--threads is checked, the studio's missing model is one clear line, and --quick / ``bench all``.

The real ``bench all --quick`` (every registered benchmark, its JSON) runs once in the README test
(tests/package/test_readme.py runs ``make bench-quick``); here the plumbing, with stand-in modules,
and one real benchmark (the one that crashed)."""
from __future__ import annotations

import argparse
import json
import types

import pytest

from spectralmesh.cli import build_parser, main
from spectralmesh.cli import bench as cli_bench


def _stub(name: str, seen: list):
    """A stand-in benchmark module recording the arguments it was run with."""
    mod = types.ModuleType(f"stub_{name}")
    mod.__doc__ = f"stand-in benchmark {name}"
    mod.QUICK = {"size": 3}

    def add_arguments(p):
        p.add_argument("--size", type=int, default=100)

    def run(args):
        seen.append((name, args.threads, args.threads_fixed, args.size, args.quick))
        return [{"task": name, "method": "stub", "vertices": None, "k": None, "seconds": 0.0, "repeats": 1,
                 "peak_mb": None}]

    mod.add_arguments, mod.run = add_arguments, run
    return mod


def test_every_benchmark_gets_the_resolved_thread_count():
    """bench spectral read args.threads (None without --threads): '>' between None and int."""
    from spectralmesh.train.distributed import SINGLE, cores_for_process

    seen = []
    mod = _stub("a", seen)
    for given, expect in ((None, cores_for_process(SINGLE)), (1, 1)):
        args = argparse.Namespace(threads=given, size=1, quick=False)
        recs = cli_bench._records(mod, args)
        assert seen[-1][:3] == ("a", expect, given)
        assert isinstance(seen[-1][1], int) and recs[0]["threads"] == expect


def test_bench_all_quick_runs_every_benchmark_and_writes_its_json(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(cli_bench, "_available", lambda: {n: _stub(n, seen) for n in ("a", "b")})
    out = tmp_path / "bench" / "all.json"
    assert main(["bench", "all", "--quick", "--json", str(out)]) == 0
    assert [(s[0], s[3], s[4]) for s in seen] == [("a", 3, True), ("b", 3, True)]
    assert all(isinstance(s[1], int) and s[1] >= 1 and s[2] is None for s in seen)
    recs = json.loads(out.read_text())
    assert [r["bench"] for r in recs] == ["a", "b"] and all(r["quick"] is True for r in recs)
    # without --quick: the defaults; --threads reaches every benchmark
    seen.clear()
    assert main(["bench", "all", "--threads", "1"]) == 0
    assert [(s[0], s[1], s[2], s[3], s[4]) for s in seen] == [("a", 1, 1, 100, False), ("b", 1, 1, 100, False)]


def test_quick_keeps_the_options_given():
    seen = []
    mod = _stub("a", seen)
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    args = p.parse_args(["--size", "7"])
    cli_bench.apply_quick(mod, p, args)
    assert args.size == 7
    args = p.parse_args([])
    cli_bench.apply_quick(mod, p, args)
    assert args.size == 3
    default = p.get_default("size")
    for argv in (["--size", str(default)], [f"--size={default}"]):  # given at its default value: kept (issue 37)
        args = p.parse_args(argv)
        args.argv = ["bench", "a", *argv, "--quick"]
        cli_bench.apply_quick(mod, p, args)
        assert args.size == default, argv


def test_the_busy_child_ends_with_its_parent(tmp_path):
    """``bench train --beside busy``'s child loops only while its parent lives: a parent killed by
    SIGTERM (or SIGKILL) leaves no busy process behind (issue 37)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from spectralmesh.bench.train import BUSY_LOOP

    pid_file = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", (
        "import os, subprocess, sys, time\n"
        f"c = subprocess.Popen([sys.executable, '-c', {BUSY_LOOP!r}, str(os.getpid())])\n"
        f"open({str(pid_file)!r}, 'w').write(str(c.pid))\n"
        "time.sleep(60)\n")])
    end = time.monotonic() + 20
    while not (pid_file.is_file() and pid_file.read_text()) and time.monotonic() < end:
        time.sleep(0.05)
    child = int(pid_file.read_text())

    def alive(pid):
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split()[2] != "Z"
        except OSError:
            return False

    time.sleep(0.5)
    assert alive(child), "the busy child did not keep running beside its parent"
    parent.send_signal(signal.SIGTERM)
    parent.wait(timeout=20)

    end = time.monotonic() + 10
    while alive(child) and time.monotonic() < end:
        time.sleep(0.05)
    gone = not alive(child)
    if not gone:
        os.kill(child, signal.SIGKILL)
    assert gone, "the busy child outlived its parent"


def test_quick_settings_are_options_of_each_benchmark():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    bsub = next(a for a in sub.choices["bench"]._actions if isinstance(a, argparse._SubParsersAction))
    mods = cli_bench._available()
    assert set(mods) == set(cli_bench.BENCH_MODULES)
    for name, mod in mods.items():
        assert mod.QUICK, name
        defaults = vars(bsub.choices[name].parse_args([]))
        for key, value in {**mod.QUICK, **getattr(mod, "ALL", {})}.items():
            assert key in defaults, f"bench {name}: QUICK/ALL names no option {key!r}"
            assert value != defaults[key], f"bench {name}: --quick leaves {key} at its default"


@pytest.mark.parametrize("name", cli_bench.BENCH_MODULES + ["all"])
@pytest.mark.parametrize("value", ["-3", "0", "two"])
def test_threads_must_be_a_positive_integer(name, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", name, "--threads", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spectralmesh: error: argument --threads: must be an integer >= 1")
    assert list(tmp_path.iterdir()) == []


def test_studio_without_a_model_is_one_clear_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "studio"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("spectralmesh: error: --model runs/demo/model_gamma1: no such model directory (")
    assert line.endswith(")") and line.count("spectralmesh:") == 1 and ";" not in line and "--make-model" in line
    assert list(tmp_path.iterdir()) == []


def test_bench_spectral_on_the_head_runs(tmp_path, monkeypatch, ict_root):
    """The command of the issue (`bench spectral --meshes head`), at its quick settings."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "spectral.json"
    assert main(["bench", "spectral", "--meshes", "head", "--quick", "--json", str(out)]) == 0
    recs = json.loads(out.read_text())
    basis = [r for r in recs if r["task"] == "basis"]
    assert {r["method"].split()[0] for r in basis} == {"rational", "eigsh"}
    assert all(r["k"] == 30 and r["mesh"] == "head" and r["quick"] is True for r in basis)
    threads = recs[0]["threads"]
    assert isinstance(threads, int) and threads >= 1
    assert {r["solver_threads"] for r in basis} == ({threads, 1} if threads > 1 else {1})
    agree = next(r for r in recs if r["task"] == "basis agreement")
    assert agree["sine"] < 1e-3 and agree["eig_rel_err"] < 1e-6
