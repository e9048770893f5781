"""More than two bands in the applications (issue 22, item 1): transfer of any bands, a weight per
band in eq. 10, the grid with the middle bands held, and the CLI over a three-band model."""
import numpy as np
import pytest


@pytest.fixture(scope="module")
def three(three_band):
    return three_band


def test_transfer_takes_the_named_bands(three):
    from spectralmesh.apps.transfer import detail_bands, transfer

    m, A = three["model"], three["A"]
    assert m.bands == ["high", "mid", "low"] and detail_bands(m) == ["high"]
    cA, cB = m.encode(A[:1]), m.encode(A[1:])
    for bands in (["high"], ["mid", "high"], ["low"]):
        want = {b: (cB if b in bands else cA)[b] for b in m.bands}
        assert np.allclose(transfer(m, A[:1], A[1:], bands), m.decode(want), atol=1e-6)
    S = transfer(m, A[:1], A[1:])
    assert np.abs(S - m.reconstruct(A[:1])).max() > 1e-6  # the detail moved: the mesh changed
    for bad, says in ((["low", "mid", "high"], "some but not all"), (["foo"], "no band 'foo'"),
                      (["mid", "mid"], "named twice")):
        with pytest.raises(Exception, match=says):
            transfer(m, A[:1], A[1:], bad)


def test_blend_has_a_weight_per_band(three):
    from spectralmesh.apps.interpolate import blend, check_weights, interpolation_grid

    m, A = three["model"], three["A"]
    rec = m.decode(m.encode(A))
    out = blend(m, A[0], A[1], [{}, {"low": 1, "mid": 1, "high": 1}, {"mid": 1}, {"mid": 0.5}])
    assert np.allclose(out[0], rec[0], atol=1e-6) and np.allclose(out[1], rec[1], atol=1e-6)
    cA, cB = m.encode(A[:1]), m.encode(A[1:])
    assert np.allclose(out[2], m.decode({"high": cA["high"], "mid": cB["mid"], "low": cA["low"]})[0], atol=1e-6)
    half = m.decode({"high": cA["high"], "mid": 0.5 * (cA["mid"] + cB["mid"]), "low": cA["low"]})[0]
    assert np.allclose(out[3], half, atol=1e-6)
    assert check_weights(m, {"mid": 0.25}) == {"high": 0.0, "mid": 0.25, "low": 0.0}
    with pytest.raises(Exception, match="no band 'foo'"):
        check_weights(m, {"foo": 0.5})
    with pytest.raises(Exception, match=r"must be in \[0, 1\]"):
        check_weights(m, {"mid": 1.5})
    grid, al, be = interpolation_grid(m, A[0], A[1], steps=2, others={"mid": 1.0})
    assert np.allclose(grid[0, 0], out[2], atol=1e-6)  # alpha = beta = 0: only the held mid band is B's


def test_cli_over_a_three_band_model(three, tmp_path):
    """encode/decode keyed by band, edit --band mid, transfer --bands, interpolate --weights: each writes
    what the API gives."""
    from spectralmesh.cli import main
    from spectralmesh.io import read_mesh

    m, run = three["model"], three["root"] / "m"
    data = sorted(three["data"].glob("*.ply"))[:2]
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    for p, src in ((a, data[0]), (b, data[1])):
        p.write_bytes(src.read_bytes())
    A, _ = m.align(np.stack([read_mesh(p).vertices for p in (a, b)]), mode="rigid")
    assert main(["encode", "--model", str(run), str(a), str(b), "--out", str(tmp_path / "c.json"),
                 "--align", "rigid"]) == 0
    import json

    doc = json.loads((tmp_path / "c.json").read_text())
    assert list(doc["bands"]) == ["high", "mid", "low"]
    assert main(["transfer", "--model", str(run), "--shape", str(a), "--detail", str(b), "--bands", "mid,high",
                 "--out", str(tmp_path / "t"), "--frame", "model", "--align", "rigid"]) == 0
    cA, cB = m.encode(A[:1]), m.encode(A[1:])
    want = m.decode({"high": cB["high"], "mid": cB["mid"], "low": cA["low"]})[0]
    got = read_mesh(tmp_path / "t" / "a_with_b_detail.ply").vertices
    assert np.abs(got - want).max() < 1e-5
    assert main(["interpolate", "--model", str(run), str(a), str(b), "--weights", "mid=1", "--out",
                 str(tmp_path / "i"), "--frame", "model", "--align", "rigid"]) == 0
    got = read_mesh(tmp_path / "i" / "interp_high0.00_mid1.00_low0.00.ply").vertices
    want = m.decode({"high": cA["high"], "mid": cB["mid"], "low": cA["low"]})[0]
    assert np.abs(got - want).max() < 1e-5
    assert main(["edit", "--model", str(run), str(a), "--band", "mid", "--add", "0=2", "--out", str(tmp_path / "e"),
                 "--frame", "model", "--align", "rigid"]) == 0
    e = read_mesh(tmp_path / "e" / "a_edit_mid_00.ply").vertices
    assert np.abs(e - m.decode(cA)[0]).max() > 1e-6
