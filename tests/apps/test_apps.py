import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from spectralmesh.apps.codes_io import load_codes, save_codes
from spectralmesh.apps.disentangle import band_leak
from spectralmesh.apps.edit import edit, edit_codes, parse_assignments
from spectralmesh.apps.interpolate import interpolation_grid, vertex_interpolation
from spectralmesh.apps.reconstruct import reconstruct
from spectralmesh.apps.sample import sample, sample_codes
from spectralmesh.cli import main
from spectralmesh.data.meshset import MeshSet
from spectralmesh.errors import SpectralMeshError
from spectralmesh.io import read_mesh, write_mesh
from spectralmesh.prepared import load_aligned


def test_align_unalign_round_trip(model_g1, tiny_models):
    ms = MeshSet.from_folder(tiny_models["data"])
    A, pose = model_g1.align(ms.vertices[:3])
    assert np.abs(A).max() < 1.2
    assert np.allclose(model_g1.unalign(A, pose), ms.vertices[:3], atol=1e-9)


@pytest.mark.parametrize("split", ["train", "test"])
def test_one_frame_for_prepare_and_inference(model_g1, tiny_models, split):
    """Raw meshes land exactly where prepare put them: one Frame implementation, the stored frame."""
    from spectralmesh.prepared import read_prepared_meta

    names = read_prepared_meta(tiny_models["prep"])["splits"][split]
    raw = np.stack([read_mesh(tiny_models["data"] / f"{n}.ply").vertices for n in names])
    A2, pose = model_g1.align(raw)
    assert not pose.similarity.any()
    assert np.abs(A2 - load_aligned(tiny_models["prep"], split)).max() < 1e-12


