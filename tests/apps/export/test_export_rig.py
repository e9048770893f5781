"""The blend-shape rig (issue 30): exact for the closed-form model (equal to `spectralmesh decode`),
a measured linearisation for a network model and for the normalised DR, weights in sigma units,
shapes of given codes, a subset of bands; the glTF file read back by an independent reader."""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest


@pytest.fixture(scope="module")
def pca3(three_band):
    """The three-band closed-form model (tests/conftest.py) and its full rig."""
    from spectralmesh.apps.export import build_rig

    m = three_band["model"]
    return {"model": m, "rig": build_rig(m), "run": three_band["root"] / "m", **three_band}


def _decode_data_units(model, codes):
    return model.to_data_units(model.decode(codes))


def test_closed_form_rig_is_the_model(pca3):
    m, rig = pca3["model"], pca3["rig"]
    sizes = m.code_sizes()
    assert rig.names == [f"{b}_{j:02d}" for b in ["high", "mid", "low"] for j in range(sizes[b])]
    assert rig.info["exact"] and rig.info["source"] == "linear-path" and rig.info["closed_form"]
    assert all(r["exact"] for r in rig.info["bands"].values())
    rng = np.random.default_rng(3)
    W = rng.uniform(-3, 3, (4, rig.n_targets))
    want = _decode_data_units(m, rig.codes_of(W))
    got = rig.evaluate(W)
    size = np.ptp(want, axis=1).max()
    assert np.abs(got - want).max() < 1e-6 * size  # float32 rounding of the features
    assert np.allclose(rig.base, _decode_data_units(m, rig.codes_of(np.zeros((1, rig.n_targets))))[0], atol=1e-9)
    # the base is the model's mean shape in data units (the pca model's mean code decodes to the mean)
    assert np.abs(rig.base - m.to_data_units(m.frame.mean[None])[0]).max() < 1e-5 * size


def test_weights_are_sigma_units(pca3):
    """weights_of the training codes have mean 0 and standard deviation 1 per used element (the
    studio's slider unit), and codes_of inverts weights_of."""
    m, rig = pca3["model"], pca3["rig"]
    codes = m.encode(pca3["A"])  # two training meshes
    from spectralmesh.prepared import load_aligned

    train = m.encode(load_aligned(pca3["prep"], "train"))
    W = rig.weights_of(train)
    used = np.array([rig.sigma[b][j] > 0 for b, j in zip(rig.band_of, rig.index_of)])
    assert used.any() and not used.all()  # 8 training meshes: 7 principal components per band
    assert np.allclose(W[:, used].mean(0), 0, atol=1e-4) and np.allclose(W[:, used].std(0, ddof=1), 1, atol=1e-3)
    assert np.all(W[:, ~used] == 0)
    back = rig.codes_of(rig.weights_of(codes))
    for b in m.bands:
        keep = rig.sigma[b] > 0
        assert np.allclose(back[b][:, keep], codes[b][:, keep], atol=1e-9)


def test_rig_equals_the_decode_command(pca3, tmp_path):
    """What `spectralmesh decode` writes for codes mean + sigma * w (a codes file without poses:
    the training data's units) is the rig at w."""
    from spectralmesh.apps.codes_io import save_codes
    from spectralmesh.cli import main
    from spectralmesh.io import read_mesh

    rig = pca3["rig"]
    W = np.zeros((2, rig.n_targets))
    W[0, rig.names.index("low_00")], W[0, rig.names.index("high_03")] = 1.0, -0.7
    W[1, rig.names.index("mid_02")] = 2.5
    save_codes(tmp_path / "c.json", rig.codes_of(W), ["a", "b"])
    assert main(["decode", "--model", str(pca3["run"]), str(tmp_path / "c.json"), "--out", str(tmp_path / "d")]) == 0
    for i, n in enumerate(["a", "b"]):
        V = read_mesh(tmp_path / "d" / f"{n}.ply").vertices
        assert np.abs(V - rig.evaluate(W[i])).max() < 1e-6 * np.ptp(V, axis=0).max()


