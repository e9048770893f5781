"""``data ict-multi``: determinism, manifest round trip, band structure, rho, swap, folder rules."""
import json

import numpy as np
import pytest

from spectralmesh.data import ict_multi as im
from spectralmesh.data.detail import FAMILIES, FAMILY_NAMES
from spectralmesh.errors import SpectralMeshError
from spectralmesh.geometry.normals import vertex_normals
from testkit import folder_digest


def _build(path, ict_root, **kw):
    kw.setdefault("n", 6)
    return im.build_ict_multi_dataset(path, src=ict_root, progress=False, **kw)


# ------------------------------------------------------------------------------ files

def test_same_seed_gives_byte_identical_files(tmp_path, ict_root):
    a = _build(tmp_path / "a", ict_root, seed=3)
    b = _build(tmp_path / "b", ict_root, seed=3)
    c = _build(tmp_path / "c", ict_root, seed=4)
    assert folder_digest(a) == folder_digest(b) != folder_digest(c)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted([f"ictmulti_head_{i:04d}.ply" for i in range(6)] + ["manifest.json", "split.json"])
    man = json.loads((a / "manifest.json").read_text())
    assert man["format"] == im.FORMAT and man["seed"] == 3 and man["n"] == 6 and "MIT" in man["licence"]
    assert man["vertices"] == 11248 and man["triangles"] == 22288
    fac = man["factors"]
    assert len(fac["identity"]) == 6 and len(fac["identity"][0]) == 100
    assert set(fac["expression"]) == set(im.EXPRESSIONS)
    assert set(fac["families"]) == set(FAMILY_NAMES)
    for fam in fac["families"].values():
        assert set(fam) == {"amplitude", "wavelength", "phase", "orientation_deg", "offset"}
    assert len(fac["pores"]["seed"]) == 6 and len(fac["age_direction"]) == 100 and fac["rho"] == 0.0


def test_manifest_round_trip_reproduces_meshes(tmp_path, ict_root):
    from spectralmesh.io import read_mesh

    out = _build(tmp_path / "s", ict_root, seed=5, rho=0.5)
    f = im.load_factors(out)
    ref = im.sample_factors(6, seed=5, rho=0.5)
    assert np.array_equal(f.identity, ref.identity) and np.array_equal(f.expression, ref.expression)
    assert f.expression_names == ref.expression_names and f.rho == 0.5 and f.seed == 5 and f.shape_k == 500
    assert np.array_equal(f.detail_latent, ref.detail_latent) and np.array_equal(f.pore_seed, ref.pore_seed)
    for name in FAMILY_NAMES:
        for key, v in ref.families[name].items():
            assert np.array_equal(f.families[name][key], v), (name, key)
    verts, faces = im.synthesize(f, src=ict_root, region=im.read_manifest(out)["region"])
    for i in range(6):
        m = read_mesh(out / f"ictmulti_head_{i:04d}.ply")
        assert np.array_equal(m.faces, faces)
        assert np.abs(m.vertices - verts[i]).max() <= 1e-9


def test_overwrite_rules(tmp_path, ict_root):
    out = tmp_path / "set"
    _build(out, ict_root, seed=0)
    with pytest.raises(SpectralMeshError, match="not empty"):
        _build(out, ict_root, seed=1)
    _build(out, ict_root, seed=1, n=4, overwrite=True)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"ictmulti_head_{i:04d}.ply" for i in range(4)] + ["manifest.json", "split.json"])
    assert im.load_factors(out).seed == 1
    (out / "mine.txt").write_text("user file")
    with pytest.raises(SpectralMeshError, match="did not write"):
        _build(out, ict_root, seed=2, overwrite=True)
    assert (out / "mine.txt").is_file()


def test_bad_arguments_are_refused_before_writing(tmp_path, ict_root):
    for kw, msg in [({"n": 0}, "--n"), ({"rho": 1.5}, "--rho"), ({"seed": -1}, "--seed"), ({"n": 2}, "at least 3")]:
        with pytest.raises(SpectralMeshError, match=msg):
            _build(tmp_path / "x", ict_root, **kw)
    assert not (tmp_path / "x").exists()
    with pytest.raises(SpectralMeshError, match="region"):
        _build(tmp_path / "y", ict_root, region="torso")


