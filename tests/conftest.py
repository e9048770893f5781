"""Shared fixtures: the ICT-FaceKit data (read from ../shared, never copied into the repo)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from spectralmesh.data.ict import default_source


def _ict_root() -> Path | None:
    p = default_source()
    return p if (p / "FaceXModel" / "generic_neutral_mesh.obj").is_file() else None


ICT_ROOT = _ict_root()

# anny's processed assets (about 1.4 GB, two minutes to build) are shared by every test, also those
# that point SPECTRALMESH_CACHE at a scratch folder: pin anny's cache to the one of the real environment
if "ANNY_CACHE_DIR" not in os.environ:
    from spectralmesh.data.anny_rig import anny_cache_dir

    os.environ["ANNY_CACHE_DIR"] = str(anny_cache_dir())
requires_ict = pytest.mark.skipif(
    ICT_ROOT is None,
    reason="ICT-FaceKit data not found: set SPECTRALMESH_ICT or place it at ../shared/ict-facekit",
)


@pytest.fixture(scope="session")
def ict_root() -> Path:
    if ICT_ROOT is None:
        pytest.skip("ICT-FaceKit data not found: set SPECTRALMESH_ICT or place it at ../shared/ict-facekit")
    return ICT_ROOT


@pytest.fixture(scope="session")
def ict_head(ict_root):
    """Neutral ICT head region: (V (11248,3), F (22288,3))."""
    from spectralmesh.data.ict import load_template

    return load_template(ict_root, "head")


@pytest.fixture(scope="session")
def ict_faces20(ict_root):
    """20 random ICT heads (all 100 modes, seed 0): (verts (20,N,3), faces, weights)."""
    from spectralmesh.data.ict import sample_faces

    return sample_faces(20, seed=0, region="head", src=ict_root)


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory, ict_root):
    """10 ICT heads (11,248 vertices), prepared (k = 50), and two tiny models (gamma 0 and 1,
    2 epochs): what the inference, application and studio tests work on."""
    from spectralmesh.data.ict_dataset import build_ict_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train

    root = tmp_path_factory.mktemp("tiny_models")
    data = build_ict_dataset(root / "data", n=10, seed=1, n_modes=40, src=ict_root, progress=False)
    prep = prepare(data, root / "prep", k=50, cache_dir=root / "cache", progress=False)
    runs = {}
    for g in (0.0, 1.0):
        run = root / f"model_g{g:g}"
        train(prep, run, preset="tiny", gamma=g, epochs=2, seed=0, device="cpu", progress=False, log=lambda s: None)
        runs[g] = run
    return {"root": root, "data": data, "prep": prep, "runs": runs}


@pytest.fixture(scope="session")
def model_g0(tiny_models):
    """The tiny gamma = 0 model of ``tiny_models``, loaded once."""
    from spectralmesh.apps.model import MeshModel

    return MeshModel.load(tiny_models["runs"][0.0])


@pytest.fixture(scope="session")
def model_g1(tiny_models):
    """The tiny gamma = 1 model of ``tiny_models``, loaded once."""
    from spectralmesh.apps.model import MeshModel

    return MeshModel.load(tiny_models["runs"][1.0])


@pytest.fixture(scope="session")
def three_band(tmp_path_factory, tiny_models):
    """tiny_models' data prepared as three bands (edges 10, 50: low, mid, high) and the closed-form
    pca model on it (seconds): what the n-band application and studio tests work on."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.features import BandSpec
    from spectralmesh.prepare import prepare
    from spectralmesh.prepared import load_aligned
    from spectralmesh.train import train

    root = tmp_path_factory.mktemp("three")
    prep = prepare(tiny_models["data"], root / "prep", k=50, bands=BandSpec.at_edges([10, 50]),
                   cache_dir=tiny_models["root"] / "cache", progress=False)
    train(prep, root / "m", preset="pca", device="cpu", progress=False, log=lambda s: None)
    return {"root": root, "prep": prep, "model": MeshModel.load(root / "m"), "A": load_aligned(prep, "train")[:2],
            "data": tiny_models["data"]}


def _anny_missing() -> str | None:
    try:
        import anny  # noqa: F401
    except ImportError:
        return "anny not installed: pip install 'spectralmesh[anny]' (the test extras include it)"
    return None


requires_anny = pytest.mark.skipif(_anny_missing() is not None, reason=str(_anny_missing()))


@pytest.fixture(scope="session")
def anny_hands(tmp_path_factory):
    """60 posed hands of ``data anny`` (seed 0), prepared (k = 40), the closed-form model on them
    and its ridge pose map on the local features: what the articulated-shape tests work on (seconds; the anny rig
    builds in about a second once its caches exist, two minutes the first time on a machine)."""
    why = _anny_missing()
    if why:
        pytest.skip(why)
    from spectralmesh.data.articulated import build_anny_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train
    from spectralmesh.workflows.pose import fit

    root = tmp_path_factory.mktemp("anny_hands")
    data = build_anny_dataset(root / "hands", part="hand", n=60, seed=0, progress=False)
    prep = prepare(data, root / "prep", k=40, cache_dir=root / "cache", progress=False)
    model = root / "model"
    train(prep, model, preset="pca", device="cpu", progress=False, cache_dir=root / "cache", log=lambda s: None)
    pose = root / "pose"
    fit(model, pose, data=data, log=lambda s: None)  # a rigid frame: the local features (auto)
    return {"root": root, "data": data, "prep": prep, "model": model, "pose": pose}
