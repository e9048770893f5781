"""prepare + FeaturePipeline: the whole chain features -> to_mesh on real ICT heads (paper 4.1, 4.5)."""
import json
import re

import numpy as np
import pytest
from safetensors.numpy import load_file

from spectralmesh.features import BandSpec, FeaturePipeline
from spectralmesh.prepare import prepare
from spectralmesh.prepared import load_aligned, read_prepared_meta


def test_layout_and_contract(prepared20):
    meta = read_prepared_meta(prepared20)
    assert [b["name"] for b in meta["bands"]] == ["high", "low"]
    assert [b["channels"] for b in meta["bands"]] == [9, 3]
    assert sum(len(v) for v in meta["splits"].values()) == 20
    t = load_file(str(prepared20 / "features.safetensors"))
    n_train = len(meta["splits"]["train"])
    assert t["high/train"].shape == (n_train, 11248, 9) and t["low/train"].shape == (n_train, 11248, 3)
    assert t["high/scale"].shape == (11248, 9) and t["low/offset"].shape == (11248, 3)
    A = t["aligned/train"]
    assert np.abs(A).max() <= 1 + 1e-9


def test_training_features_normalised(prepared20):
    t = load_file(str(prepared20 / "features.safetensors"))
    hi = t["high/train"]
    assert hi.min() >= -1 - 1e-5 and hi.max() <= 1 + 1e-5
    lo = t["low/train"].astype(np.float64)
    # standardised per vertex and coordinate: zero mean, unit std (up to the floor)
    assert np.abs(lo.mean(0)).max() < 1e-4
    sd = lo.std(0)
    assert np.median(sd) == pytest.approx(1.0, abs=1e-3) and sd.max() <= 1 + 1e-3


def test_whole_chain_round_trip(prepared20):
    """features -> to_mesh with the true features: mean abs coordinate error <= 1e-4 (cube units)."""
    pipe = FeaturePipeline.load(prepared20)
    t = load_file(str(prepared20 / "features.safetensors"))
    for split in ("train", "test"):
        A = t[f"aligned/{split}"]
        feats = {b: t[f"{b}/{split}"] for b in pipe.band_names}
        R = pipe.decode(feats)
        err = np.abs(R - A).mean()
        assert err <= 1e-4, f"{split}: {err:.3g}"


def test_high_band_alone_and_projection(prepared20):
    """P_high -> DR -> inverse alone leaves an error that eq. 9's projection and refinement reduce."""
    pipe = FeaturePipeline.load(prepared20)
    A = load_aligned(prepared20, "train")[:5]
    Ph = pipe.split(A)["high"]
    rep = pipe.reps["high"]
    out = {}
    for r in (0, 1):
        rep.config["refine"] = r
        Rh = rep.decode(rep.encode(Ph))
        alone = np.abs(Rh - Ph).mean()
        projected = np.abs(pipe.split(Rh)["high"] - Ph).mean()
        out[r] = (alone, projected)
        assert projected <= alone
    assert out[1][1] < 0.7 * out[0][1]
    print("P_high round trip (alone, after (I-X)) refine=0: %.3g %.3g  refine=1: %.3g %.3g" % (*out[0], *out[1]))


def test_pipeline_save_load_identical(prepared20, tmp_path):
    pipe = FeaturePipeline.load(prepared20)
    pipe.save(tmp_path)
    again = FeaturePipeline.load(tmp_path)
    A = load_aligned(prepared20, "test")
    f1, f2 = pipe.encode(A), again.encode(A)
    for b in f1:
        assert np.array_equal(f1[b], f2[b])


def test_rerun_is_cached(ict_dataset20, prepared20):
    before = (prepared20 / "features.safetensors").stat().st_mtime_ns
    from spectralmesh.features import BandSpec

    out = prepare(ict_dataset20, prepared20, k=500, bands=BandSpec.paper(500), progress=False)
    assert out == prepared20
    assert (prepared20 / "features.safetensors").stat().st_mtime_ns == before  # nothing rewritten
    meta = json.loads((prepared20 / "prepared.json").read_text())
    assert meta["key"] and meta["provenance"]["package"] and meta["frame"]["fitted_on"] == "train"
    assert meta["k_computed"] == 500


