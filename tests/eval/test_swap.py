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


class _Oracle:
    """A stand-in model that knows the generator: its code of a mesh is the mesh's index (shape
    from the low code, detail from the high code), its decoder synthesises that combination and
    aligns it like any mesh. ``use_high=False``: a model that ignores the high code."""

    def __init__(self, model, dataset, use_high=True):
        from spectralmesh.data.ict_multi import load_factors, read_manifest

        self._m, self.use_high = model, use_high
        self.frame, self.faces, self.pipeline, self.bands = model.frame, model.faces, model.pipeline, model.bands
        self._factors = load_factors(dataset)
        self._region = read_manifest(dataset).get("region", "head")
        self._all = self._make(np.arange(self._factors.identity.shape[0]), np.arange(self._factors.identity.shape[0]))

    def _make(self, low, high):
        from spectralmesh.data.ict_multi import swap_detail, synthesize

        P, _ = synthesize(swap_detail(self._factors, np.asarray(low), np.asarray(high)), region=self._region)
        return self.frame.align(P)[0]

    def _check_vertices(self, A):
        return np.asarray(A, dtype=np.float64)

    def encode(self, A):
        d = ((A[:, None] - self._all[None]) ** 2).sum(axis=(2, 3))
        i = d.argmin(1).astype(np.float64)[:, None]
        return {"low": i, "high": i.copy()}

    def decode(self, codes):
        low = codes["low"][:, 0].astype(int)
        return self._make(low, codes["high"][:, 0].astype(int) if self.use_high else low)

    def reconstruct(self, A):
        return self.decode(self.encode(A))


def test_tau_positive_and_negative_controls_through_band_swap_scores(multi):
    """The metric itself: a swap that returns the truth scores tau = 1, one that ignores the high
    code scores 0 (both through band_swap_scores, so the alignment and pairing are exercised)."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.prepared import split_names

    model = MeshModel.load(multi["runs"][1.0])
    names = split_names(multi["prep"], "train")[:4]
    good = band_swap_scores(_Oracle(model, multi["data"]), multi["data"], names)
    assert abs(good["detail_transferred"] - 1.0) < 1e-9
    assert all(abs(t - 1.0) < 1e-9 for t in good["detail_transferred_per_pair"])
    assert good["swap"]["l1_x1e3"] < 1e-9  # the swap is the truth
    blind = band_swap_scores(_Oracle(model, multi["data"], use_high=False), multi["data"], names)
    assert abs(blind["detail_transferred"]) < 1e-12
    assert blind["leak_low_to_high"] == 0.0 or blind["leak_low_to_high"] > 0  # defined, no division by zero
    # leaks are ratios of means with the median and spread beside them
    for key in ("leak_high_to_low", "leak_low_to_high"):
        assert np.isfinite(good[key]) and len(good[key + "_p10_p90"]) == 2


def test_leak_is_a_ratio_of_means():
    from spectralmesh.eval.swap import _leak_summary

    leak = {"norm_low_of_high_swap": np.array([1.0, 1.0]), "norm_low_of_low_swap": np.array([1e-12, 3.0]),
            "norm_high_of_low_swap": np.array([0.0, 0.0]), "norm_high_of_high_swap": np.array([2.0, 2.0]),
            "leak_high_to_low": np.array([1e12, 1 / 3]), "leak_low_to_high": np.array([0.0, 0.0])}
    s = _leak_summary(leak)
    assert np.isclose(s["leak_high_to_low"], 2.0 / 3.0)  # a mean of per-pair ratios would be 5e11
    assert s["leak_low_to_high"] == 0.0
