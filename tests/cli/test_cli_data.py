import subprocess
import sys

import numpy as np

from spectralmesh.cli import main
from spectralmesh.io import write_mesh


def test_help_lists_commands():
    r = subprocess.run([sys.executable, "-m", "spectralmesh", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "data" in r.stdout


def test_check_summary(tmp_path, ict_head, capsys):
    V, F = ict_head
    for i in range(4):  # a data set prepare accepts: 3+ meshes, not all one shape (issue 21)
        write_mesh(tmp_path / f"m{i}.ply", V * (1 + 0.05 * i) + i, F)
    assert main(["data", "check", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "meshes    4" in out and "11248" in out and "22288" in out and "train 2, val 1, test 1" in out


def test_bad_input_exit_2_one_line(tmp_path, ict_head):
    V, F = ict_head
    write_mesh(tmp_path / "a.ply", V, F)
    write_mesh(tmp_path / "b.ply", V[:100], F[F.max(1) < 100])
    r = subprocess.run([sys.executable, "-m", "spectralmesh", "data", "check", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "b.ply" in lines[0] and "vertices" in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_dir_exit_2(tmp_path, capsys):
    assert main(["data", "check", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err
