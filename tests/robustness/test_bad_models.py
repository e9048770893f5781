"""Bad model directories, codes files and input meshes (issue 21): each case ends with exit 0 and a
correct result, or exit 2 and one line naming the file and the problem (see ``robustness_kit``).

Model files: a config whose bands are in another order than the prepared pipeline's, whose sizes
(hidden, latent) do not fit the weights, weights of another shape or holding NaN, a conditioning
factor out of range. Codes files: unknown or missing bands, codes of another length, another
``format``, booleans for numbers. Input meshes: a mirror image of the model's meshes and a stray
vertex are refused by every app that reads a mesh; a rotated mesh still passes.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spectralmesh.cli import main
from spectralmesh.io import read_mesh, write_mesh

from robustness_kit import CASES, MODULE_OF, Case, case, run_case
from robustness_kit import run as _run


def _mesh(w, i=0) -> Path:
    return sorted(w.good["data"].glob("*.ply"))[i]


def _model(w) -> str:
    return str(w.good["model"])


def _reconstruct(w, model) -> Case:
    return Case(["reconstruct", "--model", str(model), str(_mesh(w)), "--out", str(w.root / "o")], out=w.root / "o")


def _config_model(w, mutate) -> Path:
    """A copy of the good model whose config.json's "model" object went through ``mutate``."""
    m = w.copy("model")
    doc = json.loads((m / "config.json").read_text())
    mutate(doc["model"])
    (m / "config.json").write_text(json.dumps(doc))
    return m


def _weights_model(w, mutate) -> Path:
    """A copy of the good model whose weights went through ``mutate(tensors)``."""
    from safetensors.torch import load_file, save_file

    m = w.copy("model")
    t = load_file(m / "weights.safetensors")
    mutate(t)
    save_file(t, m / "weights.safetensors")
    return m


def _with(c: Case, says: tuple[str, ...]) -> Case:
    c.says = says
    return c


# ----------------------------------------------------------------------------- model files

@case
def model_bands_swapped_in_config(w):
    m = _config_model(w, lambda d: d.__setitem__("bands", d["bands"][::-1]))
    return _with(_reconstruct(w, m), ("config.json", "['low', 'high']", "['high', 'low']", "another order",
                                      "pipeline.json"))


@case
def model_config_other_hidden(w):
    m = _config_model(w, lambda d: d.__setitem__("hidden", d["hidden"][:-1] + [d["hidden"][-1] * 2]))
    return _with(_reconstruct(w, m), ("weights.safetensors", "config.json", "tensor '", "has shape", "expects"))


@case
def model_config_other_latent_channels(w):
    m = _config_model(w, lambda d: d["bands"][0].__setitem__("latent_channels", d["bands"][0]["latent_channels"] + 1))
    return _with(_reconstruct(w, m), ("weights.safetensors", "config.json", "tensor '", "has shape", "expects"))


