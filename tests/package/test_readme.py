"""The README cannot drift from the code (issue 11, item 8; issue 21, item 4): its Python blocks run,
and every command line of its sh blocks RUNS, in order, in a scratch folder, with fast settings.

Each realistic setting of the README is listed in FAST with its fast replacement; each must appear
in the README (so a rename is caught) and none is left after the substitution. Outputs of earlier
lines feed later ones as in the README. What cannot run here as written:

* the studio: started in a subprocess on a free port (``--port 0``), waited for until it answers
  HTTP, then stopped; a line naming a model that no earlier line wrote (the demo's) is given
  ``runs/m1`` and runs once that model exists;
* ``--device cuda``: its own test, skipped (saying so) where torch.cuda is unavailable;
* ``--nproc 4``: run with 2 processes; the several-machines torchrun line: one node of one process
  on 127.0.0.1 (the rendezvous and the launch path are those of the README);
* ``make``: only ``make bench-quick`` runs (its recipe, read with ``make -n``, in this process);
  ``make demo`` and ``make test`` are the suite's own entry points.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
#: the README python block's realistic settings -> fast ones (each must appear, so a rename is caught)
FAST_PY = {'k=500': 'k=30', 'preset="quick"': 'preset="tiny", epochs=1'}
#: the README command lines' realistic settings -> fast ones, applied in this order (each must appear)
FAST = [
    ("data ict-multi --n 300", "data ict-multi --n 12"),
    ("data ict --n 150", "data ict --n 4"),
    ("data anny --part hand --n 1000", "data anny --part hand --n 40"),
    ("docs/anny/fist.json", str(REPO / "docs" / "anny" / "fist.json")),
    ("evaluate runs/multi300 --preset quick --out runs/eval",
     "evaluate runs/multi300 --preset tiny --epochs 1 --k 30 --variants ours,pca64 --out runs/eval"),
    ("evaluate runs/multi300 --preset quick --table 2 --out runs/eval2",
     "evaluate runs/multi300 --preset tiny --epochs 1 --k 30 --table 2 --variants feastnet --out runs/eval2"),
    ("--k auto --out runs/prep_auto", "--k auto --k-max 30 --k-energy 0.9 --out runs/prep_auto"),
    ("--bands 60,500 --out runs/prep3", "--bands 10,30 --out runs/prep3"),
    ("--ks 100,250,500,1000 --out", "--ks 10,30 --preset pca --no-reference --out"),
    ("--bands 500 60,500 --out", "--bands 30 10,30 --preset pca --no-reference --out"),
    ("--k 500", "--k 30"),
    ("--preset quick", "--preset tiny --epochs 1"),
    ("--preset paper", "--preset tiny --epochs 1"),
    ("--steps 5", "--steps 3"),
    ("--resample --n 4", "--resample --n 2"),
    ("sample --model runs/m1 --n 10", "sample --model runs/m1 --n 2"),
    ("bench spectral --json", "bench spectral --quick --json"),
    ("--nproc 4", "--nproc 2"),
    ("--nnodes 2 --nproc_per_node 8", "--nnodes 1 --nproc_per_node 1"),
    ("--rdzv_endpoint host0:29500", "--rdzv_endpoint 127.0.0.1:{port}"),
    ("runs/demo/model_gamma1", "runs/m1"),  # the demo's model: `make demo` is not run here
]
#: settings that must not survive the substitution
REALISTIC = ["--ks 100,", "60,500", "--k 500", "--preset quick", "--preset paper", "--nproc 4", "--n 300", "--n 150", "host0",
             "--n 1000"]
#: the make targets of the README, and whether this test runs them
MAKE_TARGETS = {"demo": False, "demo-hand": False, "test": False, "bench-quick": True}


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One basis cache for this module (the ict-multi low-pass basis is computed once)."""
    return tmp_path_factory.mktemp("readme_cache")


def test_python_blocks_run(tmp_path, monkeypatch, ict_root, cache):
    from spectralmesh.data.ict_multi import build_ict_multi_dataset

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(cache))
    build_ict_multi_dataset("runs/multi300", n=8, seed=0, src=ict_root, progress=False)
    blocks = _blocks("python")
    assert blocks, "README has no python block"
    for code in blocks:
        for a, b in FAST_PY.items():
            assert a in code, f"README python block no longer says {a!r}; update FAST_PY"
            code = code.replace(a, b)
        exec(compile(code, "README.md", "exec"), {})


