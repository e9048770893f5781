"""Bad input everywhere (issue 10): each case, built from a small good set, ends either with exit 0
and a correct result or with exit 2 and one line naming the file or option and the problem; no
traceback; nothing outside --out is created or changed; nothing is overwritten without --overwrite.

Every case is a function ``case(w) -> Case``; they run the CLI in-process (``spectralmesh.cli.main``).
"""
from __future__ import annotations

import json
import pickle
import shutil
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


def _bad_model(w, mutate) -> Path:
    m = w.copy("model")
    mutate(m)
    return m


def _first_line_json(path: Path, doc) -> None:
    path.write_text(json.dumps(doc))


# ----------------------------------------------------------------------------- data check / data ict

@case
def data_check_empty_folder(w):
    (w.root / "empty").mkdir()
    return Case(["data", "check", str(w.root / "empty")], says=("empty", "no .obj or .ply"))


@case
def data_check_two_files_one_name(w):
    d = w.copy("data")
    m = read_mesh(_mesh(w, 0))
    write_mesh(d / f"{_mesh(w, 0).stem}.obj", m.vertices, m.faces)
    return Case(["data", "check", str(d)], says=(f"{_mesh(w, 0).stem}.obj", f"{_mesh(w, 0).stem}.ply", "two meshes named"))


@pytest.mark.parametrize("factor", [1000.0, 1e30])
def test_data_check_scale_outlier(world, factor):
    d = world.copy("data")
    m = read_mesh(_mesh(world, 2))
    write_mesh(d / _mesh(world, 2).name, m.vertices * factor, m.faces)
    _run(world, Case(["data", "check", str(d)], says=(_mesh(world, 2).name, "x the median size", "mixed units")))
    _run(world, Case(["prepare", str(d), "--k", "30", "--out", str(world.root / "p")], out=world.root / "p",
                     says=(_mesh(world, 2).name, "mixed units")))


@case
def data_check_collapsed_mesh(w):
    d = w.copy("data")
    m = read_mesh(_mesh(w, 1))
    write_mesh(d / _mesh(w, 1).name, np.zeros_like(m.vertices), m.faces)
    return Case(["data", "check", str(d)], says=(_mesh(w, 1).name, "collapsed"))


@case
def data_check_nan_vertex(w):
    from spectralmesh.io.ply import write_ply

    d = w.copy("data")
    m = read_mesh(_mesh(w, 1))
    V = m.vertices.copy()
    V[5, 0] = np.nan
    write_ply(d / _mesh(w, 1).name, V, m.faces)
    return Case(["data", "check", str(d)], says=(_mesh(w, 1).name, "NaN"))


@case
def data_check_truncated_ply(w):
    d = w.copy("data")
    p = d / _mesh(w, 3).name
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    return Case(["data", "check", str(d)], says=(p.name, "truncated"))


@case
def data_check_other_vertex_count(w):
    d = w.copy("data")
    m = read_mesh(_mesh(w, 0))
    keep = m.faces.max(1) < 5000
    write_mesh(d / _mesh(w, 4).name, m.vertices[:5000], m.faces[keep])
    return Case(["data", "check", str(d)], says=(_mesh(w, 4).name, "vertices"))


@case
def data_check_tab_separated_obj(w):
    d = w.root / "tabs"
    d.mkdir()
    for i in range(3):
        m = read_mesh(_mesh(w, i))
        lines = ["v\t" + "\t".join(f"{x:.9g}" for x in v) for v in m.vertices]
        lines += ["f\t" + "\t".join(str(j + 1) for j in f) for f in m.faces]
        (d / f"t{i}.obj").write_text("\n".join(lines) + "\n")
    return Case(["data", "check", str(d)], rc=0)


@case
def data_check_mirror_image(w):
    d = w.copy("data")
    m = read_mesh(_mesh(w, 5))
    write_mesh(d / _mesh(w, 5).name, m.vertices * np.array([-1.0, 1.0, 1.0]), m.faces)
    return Case(["data", "check", str(d)], rc=0, warns=("mirror image", _mesh(w, 5).name))


@case
def data_check_topology_warnings(w):
    d = w.root / "topo"
    d.mkdir()
    m = read_mesh(_mesh(w, 0))
    F = np.concatenate([m.faces, m.faces[:1]])  # a duplicate face, also non-manifold edges
    for i in range(3):
        write_mesh(d / f"m{i}.ply", read_mesh(_mesh(w, i)).vertices, F)
    return Case(["data", "check", str(d)], rc=0, warns=("duplicate faces", "non-manifold"))


