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


@pytest.fixture(scope="module")
def scores_g1(multi):
    """The gamma = 1 model's band-swap scores over the first 3 training meshes (computed once: two
    tests read them)."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.prepared import split_names

    model = MeshModel.load(multi["runs"][1.0])
    names = split_names(multi["prep"], "train")[:3]
    return {"model": model, "names": names, "scores": band_swap_scores(model, multi["data"], names)}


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


def test_band_swap_scores(multi, scores_g1):
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores, swap_pairs

    names = scores_g1["names"]
    s0 = band_swap_scores(MeshModel.load(multi["runs"][0.0]), multi["data"], names)
    s1 = scores_g1["scores"]
    assert s0["n"] == 3 and s0["leak_high_to_low"] < 1e-6 and s0["leak_low_to_high"] < 1e-6
    assert s1["leak_high_to_low"] > 1e-4  # gamma = 1: the high code reaches the low band's decoder
    for s in (s0, s1):
        assert s["pairs"] == [[a, b] for a, b in swap_pairs(names)]
        assert s["swap"]["l1_x1e3"] > 0 and s["reconstruct_truth"]["l1_x1e3"] > 0


def test_a_self_swap_scores_as_the_reconstruction(multi):
    """A mesh swapped with itself: the swap is the reconstruction, the truth is the mesh, no detail
    moves (tau undefined) and neither swap moves anything (leaks 0)."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_scores
    from spectralmesh.prepared import split_names

    name = split_names(multi["prep"], "train")[1]
    s = band_swap_scores(MeshModel.load(multi["runs"][1.0]), multi["data"], [name, name])
    assert s["pairs"] == [[name, name]] * 2
    for key in ("l1_x1e3", "dame_x1e2", "dihedral_x1e2"):
        assert s["swap"][key] == s["reconstruct_A"][key] == s["reconstruct_truth"][key] > 0
    assert s["detail_transferred"] is None and s["detail_transferred_per_pair"] == [None, None]
    assert s["leak_high_to_low"] == 0.0 and s["leak_low_to_high"] == 0.0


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


def test_detail_transferred_in_the_scores(multi, scores_g1):
    """The reported tau is <S - R_A, T - A> / ||T - A||^2 of each pair (i, i+1), in the model frame."""
    from spectralmesh.apps.transfer import transfer
    from spectralmesh.eval.swap import swap_truth

    model, names, s = scores_g1["model"], scores_g1["names"], scores_g1["scores"]
    pairs = [(names[0], names[1]), (names[1], names[2]), (names[2], names[0])]
    A, B, T = (model.frame.align(X)[0] for X in swap_truth(multi["data"], pairs))
    moved = (transfer(model, A, B) - model.reconstruct(A)).reshape(3, -1)
    true = (T - A).reshape(3, -1)
    tau = (moved * true).sum(1) / (true * true).sum(1)
    assert np.allclose(s["detail_transferred_per_pair"], tau, rtol=1e-9, atol=1e-12)
    assert s["detail_transferred"] == pytest.approx(tau.mean(), rel=1e-9)
    assert np.all(np.abs(tau) < 5)  # an untrained network: not the truth, but on the scale of the change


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
    # the blind model's high swap moves nothing: no leak from it, and the reverse ratio, whose
    # denominator (the high band's change under the high swap) is 0, is reported as 0, not inf/NaN
    assert blind["leak_high_to_low"] == 0.0 and blind["leak_low_to_high"] == 0.0
    assert blind["leak_low_to_high_p10_p90"] == [0.0, 0.0]
    # the oracle's leaks, by hand: its high swap is the truth T (A's shape, B's detail), its low swap
    # is B's shape with A's detail, its reconstruction is A; ratios of the mean band norms
    from spectralmesh.eval.swap import swap_pairs, swap_truth

    pairs = swap_pairs(names)
    A, _, T = swap_truth(multi["data"], pairs)
    _, _, L = swap_truth(multi["data"], [(b, a) for a, b in pairs])  # B's shape, A's detail
    A, T, L = (model.frame.align(X)[0] for X in (A, T, L))
    eH, eL = model.pipeline.band_energy(T - A), model.pipeline.band_energy(L - A)
    hl = np.sqrt(eH["low"]).mean() / np.sqrt(eL["low"]).mean()
    lh = np.sqrt(eL["high"]).mean() / np.sqrt(eH["high"]).mean()
    assert good["leak_high_to_low"] == pytest.approx(hl, rel=1e-9) and 0 < hl < 1
    assert good["leak_low_to_high"] == pytest.approx(lh, rel=1e-9) and lh > 0
    for key in ("leak_high_to_low", "leak_low_to_high"):
        lo, hi = good[key + "_p10_p90"]
        assert lo <= good[key + "_median"] <= hi