def test_network_rig_is_a_measured_linearisation(model_g1, tiny_models):
    """The tiny network (no linear path): the whole decoder linearised at the mean. It is not the
    model (a negative control for the exactness checks), and the measured distance is what an
    independent scoring of the rig against the model's reconstructions gives."""
    from spectralmesh.apps.export import build_rig
    from spectralmesh.metrics import l1_error
    from spectralmesh.prepared import load_aligned
    from spectralmesh.workflows.export import measure_rig

    rig = build_rig(model_g1, bands=["low"])  # one band: the tiny network decodes slowly
    assert rig.info["source"] == "decoder" and not rig.info["exact"] and not rig.info["closed_form"]
    assert not rig.info["bands"]["low"]["exact"]
    meas = measure_rig(model_g1, rig, splits=("test",))
    A = load_aligned(tiny_models["prep"], "test")
    codes = model_g1.encode(A)
    mine = model_g1.decode(codes)
    rig_cube = rig.evaluate(rig.weights_of(codes)) * model_g1.frame.scale + model_g1.frame.mean.mean(0)
    want = float(np.mean(np.atleast_1d(l1_error(rig_cube, mine)))) * 1e3
    assert meas["test"]["n"] == len(A) and meas["test"]["rig_vs_model"]["l1_x1e3"] == pytest.approx(want, rel=1e-6)
    assert want > 1e-3  # well above float32 rounding: the network is not linear
    from spectralmesh.apps.reconstruct import reconstruct

    assert meas["test"]["model_vs_meshes"]["l1_x1e3"] == pytest.approx(float(reconstruct(model_g1, A, aligned=True).l1.mean()) * 1e3, rel=1e-6)
    with pytest.raises(Exception, match="no linear path"):
        build_rig(model_g1, source="linear-path")


def test_closed_form_measure_is_float_rounding(pca3):
    from spectralmesh.workflows.export import measure_rig

    meas = measure_rig(pca3["model"], pca3["rig"])
    for split in ("train", "test"):
        r = meas[split]["rig_vs_model"]
        assert r["l1_x1e3"] < 1e-5 and r["dame_x1e2"] < 1e-3, r
    # the test meshes are not in the model's span: the model is far from them, the rig is not far from the model
    assert meas["test"]["model_vs_meshes"]["l1_x1e3"] > 1e4 * meas["test"]["rig_vs_model"]["l1_x1e3"]


def test_bands_subset_and_codes_targets(pca3):
    from spectralmesh.apps.export import build_rig

    m = pca3["model"]
    rig = build_rig(m, bands=["low", "high"])
    assert [n.split("_")[0] for n in rig.names] == ["high"] * 32 + ["low"] * 32  # the model's order
    with pytest.raises(Exception, match="no band 'foo'"):
        build_rig(m, bands=["foo"])
    with pytest.raises(Exception, match="named twice"):
        build_rig(m, bands=["low", "low"])
    codes = m.encode(pca3["A"])
    r = build_rig(m, bands=["low"], codes=codes, code_names=["first", "low_00"])
    assert r.names[:32] == rig.names[32:] and r.names[-2:] == ["first", "low_00_2"]  # a name clash gets _2
    assert r.band_of[-2:] == ["codes", "codes"]
    W = np.zeros(r.n_targets)
    W[-1] = 1.0
    want = _decode_data_units(m, {b: v[1:] for b, v in codes.items()})[0]
    assert np.abs(r.evaluate(W) - want).max() < 1e-7 * np.ptp(want, 0).max()  # the model's own decode of it (float32, batch of 1 vs 2)
    held = r.evaluate(np.zeros(r.n_targets))  # bands without shapes stay at their mean
    assert np.array_equal(held, r.base) and np.allclose(r.base, rig.base)