@case
def data_ict_negative_n(w):
    return Case(["data", "ict", "--n", "-1", "--out", str(w.root / "o")], says=("--n", ">= 1"), out=w.root / "o")


@case
def data_ict_into_a_bigger_set(w):
    d = w.copy("data")
    return Case(["data", "ict", "--n", "3", "--out", str(d), "--quiet"], says=(str(d), "not empty", "--overwrite"))


@case
def data_ict_overwrite_replaces_everything(w):
    d = w.copy("data")

    def check():
        assert len(list(d.glob("*.ply"))) == 3
        assert json.loads((d / "manifest.json").read_text())["n"] == 3

    return Case(["data", "ict", "--n", "3", "--modes", "10", "--out", str(d), "--quiet", "--overwrite"], rc=0,
                out=d, check=check)


# ----------------------------------------------------------------------------- prepare

@pytest.mark.parametrize("k", ["0", "-5", "abc"])
def test_prepare_bad_k(world, k):
    _run(world, Case(["prepare", str(world.good["data"]), "--k", k, "--out", str(world.root / "p")],
                     says=("--k",), out=world.root / "p"))


@case
def prepare_out_is_a_file(w):
    f = w.root / "afile"
    f.write_text("mine")
    return Case(["prepare", str(w.good["data"]), "--k", "30", "--out", str(f)], says=(str(f), "not a directory"))


@case
def prepare_out_not_empty(w):
    o = w.root / "busy"
    o.mkdir()
    (o / "notes.txt").write_text("mine")
    return Case(["prepare", str(w.good["data"]), "--k", "30", "--out", str(o)], says=(str(o), "not empty"), out=o)


def _split_case(w, mutate, says):
    d = w.copy("data")
    doc = json.loads((d / "split.json").read_text())
    mutate(doc)
    (d / "split.json").write_text(json.dumps(doc))
    return Case(["prepare", str(d), "--k", "30", "--out", str(w.root / "p")], says=("split.json", *says),
                out=w.root / "p")


@case
def prepare_split_overlap(w):
    return _split_case(w, lambda d: d["test"].append(d["train"][0]), ("both",))


@case
def prepare_split_missing_mesh(w):
    return _split_case(w, lambda d: d["train"].pop(), ("no split",))


@case
def prepare_split_empty_train(w):
    def m(d):
        d["test"] += d["train"]
        d["train"] = []
    return _split_case(w, m, ("train split is empty",))


@case
def prepare_split_unknown_name(w):
    return _split_case(w, lambda d: d["val"].append("nobody"), ("nobody",))


@case
def prepare_split_malformed(w):
    d = w.copy("data")
    (d / "split.json").write_text('{"train": [1, 2], "val": [], "test": []}')
    return Case(["prepare", str(d), "--k", "30", "--out", str(w.root / "p")], says=("split.json", "train[0]"),
                out=w.root / "p")


@case
def prepare_other_inputs_into_existing(w):
    p = w.copy("prep")
    return Case(["prepare", str(w.good["data"]), "--k", "20", "--out", str(p), "--quiet"],
                says=(str(p), "k=30, now k=20", "--overwrite"))


# ----------------------------------------------------------------------------- train

@pytest.mark.parametrize("opt,val", [("--batch-size", "0"), ("--lr", "nan"), ("--lr", "-1"), ("--threads", "-1"),
                                     ("--latent-channels", "-2"), ("--latent-channels", "0"), ("--epochs", "-2"),
                                     ("--gamma", "2"), ("--gamma", "nan"), ("--steps", "0"), ("--linear-lr", "-1"),
                                     ("--linear-lr", "inf"), ("--linear-basis", "pixels"), ("--conditioning", "sideways")])
def test_train_bad_numbers(world, opt, val):
    _run(world, Case(["train", str(world.good["prep"]), "--preset", "tiny", opt, val, "--out", str(world.root / "r")],
                     says=(opt,), out=world.root / "r"))


@case
def train_missing_prepared(w):
    return Case(["train", str(w.root / "nope"), "--out", str(w.root / "r"), "--no-progress"], says=("nope", "not found"),
                out=w.root / "r")