@case
def model_config_other_n_latent(w):
    m = _config_model(w, lambda d: d.__setitem__("n_latent", d["n_latent"] // 2))
    return _with(_reconstruct(w, m), ("config.json", "hierarchy.safetensors", "n_latent=4"))


def _grow_first(t):
    k = sorted(t)[0]
    t[k] = t[k].new_zeros(tuple(s + 1 for s in t[k].shape))


@case
def model_weights_tensor_wrong_shape(w):
    from safetensors.torch import load_file

    m = _weights_model(w, _grow_first)
    k = sorted(load_file(m / "weights.safetensors"))[0]
    return _with(_reconstruct(w, m), ("weights.safetensors", f"tensor '{k}'", "has shape", "expects"))


@case
def model_weights_nan(w):
    def poison(t):
        k = sorted(t)[-1]
        t[k] = t[k].clone()
        t[k].view(-1)[0] = float("nan")

    m = _weights_model(w, poison)
    return _with(_reconstruct(w, m), ("weights.safetensors", "tensor '", "NaN"))


@case
def model_config_gamma_out_of_range(w):
    m = _config_model(w, lambda d: d.__setitem__("gamma", 5))
    return _with(_reconstruct(w, m), ("config.json", "model.gamma", "[0, 1]", "got 5"))


# ----------------------------------------------------------------------------- codes files

def _code_sizes(w) -> dict[str, int]:
    doc = json.loads((w.good["model"] / "config.json").read_text())["model"]
    return {b["name"]: doc["n_latent"] * b["latent_channels"] for b in doc["bands"]}


def _codes_doc(w, n=2) -> dict:
    rng = np.random.default_rng(0)
    return {"format": "spectralmesh-codes",
            "bands": {b: rng.normal(size=(n, d)).round(3).tolist() for b, d in _code_sizes(w).items()}}


def _decode(w, path: Path) -> Case:
    return Case(["decode", "--model", _model(w), str(path), "--out", str(w.root / "d")], out=w.root / "d")


def _json_codes(w, mutate, name="c.json") -> Path:
    doc = _codes_doc(w)
    mutate(doc)
    p = w.root / name
    p.write_text(json.dumps(doc))
    return p


def _npz_codes(w, mutate, name="c.npz") -> Path:
    arrays = {f"band_{b}": np.asarray(v) for b, v in _codes_doc(w)["bands"].items()}
    mutate(arrays)
    p = w.root / name
    np.savez(p, **arrays)
    return p


@case
def decode_codes_unknown_band_json(w):
    p = _json_codes(w, lambda d: d["bands"].__setitem__("mid", d["bands"]["low"]))
    return _with(_decode(w, p), ("c.json", "'mid'", "not a band of the model", "['high', 'low']"))


@case
def decode_codes_unknown_band_npz(w):
    p = _npz_codes(w, lambda a: a.__setitem__("band_mid", a["band_low"]))
    return _with(_decode(w, p), ("c.npz", "'mid'", "not a band of the model", "['high', 'low']"))


@case
def decode_codes_other_format(w):
    p = _json_codes(w, lambda d: d.__setitem__("format", "other"))
    return _with(_decode(w, p), ("c.json", "'format'", "'other'", "spectralmesh-codes"))


@case
def decode_codes_other_format_npz(w):
    p = _npz_codes(w, lambda a: a.__setitem__("format", np.asarray("other")))
    return _with(_decode(w, p), ("c.npz", "'format'", "'other'"))


@case
def decode_codes_boolean_for_number(w):
    p = _json_codes(w, lambda d: d["bands"]["low"][0].__setitem__(3, True))
    return _with(_decode(w, p), ("c.json", "band 'low'", "numbers only", "True"))


@case
def decode_codes_string_for_number(w):
    p = _json_codes(w, lambda d: d["bands"]["high"][1].__setitem__(0, "1.5"))
    return _with(_decode(w, p), ("c.json", "band 'high'", "numbers only"))


@case
def decode_codes_one_number_too_many(w):
    p = _json_codes(w, lambda d: [r.append(0.0) for r in d["bands"]["low"]])
    d = _code_sizes(w)["low"]
    return _with(_decode(w, p), ("c.json", "band 'low'", f"must have {d} numbers", f"(2, {d + 1})"))


@case
def decode_codes_missing_band(w):
    p = _npz_codes(w, lambda a: a.pop("band_high"))
    return _with(_decode(w, p), ("c.npz", "no codes for band(s) ['high']", "['high', 'low']"))


# ----------------------------------------------------------------------------- input meshes

def _variant(w, name: str, fn) -> Path:
    m = read_mesh(_mesh(w, 0))
    p = w.root / name
    write_mesh(p, fn(m.vertices.copy()), m.faces)
    return p


def _mirrored(V):
    return V * np.array([-1.0, 1.0, 1.0])


def _stray(V):
    V[100] = 1e30
    return V


def _rotation() -> np.ndarray:
    a, b = np.deg2rad(35.0), np.deg2rad(-70.0)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Rz = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]])
    return Rz @ Rx


@case
def reconstruct_mirror_image(w):
    p = _variant(w, "mirrored.ply", _mirrored)
    return _with(_reconstruct_file(w, p), ("mirrored.ply", "mirror image of the model's meshes", "reflection"))


@case
def reconstruct_mirror_image_in_other_units(w):
    p = _variant(w, "mirrored_mm.ply", lambda V: _mirrored(V) @ _rotation().T * 10.0 + 3.0)
    return _with(_reconstruct_file(w, p), ("mirrored_mm.ply", "mirror image of the model's meshes"))


