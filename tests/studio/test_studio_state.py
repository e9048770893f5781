"""The studio's state and actions without a browser: editing (paper 7.3), blends (eq. 10, 11),
detail transfer, validation of every page value, exports that round-trip with `decode`."""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from spectralmesh.errors import SpectralMeshError
from spectralmesh.studio.directions import SLIDER_RANGE, directions_from_codes
from spectralmesh.studio.state import StudioState


@pytest.fixture()
def state_g0(model_g0, tmp_path):
    return StudioState(model_g0, out=tmp_path / "exports")


def _band_share(st):
    """Share of the change from the start in each band (M-norm energy of its eq. 5 band)."""
    e = st.model.pipeline.band_energy((st.current - st.start)[None])
    e = {b: float(np.asarray(v).ravel()[0]) for b, v in e.items()}
    return {b: v / sum(e.values()) for b, v in e.items()}


def _features(model, codes):
    return model.decode_features({b: np.asarray(v)[None] for b, v in codes.items()})


def test_library_lists_training_test_meshes_and_samples(state_g0, model_g0):
    st = state_g0
    kinds = {st.library[m].kind for m in st.mesh_ids()}
    assert {"train", "test"} <= kinds
    assert st.base_id == "train:0" and st.bands == model_g0.bands
    assert (st.low_band, st.high_band) == ("low", "high") and st.can_transfer
    # the picked mesh's codes are its encoding; the start is their decode (eq. 9)
    entry = st.library["test:0"]
    assert st.pick("test:0")
    enc = model_g0.encode(entry.geometry[None])
    for b in st.bands:
        np.testing.assert_allclose(st.codes[b], enc[b][0], atol=1e-6)
    np.testing.assert_array_equal(st.current, st.start)
    np.testing.assert_allclose(st.current, model_g0.decode({b: v[None] for b, v in st.codes.items()})[0],
                               atol=1e-12, rtol=0)
    mid = st.new_sample()
    assert st.base_id == mid and st.library[mid].kind == "sample" and mid in st.mesh_ids()
    # directions: principal directions of the training codes, orthonormal
    for b in st.bands:
        d = st.directions[b]
        assert 1 <= d.n <= 6 and "training codes" in d.source
        np.testing.assert_allclose(d.vectors @ d.vectors.T, np.eye(d.n), atol=1e-9)


def test_slider_moves_one_coordinate_and_reset_resample(state_g0):
    st = state_g0
    before = {b: v.copy() for b, v in st.codes.items()}
    coords = st.directions["low"].coords(st.codes["low"])
    assert st.set_slider("low", 0, 1.25)
    after = st.directions["low"].coords(st.codes["low"])
    assert after[0] == pytest.approx(1.25, abs=1e-9)
    np.testing.assert_allclose(after[1:], coords[1:], atol=1e-9)
    np.testing.assert_array_equal(st.codes["high"], before["high"])
    assert st.slider_values("low")[0] == pytest.approx(1.25)
    assert st.reset_band("low")
    np.testing.assert_array_equal(st.codes["low"], before["low"])
    assert st.resample_band("high")
    assert not np.array_equal(st.codes["high"], before["high"])
    np.testing.assert_array_equal(st.codes["low"], before["low"])


def test_low_move_leaves_high_features_unchanged_at_gamma0(state_g0, model_g0):
    """Section 5: at gamma = 0 the high decoder never sees the low code, so a low-band edit
    changes the mesh only inside the low band (span of U_k, eq. 9); and vice versa."""
    st, model = state_g0, model_g0
    assert st.gamma == 0.0
    f0 = _features(model, st.codes)
    st.render()
    assert st.set_slider("low", 0, 2.0)
    f1 = _features(model, st.codes)
    np.testing.assert_array_equal(f1["high"], f0["high"])
    assert not np.array_equal(f1["low"], f0["low"])
    d = st.render()
    assert d.reused == ["high"]  # the DR inverse of the unchanged high band was reused
    share = _band_share(st)
    assert np.abs(st.current - st.start).max() > 1e-4
    assert share["high"] < 1e-8 and share["low"] > 1 - 1e-8
    # a high-band edit changes only the high band
    assert st.reset_band("low")
    assert st.set_slider("high", 0, -2.0)
    f2 = _features(model, st.codes)
    np.testing.assert_array_equal(f2["low"], f0["low"])
    share = _band_share(st)
    assert share["low"] < 1e-8 and share["high"] > 1 - 1e-8


