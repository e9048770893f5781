import json

import numpy as np

from spectralmesh.workflows.evaluate import DEFAULT_VARIANTS, EvalConfig, evaluate


def test_evaluate_tiny_on_12_heads(tmp_path, ict_root):
    from spectralmesh.data.ict_dataset import build_ict_dataset

    data = build_ict_dataset(tmp_path / "data", n=12, seed=2, n_modes=40, src=ict_root, progress=False)
    # the default variants but those the next tests train (ours, ours_g04, spectral_pca: the multi-frequency
    # test; euclidean: Table 2), to keep CI short: every default variant runs in this file
    variants = tuple(v for v in DEFAULT_VARIANTS if v not in ("ours", "ours_g04", "spectral_pca", "euclidean"))
    cfg = EvalConfig(dataset=data, out=tmp_path / "eval", preset="tiny", epochs=1, k=50, device="cpu", progress=False,
                     variants=variants, figure_steps=3, edit_columns=1, tile_scale=0.5)
    summary = evaluate(cfg)
    doc = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert doc == json.loads(json.dumps(summary))
    assert set(doc["variants"]) == set(variants) and "ours_g04" in DEFAULT_VARIANTS
    assert DEFAULT_VARIANTS[:2] == ("ours_e", "spectral_pca")  # the shipped default and its closed form first
    for v, d in doc["variants"].items():
        for split in ("train", "val", "test"):
            assert d[split]["n"] >= 1
            assert d[split]["l1_x1e3"] > 0 and d[split]["dame_x1e2"] >= 0 and d[split]["dihedral_x1e2"] >= 0
    report = (tmp_path / "eval" / "report.md").read_text()
    assert "Table 3" in report and "Table 4" in report and (tmp_path / "eval" / "pareto_test.png").is_file()
    assert "PCA-9" in doc["variants"]["pca64"]["label"]  # 10 training meshes: 9 components, said so
    assert "per vertex" in report and "DAME*" in report and "tiny" in report
    # a rerun reuses every finished variant, and then the report and its figures
    stamp = {q: q.stat().st_mtime_ns for q in (tmp_path / "eval").rglob("*") if q.is_file()}
    again = evaluate(cfg)
    assert again == doc
    assert {q: q.stat().st_mtime_ns for q in (tmp_path / "eval").rglob("*") if q.is_file()} == stamp


def test_evaluate_on_a_multi_frequency_set_reports_swaps_and_figures(tmp_path, ict_root):
    from spectralmesh.data.ict_multi import build_ict_multi_dataset

    data = build_ict_multi_dataset(tmp_path / "data", n=10, seed=1, src=ict_root, progress=False)
    cfg = EvalConfig(dataset=data, out=tmp_path / "eval", preset="tiny", epochs=1, k=30, device="cpu",
                     variants=("ours", "ours_g04", "ours_hv", "spectral_pca", "pca64"), progress=False, figure_steps=3,
                     edit_columns=1, tile_scale=0.5)
    summary = evaluate(cfg)
    apps = summary["applications"]
    assert set(apps["band_swap"]) == {"ours γ=1", "ours γ=0.4", "ours γ=1, high per vertex", "spectral PCA"}
    # the closed-form linear reference moves the detail (tau well above the untrained networks')
    assert apps["band_swap"]["spectral PCA"]["detail_transferred"] > 0.05
    assert apps["band_swap"]["spectral PCA"]["leak_high_to_low"] < 1e-9
    for r in apps["band_swap"].values():
        assert r["n"] >= 1 and r["swap"]["l1_x1e3"] > 0 and r["leak_high_to_low"] >= 0
        assert np.isfinite(r["detail_transferred"])
    # ours_hv: its own prepared directory, the high band normalised per vertex; ours and ours_g04 share one
    meta = json.loads((tmp_path / "eval" / "prepared" / "ours_dr_norm_vertex" / "prepared.json").read_text())
    assert {b["name"]: b["representation"] for b in meta["bands"]} == {"high": "dr_norm_vertex", "low": "euclidean_std"}
    assert sorted(p.name for p in (tmp_path / "eval" / "prepared").iterdir()) == [
        "euclidean", "ours", "ours_dr_norm_vertex", "ours_euclidean_std"]
    assert apps["diversity"]["ours γ=1"]["data"] > 0
    report = (tmp_path / "eval" / "report.md").read_text()
    assert "Band swap against the truth" in report and "figures/interpolation_ours" in report
    assert len(list((tmp_path / "eval" / "figures").glob("edit_*.png"))) == 8
    # the swap rows: A, B, truth, transfer, |S - R_A| beside |T - A|, one figure per model, in the report
    swaps = sorted((tmp_path / "eval" / "figures").glob("swap_*.png"))
    assert len(swaps) == 4 and all(f"figures/{p.name}" in report for p in swaps)


def test_evaluate_table2_architectures(tmp_path, ict_root):
    from spectralmesh.data.ict_dataset import build_ict_dataset
    from spectralmesh.workflows.evaluate import TABLE2_VARIANTS

    data = build_ict_dataset(tmp_path / "data", n=10, seed=2, n_modes=20, src=ict_root, progress=False)
    # the four other architectures; "ours" (and its figures) runs in the tests above, to keep CI short
    variants = tuple(v for v in TABLE2_VARIANTS if v != "ours")
    cfg = EvalConfig(dataset=data, out=tmp_path / "eval", preset="tiny", epochs=1, k=30, device="cpu",
                     variants=variants, progress=False, tile_scale=0.5)
    summary = evaluate(cfg)
    assert set(summary["variants"]) == set(variants) and len(variants) == 4
    report = (tmp_path / "eval" / "report.md").read_text()
    assert "Table 2: architectures" in report and "FeaStNet" in report and "spiralnet" in report
    doc = json.loads((tmp_path / "eval" / "variants" / "feastnet.json").read_text())
    assert doc["architecture"] == "feastnet" and doc["parameters"] > 0 and doc["seconds_per_epoch"] > 0
