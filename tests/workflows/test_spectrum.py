"""The ``spectrum`` command (:mod:`spectralmesh.workflows.spectrum`): its plots, the command on a mesh,
a data set and several mesh files, and on a prepared directory of three bands."""
from __future__ import annotations

import json

import numpy as np
import pytest
from spectral.conftest import bumpy_ellipsoid, icosphere  # tests/ is on sys.path (its conftest)

from spectralmesh.cli import main
from spectralmesh.io import write_mesh
from spectralmesh.workflows.spectrum import plot_eigenvalues, plot_energy


@pytest.fixture(scope="module")
def ellipsoid():
    return bumpy_ellipsoid(3)  # 642 vertices, as in tests/spectral


@pytest.fixture(scope="module")
def small_basis(ellipsoid):
    """Exact (dense) basis of 40 vectors on the bumpy ellipsoid."""
    from spectralmesh.spectral import compute_basis

    return compute_basis(*ellipsoid, k=40, method="dense")


def test_plots_are_pngs(tmp_path, small_basis):
    p1 = plot_eigenvalues(small_basis.eigenvalues, tmp_path / "e.png")
    p2 = plot_energy(np.linspace(0.5, 1, 40), tmp_path / "f.png")
    for p in (p1, p2):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_spectrum_command(tmp_path, ellipsoid, capsys):
    V, F = ellipsoid
    mesh = write_mesh(tmp_path / "mean.obj", V, F)
    rng = np.random.default_rng(0)
    ds = tmp_path / "ds"
    ds.mkdir()
    for i in range(4):  # registered meshes: smooth random deformations of the mean
        w = np.sin((i + 1) * V[:, :1]) * 0.05 + 0.002 * rng.standard_normal(V.shape)
        write_mesh(ds / f"m{i}.obj", V + w, F)
    out = tmp_path / "out"
    assert main(["spectrum", str(mesh), "--k", "30", "--out", str(out), "--dataset", str(ds)]) == 0
    for name in ("basis.safetensors", "eigenvalues.png", "energy.png", "summary.json"):
        assert (out / name).is_file(), name
    s = json.loads((out / "summary.json").read_text())
    assert s["k"] == 30 and s["n_dataset"] == 4 and 0 < s["energy_at_k"] <= 1
    assert "energy.png" in capsys.readouterr().out
    # a mesh alone: basis and eigenvalue plot, and a note that energy needs a data set
    out2 = tmp_path / "out2"
    assert main(["spectrum", str(mesh), "--k", "10", "--out", str(out2)]) == 0
    assert (out2 / "eigenvalues.png").is_file() and not (out2 / "energy.png").exists()
    assert "needs a data set" in capsys.readouterr().out
    # several MESH files form the data set; a non-registered one is a user error (exit 2)
    files = [str(mesh)] + [str(p) for p in sorted(ds.iterdir())]
    assert main(["spectrum", *files, "--k", "10", "--out", str(tmp_path / "out3")]) == 0
    other = write_mesh(tmp_path / "other.obj", *icosphere(1))
    assert main(["spectrum", str(mesh), str(other), "--k", "10", "--out", str(tmp_path / "o4")]) == 2


def test_spectrum_of_a_three_band_folder_marks_every_edge(three_band, tmp_path):
    """``spectrum PREPARED`` of a three-band directory: both edges (10, 50) in the summary and the
    energy at each read from the same curve."""
    from spectralmesh.workflows.spectrum import spectrum_folder

    s = spectrum_folder(three_band["prep"], tmp_path / "s")
    assert s["band_edges"] == [10, 50] and s["k_chosen"] == 50 and (tmp_path / "s" / "energy.png").is_file()
    assert 0 < s["energy"][9] < s["energy"][49] <= 1
