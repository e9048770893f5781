"""The main job's wiring, small: 10 heads, tiny preset, 1 epoch (the real run is `make demo`)."""
import json

from spectralmesh.workflows.demo import DemoConfig, run_demo


def test_demo_small_end_to_end(tmp_path, ict_root):
    cfg = DemoConfig(out=tmp_path / "demo", n=10, data="ict", seed=0, k=50, preset="tiny", epochs=1, src=str(ict_root),
                     device="cpu", n_edits=2, grid_steps=2, edit_columns=1, progress=False, tile_scale=0.5)
    report = run_demo(cfg)
    html = report.read_text()
    assert report.name == "report.html" and html.count("data:image/png;base64,") >= 8
    res = json.loads((tmp_path / "demo" / "results.json").read_text())
    assert {"spectral, gamma=1", "spectral, gamma=0.4", "closed form (train --preset pca)"} <= set(res["models"])
    assert set(res["disentanglement"]) == {"spectral gamma=1", "spectral gamma=0.4", "single"}
    assert res["diversity"]["gamma = 1"]["fitted"] > 0 and res["preset"].startswith("tiny")
    # a rerun reuses the dataset, the prepared features and the finished models
    from spectralmesh.prepare import prepare
    from spectralmesh.train.runs import ensure_trained, run_status

    run = tmp_path / "demo" / "model_gamma1"
    stamp = (run / "weights.safetensors").stat().st_mtime_ns
    assert run_status(run)["finished"]
    assert ensure_trained(tmp_path / "demo" / "prepared", run, "tiny", 1.0, 1, 0, "cpu", False,
                          say=lambda s: None) == "reused"
    assert (run / "weights.safetensors").stat().st_mtime_ns == stamp
    feats = tmp_path / "demo" / "prepared" / "features.safetensors"
    stamp = feats.stat().st_mtime_ns
    prepare(tmp_path / "demo" / "data", tmp_path / "demo" / "prepared", k=50, progress=False)
    assert feats.stat().st_mtime_ns == stamp


def test_demo_on_the_multi_frequency_set_reports_swaps(tmp_path, ict_root):
    cfg = DemoConfig(out=tmp_path / "demo", n=20, seed=0, k=30, preset="tiny", epochs=1, src=str(ict_root),
                     device="cpu", n_edits=2, grid_steps=2, edit_columns=1, progress=False, tile_scale=0.5)
    assert cfg.data == "ict-multi"
    run_demo(cfg)
    res = json.loads((tmp_path / "demo" / "results.json").read_text())
    assert set(res["band_swap"]) == {"gamma=1", "gamma=0.4", "closed form"}
    assert "Band swap against the truth" in (tmp_path / "demo" / "report.html").read_text()
    # the first result: the closed-form model and its report, written before any network trained
    demo = tmp_path / "demo"
    early = json.loads((demo / "results_closed_form.json").read_text())
    assert early["metrics"] == res["models"]["closed form (train --preset pca)"]
    assert early["band_swap"]["closed form"]["detail_transferred"] == res["band_swap"]["closed form"]["detail_transferred"]
    html = (demo / "report_closed_form.html").read_text()
    assert "spectralmesh studio --model" in html and "Band swap against the truth" in html
    assert (demo / "report_closed_form.html").stat().st_mtime_ns < (demo / "model_gamma1" / "weights.safetensors").stat().st_mtime_ns
    t = json.loads((demo / "timings.json").read_text())
    assert list(t).index("first result") < list(t).index("train gamma=1")
