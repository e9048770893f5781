"""The learning curve's subsets (issue 27): the first n training meshes, the same val/test for every n."""
from __future__ import annotations

import json

import numpy as np
import pytest

from spectralmesh.errors import SpectralMeshError
from spectralmesh.io.mesh_io import write_mesh
from research.learning_curve import load, result_name, subset_folder, table


@pytest.fixture()
def folder(tmp_path):
    rng = np.random.default_rng(0)
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    d = tmp_path / "data"
    d.mkdir()
    names = [f"m{i:02d}" for i in range(10)]
    for n in names:
        write_mesh(d / f"{n}.ply", V + 0.05 * rng.standard_normal(V.shape), F)
    split = {"train": names[:6], "val": names[6:8], "test": names[8:]}
    (d / "split.json").write_text(json.dumps(split))
    return d, split


def test_subsets_keep_val_and_test(folder, tmp_path):
    d, split = folder
    for n in (2, 4, 6):
        out = subset_folder(d, n, tmp_path / f"n{n}")
        got = json.loads((out / "split.json").read_text())
        assert got == {"train": split["train"][:n], "val": split["val"], "test": split["test"]}
        links = sorted(p.name for p in out.glob("*.ply"))
        assert links == sorted(f"{m}.ply" for m in got["train"] + got["val"] + got["test"])
        assert all((out / f).resolve() == (d / f).resolve() for f in links)


@pytest.mark.parametrize("n", [1, 7])
def test_subset_size_checked(folder, tmp_path, n):
    d, _ = folder
    with pytest.raises(SpectralMeshError, match=f"--ns {n}: must be in 2..6"):
        subset_folder(d, n, tmp_path / "x")


def test_table_needs_results(tmp_path):
    with pytest.raises(SpectralMeshError, match="no learning-curve results"):
        table(tmp_path)


def test_a_set_epoch_count_is_its_own_row_after_the_preset_schedule(tmp_path):
    assert result_name("quick", None) == "quick"
    assert result_name("quick", 10) == "quick_e10"
    for n, cfg in [(1000, "quick_e10"), (255, "quick"), (1000, "pca512"), (255, "quick_e10"), (1000, "quick")]:
        (tmp_path / f"n{n}_{cfg}.json").write_text(json.dumps({"n_train": n, "config": cfg}))
    assert [(d["config"], d["n_train"]) for d in load(tmp_path)] == [
        ("pca512", 1000), ("quick", 255), ("quick", 1000), ("quick_e10", 255), ("quick_e10", 1000)]