def test_cli_writes_and_validates(tmp_path, ict_root, capsys):
    from spectralmesh.cli import main

    out = tmp_path / "cli"
    rc = main(["data", "ict-multi", "--src", str(ict_root), "--n", "4", "--seed", "2", "--rho", "0.3",
               "--no-pores", "--out", str(out), "--quiet"])
    assert rc == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("wrote 4 meshes (11248 vertices, 22288 triangles") and str(out) in line
    f = im.load_factors(out)
    assert f.rho == 0.3 and np.all(f.pore_amplitude == 0)
    assert main(["data", "ict-multi", "--src", str(ict_root), "--n", "4", "--out", str(out), "--quiet"]) == 2
    for bad, opt in ((["--rho", "1.5"], "--rho"), (["--n", "0"], "--n")):
        try:
            rc = main(["data", "ict-multi", "--out", str(tmp_path / "z"), *bad])
        except SystemExit as e:  # argparse usage errors exit 2
            rc = e.code
        assert rc == 2 and opt in capsys.readouterr().err
        assert not (tmp_path / "z").exists()


# ------------------------------------------------------------------------------ factors

def test_rho_correlates_age_with_detail_amplitude():
    f9 = im.sample_factors(200, seed=0, rho=0.9)
    f0 = im.sample_factors(200, seed=0, rho=0.0)
    fm = im.sample_factors(200, seed=0, rho=-0.9)
    r9 = np.corrcoef(f9.age, f9.detail_level)[0, 1]
    r0 = np.corrcoef(f0.age, f0.detail_level)[0, 1]
    rm = np.corrcoef(fm.age, fm.detail_level)[0, 1]
    # corr(Z, Phi(rho Z + sqrt(1-rho^2) E)) = rho sqrt(3/pi) = 0.879 for rho = 0.9
    assert abs(r9 - 0.9 * np.sqrt(3 / np.pi)) < 0.05 and abs(r9 - 0.9) < 0.07
    # n = 200: the sample correlation has a standard error of ~0.07 (0.014 at rho = 0.9)
    assert abs(r0) < 0.2 and abs(rm + 0.9 * np.sqrt(3 / np.pi)) < 0.05
    # each family's amplitude follows the level (u ~ U(0.7, 1) jitter only)
    for name in FAMILY_NAMES:
        assert np.corrcoef(f9.age, f9.families[name]["amplitude"])[0, 1] > 0.75
    # rho changes the detail's latent only: shape factors and the other detail draws are the same
    assert np.array_equal(f9.identity, f0.identity) and np.array_equal(f9.expression, f0.expression)
    assert np.array_equal(f9.families["neck"]["phase"], f0.families["neck"]["phase"])
    assert np.allclose(f9.age, f9.identity[:, 0])  # default age direction: identity mode 0


def test_factor_ranges_and_expression_sampling():
    f = im.sample_factors(400, seed=2)
    assert np.array_equal(f.identity, np.random.default_rng(2).standard_normal((400, 100)))  # as data ict
    E = f.expression
    assert E.min() >= 0 and E.max() <= 1
    col = {n: j for j, n in enumerate(f.expression_names)}
    assert not E[:, [col["PupilDilate_L"], col["PupilDilate_R"]]].any()
    assert not np.any((E[:, col["mouthLeft"]] > 0) & (E[:, col["mouthRight"]] > 0))
    units = im._expression_units(f.expression_names)
    assert len(units) == 21
    active_units = np.zeros(400, int)
    for kind, members in units:
        active_units += np.any(E[:, [col[m] for m in members]] > 0, axis=1)
    assert active_units.max() == 3 and 0.03 < np.mean(active_units == 0) < 0.2
    both = (E[:, col["browDown_L"]] > 0) & (E[:, col["browDown_R"]] > 0)
    assert both.any()  # mirrored pairs co-occur
    for fam in FAMILIES:
        p = f.families[fam.name]
        assert np.all((p["amplitude"] >= 0) & (p["amplitude"] <= fam.depth))
        assert np.all((p["wavelength"] >= fam.wavelength[0]) & (p["wavelength"] <= fam.wavelength[1]))
        assert 1.0 <= fam.wavelength[0] and fam.wavelength[1] <= 2.5  # 10-25 mm
        assert np.all(np.abs(p["orientation_deg"] - fam.angle) <= fam.angle_jitter)
        assert np.all(np.abs(p["offset"]) <= fam.position_jitter)
    assert np.all((f.pore_amplitude >= im.PORE_AMPLITUDE[0]) & (f.pore_amplitude <= im.PORE_AMPLITUDE[1]))
    g = im.sample_factors(400, seed=2, pores=False)
    assert np.all(g.pore_amplitude == 0) and np.array_equal(g.families["forehead"]["phase"],
                                                           f.families["forehead"]["phase"])


# ------------------------------------------------------------------------------ synthesis

