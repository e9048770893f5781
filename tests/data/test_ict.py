import json

import numpy as np

from spectralmesh.data.ict import load_modes, sample_faces
from spectralmesh.data.ict_dataset import build_ict_dataset
from spectralmesh.data.meshset import MeshSet
from spectralmesh.data.splits import make_split
from testkit import folder_digest


def test_same_seed_gives_byte_identical_dataset(tmp_path, ict_root):
    a = build_ict_dataset(tmp_path / "a", n=5, seed=3, n_modes=10, src=ict_root, progress=False)
    b = build_ict_dataset(tmp_path / "b", n=5, seed=3, n_modes=10, src=ict_root, progress=False)
    c = build_ict_dataset(tmp_path / "c", n=5, seed=4, n_modes=10, src=ict_root, progress=False)
    assert folder_digest(a) == folder_digest(b) != folder_digest(c)
    man = json.loads((a / "manifest.json").read_text())
    assert man["seed"] == 3 and len(man["weights"]) == 5 and "MIT" in man["licence"]
    ms = MeshSet.from_folder(a)
    assert ms.vertices.shape == (5, 11248, 3)


def test_faces_follow_model(ict_root):
    neutral, deltas, faces = load_modes(ict_root, "head", n_modes=5)
    verts, f2, w = sample_faces(3, seed=1, n_modes=5, src=ict_root)
    expect = neutral + np.einsum("m,mnc->nc", w[1], deltas)
    assert np.allclose(verts[1], expect)
    assert np.array_equal(faces, f2)


def test_split_85_5_10():
    names = [f"m{i}" for i in range(150)]
    s = make_split(names, seed=0)
    assert (len(s["train"]), len(s["val"]), len(s["test"])) == (127, 8, 15)
    assert sorted(s["train"] + s["val"] + s["test"]) == sorted(names)
    assert s == make_split(names, seed=0) and s != make_split(names, seed=1)