def test_gamma1_conditioning_moves_the_other_band(model_g1, tmp_path):
    st = StudioState(model_g1, out=tmp_path)
    f0 = _features(model_g1, st.codes)
    assert st.set_slider("low", 0, 2.0)
    f1 = _features(model_g1, st.codes)
    assert not np.array_equal(f1["high"], f0["high"])  # the high decoder is conditioned on Z_low


def test_blend_eq10_transfer_and_vertex_lerp_eq11(state_g0):
    from spectralmesh.apps.interpolate import interpolate_codes

    st = state_g0
    ca = {b: v[None] for b, v in st.library["train:1"].codes.items()}
    cb = {b: v[None] for b, v in st.library["train:2"].codes.items()}
    assert st.set_blend(a="train:1", b="train:2", alpha=0.3, beta=0.8)
    ref = interpolate_codes(ca, cb, {"high": 0.3, "low": 0.8})
    for b in st.bands:
        np.testing.assert_allclose(st.codes[b], ref[b][0], atol=1e-12)
    assert st.base_id == "train:1"
    assert st.set_blend(alpha=1.0)  # keeps A, B and beta
    np.testing.assert_allclose(st.codes["high"], cb["high"][0], atol=1e-12)
    assert st.transfer()  # A's low band with B's high band
    np.testing.assert_array_equal(st.codes["low"], ca["low"][0])
    np.testing.assert_array_equal(st.codes["high"], cb["high"][0])
    pa, pb = st.library["train:1"].geometry, st.library["train:2"].geometry
    np.testing.assert_allclose(st.vertex_lerp(0.25), pa + 0.25 * (pb - pa), atol=1e-12)
    # at gamma 0 the transfer's high band is B's decoded high band: same features as B
    f = _features(st.model, st.codes)
    np.testing.assert_array_equal(f["high"], _features(st.model, st.library["train:2"].codes)["high"])


def test_three_band_blend_has_a_weight_per_middle_band(three_band, tmp_path):
    """A three-band model: one slider group per band (directions of every band); alpha weights the top
    band, beta the lowest, the middle band its own weight; transfer takes only the top band."""
    st = StudioState(three_band["model"], prepared=three_band["prep"], out=tmp_path / "exports", n_directions=3)
    assert st.bands == ["high", "mid", "low"] and set(st.directions) == {"high", "mid", "low"}
    assert st.mid_weights == {"mid": 0.0} and (st.low_band, st.high_band) == ("low", "high")
    ca, cb = st.library["train:1"].codes, st.library["train:2"].codes
    assert st.set_blend(a="train:1", b="train:2", alpha=0.0, beta=0.0, weights={"mid": 1.0})
    np.testing.assert_array_equal(st.codes["mid"], cb["mid"])
    np.testing.assert_array_equal(st.codes["low"], ca["low"])
    np.testing.assert_array_equal(st.codes["high"], ca["high"])
    assert st.set_blend(alpha=0.5)  # keeps the mid weight
    np.testing.assert_array_equal(st.codes["mid"], cb["mid"])
    np.testing.assert_allclose(st.codes["high"], 0.5 * (ca["high"] + cb["high"]), atol=1e-12)
    for bad in ({"low": 0.5}, {"nope": 0.5}, {"mid": 1.5}, {"mid": float("nan")}, ["mid"], {"mid": "1"}):
        before = {b: v.copy() for b, v in st.codes.items()}
        assert not st.set_blend(weights=bad)
        assert all(np.array_equal(before[b], st.codes[b]) for b in st.bands) and st.mid_weights == {"mid": 1.0}
    assert st.transfer()
    assert st.mid_weights == {"mid": 0.0}
    np.testing.assert_array_equal(st.codes["mid"], ca["mid"])
    np.testing.assert_array_equal(st.codes["high"], cb["high"])
    assert st.pick("train:3") and st.mid_weights == {"mid": 0.0}


