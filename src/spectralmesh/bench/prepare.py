"""Big data sets in bounded memory (issue 15): ``prepare`` and training at 1k / 3k / 10k ICT heads.

For each size: write ``n`` ICT heads (``data ict``; once, kept under ``--root``), run ``spectralmesh
prepare`` in a child process and sample its anonymous memory (``RssAnon`` of /proc/<pid>/status:
resident memory minus file-backed pages, so memory-mapped features do not count) every 20 ms;
then train ``--steps`` optimiser steps of the ``quick`` preset on the result, sampled the same way.
Records: seconds, peak anonymous MB (and the part beyond the spectral basis, 45 MB for k = 500 on
the head), bytes written, and throughput, so growth with n can be read off the table.
"""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

from ..spectral.bands import DEFAULT_K
from .common import record


#: ``--quick``: one set of 6 heads, k = 30, one training step, in a temporary folder
QUICK = {"sizes": "6", "steps": 1, "k": 30, "root": None}


def add_arguments(p) -> None:
    p.add_argument("--sizes", default="1000,3000,10000", help="comma list of data set sizes")
    p.add_argument("--root", default="runs/bench_prepare",
                   help="where the data sets and outputs go (kept; --quick: a temporary folder)")
    p.add_argument("--steps", type=int, default=20, help="training steps measured after each prepare")
    p.add_argument("--k", type=int, default=DEFAULT_K)


def _rss_anon_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("RssAnon:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def run_sampled(cmd: list[str], env: dict | None = None) -> tuple[int, float, float, str]:
    """(exit code, seconds, peak RssAnon MB, stderr tail) of ``cmd``, sampled every 20 ms."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    peak = [0]

    def sample():
        while p.poll() is None:
            peak[0] = max(peak[0], _rss_anon_kb(p.pid))
            time.sleep(0.02)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, err = p.communicate()
    th.join()
    return p.returncode, time.perf_counter() - t0, peak[0] / 1024, (err or "")[-400:]


def train_probe(prepared: str, steps: int) -> None:
    """``steps`` optimiser steps of the quick preset on ``prepared`` (run in a child process)."""
    import torch

    from ..train.loop import build_run, resolve_settings, train_step

    st = resolve_settings(prepared, Path(prepared) / "unused", "quick", 1.0, None, 0, "cpu", False, None, None)
    run = build_run(st)
    feats, n = run.data.features["train"], run.data.n("train")
    g = torch.Generator().manual_seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        idx = torch.randperm(n, generator=g)[: st.preset.batch_size]
        train_step(run, {b: t[idx] for b, t in feats.items()})
    print(f"{(time.perf_counter() - t0) / steps:.4f}", file=sys.stderr)


def _dir_bytes(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def run(args) -> list[dict]:
    import tempfile

    if args.root is None:  # --quick: nothing kept
        with tempfile.TemporaryDirectory() as tmp:
            return _run(args, Path(tmp))
    return _run(args, Path(args.root))


def _run(args, root: Path) -> list[dict]:
    import os

    root.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    recs = []
    for n in [int(x) for x in args.sizes.split(",") if x]:
        data = root / f"ict{n}"
        if not (data / "manifest.json").is_file():  # the input (not measured): `data ict --n n`
            from ..data.ict_dataset import build_ict_dataset

            build_ict_dataset(data, n=n, progress=False, overwrite=True)
        prep = root / f"prep{n}"
        rc, sec, peak, err = run_sampled([sys.executable, "-m", "spectralmesh", "prepare", str(data), "--k",
                                          str(args.k), "--out", str(prep), "--quiet", "--force", "--overwrite"], env)
        if rc:
            raise RuntimeError(f"prepare of {n} meshes failed: {err}")
        recs.append(record("prepare", f"{n} ICT heads", 11248, sec, 1, k=args.k, peak=peak, meshes=n,
                           peak_anon_mb=round(peak, 1), beyond_basis_mb=round(peak - 11248 * args.k * 8 / 2**20, 1),
                           output_gb=round(_dir_bytes(prep) / 2**30, 2), meshes_per_s=round(n / sec, 1)))
        rc, sec, peak, err = run_sampled([sys.executable, "-c", "import sys; from spectralmesh.bench.prepare import "
                                          f"train_probe; train_probe({str(prep)!r}, {args.steps})"], env)
        if rc:
            raise RuntimeError(f"training on {n} meshes failed: {err}")
        step_s = float(err.strip().splitlines()[-1])
        recs.append(record("train_steps", f"quick preset, {n} ICT heads", 11248, sec, args.steps, k=args.k,
                           peak=peak, meshes=n, peak_anon_mb=round(peak, 1), seconds_per_step=round(step_s, 3)))
    return recs
