"""evaluate's report.md (issue 21, item 5): the render rows are written, and an error while
rendering them is not swallowed (a bare ``except Exception`` once hid a NameError there)."""
from __future__ import annotations

from types import SimpleNamespace

import pytest


def _results(tiny_models):
    """A results set as evaluate makes it, for one trained model ("ours") scored on each split."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.metrics.scoring import score_reconstructions
    from spectralmesh.prepared import load_aligned

    run = tiny_models["runs"][1.0]
    model = MeshModel.load(run)
    splits = {}
    for split in ("train", "val", "test"):
        A = load_aligned(tiny_models["prep"], split)
        splits[split] = score_reconstructions(model.reconstruct(A), A, model.faces)
    return {"ours": {"label": "ours γ=1", "splits": splits, "run": str(run), "epochs": 2, "steps": 2}}


def _write(tmp_path, tiny_models):
    from spectralmesh.workflows.evaluate_report import write_eval_report

    cfg = SimpleNamespace(out=tmp_path, dataset=tiny_models["data"], k=50, seed=0, tile_scale=1.0)
    return write_eval_report(cfg, _results(tiny_models), {"preset": "tiny"}, None,
                             prepared_of=lambda out, variant: tiny_models["prep"])


def test_report_has_its_render_rows(tmp_path, tiny_models):
    report = _write(tmp_path, tiny_models).read_text()
    assert "## Worst and median test meshes (by our L1)" in report
    assert "![renders](render_rows.png)" in report and "skipped" not in report
    png = (tmp_path / "render_rows.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_an_error_in_the_render_rows_is_not_swallowed(tmp_path, tiny_models, monkeypatch):
    import spectralmesh.render as render

    def broken(*a, **k):
        return undefined_name  # noqa: F821 - the kind of bug the old `except Exception` hid

    monkeypatch.setattr(render, "figure_reconstruction_rows", broken)
    with pytest.raises(NameError):
        _write(tmp_path, tiny_models)
    assert not (tmp_path / "report.md").exists()