def _corrupt_prep(w, name, how):
    p = w.copy("prep")
    f = p / name
    if how == "truncate":
        f.write_bytes(f.read_bytes()[:100])
    elif how == "pickle":
        f.write_bytes(pickle.dumps({"a": 1}))
    else:
        f.write_text(how)
    return p


@pytest.mark.parametrize("name,how,says", [
    ("features.safetensors", "truncate", "corrupt or truncated"),
    ("features.safetensors", "pickle", "corrupt or truncated"),
    ("template.safetensors", "truncate", "corrupt or truncated"),
    ("prepared.json", "{not json", "not valid JSON"),
    ("prepared.json", '{"format": "spectralmesh-prepared", "version": 2, "n_vertices": "many", "bands": []}',
     "n_vertices"),
])
def test_train_corrupt_prepared(world, name, how, says):
    p = _corrupt_prep(world, name, how)
    _run(world, Case(["train", str(p), "--preset", "tiny", "--out", str(world.root / "r"), "--no-progress"],
                     says=(name, says), out=world.root / "r"))


@case
def train_out_is_a_file(w):
    f = w.root / "afile"
    f.write_text("mine")
    return Case(["train", str(w.good["prep"]), "--preset", "tiny", "--out", str(f), "--no-progress"],
                says=(str(f), "not a directory"))


@case
def train_out_not_empty(w):
    o = w.root / "busy"
    o.mkdir()
    (o / "notes.txt").write_text("mine")
    return Case(["train", str(w.good["prep"]), "--preset", "tiny", "--out", str(o), "--no-progress"],
                says=(str(o), "not empty"), out=o, check=None)


@pytest.mark.parametrize("mutate,says", [
    (lambda r: (r / "checkpoint.json").write_text("{"), ("checkpoint.json", "not valid JSON")),
    (lambda r: (r / "checkpoint.json").write_text('{"format": "spectralmesh-checkpoint", "epoch": "one"}'),
     ("checkpoint.json", "epoch")),
    (lambda r: [p.write_bytes(b"garbage") for p in r.glob("checkpoint-*.safetensors")],
     ("checkpoint-0001.safetensors", "corrupt or truncated")),
    (lambda r: (r / "config.json").write_text('{"format": "spectralmesh-model", "model": {"bands": 3}}'),
     ("config.json", "model.bands")),
])
def test_resume_corrupt_run(world, mutate, says):
    r = world.copy("model", "run")
    mutate(r)
    _run(world, Case(["train", "--resume", "--out", str(r), "--epochs", "2", "--no-progress"], says=says))


# ----------------------------------------------------------------------------- model files

@pytest.mark.parametrize("name,how,says", [
    ("weights.safetensors", "truncate", "corrupt or truncated"),
    ("weights.safetensors", "pickle", "corrupt or truncated"),
    ("hierarchy.safetensors", "truncate", "corrupt or truncated"),
    ("normalisation.safetensors", "pickle", "corrupt or truncated"),
    ("prepared/basis.safetensors", "truncate", "corrupt or truncated"),
    ("config.json", "[1, 2", "not valid JSON"),
    ("config.json", '{"format": "spectralmesh-model"}', "model"),
    ("prepared/pipeline.json", "{", "not valid JSON"),
    ("prepared/pipeline.json", '{"bands": [], "representations": {}}', "scale"),
])
def test_reconstruct_with_corrupt_model(world, name, how, says):
    m = world.copy("model")
    f = m / name
    if how == "truncate":
        f.write_bytes(f.read_bytes()[:64])
    elif how == "pickle":
        f.write_bytes(pickle.dumps(list(range(100))))
    else:
        f.write_text(how)
    _run(world, Case(["reconstruct", "--model", str(m), str(_mesh(world)), "--out", str(world.root / "o")],
                     says=(name.split("/")[-1], says), out=world.root / "o"))


# ----------------------------------------------------------------------------- reconstruct

@case
def reconstruct_directory_as_mesh(w):
    return Case(["reconstruct", "--model", _model(w), str(w.good["data"]), "--out", str(w.root / "o")],
                says=(str(w.good["data"]), "is a directory"), out=w.root / "o")


@case
def reconstruct_missing_mesh(w):
    return Case(["reconstruct", "--model", _model(w), str(w.root / "nope.ply"), "--out", str(w.root / "o")],
                says=("nope.ply", "no such file"), out=w.root / "o")