@case
def reconstruct_stray_vertex(w):
    p = _variant(w, "stray.ply", _stray)
    return _with(_reconstruct_file(w, p), ("stray.ply", "stray vertex", "mixed units"))


@case
def reconstruct_rotated_mesh(w):
    """A rotated, shifted mesh is aligned rigidly: the same error as the mesh itself, mapped back."""
    R = _rotation()
    p = _variant(w, "rotated.ply", lambda V: V @ R.T + np.array([4.0, -2.0, 7.0]))
    ref, o = w.root / "ref", w.root / "o"
    assert main(["reconstruct", "--model", _model(w), str(_mesh(w, 0)), "--out", str(ref)]) == 0

    def check():
        l1 = json.loads((o / "metrics.json").read_text())["mean_l1_x1e3"]
        l1_ref = json.loads((ref / "metrics.json").read_text())["mean_l1_x1e3"]
        assert abs(l1 - l1_ref) < 1e-6 * l1_ref
        rec = read_mesh(o / "rotated_rec.ply").vertices
        rec0 = read_mesh(ref / f"{_mesh(w, 0).stem}_rec.ply").vertices
        assert np.abs((rec - np.array([4.0, -2.0, 7.0])) @ R - rec0).max() < 1e-4 * np.ptp(rec0)

    c = _reconstruct_file(w, p)
    c.rc, c.check = 0, check
    return c


def _reconstruct_file(w, p: Path) -> Case:
    return Case(["reconstruct", "--model", _model(w), str(p), "--out", str(w.root / "o")], out=w.root / "o")


def _app_argv(w, app: str, bad: Path) -> tuple[list[str], Path]:
    """The command line of ``app`` with ``bad`` as (one of) its input meshes, and its --out."""
    good = str(_mesh(w, 1))
    out = w.root / ("c.json" if app == "encode" else "o")
    argv = {
        "encode": ["encode", "--model", _model(w), good, str(bad), "--out", str(out)],
        "edit": ["edit", "--model", _model(w), str(bad), "--band", "low", "--set", "0=1", "--out", str(out)],
        "transfer": ["transfer", "--model", _model(w), "--shape", good, "--detail", str(bad), "--out", str(out)],
        "interpolate": ["interpolate", "--model", _model(w), good, str(bad), "--steps", "2", "--out", str(out)],
        "sample": ["sample", "--model", _model(w), "--band", "high", "--base", str(bad), "--n", "2", "--out", str(out)],
    }[app]
    return argv, out


@pytest.mark.parametrize("kind", ["mirror", "stray"])
@pytest.mark.parametrize("app", ["encode", "edit", "transfer", "interpolate", "sample"])
def test_bad_mesh_every_app(world, app, kind):
    """Every app that reads a mesh refuses a mirror image and a stray vertex, naming the file."""
    p = _variant(world, f"bad_{kind}.ply", _mirrored if kind == "mirror" else _stray)
    argv, out = _app_argv(world, app, p)
    _run(world, Case(argv, out=out, says=(f"bad_{kind}.ply", "mirror image" if kind == "mirror" else "stray vertex")))


def test_check_inputs_api(world):
    """The API refuses the same meshes (``MeshModel.align`` runs ``check_inputs``), naming the mesh's
    label; a mesh in other units and pose passes; ``data check``'s mirror detection is the same."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.data.meshset import mirror_images
    from spectralmesh.errors import SpectralMeshError

    m = MeshModel.load(world.good["model"])
    V = read_mesh(_mesh(world, 0)).vertices
    m.align(np.stack([V, V @ _rotation().T * 1000.0]))
    with pytest.raises(SpectralMeshError, match=r"^mesh 1: mirror image"):
        m.align(np.stack([V, _mirrored(V)]))
    with pytest.raises(SpectralMeshError, match=r"^head\.obj: a vertex lies"):
        m.check_inputs(_stray(V.copy()), ["head.obj"])
    flags = mirror_images(np.stack([V, _mirrored(V) * 1e200, V * np.array([1.0, 1.0, -1.0]), V @ _rotation().T]),
                          m.frame.mean)
    assert flags.tolist() == [False, True, True, False]


# ----------------------------------------------------------------------------- every named case

@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)