BAD_NUMBERS = [float("nan"), float("inf"), -float("inf"), 1e308, SLIDER_RANGE + 0.01, "1.0", None, True, [],
               {"v": 1}, "x" * 1_000_000, object(), np.array([1.0, 2.0])]
BAD_IDS = ["nope", "", None, 3, 1.5, float("nan"), ["train:0"], "train:0" * 1000, "x" * 1_000_000, "../../etc"]


def test_bad_page_values_are_ignored_with_one_logged_line(state_g0, caplog):
    st = state_g0
    snap = {b: v.copy() for b, v in st.codes.items()}
    base, blend = st.base_id, (st.blend_a, st.blend_b, st.alpha, st.beta)
    calls = []
    for v in BAD_NUMBERS:
        calls += [lambda v=v: st.set_slider("low", 0, v), lambda v=v: st.set_slider("high", v, 0.5),
                  lambda v=v: st.vertex_lerp(v)]
        if v is not None:  # None means "keep" for set_blend's keywords
            calls += [lambda v=v: st.set_blend(alpha=v), lambda v=v: st.set_blend(beta=v)]
    for v in BAD_IDS:
        calls += [lambda v=v: st.pick(v), lambda v=v: st.set_slider(v, 0, 0.5), lambda v=v: st.resample_band(v),
                  lambda v=v: st.reset_band(v), lambda v=v: st.export_mesh(v),
                  lambda v=v: st.set_slider("low", 99, 0.5)]
        if v is not None:
            calls += [lambda v=v: st.set_blend(a=v), lambda v=v: st.set_blend(b=v)]
    for i, call in enumerate(calls):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
            out = call()
        assert out is False or out is None, i
        lines = [r for r in caplog.records if r.name == "spectralmesh.studio"]
        assert len(lines) == 1, (i, [r.getMessage() for r in lines])
        assert len(lines[0].getMessage()) < 300  # a huge value is never logged whole
    for b in st.bands:
        np.testing.assert_array_equal(st.codes[b], snap[b])
    assert st.base_id == base and (st.blend_a, st.blend_b, st.alpha, st.beta) == blend
    assert not st.exports


def test_bad_export_names_and_unique_names(state_g0, tmp_path):
    st = state_g0
    for bad in ["../evil", "a/b", ".hidden", "x" * 300, "\x00", 5, ["a"]]:
        assert st.export_mesh("ply", bad) is None
        assert st.export_codes(bad) is None
    assert not st.out.exists() or not any(st.out.iterdir())
    p1 = st.export_mesh("obj", "face")
    p2 = st.export_mesh("obj", "face")
    p3 = st.export_mesh("ply", "face.ply")
    assert (p1.name, p2.name, p3.name) == ("face.obj", "face_2.obj", "face.ply")
    st.overwrite = True
    assert st.export_mesh("obj", "face").name == "face.obj"


def _decode_cli(run, codes_path, out):
    from spectralmesh.cli import main

    assert main(["decode", "--model", str(run), str(codes_path), "--out", str(out)]) == 0


def test_exports_round_trip_with_decode(state_g0, tiny_models, tmp_path):
    """Export mesh + codes; `spectralmesh decode` of the codes gives the exported mesh."""
    from spectralmesh.apps.codes_io import load_codes
    from spectralmesh.io import read_mesh

    st = state_g0
    assert st.set_slider("low", 1, -1.5) and st.set_slider("high", 0, 1.0)
    mesh = st.export_mesh("ply", "edit")
    codes = st.export_codes("edit")
    c, names = load_codes(codes)
    assert names == ["edit"]
    for b in st.bands:
        np.testing.assert_allclose(c[b][0], st.codes[b], atol=0)
    _decode_cli(tiny_models["runs"][0.0], codes, tmp_path / "dec")
    got = read_mesh(tmp_path / "dec" / "edit.ply").vertices
    exp = read_mesh(mesh).vertices
    np.testing.assert_allclose(got, exp, atol=1e-5 * np.abs(exp).max())
    X, _ = st.export_frame(st.current)
    np.testing.assert_allclose(exp, X, atol=1e-5 * np.abs(exp).max())