def test_swap_detail_and_shape_only(ict_root):
    f = im.sample_factors(4, seed=7)
    P, _ = im.synthesize(f, src=ict_root)
    same = im.synthesize(im.swap_detail(f, 2, 2), src=ict_root)[0]
    assert np.allclose(same[0], P[2], rtol=0, atol=1e-12)  # one mesh vs a batch of 4: rounding only
    # A = 0's identity and expression with B = 3's detail: its shape is A's, its heights B's
    sw = im.swap_detail(f, [0, 1], [3, 3])
    S_sw, D_sw, F = im.synthesize_parts(sw, src=ict_root)
    S, D, _ = im.synthesize_parts(f, src=ict_root)
    assert np.allclose(S_sw, S[:2], rtol=0, atol=1e-12)
    h = im.detail_heights(f, src=ict_root)
    n0 = vertex_normals(S[0], F)
    assert np.allclose(D_sw[0], h[3][:, None] * n0, atol=1e-12)
    assert not np.allclose(D_sw[0], D[0])
    # shape_only == detail=False; the detail is along the normals of the shape
    assert np.array_equal(im.synthesize(im.shape_only(f), src=ict_root)[0], im.synthesize(f, src=ict_root, detail=False)[0])
    assert np.allclose(np.cross(D[1], vertex_normals(S[1], F)), 0, atol=1e-12)
    assert np.allclose(P, S + D)


def test_detail_amplitudes_and_regions(ict_root):
    from spectralmesh.data.ict import load_template

    f = im.sample_factors(8, seed=1, pores=False)
    tmpl = im.detail_template(ict_root)
    V, F = load_template(ict_root, "head")
    for fam in FAMILIES:
        p = f.families[fam.name]
        ids, h = tmpl.family_heights(fam, p["amplitude"], p["wavelength"], p["phase"], p["orientation_deg"], p["offset"])
        assert len(ids) > 300
        assert np.all(np.abs(h) <= p["amplitude"][:, None] + 1e-15)
        assert np.abs(h).max(axis=1).min() > 0.3 * p["amplitude"].min()
        live = ids[np.any(np.abs(h) > 0, axis=0)]
        assert np.linalg.norm(V[live] - tmpl.frames[fam.name].centre, axis=1).max() < 8.0  # local patches
    # the families never touch the eyelids or the lips
    lm = V[tmpl.landmarks]
    h = tmpl.wrinkle_heights(f.families, f.n)
    for c in (lm[36:42].mean(0), lm[42:48].mean(0), lm[48:60].mean(0), lm[30]):  # eyes, lips, nose tip
        near = np.linalg.norm(V - c, axis=1) < 0.8
        assert np.abs(h[:, near]).max() < 1e-12
    # region face: the head's first 9409 values; full: zero beyond the head
    hf = im.detail_heights(f, src=ict_root, region="face")
    hh = im.detail_heights(f, src=ict_root, region="head")
    assert np.array_equal(hf, hh[:, :9409])


def test_pores_are_seeded_and_scaled(ict_root):
    tmpl = im.detail_template(ict_root)
    a = tmpl.pore_heights(np.array([5, 6, 5]), np.array([0.004, 0.004, 0.002]))
    assert np.allclose(a[0], 2 * a[2], rtol=1e-12, atol=0)  # same seed: same pattern, scaled
    assert not np.allclose(a[0], a[1])
    # RMS over the mask: sum_v m_v h_v^2 / sum_v m_v mask_v^2 = amplitude^2
    mass = tmpl._pores.mass
    rms = np.sqrt((mass * a[0] ** 2).sum() / (mass * tmpl.pore_mask ** 2).sum())
    assert abs(rms - 0.004) < 1e-12
    mask = tmpl.pore_mask  # the smoothed face range: the back of the head and the neck stay smooth
    assert np.all(a[:, mask == 0] == 0) and np.mean(mask[9409:] == 0) > 0.7 and mask.max() <= 1


def test_normals_of_a_stack_match_one_mesh_at_a_time(ict_root):
    S, F = im.synthesize(im.sample_factors(3, seed=0), src=ict_root, detail=False)
    nb = vertex_normals(S, F)
    for b in range(3):
        assert np.allclose(nb[b], vertex_normals(S[b], F), atol=1e-12)


def test_synthesis_is_deterministic_and_factors_subset(ict_root):
    f = im.sample_factors(5, seed=9)
    a = im.synthesize(f, src=ict_root)[0]
    b = im.synthesize(f, src=ict_root)[0]
    assert np.array_equal(a, b)
    assert np.allclose(im.synthesize(f.subset([3, 1]), src=ict_root)[0], a[[3, 1]], rtol=0, atol=1e-12)
    back = im.MultiFactors.from_json(json.loads(json.dumps(f.to_json())))
    assert np.array_equal(im.synthesize(back, src=ict_root)[0], a)