@case
def reconstruct_out_is_a_file(w):
    f = w.root / "afile"
    f.write_text("mine")
    return Case(["reconstruct", "--model", _model(w), str(_mesh(w)), "--out", str(f)], says=(str(f), "not a directory"))


@case
def reconstruct_refuses_existing_output(w):
    o = w.root / "o"
    o.mkdir()
    (o / f"{_mesh(w).stem}_rec.ply").write_text("mine")
    return Case(["reconstruct", "--model", _model(w), str(_mesh(w)), "--out", str(o)], says=("_rec.ply", "--overwrite"))


@case
def reconstruct_overwrite_replaces(w):
    o = w.root / "o"
    o.mkdir()
    (o / f"{_mesh(w).stem}_rec.ply").write_text("mine")
    return Case(["reconstruct", "--model", _model(w), str(_mesh(w)), "--out", str(o), "--overwrite"], rc=0, out=o,
                check=lambda: read_mesh(o / f"{_mesh(w).stem}_rec.ply"))


@case
def reconstruct_two_inputs_one_stem(w):
    a, b = w.root / "a", w.root / "b"
    a.mkdir(), b.mkdir()
    shutil.copy(_mesh(w, 0), a / "x.ply")
    shutil.copy(_mesh(w, 1), b / "x.ply")
    o = w.root / "o"

    def check():
        assert sorted(p.name for p in o.glob("*.ply")) == ["x_2_rec.ply", "x_rec.ply"]
        assert len(json.loads((o / "metrics.json").read_text())["meshes"]) == 2

    return Case(["reconstruct", "--model", _model(w), str(a / "x.ply"), str(b / "x.ply"), "--out", str(o)], rc=0,
                out=o, check=check, warns=("also named",))


@pytest.mark.parametrize("factor", [1000.0, 1e-3, 1e200])
def test_reconstruct_other_units(world, factor):
    """A mesh in other units (mm for cm, or absurd) is aligned by a similarity transform and mapped
    back: its result is exactly the unscaled mesh's similarity-aligned result, scaled."""
    m = read_mesh(_mesh(world, 0))
    p = world.root / "big.ply"
    write_mesh(p, m.vertices * factor, m.faces)
    ref = world.root / "ref"
    o = world.root / "o"
    assert main(["reconstruct", "--model", _model(world), str(_mesh(world, 0)), "--align", "similarity",
                 "--out", str(ref)]) == 0

    def check():
        doc = json.loads((o / "metrics.json").read_text())
        base = json.loads((ref / "metrics.json").read_text())
        assert doc["meshes"][0]["similarity_aligned"]
        assert abs(doc["mean_l1_x1e3"] - base["mean_l1_x1e3"]) < 1e-6 * base["mean_l1_x1e3"]
        rec = read_mesh(o / "big_rec.ply").vertices
        rec0 = read_mesh(ref / f"{_mesh(world, 0).stem}_rec.ply").vertices
        assert np.isfinite(rec).all()
        assert np.abs(rec / factor - rec0).max() < 1e-6 * np.ptp(rec0)

    _run(world, Case(["reconstruct", "--model", _model(world), str(p), "--out", str(o)], rc=0, out=o, check=check,
                     warns=("big", "similarity")), exclude_extra=ref)


# ----------------------------------------------------------------------------- encode / decode

def _codes(w, name="c.json", names=None, mutate=None) -> Path:
    from spectralmesh.apps.codes_io import save_codes
    from spectralmesh.apps.model import MeshModel

    m = MeshModel.load(w.good["model"])
    A, _ = m.align(read_mesh(_mesh(w, 0)).vertices[None].repeat(2, 0))
    codes = m.encode(A)
    p = w.root / name
    save_codes(p, codes, names)
    if mutate is not None:
        mutate(p)
    return p


@pytest.mark.parametrize("bad", ["../../x", "/abs/path", "", ".hidden", "a/b", "..", "a\\b"])
def test_decode_unsafe_names(world, bad):
    c = _codes(world, names=[bad, "ok"])
    _run(world, Case(["decode", "--model", _model(world), str(c), "--out", str(world.root / "d")],
                     says=("c.json", "name"), out=world.root / "d"))


