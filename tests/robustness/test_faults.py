"""Faults (issue 10, items 3 and 18): two trainings into one folder, kill -9, stale temporaries."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from spectralmesh.cli import main


def _weights_epoch(run) -> int:
    from safetensors import safe_open

    with safe_open(str(run / "weights.safetensors"), "pt") as f:
        return int(f.metadata()["epoch"])


def _wait_for(pred, timeout=120.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_second_training_into_a_locked_folder_is_refused(good, tmp_path, capsys):
    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from spectralmesh.train.lock import RunLock; RunLock(sys.argv[1]).acquire(); "
        "print('locked', flush=True); time.sleep(120)"), str(run)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        rc = main(["train", str(good["prep"]), "--preset", "tiny", "--epochs", "1", "--out", str(run), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and f"PID {holder.pid}" in err and str(run) in err and len(err.strip().splitlines()) == 1
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the dead holder's lock is gone with it: the folder is usable again
    assert main(["train", str(good["prep"]), "--preset", "tiny", "--epochs", "1", "--out", str(run),
                 "--no-progress"]) == 0


def test_two_real_trainings_race(good, tmp_path, capsys):
    """The first run holds the folder from its start, before any checkpoint exists."""
    run = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    first = subprocess.Popen([sys.executable, "-m", "spectralmesh", "train", str(good["prep"]), "--preset", "tiny",
                              "--epochs", "3", "--out", str(run), "--no-progress", "--device", "cpu"], env=env,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: (run / ".lock").is_file() and (run / ".lock").read_text().strip() == str(first.pid))
        rc = main(["train", str(good["prep"]), "--preset", "tiny", "--epochs", "1", "--out", str(run), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and f"PID {first.pid}" in err
    finally:
        assert first.wait(timeout=300) == 0, first.stderr.read()
    assert json.loads((run / "checkpoint.json").read_text())["epoch"] == 3


def test_kill_during_training_then_resume(good, tmp_path, capsys):
    run = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "spectralmesh", "train", str(good["prep"]), "--preset", "tiny",
                          "--epochs", "40", "--out", str(run), "--no-progress", "--device", "cpu"], env=env,
                         stderr=subprocess.DEVNULL)
    try:
        assert _wait_for(lambda: (run / "checkpoint.json").is_file()
                         and json.loads((run / "checkpoint.json").read_text() or "{}").get("epoch", 0) >= 2)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    done = json.loads((run / "checkpoint.json").read_text())["epoch"]
    assert _weights_epoch(run) <= done  # the weights are never ahead of the checkpoint
    # what a kill in the middle of a checkpoint write leaves behind (dead PID), old and new naming
    dead = 2 ** 22 + 12345
    (run / f".spectralmesh-tmp-{dead}-checkpoint-9999.safetensors").write_bytes(b"\0" * 1000)
    (run / f".checkpoint-9999.safetensors.tmp{dead}").write_bytes(b"\0" * 1000)
    (run / ".tmpAb3dE9").write_bytes(b"\0" * 1000)  # the safetensors library's own temporary (no PID)
    assert main(["train", "--resume", "--out", str(run), "--epochs", str(done + 2), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"trained 2 epochs (epochs {done}->{done + 2})" in out
    assert not [q.name for q in run.iterdir() if "tmp" in q.name]
    # the checkpoint holds the last epoch (to resume); the model's weights the selected one
    # (spectralmesh.train.selection: the best validation epoch, the start included), whichever that is
    assert json.loads((run / "checkpoint.json").read_text())["epoch"] == done + 2
    selected = json.loads((run / "config.json").read_text())["selection"]["epoch"]
    assert _weights_epoch(run) == selected <= done + 2


@pytest.mark.parametrize("argv", [["--debug", "data", "check"], ["data", "check", "--debug"], ["data", "--debug", "check"]])
def test_debug_anywhere_shows_the_traceback(tmp_path, argv):
    (tmp_path / "empty").mkdir()
    r = subprocess.run([sys.executable, "-m", "spectralmesh", *argv, str(tmp_path / "empty")], capture_output=True,
                       text=True)
    assert r.returncode != 0 and "Traceback" in r.stderr
    r = subprocess.run([sys.executable, "-m", "spectralmesh", "data", "check", str(tmp_path / "empty")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