# ------------------------------------------------------------------------------ band structure

def test_detail_energy_is_above_k500_on_the_head(ict_root):
    from spectralmesh.data.ict import load_template
    from spectralmesh.spectral import load_or_compute_basis

    V, F = load_template(ict_root, "head")
    basis = load_or_compute_basis(V, F, 500)
    m, U = basis.mass, basis.U
    assert np.abs(U.T @ (m[:, None] * U) - np.eye(500)).max() < 1e-8
    f = im.sample_factors(6, seed=0)
    S, D, _ = im.synthesize_parts(f, src=ict_root)
    hi, tot = im.energy_above_k(D, basis)
    assert hi / tot >= 0.9
    # projection identity: the high part (I - X) D is M-orthogonal to U and Pythagoras holds
    Df = D.transpose(1, 0, 2).reshape(len(V), -1)
    coef = U.T @ (m[:, None] * Df)
    H = Df - U @ coef
    assert np.abs(U.T @ (m[:, None] * H)).max() < 1e-9 * np.abs(coef).max()
    assert np.isclose(float((m[:, None] * H * H).sum()), hi, rtol=1e-9)
    # the shapes (low-passed ICT) lie in the low band of this basis
    dev = (S - S.mean(0)).transpose(1, 0, 2).reshape(len(V), -1)
    c = U.T @ (m[:, None] * dev)
    assert ((m[:, None] * dev * dev).sum() - (c * c).sum()) < 1e-10 * (m[:, None] * dev * dev).sum()


def test_detail_energy_share_matches_a_dense_eigendecomposition(ict_root):
    """Independent check on a forehead + brow patch: all eigenpairs by dense LAPACK vs the k-basis formula."""
    import scipy.linalg

    from spectralmesh.data.ict import load_template
    from spectralmesh.geometry.topology import submesh
    from spectralmesh.spectral import compute_basis, laplace_operators, load_or_compute_basis

    V, F = load_template(ict_root, "head")
    tmpl = im.detail_template(ict_root)
    c = tmpl.frames["forehead"].centre
    ids = np.flatnonzero((np.linalg.norm(V - c, axis=1) < 6.5) & (tmpl.normals @ tmpl.frames["forehead"].normal > 0.2))
    Fs, _ = submesh(F, ids)
    Vs = V[ids]
    assert 900 < len(ids) < 2200
    f = im.sample_factors(6, seed=0, pores=False)
    D = im.synthesize_parts(f, src=ict_root)[1][:, ids]
    K, mass = laplace_operators(Vs, Fs)
    lam, Ufull = scipy.linalg.eigh(K.toarray(), np.diag(mass))
    # the cut at the head's band edge frequency: eigenvalues <= lambda_500 of the head
    lam500 = load_or_compute_basis(V, F, 500).eigenvalues[-1]
    k = int(np.searchsorted(lam, lam500, side="right"))
    assert 10 < k < len(ids) // 2
    coef = np.einsum("nj,n,bnc->bjc", Ufull, mass, D)
    dense_share = float((coef[:, k:] ** 2).sum() / (coef ** 2).sum())
    hi, tot = im.energy_above_k(D, compute_basis(Vs, Fs, k, method="eigsh", on_cluster="ignore"))
    assert np.isclose(tot, float(np.einsum("bnc,n,bnc->", D, mass, D)), rtol=1e-12)
    assert np.isclose(tot, float((coef ** 2).sum()), rtol=1e-8)  # Parseval over all eigenvectors
    assert abs(hi / tot - dense_share) < 1e-6
    assert dense_share >= 0.9


def test_swap_group_takes_one_factor_group(ict_root):
    from spectralmesh.data.ict_multi import sample_factors, swap_detail, swap_group

    f = sample_factors(4, seed=2)
    for g in ("identity", "expression", "detail"):
        s = swap_group(f, [0, 1], [2, 3], g)
        assert np.array_equal(s.identity, f.identity[[2, 3]] if g == "identity" else f.identity[[0, 1]])
        assert np.array_equal(s.expression, f.expression[[2, 3]] if g == "expression" else f.expression[[0, 1]])
        assert np.array_equal(s.pore_seed, f.pore_seed[[2, 3]] if g == "detail" else f.pore_seed[[0, 1]])
        same = swap_group(f, [1], [1], g)
        assert np.array_equal(same.identity, f.identity[[1]]) and np.array_equal(same.expression, f.expression[[1]])
    d = swap_detail(f, [0], [2])
    assert np.array_equal(swap_group(f, [0], [2], "detail").detail_latent, d.detail_latent)
    with pytest.raises(Exception, match="unknown factor group 'pose'"):
        swap_group(f, [0], [1], "pose")