@case
def decode_duplicate_names_made_unique(w):
    c = _codes(w, names=["a", "a"])
    d = w.root / "d"
    return Case(["decode", "--model", _model(w), str(c), "--out", str(d)], rc=0, out=d,
                check=lambda: sorted(p.name for p in d.glob("*.ply")) == ["a.ply", "a_2.ply"] or pytest.fail("names"))


@case
def decode_names_shorter_than_codes(w):
    def cut(p):
        doc = json.loads(p.read_text())
        doc["names"] = ["only_one"]
        p.write_text(json.dumps(doc))
    c = _codes(w, names=["a", "b"], mutate=cut)
    return Case(["decode", "--model", _model(w), str(c), "--out", str(w.root / "d")], says=("c.json", "1 names for 2"),
                out=w.root / "d")


@case
def decode_into_the_input_folder(w):
    d = w.copy("data")
    names = [_mesh(w, 0).stem, _mesh(w, 1).stem]
    c = _codes(w, names=names)
    return Case(["decode", "--model", _model(w), str(c), "--out", str(d)], says=(names[0], "exists", "--overwrite"))


@pytest.mark.parametrize("content,says", [
    ('{"format": "spectralmesh-codes", "bands": {"high": [[NaN]], "low": [[0]]}}', "not valid JSON"),
    ('{"format": "spectralmesh-codes", "bands": {"high": [[1e300]], "low": [[0]]}}', None),
    ('{"bands": {"high": "x"}}', "high"),
    ('{"bands": {"high": [[1, 2], [3]]}}', "high"),
    ("[]", "no 'bands'"),
    ("{", "not valid JSON"),
])
def test_decode_bad_codes_json(world, content, says):
    p = world.root / "c.json"
    p.write_text(content)
    _run(world, Case(["decode", "--model", _model(world), str(p), "--out", str(world.root / "d")],
                     says=("c.json",) + ((says,) if says else ()), out=world.root / "d"))


@pytest.mark.parametrize("kind", ["nan", "object", "truncated", "shape"])
def test_decode_bad_codes_npz(world, kind):
    p = world.root / "c.npz"
    if kind == "nan":
        np.savez(p, band_high=np.full((1, 32), np.nan), band_low=np.zeros((1, 32)))
    elif kind == "object":
        np.savez(p, band_high=np.array([[1.0], "x"], dtype=object), band_low=np.zeros((1, 32)))
    elif kind == "truncated":
        np.savez(p, band_high=np.zeros((1, 32)), band_low=np.zeros((1, 32)))
        p.write_bytes(p.read_bytes()[:50])
    else:
        np.savez(p, band_high=np.zeros((1, 5)), band_low=np.zeros((1, 32)))
    _run(world, Case(["decode", "--model", _model(world), str(p), "--out", str(world.root / "d")],
                     says=("c.npz" if kind != "shape" else "band",), out=world.root / "d"))


@case
def encode_refuses_existing_file(w):
    f = w.root / "codes.json"
    f.write_text("mine")
    return Case(["encode", "--model", _model(w), str(_mesh(w)), "--out", str(f)], says=("codes.json", "--overwrite"))


@case
def encode_bad_suffix(w):
    return Case(["encode", "--model", _model(w), str(_mesh(w)), "--out", str(w.root / "codes.txt")],
                says=("codes.txt", ".json or .npz"))


@case
def encode_decode_round_trip_in_input_pose(w):
    c, d = w.root / "c.json", w.root / "d"
    assert main(["encode", "--model", _model(w), str(_mesh(w, 0)), "--out", str(c)]) == 0

    def check():
        V = read_mesh(d / f"{_mesh(w, 0).stem}.ply").vertices
        X = read_mesh(_mesh(w, 0)).vertices
        assert np.abs(V.mean(0) - X.mean(0)).max() < 1.0 and np.ptp(V) > 10  # the input's units and pose

    return Case(["decode", "--model", _model(w), str(c), "--out", str(d)], rc=0, out=d, check=check)


# ----------------------------------------------------------------------------- edit / interpolate / sample

@pytest.mark.parametrize("args,says", [
    (["--set", "0=nan"], "0=nan"), (["--set", "0=inf"], "0=inf"), (["--set", "x=1"], "x=1"),
    (["--set", "999=1"], "999"), ([], "nothing to edit"), (["--resample", "--n", "0"], "--n"),
    (["--band", "nope", "--set", "0=1"], "nope"),
])
def test_edit_bad_values(world, args, says):
    argv = ["edit", "--model", _model(world), str(_mesh(world)), "--out", str(world.root / "e")]
    if "--band" not in args:
        argv += ["--band", "low"]
    _run(world, Case(argv + args, says=(says,), out=world.root / "e"))