def test_input_file_in_its_own_pose_round_trips(model_g0, tiny_models, tmp_path):
    """A mesh given as a file (other pose and position) is edited and exported in its own frame."""
    from spectralmesh.cli.studio import read_inputs
    from spectralmesh.io import read_mesh, write_mesh

    model = model_g0
    st0 = StudioState(model, out=tmp_path / "x")
    A = st0.library["test:0"].geometry
    th = 0.4
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    P = (A / model.pipeline.scale) @ R.T + np.array([10.0, -3.0, 2.0])
    write_mesh(tmp_path / "posed.ply", P, model.faces)
    meshes, codes = read_inputs([tmp_path / "posed.ply"], model)
    st = StudioState(model, meshes, codes, out=tmp_path / "exports")
    assert st.base_id == "input:0" and st.label("input:0") == "file posed"
    # the start is the reconstruction, shown in the model frame, near the file's geometry
    assert st.set_slider("low", 0, 1.0)
    mesh = st.export_mesh("obj")
    exp = read_mesh(mesh).vertices
    np.testing.assert_allclose(exp, model.unalign(st.current[None], st.library["input:0"].pose)[0],
                               atol=1e-5 * np.abs(exp).max())
    assert np.linalg.norm(exp.mean(axis=0) - P.mean(axis=0)) < 0.1 * np.ptp(P, axis=0).max()
    codes_path = st.export_codes()
    _decode_cli(tiny_models["runs"][0.0], codes_path, tmp_path / "dec")
    got = read_mesh(tmp_path / "dec" / f"{codes_path.stem}.ply").vertices
    np.testing.assert_allclose(got, exp, atol=1e-5 * np.abs(exp).max())
    # the exported codes open in the studio again (codes files are inputs too)
    meshes2, codes2 = read_inputs([codes_path], model)
    st2 = StudioState(model, meshes2, codes2, prepared=None, out=tmp_path / "e2")
    np.testing.assert_allclose(st2.current, st.current, atol=1e-9)


def test_inputs_checked_against_the_model(model_g0, tmp_path):
    from spectralmesh.cli.studio import read_inputs
    from spectralmesh.io import write_mesh

    model = model_g0
    V, F = model.pipeline.mean, model.faces
    write_mesh(tmp_path / "small.ply", V[:-1], F[F.max(axis=1) < len(V) - 1])
    with pytest.raises(SpectralMeshError, match="vertices, the model expects"):
        read_inputs([tmp_path / "small.ply"], model)
    write_mesh(tmp_path / "faces.ply", V, F[:, ::-1])
    with pytest.raises(SpectralMeshError, match="face table"):
        read_inputs([tmp_path / "faces.ply"], model)
    (tmp_path / "bad.json").write_text('{"format": "spectralmesh-codes", "bands": {"low": [[1, 2]]}}')
    with pytest.raises(SpectralMeshError, match=r"bad\.json: no codes for band"):
        read_inputs([tmp_path / "bad.json"], model)
    zeros = {b: [[0.0] * model.code_size(b)] for b in model.bands}
    (tmp_path / "extra.json").write_text(json.dumps({"format": "spectralmesh-codes", "bands": {**zeros, "mid": [[1.0]]}}))
    with pytest.raises(SpectralMeshError, match=r"extra\.json: band 'mid' is not a band of the model"):
        read_inputs([tmp_path / "extra.json"], model)


def test_without_prepared_directory(model_g0, tmp_path):
    st = StudioState(model_g0, prepared=tmp_path / "gone", out=tmp_path)
    assert {e.kind for e in st.library.values()} == {"sample"}
    assert st.notes
    assert all(d.n >= 1 for d in st.directions.values())
    assert st.set_slider("low", 0, 0.5) and st.render().vertices.shape == (model_g0.n_vertices, 3)


def test_directions_helpers():
    rng = np.random.default_rng(0)
    codes = rng.standard_normal((40, 5)) * np.array([5.0, 3.0, 1.0, 0.5, 0.1])
    d = directions_from_codes(codes, 3, "t")
    assert d.n == 3 and np.all(np.diff(d.std) <= 0)
    z = codes[0]
    z2 = d.moved(z, 1, 0.7)
    assert d.coords(z2)[1] == pytest.approx(0.7)
    np.testing.assert_allclose(d.coords(z2)[[0, 2]], d.coords(z)[[0, 2]], atol=1e-12)
    assert directions_from_codes(codes[:1], 3, "t") is None