def _raw_lines() -> list[str]:
    """The README's command lines (sh blocks, continuations joined, comments dropped), in order."""
    lines = []
    for block in _blocks("sh"):
        for line in block.replace("\\\n", " ").splitlines():
            line = " ".join(line.split("#", 1)[0].split())
            if line:
                lines.append(line)
    return lines


def _kind(argv: list[str]) -> str:
    if argv[0] == "spectralmesh":
        return "spectralmesh"
    if argv[0] == "torchrun":
        return "torchrun"
    if argv[0] == "make":
        return "make"
    raise AssertionError(f"README command {' '.join(argv)!r}: not a spectralmesh, torchrun or make line; "
                         "teach tests/package/test_readme.py to run it")


def _command_lines() -> list[list[str]]:
    return [shlex.split(line) for line in _raw_lines()]


def fast_lines(port: int = 0) -> list[list[str]]:
    """Every README command line with FAST applied (checked: each key used, no realistic value left)."""
    text = _raw_lines()
    for old, new in FAST:
        assert any(old in line for line in text), f"README no longer says {old!r}; update FAST"
        text = [line.replace(old, new.format(port=port)) for line in text]
    for line in text:
        left = [r for r in REALISTIC if re.search(rf"{re.escape(r)}(\s|$)", line)]
        assert not left, f"{line!r} keeps the realistic {left}; add a FAST entry"
    return [shlex.split(line) for line in text]


@pytest.mark.parametrize("argv", [a for a in _command_lines() if a[0] != "make"], ids=lambda a: " ".join(a[:3]))
def test_command_lines_parse(argv):
    """Every `spectralmesh ...` line (and the torchrun line's spectralmesh part) parses as written."""
    from spectralmesh.cli import build_parser

    _kind(argv)
    rest = argv[argv.index("spectralmesh") + 1:]
    args = build_parser().parse_args(rest)
    assert getattr(args, "func", None) is not None, argv


def test_make_lines_are_known():
    targets = [a[1] for a in _command_lines() if a[0] == "make"]
    assert targets and set(targets) <= set(MAKE_TARGETS), f"README make targets {targets}; update MAKE_TARGETS"
    assert "bench-quick" in targets


# ------------------------------------------------------------------------------------------ running

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(cache: Path) -> dict:
    return dict(os.environ, SPECTRALMESH_CACHE=str(cache), OMP_NUM_THREADS="1")


def _main(argv: list[str]) -> None:
    """``spectralmesh ARGV`` in this process (its output kept for the failure message)."""
    import contextlib
    import io

    from spectralmesh.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        rc = main(list(argv))
    assert rc == 0, f"spectralmesh {' '.join(argv)}: exit {rc}\n{buf.getvalue()[-3000:]}"


def _studio(argv: list[str], cache: Path) -> None:
    """Start the studio on a free port, wait until it answers HTTP, stop it."""
    import queue
    import threading

    cmd = [sys.executable, "-m", "spectralmesh", *argv, "--port", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_env(cache))
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in p.stdout], daemon=True).start()
    seen, url, end = [], None, time.monotonic() + 120
    try:
        while url is None:
            assert p.poll() is None, f"{' '.join(argv)} ended (exit {p.returncode}):\n{''.join(seen)[-3000:]}"
            assert time.monotonic() < end, f"{' '.join(argv)}: no address within 120 s:\n{''.join(seen)}"
            try:
                seen.append(lines.get(timeout=0.5))
            except queue.Empty:
                continue
            m = re.search(r"open (http://127\.0\.0\.1:\d+)", seen[-1])
            url = m.group(1) if m else None
        while True:
            try:
                with urllib.request.urlopen(url, timeout=5) as r:
                    assert r.status == 200 and b"<html" in r.read(2000).lower()
                break
            except OSError:
                assert p.poll() is None and time.monotonic() < end, f"{url} never answered:\n{''.join(seen)}"
                time.sleep(0.2)
    finally:
        p.terminate()
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _torchrun(argv: list[str], cache: Path) -> None:
    cmd = [sys.executable, "-m", "torch.distributed.run", *argv[1:]]
    r = subprocess.run(cmd, env=_env(cache), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{' '.join(argv)}: exit {r.returncode}\n{r.stderr[-3000:]}"


def _make_recipe(target: str) -> list[str]:
    """The spectralmesh command of ``make TARGET`` (``make -n``; the Makefile's text without make)."""
    if shutil.which("make"):
        out = subprocess.run(["make", "-s", "-n", "-C", str(REPO), target], capture_output=True, text=True,
                             check=True).stdout
    else:
        m = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n)+)", (REPO / "Makefile").read_text(), flags=re.M)
        out = m.group(1).replace("$(BIN)", ".venv/bin")
    cmds = [shlex.split(line) for line in out.splitlines() if "spectralmesh " in line]
    assert len(cmds) == 1 and cmds[0][0].endswith("bin/spectralmesh"), out
    return cmds[0][1:]