def test_single_band_baseline(ict_dataset20, tmp_path):
    out = prepare(ict_dataset20, tmp_path / "single", bands=BandSpec.single("euclidean"), progress=False)
    pipe = FeaturePipeline.load(out)
    A = load_aligned(out, "train")
    assert np.allclose(pipe.decode(pipe.encode(A)), A, atol=1e-6)  # float32 features
    assert not (out / "basis.safetensors").exists()


def test_band_specs_validated():
    from spectralmesh.errors import SpectralMeshError

    with pytest.raises(SpectralMeshError):
        from spectralmesh.geometry.alignment import Frame

        FeaturePipeline([BandSpec("a", "euclidean", 0, 10)], np.zeros((1, 3), int), Frame(np.zeros((3, 3)), 1.0))


def test_default_bands_are_both_standardised_euclidean(tmp_path, ict_dataset20):
    """Issue 20: the default high band is standardised Euclidean (3 channels); the paper's DR is
    BandSpec.paper / `prepare --high dr_norm`."""
    import json

    from spectralmesh.prepare import prepare

    out = prepare(ict_dataset20, tmp_path / "p", k=30, cache_dir=tmp_path / "c", progress=False)
    meta = json.loads((out / "prepared.json").read_text())
    assert [(b["name"], b["representation"], b["channels"]) for b in meta["bands"]] == [
        ("high", "euclidean_std", 3), ("low", "euclidean_std", 3)]


def test_band_names_and_edges():
    assert BandSpec.names_for(2) == ["high", "low"] and BandSpec.names_for(3) == ["high", "mid", "low"]
    assert BandSpec.names_for(5) == ["high", "mid3", "mid2", "mid1", "low"]
    b = BandSpec.at_edges([60, 500], {"high": "dr_norm"})
    assert [(x.name, x.representation, x.k_start, x.k_stop) for x in b] == [
        ("high", "dr_norm", 500, None), ("mid", "euclidean_std", 60, 500), ("low", "euclidean_std", 0, 60)]
    assert BandSpec.at_edges([500]) == BandSpec.default(500)
    for bad in ([], [500, 60], [0, 5], [5, 5]):
        with pytest.raises(Exception, match="ascending"):
            BandSpec.at_edges(bad)
    with pytest.raises(Exception, match="no band 'mid'"):
        BandSpec.at_edges([500], {"mid": "euclidean"})


def test_one_edge_rule_and_errors_that_name_the_file(tmp_path):
    """Issue 29: one band-edge rule (features.check_edges) for every caller, and the band table and
    basis checks name the file they read."""
    from types import SimpleNamespace

    from spectralmesh.errors import SpectralMeshError
    from spectralmesh.features import check_basis_covers, check_bands, check_edges

    assert check_edges([60, 500]) == [60, 500] and check_edges(np.array([3, 7])) == [3, 7]
    for bad in ([], [0, 5], [5, 5], [9, 3], [1.5, 3], [True, 3]):
        with pytest.raises(SpectralMeshError, match=r"^--ks: must be strictly ascending positive"):
            check_edges(bad, "--ks")
    pj = tmp_path / "pipeline.json"
    gap = [BandSpec("high", "euclidean_std", 30, None), BandSpec("mid", "euclidean_std", 12, 30),
           BandSpec("low", "euclidean_std", 0, 10)]
    with pytest.raises(SpectralMeshError, match=rf"^{re.escape(str(pj))}: bands must tile the spectrum"):
        check_bands(gap, pj)
    check_bands(BandSpec.at_edges([10, 30]), pj)  # a good table passes
    basis = SimpleNamespace(U=np.zeros((100, 30)))
    check_basis_covers(BandSpec.at_edges([10, 30]), basis)  # 30 vectors cover the edge 30
    with pytest.raises(SpectralMeshError, match=r"^B: basis has 30 vectors, the band cuts of P need 60$"):
        check_basis_covers(BandSpec.at_edges([10, 60]), basis, "B", "P")