def _read_glb(path):
    """An independent reader of a .glb (the glTF 2.0 specification's layout, with struct and json only)."""
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON"
    doc = json.loads(data[20:20 + jlen])
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert btype == b"BIN\0"
    blob = data[28 + jlen:28 + jlen + blen]

    def accessor(i):
        a = doc["accessors"][i]
        v = doc["bufferViews"][a["bufferView"]]
        dt = {5126: np.float32, 5125: np.uint32}[a["componentType"]]
        width = {"SCALAR": 1, "VEC3": 3}[a["type"]]
        arr = np.frombuffer(blob, dt, a["count"] * width, v.get("byteOffset", 0) + a.get("byteOffset", 0))
        return arr.reshape(a["count"], width) if width > 1 else arr, a

    return doc, accessor


def test_glb_read_back_independently(pca3, tmp_path, capsys):
    """The command writes a .glb whose every morph target, name, normal and min/max an independent
    reader finds as the rig holds them; the metadata says what the rig is and what was measured."""
    from spectralmesh.cli import main

    out = tmp_path / "rig.glb"
    assert main(["export", "--model", str(pca3["run"]), "--out", str(out), "--json", str(tmp_path / "rig.json")]) == 0
    said = capsys.readouterr().out
    assert "the rig is the model" in said and "rig vs the model's reconstructions" in said
    doc, acc = _read_glb(out)
    rig = pca3["rig"]
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["meshes"][0]["extras"]["targetNames"] == rig.names and len(prim["targets"]) == rig.n_targets
    assert doc["meshes"][0]["weights"] == [0.0] * rig.n_targets
    V, a = acc(prim["attributes"]["POSITION"])
    assert np.abs(V - rig.base).max() < 1e-5 and np.allclose(a["min"], V.min(0)) and np.allclose(a["max"], V.max(0))
    I, _ = acc(prim["indices"])
    assert np.array_equal(I.reshape(-1, 3), rig.faces)
    N, _ = acc(prim["attributes"]["NORMAL"])
    assert np.allclose(np.linalg.norm(N, axis=1), 1, atol=1e-5)
    for t in (0, 40, rig.n_targets - 1):
        D, a = acc(prim["targets"][t]["POSITION"])
        assert np.abs(D - rig.deltas[t]).max() < 1e-6 and np.allclose(a["max"], D.max(0))
    meta = doc["asset"]["extras"]["spectralmesh"]
    assert meta["format"] == "spectralmesh-rig" and meta["rig"]["exact"] and meta["targets"] == rig.names
    assert np.allclose(meta["code_sigma"]["low"], rig.sigma["low"])
    assert meta["measured"]["test"]["rig_vs_model"]["l1_x1e3"] < 1e-5
    side = json.loads((tmp_path / "rig.json").read_text())
    assert side.pop("file") == str(out) and side == meta  # --json: the same description beside the file
    # .gltf: the same document with the buffer embedded
    assert main(["export", "--model", str(pca3["run"]), "--out", str(tmp_path / "rig.gltf"), "--bands", "low"]) == 0
    g = json.loads((tmp_path / "rig.gltf").read_text())
    assert g["buffers"][0]["uri"].startswith("data:application/octet-stream;base64,")
    assert g["meshes"][0]["extras"]["targetNames"] == [f"low_{j:02d}" for j in range(32)]


def test_dr_band_is_linearised_with_its_error(tiny_models, tmp_path_factory):
    """A band in the normalised DR (the paper's high band) is not affine in its code: its shapes are
    the linearisation at the mean, flagged and measured; the Euclidean low band stays exact."""
    from spectralmesh.apps.export import build_rig
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.features import BandSpec
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train
    from spectralmesh.workflows.export import measure_rig

    root = tmp_path_factory.mktemp("dr")
    prep = prepare(tiny_models["data"], root / "prep", k=50, bands=BandSpec.paper(50),
                   cache_dir=tiny_models["root"] / "cache", progress=False)
    train(prep, root / "m", preset="pca", device="cpu", progress=False, log=lambda s: None)
    m = MeshModel.load(root / "m")
    rig = build_rig(m)
    bands = rig.info["bands"]
    assert bands["high"]["representation"] == "dr_norm" and not bands["high"]["exact"]
    assert bands["low"]["exact"] and not rig.info["exact"]
    meas = measure_rig(m, rig)
    assert meas["train"]["rig_vs_model"]["l1_x1e3"] > 1e-5  # the linearisation's error, printed and written
