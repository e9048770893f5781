"""Bad input to ``spectralmesh export`` (issue 30): each case ends with exit 0 and a rig file, or exit 2,
one line naming the option or file and the problem, and nothing written (see ``robustness_kit``).

A folder that is not a model, an unknown format or file suffix, ``--out`` that is an input (the codes
file, a file of the model), a directory or an existing file, codes of the wrong shape or of unknown
bands, an unknown band in ``--bands``, a linear path asked of a model without one.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robustness_kit import CASES, MODULE_OF, Case, case, run, run_case


def _export(w, *extra, out: Path | None = None, model: str | Path | None = None) -> Case:
    out = out if out is not None else w.root / "rig.glb"
    return Case(["export", "--model", str(model or w.good["model3"]), "--out", str(out), *extra], out=out)


def _codes(w, mutate=None) -> Path:
    """A codes file of the three-band model (two meshes), through ``mutate(bands)``."""
    bands = {"high": np.zeros((2, 32)).tolist(), "mid": np.zeros((2, 32)).tolist(), "low": np.zeros((2, 32)).tolist()}
    if mutate:
        mutate(bands)
    p = w.root / "codes.json"
    p.write_text(json.dumps({"format": "spectralmesh-codes", "bands": bands, "names": ["a", "b"]}))
    return p


@case
def export_good_three_bands(w):
    c = _export(w, "--bands", "low,mid", "--codes", str(_codes(w)))

    def check():
        data = c.out.read_bytes()
        assert data[:4] == b"glTF"
        assert b'"targetNames":["mid_00"' in data and b'"a","b"]' in data

    c.rc, c.check = 0, check
    return c


@case
def export_not_a_model(w):
    return _with(_export(w, model=w.good["data"]), (str(w.good["data"]),))


@case
def export_unknown_format(w):
    return _with(_export(w, "--format", "fbx"), ("--format fbx", "unknown export format", "gltf, usd"))


@case
def export_unknown_suffix(w):
    return _with(_export(w, out=w.root / "rig.fbx"), ("--out", "rig.fbx", ".glb", "--format"))


@case
def export_suffix_not_the_format(w):
    return _with(_export(w, "--format", "gltf", out=w.root / "rig.usda"), ("--out", "rig.usda", ".glb or .gltf"))


@case
def export_out_is_the_codes(w):
    codes = _codes(w)
    return _with(_export(w, "--format", "gltf", "--codes", str(codes), out=codes),
                 ("codes.json", "is an input of this command"))


@case
def export_out_is_a_model_file(w):
    m = w.copy("model3", "m")
    return _with(_export(w, "--format", "gltf", model=m, out=m / "weights.safetensors"),
                 ("weights.safetensors", "inside the model folder"))


@case
def export_out_inside_the_model_folder(w):
    m = w.copy("model3", "m")
    return _with(_export(w, model=m, out=m / "rig.glb"), ("--out", "rig.glb", "inside the model folder"))


@case
def export_out_is_a_directory(w):
    (w.root / "d.glb").mkdir()
    return _with(_export(w, out=w.root / "d.glb"), ("--out", "d.glb", "is a directory"))


@case
def export_out_exists(w):
    (w.root / "rig.glb").write_bytes(b"mine")
    c = _with(_export(w), ("rig.glb", "exists already", "--overwrite"))
    c.out = None  # the file is the user's: it must stay as it was
    return c


@case
def export_codes_wrong_length(w):
    codes = _codes(w, lambda b: b.__setitem__("mid", np.zeros((2, 31)).tolist()))
    return _with(_export(w, "--codes", str(codes)), ("codes.json", "'mid'", "32 numbers per mesh", "(2, 31)"))


@case
def export_codes_unknown_band(w):
    codes = _codes(w, lambda b: b.__setitem__("detail", np.zeros((2, 32)).tolist()))
    return _with(_export(w, "--codes", str(codes)), ("codes.json", "'detail'", "not a band of the model"))


@case
def export_bands_unknown(w):
    return _with(_export(w, "--bands", "low,wrinkles"), ("--bands", "'wrinkles'", "['high', 'mid', 'low']"))


@case
def export_linear_path_of_a_network(w):
    return _with(_export(w, "--source", "linear-path", model=w.good["model"]), ("no linear path", "decoder"))


def _with(c: Case, says: tuple[str, ...]) -> Case:
    c.says = says
    return c


MINE = sorted(n for n in CASES if MODULE_OF[n] == __name__)


@pytest.mark.parametrize("name", MINE)
def test_case(world, name):
    run_case(world, name)


@pytest.mark.parametrize("name", [n for n in MINE if n != "export_good_three_bands"])
def test_refused_export_writes_nothing(world, name):
    """Beyond the kit's check (nothing outside --out changes): a refused export writes no --out either."""
    c = CASES[name](world)
    existed = {p: p.read_bytes() if p.is_file() else None for p in [Path(c.argv[c.argv.index("--out") + 1])]
               if p.exists()}
    assert run(world, c).rc == 2
    out = Path(c.argv[c.argv.index("--out") + 1])
    if out in existed:
        assert (out.read_bytes() if out.is_file() else None) == existed[out]
    else:
        assert not out.exists()