def test_three_bands_prepared_and_round_trip(ict_dataset20, tmp_path):
    """``prepare --bands 20,100``: three bands whose features decode back to the aligned meshes
    (eq. 3: the three band meshes assemble to the input), each band's energy its own eigenvectors'."""
    from spectralmesh.cli import main

    out = tmp_path / "p3"
    assert main(["prepare", str(ict_dataset20), "--bands", "20,100", "--band-repr", "mid=euclidean",
                 "--out", str(out), "--quiet"]) == 0
    meta = read_prepared_meta(out)
    assert [(b["name"], b["representation"], b["k_start"], b["k_stop"]) for b in meta["bands"]] == [
        ("high", "euclidean_std", 100, None), ("mid", "euclidean", 20, 100), ("low", "euclidean_std", 0, 20)]
    pipe = FeaturePipeline.load(out)
    A = load_aligned(out, "test")
    assert np.abs(pipe.decode(pipe.encode(A)) - A).max() < 1e-6
    parts = pipe.split(A)
    coef = pipe.basis.U.T @ (pipe.basis.mass[:, None] * (parts["mid"][0] - pipe.mean))
    assert np.abs(coef[:20]).max() < 1e-8 * np.abs(coef[20:100]).max()  # mid holds eigenvectors 20..99 only


def test_align_fixed_keeps_the_data_frame_and_is_recorded(ict_dataset20, tmp_path, capsys):
    """`prepare --align fixed`: no per-mesh rotation or centroid (geometry.alignment), recorded in
    prepared.json and pipeline.json, loaded back, and a change of --align is a new preparation."""
    from spectralmesh.cli import main
    from spectralmesh.data.meshset import MeshSet

    out = tmp_path / "fixed"
    assert main(["prepare", str(ict_dataset20), "--k", "30", "--align", "fixed", "--out", str(out), "--quiet",
                 "--no-cache"]) == 0
    meta = read_prepared_meta(out)
    assert meta["frame"]["motion"] == "fixed" and meta["provenance"]["align"] == "fixed"
    pipe = FeaturePipeline.load(out)
    assert pipe.frame.motion == "fixed"
    ms = MeshSet.from_folder(ict_dataset20)
    name = meta["splits"]["test"][0]
    V = np.asarray(ms.vertices[ms.names.index(name)], np.float64)
    np.testing.assert_allclose(load_aligned(out, "test")[meta["splits"]["test"].index(name)],
                               (V - pipe.frame.centre) * pipe.frame.scale, atol=1e-5)  # float32 on disk
    capsys.readouterr()
    assert main(["prepare", str(ict_dataset20), "--k", "30", "--out", str(out), "--quiet", "--no-cache"]) == 2
    assert "--overwrite" in capsys.readouterr().err  # another preparation (rigid) is not silently reused
    assert main(["prepare", str(ict_dataset20), "--align", "spin", "--out", str(tmp_path / "x")]) == 2
    assert "--align: invalid choice: 'spin'" in capsys.readouterr().err and not (tmp_path / "x").exists()
    from spectralmesh.errors import SpectralMeshError

    pj = out / "pipeline.json"
    doc = json.loads(pj.read_text())
    for frame, msg in (({**doc["frame"], "motion": "spin"}, "frame motion 'spin'"),
                       ({**doc["frame"], "centre": [0.0, "x", 1.0]}, "a fixed frame needs 'centre'")):
        pj.write_text(json.dumps({**doc, "frame": frame}))
        with pytest.raises(SpectralMeshError, match=msg) as e:
            FeaturePipeline.load(out)
        assert str(pj) in str(e.value)
