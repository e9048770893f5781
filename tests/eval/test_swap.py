"""Band swaps against the generator's ground truth (issue 12, item 2)."""
import numpy as np
import pytest


@pytest.fixture(scope="module")
def multi(tmp_path_factory, ict_root):
    from spectralmesh.data.ict_multi import build_ict_multi_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train

    root = tmp_path_factory.mktemp("swap")
    data = build_ict_multi_dataset(root / "data", n=8, seed=3, src=ict_root, progress=False)
    prep = prepare(data, root / "prep", k=30, cache_dir=root / "cache", progress=False)
    runs = {}
    for g in (0.0, 1.0):
        runs[g] = root / f"m{g:g}"
        train(prep, runs[g], preset="tiny", gamma=g, epochs=1, device="cpu", progress=False, cache_dir=root / "cache",
              log=lambda s: None)
    return {"data": data, "prep": prep, "runs": runs}


def test_truth_of_a_self_swap_is_the_mesh(multi):
    from spectralmesh.eval.swap import swap_truth
    from spectralmesh.io import read_mesh

    A, B, T = swap_truth(multi["data"], [("ictmulti_head_0002", "ictmulti_head_0002"),
                                         ("ictmulti_head_0002", "ictmulti_head_0005")])
    file = read_mesh(multi["data"] / "ictmulti_head_0002.ply").vertices
    assert np.abs(A[0] - file).max() < 1e-9 and np.abs(T[0] - file).max() < 1e-9
    # another mesh's detail: the truth differs from A only by detail (sub-millimetre, here in cm)
    d = np.linalg.norm(T[1] - A[1], axis=1)
    assert 0 < d.max() < 0.3


def test_band_swap_scores(multi):
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.prepared import split_names

    names = split_names(multi["prep"], "train")[:3]
    s0 = band_swap_scores(MeshModel.load(multi["runs"][0.0]), multi["data"], names)
    s1 = band_swap_scores(MeshModel.load(multi["runs"][1.0]), multi["data"], names)
    assert s0["n"] == 3 and s0["leak_high_to_low"] < 1e-6 and s0["leak_low_to_high"] < 1e-6
    for s in (s0, s1):
        assert s["swap"]["l1_x1e3"] > 0 and s["reconstruct_truth"]["l1_x1e3"] > 0


def test_detail_transferred_on_hand_cases():
    from spectralmesh.eval.swap import detail_transferred

    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 10, 3))
    T = A + rng.normal(scale=0.01, size=A.shape)
    R = A + rng.normal(scale=0.1, size=A.shape)  # the model's reconstruction of A, with its own error
    d = T - A
    S = np.stack([R[0] + d[0], R[1], R[2] - d[2], R[3] + 0.5 * d[3]])
    tau = detail_transferred(S, R, A, T)
    assert np.allclose(tau, [1.0, 0.0, -1.0, 0.5])
    # a change orthogonal to the true one transfers nothing
    o = rng.normal(size=(10, 3))
    o -= (o * d[0]).sum() / (d[0] * d[0]).sum() * d[0]
    assert abs(detail_transferred(R[:1] + o, R[:1], A[:1], T[:1])[0]) < 1e-12
    # identical detail: undefined
    assert np.isnan(detail_transferred(S[:1], R[:1], A[:1], A[:1])[0])


def test_detail_transferred_in_the_scores(multi):
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.prepared import split_names

    names = split_names(multi["prep"], "train")[:3]
    s = band_swap_scores(MeshModel.load(multi["runs"][1.0]), multi["data"], names)
    assert np.isfinite(s["detail_transferred"])
