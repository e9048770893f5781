"""A small good ICT set, its prepared directory and a tiny model: every bad-input case starts from them."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def good(tmp_path_factory, ict_root):
    """{"data": 8 ICT heads (+ manifest, split), "prep": prepared (k = 30), "model": tiny model (1 epoch),
    "prep3"/"model3": three bands (edges 10, 30) and their pca model}."""
    from spectralmesh.data.ict_dataset import build_ict_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train

    root = tmp_path_factory.mktemp("good")
    cache = root / "cache"
    data = build_ict_dataset(root / "data", n=8, seed=4, n_modes=30, src=ict_root, progress=False)
    prep = prepare(data, root / "prep", k=30, cache_dir=cache, progress=False)
    model = root / "model"
    train(prep, model, preset="tiny", epochs=1, seed=0, device="cpu", progress=False, cache_dir=cache,
          log=lambda s: None)
    from spectralmesh.features import BandSpec

    prep3 = prepare(data, root / "prep3", k=30, bands=BandSpec.at_edges([10, 30]), cache_dir=cache, progress=False)
    model3 = root / "model3"  # three bands (issue 22), the closed-form pca preset: seconds
    train(prep3, model3, preset="pca", seed=0, device="cpu", progress=False, cache_dir=cache, log=lambda s: None)
    good = {"data": data, "prep": prep, "model": model, "cache": cache, "prep3": prep3, "model3": model3}
    try:  # the articulated set of data anny (optional extra): 30 hands, their pca model and pose map
        import anny  # noqa: F401
    except ImportError:
        return good
    from spectralmesh.data.articulated import build_anny_dataset
    from spectralmesh.workflows.pose import fit

    hands = build_anny_dataset(root / "hands", part="hand", n=30, seed=2, progress=False)
    hprep = prepare(hands, root / "hand_prep", k=30, cache_dir=cache, progress=False)
    hmodel = root / "hand_model"
    train(hprep, hmodel, preset="pca", seed=0, device="cpu", progress=False, cache_dir=cache, log=lambda s: None)
    fit(hmodel, root / "hand_pose", data=hands, log=lambda s: None)
    return {**good, "hands": hands, "hand_model": hmodel, "hand_pose": root / "hand_pose"}


class World:
    """A scratch folder with copies of the good set (robustness_kit snapshots it and the good set)."""

    def __init__(self, root: Path, good: dict):
        self.root = root
        self.good = good

    def copy(self, what: str, name: str | None = None) -> Path:
        dst = self.root / (name or what)
        shutil.copytree(self.good[what], dst)
        return dst


@pytest.fixture
def world(tmp_path, good, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    return World(tmp_path, good)


@pytest.fixture(scope="session", autouse=True)
def _robustness_doc():
    """With SPECTRALMESH_WRITE_DOCS=1, rewrite docs/robustness.md from the cases run (all must run)."""
    yield
    if os.environ.get("SPECTRALMESH_WRITE_DOCS") == "1":
        from robustness_kit import write_doc

        write_doc()
