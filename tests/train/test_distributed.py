"""Data-parallel training (issue 15): 2 processes (gloo) give one process's losses and weights; resume under DDP."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from spectralmesh.train import train


def _weights(run):
    from safetensors.torch import load_file

    return load_file(str(run / "weights.safetensors"))


def _torchrun(*args, nproc=2, wait=True):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}",
           "-m", "spectralmesh", "train", *args, "--device", "cpu", "--no-progress", "--threads", "1"]
    if not wait:
        return subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


#: loss history: relative agreement of every train_*/val_* figure of every epoch (fp32)
LOSS_RTOL = 1e-5
#: weights: a difference above this is a weight that moved differently (lr 1e-3: a whole Adam step)
WEIGHT_TOL = 1e-3
#: ... and the share of such weights allowed (~0: float noise flips at most a handful)
WEIGHT_SHARE = 1e-5


def _losses(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k.startswith(("train_", "val_"))} for row in history]


def _same_losses(one: list[dict], two: list[dict]) -> None:
    """Every epoch's train/val losses agree to LOSS_RTOL (relative)."""
    a, b = _losses(one), _losses(two)
    assert len(a) == len(b) > 0 and all(r for r in a)
    for epoch, (ra, rb) in enumerate(zip(a, b), 1):
        assert ra.keys() == rb.keys(), epoch
        for k in ra:
            assert abs(ra[k] - rb[k]) <= LOSS_RTOL * abs(ra[k]), (epoch, k, ra[k], rb[k])


def _far_share(a: dict, b: dict) -> float:
    """Share of the weights that differ by more than WEIGHT_TOL."""
    assert a.keys() == b.keys()
    far = sum(int(((a[k] - b[k]).abs() > WEIGHT_TOL).sum()) for k in a)
    return far / sum(a[k].numel() for k in a)


def _same_weights(a: dict, b: dict) -> None:
    share = _far_share(a, b)
    assert share <= WEIGHT_SHARE, f"{share:.2e} of the weights differ by more than {WEIGHT_TOL}"


def _history(run) -> list[dict]:
    return json.loads((run / "checkpoint.json").read_text())["history"]


@pytest.mark.parametrize("batch", [4, 3])  # 3: batches of 3, 3, 2 split unevenly over the ranks
def test_two_processes_equal_one(prepared8, tmp_path, hierarchy_cache, batch, monkeypatch):
    """2 processes (gloo) give one process's run: the same loss history (fp32, relative 1e-5) and
    the same weights (no more than ~0 of them apart by more than 1e-3)."""
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(hierarchy_cache))
    kw = dict(preset="tiny", epochs=3, seed=5, gamma=0.5, batch_size=batch, lr=1e-3, device="cpu", progress=False,
              cache_dir=hierarchy_cache, threads=1, precision="fp32")
    one = train(prepared8, tmp_path / "one", **kw)
    r = _torchrun(str(prepared8), "--preset", "tiny", "--epochs", "3", "--seed", "5", "--gamma", "0.5", "--lr", "1e-3",
                  "--batch-size", str(batch), "--precision", "fp32", "--out", str(tmp_path / "two"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "2 processes (gloo)" in r.stderr and ", fp32," in r.stderr
    _same_losses(one.history, _history(tmp_path / "two"))
    _same_weights(_weights(tmp_path / "one"), _weights(tmp_path / "two"))


def test_kill_under_ddp_then_resume_under_ddp(prepared8, tmp_path, hierarchy_cache, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(hierarchy_cache))
    args = [str(prepared8), "--preset", "tiny", "--seed", "2", "--batch-size", "4"]
    full = _torchrun(*args, "--epochs", "6", "--out", str(tmp_path / "full"))
    assert full.returncode == 0, full.stderr[-2000:]
    run = tmp_path / "part"
    p = _torchrun(*args, "--epochs", "40", "--out", str(run), wait=False)
    t0 = time.time()
    while time.time() - t0 < 300:
        cj = run / "checkpoint.json"
        if cj.is_file() and json.loads(cj.read_text() or "{}").get("epoch", 0) >= 2:
            break
        time.sleep(0.05)
    subprocess.run(["pkill", "-9", "-f", str(run)], check=False)  # the launcher and both workers
    p.wait()
    done = json.loads((run / "checkpoint.json").read_text())["epoch"]
    assert 2 <= done < 40
    r = _torchrun("--resume", "--out", str(run), "--epochs", "6")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads((run / "checkpoint.json").read_text())["epoch"] == 6
    _same_losses(_history(tmp_path / "full"), _history(run))
    _same_weights(_weights(tmp_path / "full"), _weights(run))


def test_nproc_launches_torchrun(prepared8, tmp_path, hierarchy_cache, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(hierarchy_cache))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "spectralmesh", "train", str(prepared8), "--preset", "tiny", "--epochs",
                        "1", "--nproc", "2", "--threads", "1", "--device", "cpu", "--no-progress", "--out",
                        str(tmp_path / "r")], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "2 processes (gloo)" in r.stderr and (tmp_path / "r" / "weights.safetensors").is_file()