def test_reconstruct_cli_l1_equals_evaluation_scoring(model_g1, tiny_models, tmp_path):
    """The L1 that `reconstruct` prints for a test mesh is the evaluation's (same frame, same scorer)."""
    from spectralmesh.metrics.scoring import score_reconstructions
    from spectralmesh.prepared import read_prepared_meta

    names = read_prepared_meta(tiny_models["prep"])["splits"]["test"]
    A = load_aligned(tiny_models["prep"], "test")
    ev = score_reconstructions(model_g1.reconstruct(A), A, model_g1.faces)
    out = tmp_path / "rec"
    files = [str(tiny_models["data"] / f"{n}.ply") for n in names]
    assert main(["reconstruct", "--model", str(tiny_models["runs"][1.0]), *files, "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    for i, row in enumerate(doc["meshes"]):
        assert abs(row["l1_x1e3"] - ev["per_mesh_l1_x1e3"][i]) <= 1e-6
        assert abs(row["dame_x1e2"] - ev["per_mesh_dame_x1e2"][i]) <= 1e-6


def test_reconstruct_cli_writes_meshes_in_input_units(model_g1, tiny_models, tmp_path):
    files = sorted(tiny_models["data"].glob("*.ply"))[:2]
    out = tmp_path / "rec"
    assert main(["reconstruct", "--model", str(tiny_models["runs"][1.0]), *map(str, files), "--out", str(out),
                 "--format", "obj"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert len(doc["meshes"]) == 2 and all(r["l1_x1e3"] > 0 and r["dame_x1e2"] >= 0 for r in doc["meshes"])
    for f in files:
        orig = read_mesh(f)
        rec = read_mesh(out / f"{f.stem}_rec.obj")
        assert np.array_equal(rec.faces, model_g1.faces)
        # input units (cm) and pose: within a few cm of the input, not in the [-1,1] cube
        assert np.abs(rec.vertices.mean(0) - orig.vertices.mean(0)).max() < 1.0
        assert np.ptp(rec.vertices, axis=0).max() > 10


def test_reconstruct_api_metrics(model_g1, tiny_models):
    A = load_aligned(tiny_models["prep"], "test")
    r = reconstruct(model_g1, A, aligned=True)
    assert r.l1.shape == (len(A),) and np.all(r.l1 > 0)


def test_interpolation_endpoints(model_g1, tiny_models):
    A = load_aligned(tiny_models["prep"], "train")[:2]
    grid, al, be = interpolation_grid(model_g1, A[0], A[1], steps=3)
    dec = model_g1.decode(model_g1.encode(A))
    assert np.allclose(grid[0, 0], dec[0], atol=1e-6) and np.allclose(grid[-1, -1], dec[1], atol=1e-6)
    lin = vertex_interpolation(A[0], A[1], 4)
    assert np.allclose(lin[0], A[0]) and np.allclose(lin[-1], A[1])


@pytest.mark.parametrize("band,other", [("low", "high"), ("high", "low")])
def test_edit_with_gamma0_keeps_other_band(model_g0, tiny_models, band, other):
    A = load_aligned(tiny_models["prep"], "train")[0]
    base = model_g0.decode(model_g0.encode(A[None]))
    E = edit(model_g0, A, band, resample=True, seed=3, n=2)
    pipe = model_g0.pipeline
    keep = pipe.split(base)[other]
    for e in E:
        assert np.abs(pipe.split(e[None])[other] - keep).max() < 1e-5
        assert np.abs(e - base[0]).max() > 1e-6  # the edit did change the mesh


def test_gamma0_leak_is_zero_gamma1_not(model_g0, model_g1, tiny_models):
    A = load_aligned(tiny_models["prep"], "train")[:2]
    l0 = band_leak(model_g0, A, n_edits=2)
    l1 = band_leak(model_g1, A, n_edits=2)
    assert max(r["leak_mean"] for r in l0.values()) < 1e-6
    assert max(r["leak_mean"] for r in l1.values()) > 1e-4


def test_codes_json_npz_round_trip(model_g1, tiny_models, tmp_path):
    A = load_aligned(tiny_models["prep"], "train")[:2]
    codes = model_g1.encode(A)
    for suffix in (".json", ".npz"):
        p = save_codes(tmp_path / f"c{suffix}", codes, ["a", "b"])
        back, names = load_codes(p)
        assert names == ["a", "b"]
        for b in codes:
            assert np.allclose(back[b], codes[b])
    files = sorted(tiny_models["data"].glob("*.ply"))[:2]
    assert main(["encode", "--model", str(tiny_models["runs"][1.0]), *map(str, files), "--out", str(tmp_path / "e.json")]) == 0
    assert main(["decode", "--model", str(tiny_models["runs"][1.0]), str(tmp_path / "e.json"), "--out", str(tmp_path / "d")]) == 0
    assert len(list((tmp_path / "d").glob("*.ply"))) == 2


def test_edit_set_add_and_sample(model_g1, tiny_models):
    A = load_aligned(tiny_models["prep"], "train")[:1]
    codes = model_g1.encode(A)
    e = edit_codes(model_g1, codes, "low", set_dims={0: 2.0}, add_dims={1: 0.5})
    assert e["low"][0, 0] == 2.0 and np.isclose(e["low"][0, 1], codes["low"][0, 1] + 0.5)
    assert np.array_equal(e["high"], codes["high"])
    assert parse_assignments("0=1.5, 3=-2") == {0: 1.5, 3: -2.0}
    with pytest.raises(SpectralMeshError):
        parse_assignments("x=1")
    with pytest.raises(SpectralMeshError):
        edit_codes(model_g1, codes, "low", set_dims={999: 1.0})
    s = sample_codes(model_g1, 3, seed=0, band="high", base=codes)
    assert np.array_equal(s["low"], np.repeat(codes["low"], 3, 0)) and s["high"].shape == (3, model_g1.code_size("high"))
    assert sample(model_g1, 2, seed=1).shape == (2, model_g1.n_vertices, 3)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "spectralmesh", *args], capture_output=True, text=True)


def test_cli_model_missing_file(tiny_models, tmp_path):
    bad = tmp_path / "model"
    shutil.copytree(tiny_models["runs"][1.0], bad)
    (bad / "weights.safetensors").unlink()
    f = sorted(tiny_models["data"].glob("*.ply"))[0]
    r = _cli("reconstruct", "--model", str(bad), str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "weights.safetensors" in r.stderr
    assert "Traceback" not in r.stderr


def test_cli_wrong_vertex_count(tiny_models, tmp_path, ict_head):
    V, F = ict_head
    p = write_mesh(tmp_path / "small.ply", V[:500], F[F.max(1) < 500])
    r = _cli("reconstruct", "--model", str(tiny_models["runs"][1.0]), str(p), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "small.ply" in r.stderr and "vertices" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_transfer_of_identical_codes_is_reconstruction(model_g1, tiny_models):
    from spectralmesh.apps.transfer import transfer

    A = load_aligned(tiny_models["prep"], "train")[:2]
    assert np.allclose(transfer(model_g1, A, A), model_g1.reconstruct(A), atol=1e-9)
    S = transfer(model_g1, A, A[::-1])
    assert S.shape == A.shape and not np.allclose(S, model_g1.reconstruct(A))


def test_swap_leakage_is_zero_at_gamma0(model_g0, model_g1, tiny_models):
    from spectralmesh.apps.disentangle import swap_leakage

    A = load_aligned(tiny_models["prep"], "train")[:3]
    B = A[[1, 2, 0]]
    l0 = swap_leakage(model_g0, A, B)
    assert np.abs(l0["leak_high_to_low"]).max() < 1e-6 and np.abs(l0["leak_low_to_high"]).max() < 1e-6
    assert (l0["high_swap_rms"] > 0).all() and (l0["low_swap_rms"] > 0).all()
    l1 = swap_leakage(model_g1, A, B)
    assert np.max(l1["leak_high_to_low"]) > 1e-4  # gamma = 1: each decoder sees the other's code
    same = swap_leakage(model_g1, A, A)
    assert np.all(same["high_swap_rms"] == 0) and np.all(same["leak_high_to_low"] == 0)


def test_transfer_cli(tiny_models, tmp_path):
    files = sorted(tiny_models["data"].glob("*.ply"))
    out = tmp_path / "t"
    assert main(["transfer", "--model", str(tiny_models["runs"][1.0]), "--shape", str(files[0]), str(files[1]),
                 "--detail", str(files[2]), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.ply"))
    assert names == [f"{files[0].stem}_with_{files[2].stem}_detail.ply", f"{files[1].stem}_with_{files[2].stem}_detail.ply"]
    V = read_mesh(out / names[0]).vertices
    assert np.ptp(V) > 10  # the shape mesh's units (cm)
