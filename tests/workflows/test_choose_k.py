"""``prepare --k auto`` (issue 22, item 2): the criteria through prepare, what they read, the record,
reuse, and the validated criterion's controls; ``spectrum`` of a prepared folder.

Data sets with known spectral content (tests/k_testdata.py): deformations of a bumpy ellipsoid
along its own eigenvectors, so E(k) is known up to what the rigid alignment (section 4.1) moves.
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from k_testdata import expected_energy, modal_dataset, perturb_split
from spectralmesh.cli import main
from spectralmesh.prepare import prepare


def _meta(folder):
    return json.loads((folder / "prepared.json").read_text())


@pytest.fixture(scope="module")
def decaying(tmp_path_factory):
    """Energy on eigenvectors 4..18 decaying by 0.8 per index; 20 train, 4 val, 3 test meshes."""
    root = tmp_path_factory.mktemp("decaying")
    return modal_dataset(root / "data", [(j, 1, 0.02 * 0.8 ** j) for j in range(4, 19)], 20, 4, 3, k_basis=40)


def test_energy_criterion_through_prepare(decaying, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    data = decaying["folder"]
    share, k_max = 0.9, 40
    E_exact = expected_energy(decaying, k_max)
    k_exact = int(np.argmax(E_exact >= share)) + 1
    assert E_exact[k_exact - 1] - share > 0.01 and share - E_exact[k_exact - 2] > 0.01  # a crossing with margin
    out = tmp_path / "auto"
    argv = ["prepare", str(data), "--k", "auto", "--k-energy", str(share), "--k-max", str(k_max), "--out", str(out),
            "--quiet"]
    assert main(argv) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert line.startswith(f"k = {k_exact} (energy criterion): smallest k whose low band holds 90.0% of the train "
                           "deformations' M-norm energy")
    meta = _meta(out)
    ch = meta["k_choice"]
    assert meta["k"] == ch["k"] == k_exact and ch["criterion"] == "energy" and ch["line"] == line
    assert ch["options"] == {"k_max": k_max, "energy": share}
    assert meta["provenance"]["k_choice"] == {"criterion": "energy", "k_max": k_max, "energy": share}
    assert [b["k_start"] for b in meta["bands"]] == [k_exact, 0] and meta["bands"][1]["k_stop"] == k_exact
    E = np.array(ch["curve"]["energy"])
    assert len(E) == k_max and np.abs(E - E_exact).max() < 0.01  # what the rigid alignment moves: below 1 %
    # the curve is the training split's, aligned, on the basis of the training mean: recomputed from the folder
    from spectralmesh.features import FeaturePipeline
    from spectralmesh.prepared import load_aligned
    from spectralmesh.spectral import energy_below_k

    pipe = FeaturePipeline.load(out)
    np.testing.assert_allclose(energy_below_k(load_aligned(out, "train") - pipe.mean, pipe.basis), E[:k_exact],
                               rtol=1e-7)
    # reproducible: the same as a fixed --k at the chosen value, feature for feature
    fixed = prepare(data, tmp_path / "fixed", k=k_exact, progress=False)
    from spectralmesh.io.tensors import read_tensors

    a, b = read_tensors(out / "features.safetensors"), read_tensors(fixed / "features.safetensors")
    assert sorted(a) == sorted(b) and all(np.array_equal(a[key], b[key]) for key in a)
    # up to date: the same command reuses the folder (and says the same line); another share is refused
    stamp = (out / "prepared.json").stat().st_mtime_ns
    assert main(argv) == 0
    assert capsys.readouterr().out.splitlines()[-1] == line and (out / "prepared.json").stat().st_mtime_ns == stamp
    assert main(argv[:5] + ["0.95"] + argv[6:]) == 2
    err = capsys.readouterr().err
    assert '"energy":0.9' in err and '"energy":0.95' in err and "--overwrite" in err


def test_criteria_read_only_the_train_split(decaying, tmp_path, monkeypatch):
    """Noise on every validation and test mesh changes nothing the energy and knee criteria see."""
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    other = dict(decaying, folder=tmp_path / "perturbed")
    shutil.copytree(decaying["folder"], other["folder"])
    perturb_split(other, "val")
    perturb_split(other, "test")
    for crit in ("energy", "knee"):
        a = prepare(decaying["folder"], tmp_path / f"{crit}-a", k="auto", k_criterion=crit, k_options={"k_max": 40},
                    progress=False)
        b = prepare(other["folder"], tmp_path / f"{crit}-b", k="auto", k_criterion=crit, k_options={"k_max": 40},
                    progress=False)
        ca, cb = _meta(a)["k_choice"], _meta(b)["k_choice"]
        assert ca["k"] == cb["k"], crit
        np.testing.assert_allclose(ca["curve"]["energy"], cb["curve"]["energy"], rtol=1e-10, err_msg=crit)
        assert _meta(a)["provenance"]["dataset"] != _meta(b)["provenance"]["dataset"]  # the sets do differ
    # while noise on the training meshes moves the curve
    perturb_split(other, "train", scale=0.002)
    c = prepare(other["folder"], tmp_path / "knee-c", k="auto", k_criterion="knee", k_options={"k_max": 40},
                progress=False)
    assert np.abs(np.subtract(_meta(c)["k_choice"]["curve"]["energy"], ca["curve"]["energy"])).max() > 1e-3


# ----------------------------------------------------------------------------- validated

SD = 0.02


@pytest.fixture(scope="module")
def controls(tmp_path_factory):
    """Two sets, sweep [15, 25, 45], k0 = 25 (the pca preset codes 32 dimensions per band).

    positive: 20 low dimensions (eigenvectors 5..24) and 28 of detail at 60..87: below k0 the high
    band must hold 10 + 28 = 38 > 32 dimensions, from k0 on 28; so the validated score must prefer
    k >= k0. negative: 40 dimensions (eigenvectors 5..24, two directions each) and no detail: from
    k0 on the low band must hold all 40 > 32, at 15 each band 20; so it must prefer k < k0.
    """
    root = tmp_path_factory.mktemp("controls")
    pos = modal_dataset(root / "pos", [(j, 1, SD) for j in range(5, 25)] + [(j, 1, SD / 2) for j in range(60, 88)],
                        56, 8, 4, subdivisions=2, k_basis=90)
    neg = modal_dataset(root / "neg", [(j, 2, SD) for j in range(5, 25)], 56, 8, 4, subdivisions=2, k_basis=90)
    return pos, neg


def _validated(data, out):
    import spectralmesh.workflows.choose_k  # noqa: F401  (registers the criterion)

    p = prepare(data, out, k="auto", k_criterion="validated", k_options={"k_max": 45, "sweep": [15, 25, 45]},
                progress=False, say=lambda m: None)
    return _meta(p)["k_choice"]


def test_validated_positive_and_negative_control(controls, tmp_path, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    pos, neg = controls
    cp = _validated(pos["folder"], tmp_path / "pos")
    J = dict(zip(cp["curve"]["sweep"], cp["curve"]["objective"]))
    assert cp["k"] >= 25 and cp["k"] == 25  # the smallest of the equally good ks
    assert J[15] > 20 * max(J[25], J[45])  # below k0 the detail does not fit: a large gap, not noise
    cn = _validated(neg["folder"], tmp_path / "neg")
    Jn = dict(zip(cn["curve"]["sweep"], cn["curve"]["objective"]))
    assert cn["k"] == 15 and min(Jn[25], Jn[45]) > 20 * Jn[15]
    for c in (cp, cn):
        assert c["criterion"] == "validated" and "val L1" in c["line"] and c["options"]["preset"] == "pca"
        assert len(c["curve"]["val_l1_x1e3"]) == len(c["curve"]["val_dame_x1e2"]) == 3
        assert c["curve"]["n_val"] == 8 and len(c["curve"]["energy"]) == 45
    # the test split is never read: noise on every test mesh changes no score
    other = dict(pos, folder=tmp_path / "pos-perturbed")
    shutil.copytree(pos["folder"], other["folder"])
    perturb_split(other, "test", scale=0.05)
    co = _validated(other["folder"], tmp_path / "pos2")
    assert co["k"] == cp["k"]
    for key in ("val_l1_x1e3", "val_dame_x1e2", "objective", "energy"):
        np.testing.assert_allclose(co["curve"][key], cp["curve"][key], rtol=1e-6, err_msg=key)  # float32 noise


def test_pick_and_default_sweep():
    from spectralmesh.workflows.choose_k import default_sweep, objective, pick

    assert default_sweep(1000) == [50, 100, 250, 500, 1000] and default_sweep(10) == [1, 2, 5, 10]
    assert pick([50, 100, 250], [0.5, 0.302, 0.3]) == 100 and pick([50, 100, 250], [0.5, 0.4, 0.3]) == 250
    assert objective(1.0, 2.0, 4.0, 4.0) == 0.75


# ----------------------------------------------------------------------------- spectrum

def test_spectrum_of_a_prepared_folder_marks_the_chosen_k(decaying, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPECTRALMESH_CACHE", str(tmp_path / "cache"))
    p = prepare(decaying["folder"], tmp_path / "p", k="auto", k_criterion="knee", k_options={"k_max": 40},
                progress=False)
    ch = _meta(p)["k_choice"]
    assert main(["spectrum", str(p), "--out", str(tmp_path / "s")]) == 0
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["k_chosen"] == ch["k"] and s["chosen_by"] == "knee criterion" and s["energy"] == ch["curve"]["energy"]
    assert (tmp_path / "s" / "energy.png").read_bytes()[:4] == b"\x89PNG"
    assert f"k = {ch['k']} (knee criterion) marked" in capsys.readouterr().out
    # a data set folder: its training split as prepare sees it, and the energy criterion's k marked
    pe = prepare(decaying["folder"], tmp_path / "pe", k="auto", k_options={"k_max": 40, "energy": 0.95},
                 progress=False)
    assert main(["spectrum", str(decaying["folder"]), "--k", "40", "--k-energy", "0.95", "--out",
                 str(tmp_path / "s2")]) == 0
    s2 = json.loads((tmp_path / "s2" / "summary.json").read_text())
    assert s2["k_chosen"] == _meta(pe)["k"] and s2["n_train"] == 20
    np.testing.assert_allclose(s2["energy"], _meta(pe)["k_choice"]["curve"]["energy"], atol=1e-9)
    # a prepared folder with a fixed k: the curve up to that k, that k marked
    pf = prepare(decaying["folder"], tmp_path / "pf", k=12, progress=False)
    assert main(["spectrum", str(pf), "--out", str(tmp_path / "s3")]) == 0
    s3 = json.loads((tmp_path / "s3" / "summary.json").read_text())
    assert s3["k_chosen"] == 12 and s3["chosen_by"] == "prepare --k" and len(s3["energy"]) == 12
    np.testing.assert_allclose(s3["energy"], s["energy"][:12], atol=1e-9)
