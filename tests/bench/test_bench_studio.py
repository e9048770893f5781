"""bench studio --run-idle (issue 28, item 3): the decode of a model whose graph decoders are idle
is timed with those decoders run, and running them changes no output."""
import numpy as np
import torch

from spectralmesh.apps.model import MeshModel
from spectralmesh.bench.studio import run_idle_paths


def test_run_idle_runs_the_skipped_decoders_and_decodes_the_same(tiny_models):
    model = MeshModel.load(tiny_models["runs"][1.0])  # its own copy: the weights are edited below
    net = model.net.module
    with torch.no_grad():  # the closed-form start's decoders: last block's basis and mix at 0
        for dec in net.decoders.values():
            dec.blocks[-1].conv.basis.zero_()
            if dec.blocks[-1].res.mix is not None:
                dec.blocks[-1].res.mix.zero_()
    skipped = net.skip_idle()
    assert sorted(skipped["decoders"]) == sorted(net.band_names) and net._skip_idle
    codes = {b: np.random.default_rng(0).standard_normal((2, *v.shape[1:])) for b, v in
             model.encode(np.asarray(model.pipeline.mean)[None]).items()}
    idle = model.decode_features(codes)
    assert run_idle_paths(model, False) is model and net._skip_idle  # off: nothing changes
    run_idle_paths(model, True)
    assert not net._skip_idle
    ran = model.decode_features(codes)
    for b in idle:
        np.testing.assert_allclose(ran[b], idle[b], rtol=0, atol=1e-6)


def test_moves_from_a_client_process_and_a_client_thread(model_g0, tmp_path):
    """bench studio's ``move``: the page client in its own process (as a browser) or in a thread;
    each move yields one latency and the server's breakdown of that move's render."""
    import pytest

    pytest.importorskip("viser")
    from spectralmesh.bench.studio import _moves
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    st = StudioState(model_g0, out=tmp_path / "exports")
    studio = Studio(st, port=0)
    try:
        assert studio.wait_rendered(0, timeout=60)
        for client in ("process", "thread"):
            frames = studio.frames
            lat, parts = _moves(studio, 4, client)
            lat2, _ = _moves(studio, 4, client)  # again from where the last moves left the slider
            assert len(lat2) == 4
            assert len(lat) == 4 and len(parts) == 4 and all(x > 0 for x in lat)
            assert studio.frames - frames == 2 * (4 + 3)  # one render per move, warm-up included
            assert all(p["network_ms"] > 0 and p["total_ms"] >= p["network_ms"] for p in parts)
    finally:
        studio.stop()