@case
def interpolate_one_step(w):
    return Case(["interpolate", "--model", _model(w), str(_mesh(w, 0)), str(_mesh(w, 1)), "--steps", "1", "--out",
                 str(w.root / "i")], says=("--steps",), out=w.root / "i")


@case
def interpolate_writes_input_units(w):
    i = w.root / "i"

    def check():
        V = read_mesh(i / "interp_beta0.00_alpha0.00.ply").vertices
        assert np.ptp(V) > 10  # cm, not the cube

    return Case(["interpolate", "--model", _model(w), str(_mesh(w, 0)), str(_mesh(w, 1)), "--steps", "2", "--out",
                 str(i)], rc=0, out=i, check=check)


@pytest.mark.parametrize("args,says", [(["--n", "0"], "--n"), (["--band", "nope"], "nope"),
                                       (["--base", "x.ply"], "--base needs --band"), (["--seed", "-3"], "--seed")])
def test_sample_bad_values(world, args, says):
    _run(world, Case(["sample", "--model", _model(world), "--out", str(world.root / "s")] + args, says=(says,),
                     out=world.root / "s"))


# ----------------------------------------------------------------------------- spectrum, --debug

@case
def spectrum_of_a_data_folder_below_the_share(w):
    """A data folder is read as prepare sees it; 99 % of the energy is not reached below k = 10: the curve
    is written all the same, its knee marked, and the note says why."""
    s = w.root / "s"

    def check():
        doc = json.loads((s / "summary.json").read_text())
        assert (s / "energy.png").is_file() and doc["k_energy"] is None and "not reached" in doc["chosen_by"]
        assert 1 <= doc["k_chosen"] <= 10

    return Case(["spectrum", str(w.good["data"]), "--k", "10", "--out", str(s)], rc=0, out=s, check=check,
                warns=("holds only", "raise --k"))


@case
def spectrum_of_a_folder_with_more_meshes(w):
    return Case(["spectrum", str(w.good["data"]), str(_mesh(w, 0)), "--k", "10", "--out", str(w.root / "s")],
                says=(str(w.good["data"]), "a folder is given alone"), out=w.root / "s")


@case
def spectrum_bad_k(w):
    return Case(["spectrum", str(_mesh(w)), "--k", "0", "--out", str(w.root / "s")], says=("--k",), out=w.root / "s")


@case
def debug_after_the_subcommand(w):
    return Case(["data", "check", str(w.good["data"]), "--debug"], rc=0)


# ----------------------------------------------------------------------------- bench

@pytest.mark.parametrize("bench", ["spectral", "all"])
@pytest.mark.parametrize("val", ["-3", "0", "two"])
def test_bench_bad_threads(world, bench, val):
    _run(world, Case(["bench", bench, "--threads", val, "--json", str(world.root / "b.json")], says=("--threads",)))


@case
def bench_threads_negative(w):
    return Case(["bench", "spectral", "--threads", "-3", "--json", str(w.root / "b.json")],
                says=("--threads", ">= 1", "-3"))


@case
def bench_studio_without_a_model(w):
    return Case(["bench", "studio", "--model", str(w.root / "nomodel"), "--json", str(w.root / "b.json")],
                says=(str(w.root / "nomodel"), "no such model directory", "--make-model"))


@case
def bench_studio_unknown_client(w):
    return Case(["bench", "studio", "--client", "browser", "--model", str(w.root / "nomodel"),
                 "--json", str(w.root / "b.json")], says=("--client", "browser", "process"))


# ----------------------------------------------------------------------------- every named case

@pytest.mark.parametrize("name", sorted(n for n in CASES if MODULE_OF[n] == __name__))
def test_case(world, name):
    run_case(world, name)


def test_doc_rows_are_the_cases():
    """docs/robustness.md lists every named case of every robustness module, and nothing else."""
    import importlib

    from robustness_kit import doc_rows

    for f in sorted(Path(__file__).parent.glob("test_*.py")):
        importlib.import_module(f.stem)
    assert sorted(doc_rows()) == sorted(CASES)