def test_leak_is_a_ratio_of_means():
    from spectralmesh.eval.swap import _leak_summary

    leak = {"norm_low_of_high_swap": np.array([1.0, 1.0]), "norm_low_of_low_swap": np.array([1e-12, 3.0]),
            "norm_high_of_low_swap": np.array([0.0, 0.0]), "norm_high_of_high_swap": np.array([2.0, 2.0]),
            "leak_high_to_low": np.array([1e12, 1 / 3]), "leak_low_to_high": np.array([0.0, 0.0])}
    s = _leak_summary(leak)
    assert np.isclose(s["leak_high_to_low"], 2.0 / 3.0)  # a mean of per-pair ratios would be 5e11
    assert s["leak_low_to_high"] == 0.0


def test_factor_shares_controls():
    """Joint shares: a change equal to one factor's true change scores 1 there and 0 elsewhere, with
    nothing unexplained; no change scores 0; a change orthogonal to every factor is all unexplained;
    a mix of two factors is split between them even where their changes overlap (tau would not)."""
    from spectralmesh.eval.swap import factor_shares

    rng = np.random.default_rng(0)
    A = rng.normal(size=(2, 50, 3))
    d = {g: rng.normal(size=(2, 50, 3)) for g in ("identity", "expression", "detail")}
    d["expression"] = d["expression"] + 0.8 * d["identity"]  # overlapping changes
    T = {g: A + v for g, v in d.items()}
    R = rng.normal(size=A.shape)
    s = factor_shares(R + d["identity"], R, A, T)
    assert np.allclose(s["identity"], 1) and np.allclose(s["expression"], 0, atol=1e-12)
    assert np.allclose(s["detail"], 0, atol=1e-12) and np.allclose(s["unexplained"], 0, atol=1e-12)
    mix = factor_shares(R + 0.3 * d["identity"] + 0.6 * d["expression"], R, A, T)
    assert np.allclose(mix["identity"], 0.3) and np.allclose(mix["expression"], 0.6)
    none = factor_shares(R, R, A, T)
    assert np.allclose(none["identity"], 0) and np.isnan(none["unexplained"]).all()
    # orthogonal to all three: project a random change off their span
    D = np.stack([v.reshape(2, -1) for v in d.values()], axis=2)
    y = rng.normal(size=(2, 150))
    for i in range(2):
        q, _ = np.linalg.qr(D[i])
        y[i] -= q @ (q.T @ y[i])
    o = factor_shares(R + y.reshape(2, 50, 3), R, A, T)
    assert np.allclose(o["identity"], 0, atol=1e-10) and np.allclose(o["unexplained"], 1)


def test_band_swap_matrix(multi, tmp_path):
    """Per band and factor: the top band's tau against the detail truth is band_swap_scores' tau;
    the oracle (true band components) of the low band of k = 30 moves the identity and expression
    (low-passed to 500 eigenvectors of the neutral head: mostly, not all, below 30), the top band
    the detail; a three-band model has a row per band."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.eval.swap import band_swap_matrix, band_swap_scores
    from spectralmesh.features import BandSpec
    from spectralmesh.prepare import prepare
    from spectralmesh.prepared import split_names
    from spectralmesh.train import train

    names = split_names(multi["prep"], "train")[:3]
    model = MeshModel.load(multi["runs"][1.0])
    m = band_swap_matrix(model, multi["data"], names)
    s = band_swap_scores(model, multi["data"], names)
    assert m["bands"] == ["high", "low"] and m["groups"] == ["identity", "expression", "detail"] and m["n"] == 3
    assert m["tau"]["high"]["detail"] == pytest.approx(s["detail_transferred"], rel=1e-9)
    o = m["oracle_share"]
    assert o["low"]["identity"] > 0.6 and o["high"]["detail"] > 0.6
    assert abs(o["high"]["identity"]) < 0.2 and abs(o["low"]["detail"]) < 0.5
    prep3 = prepare(multi["data"], tmp_path / "p3", k=30, bands=BandSpec.at_edges([10, 30]),
                    cache_dir=tmp_path / "cache", progress=False)
    train(prep3, tmp_path / "m3", preset="pca", device="cpu", progress=False, cache_dir=tmp_path / "cache",
          log=lambda s: None)
    m3 = band_swap_matrix(MeshModel.load(tmp_path / "m3"), multi["data"], names)
    assert m3["bands"] == ["high", "mid", "low"] and set(m3["share"]) == set(m3["oracle_share"]) == {"high", "mid", "low"}
    # the bands sum to the identity (eq. 3) and the shares are linear in the change, so the oracle's
    # shares over the bands add up to those of the whole change B - A (the sum of the three factors'
    # changes up to the detail's turn with the normals and each mesh's own alignment: close to 1)
    from spectralmesh.eval.swap import factor_shares, group_truths, swap_pairs

    model3 = MeshModel.load(tmp_path / "m3")
    A, B, T = group_truths(multi["data"], swap_pairs(names))
    Aa, Ba = model3.frame.align(A)[0], model3.frame.align(B)[0]
    whole = factor_shares(Ba, Aa, Aa, {g: model3.frame.align(t)[0] for g, t in T.items()})
    for g in m3["groups"]:
        assert sum(m3["oracle_share"][b][g] for b in m3["bands"]) == pytest.approx(float(np.mean(whole[g])), abs=1e-9)
        assert float(np.mean(whole[g])) == pytest.approx(1.0, abs=0.05)