def _model_of(argv: list[str]) -> str | None:
    return argv[argv.index("--model") + 1] if "--model" in argv else None


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory, ict_root, cache):
    """Run the README's command lines (the CUDA ones are returned, not run): {"dir", "cuda", "ran"}."""
    work = tmp_path_factory.mktemp("readme_commands")
    mp = pytest.MonkeyPatch()
    mp.chdir(work)
    mp.setenv("SPECTRALMESH_CACHE", str(cache))
    mp.setenv("SPECTRALMESH_ICT", str(ict_root))
    ran, cuda, waiting = [], [], []
    t0 = time.perf_counter()

    def run(argv):
        kind, t = _kind(argv), time.perf_counter()
        if kind == "make":
            if not MAKE_TARGETS[argv[1]]:
                return
            _main(_make_recipe(argv[1]))
        elif kind == "torchrun":
            _torchrun(argv, cache)
        elif argv[1] == "studio":
            _studio(argv[1:], cache)
        else:
            _main(argv[1:])
        ran.append((argv, time.perf_counter() - t))

    try:
        for argv in fast_lines(_free_port()):
            if "--device" in argv and argv[argv.index("--device") + 1] == "cuda":
                cuda.append(argv)
                continue
            model = _model_of(argv)
            if model is not None and not Path(model).is_dir():
                waiting.append(argv)  # the demo's model: runs once an earlier line wrote it
                continue
            run(argv)
            for w in [w for w in waiting if Path(_model_of(w)).is_dir()]:
                waiting.remove(w)
                run(w)
        assert not waiting, f"no README line writes the model of {waiting}"
    finally:
        mp.undo()
    return {"dir": work, "cuda": cuda, "ran": ran, "seconds": time.perf_counter() - t0}


def test_readme_commands_run(readme_run):
    work = readme_run["dir"]
    n_run = len(readme_run["ran"]) + len(readme_run["cuda"])
    expected = len([a for a in _command_lines() if a[0] != "make" or MAKE_TARGETS.get(a[1])])
    assert n_run == expected, (n_run, expected)
    # a few of the outputs the README promises
    assert len(list((work / "runs" / "multi300").glob("*.ply"))) == 12
    for run in ("m1", "m2", "pca", "paper4", "paper16"):
        assert (work / "runs" / run / "config.json").is_file(), run
    report = (work / "runs" / "eval" / "report.md").read_text()
    assert "![renders](render_rows.png)" in report and (work / "runs" / "eval" / "render_rows.png").is_file()
    assert "Table 2: architectures" in (work / "runs" / "eval2" / "report.md").read_text()
    from spectralmesh.cli.bench import _available

    quick = json.loads((work / "runs" / "bench" / "quick.json").read_text())
    assert {r["bench"] for r in quick} == set(_available()), "bench all --quick skipped a benchmark"
    assert all(r.get("quick") is True for r in quick)
    spectral = json.loads((work / "runs" / "bench" / "spectral.json").read_text())
    assert {r["task"] for r in spectral} >= {"operators", "basis", "basis agreement", "split+assemble"}
    print(f"README commands: {readme_run['seconds']:.0f} s")
    for argv, sec in readme_run["ran"]:
        print(f"{sec:6.1f} s  {' '.join(argv)}")


def test_readme_cuda_lines(readme_run):
    import torch

    lines = readme_run["cuda"]
    assert lines, "README has no --device cuda line any more; drop this test"
    if not torch.cuda.is_available():
        pytest.skip(f"torch.cuda unavailable: the README's --device cuda line(s) not run: {lines}")
    mp = pytest.MonkeyPatch()
    mp.chdir(readme_run["dir"])
    try:
        for argv in lines:
            _main(argv[1:])
    finally:
        mp.undo()
