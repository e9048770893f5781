"""The studio server against hostile page messages, over viser's websocket protocol (no browser).

A Python websocket client speaks what the page speaks (msgpack GuiUpdateMessage); bad values,
unknown widgets, garbage frames and huge strings must leave the server serving and the state
unchanged, each ignored with a logged line.
"""
from __future__ import annotations

import logging
import time

import numpy as np
import pytest

pytest.importorskip("viser")
pytest.importorskip("websockets.sync.client")
pytest.importorskip("msgspec")
pytest.importorskip("zstandard")


def PageClient(port: int):
    """What the page speaks (the benchmark's client, spectralmesh.bench.studio.PageClient)."""
    from spectralmesh.bench.studio import PageClient as Client

    return Client(port, open_timeout=20)


def _wait(cond, timeout=30.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture()
def studio(model_g0, tmp_path):
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    st = StudioState(model_g0, out=tmp_path / "exports")
    s = Studio(st, port=0)
    assert s.wait_rendered(0, timeout=60)
    yield s
    s.stop()


def test_bad_messages_never_crash_the_server(studio, caplog):
    st = studio.state
    slider = studio.sliders["low"][0]._impl.uuid
    alpha = studio.alpha._impl.uuid
    picker = studio.picker._impl.uuid
    name = studio.export_name._impl.uuid
    export = studio.export_mesh_btn._impl.uuid
    snap = {b: v.copy() for b, v in st.codes.items()}
    page = PageClient(studio.port)
    assert _wait(lambda: page.frames > 0)
    def ignored() -> int:
        return sum("ignored" in r.getMessage() for r in caplog.records if r.name == "spectralmesh.studio")

    def expect_ignored(uuid, value) -> None:
        # one message at a time: a widget's callback reads the widget's latest value
        n = ignored()
        page.update(uuid, value)
        assert _wait(lambda: ignored() > n, 20), (uuid, repr(value)[:40])

    with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
        for v in (float("nan"), float("inf"), -float("inf"), 1e308, 5.0, -3.5):
            expect_ignored(slider, v)
            expect_ignored(alpha, v if v != 5.0 else 1.5)
        expect_ignored(picker, "x" * 100_000)  # a huge string
        expect_ignored(picker, "no such mesh")
        expect_ignored(picker, 12)  # viser casts it to "12": unknown
        page.update(name, "../../etc/passwd")  # read when the export button is pressed
        assert _wait(lambda: studio.export_name.value == "../../etc/passwd")
        n = ignored()
        page.send({"type": "GuiUpdateMessage", "uuid": export, "updates": {"value": True}})  # export that name
        assert _wait(lambda: ignored() > n, 20)
        # what viser itself refuses (its cast fails, unknown widget/property/message): no effect
        page.update(slider, "garbage")
        page.update(slider, [1, 2, 3])
        page.update("no-such-widget", 1.0)
        page.send({"type": "GuiUpdateMessage", "uuid": slider, "updates": {"value": 0.5, "no_such_prop": 1}})
        page.send({"type": "NoSuchMessage"})
    lines = [r.getMessage() for r in caplog.records if r.name == "spectralmesh.studio"]
    assert any("not finite" in x for x in lines) and any("outside" in x for x in lines)
    assert any("longer than" in x for x in lines) and any("unknown" in x for x in lines)
    assert any("export name" in x for x in lines)
    assert all(len(x) < 300 for x in lines)
    for b in st.bands:
        np.testing.assert_array_equal(st.codes[b], snap[b])
    assert not st.exports and studio.errors == 0
    # garbage bytes end that connection at most; the server keeps serving others
    page.ws.send(b"\x00\xffnot msgpack")
    page2 = PageClient(studio.port)
    n0 = st.n_decodes
    page2.update(slider, 1.0)
    assert _wait(lambda: st.n_decodes > n0 and studio.pushed_serial >= st.last.serial)
    assert st.directions["low"].coords(st.decoded_codes["low"])[0] == pytest.approx(1.0, abs=1e-9)
    page2.update(slider, 1.0 + 1e-3)
    assert _wait(lambda: abs(st.directions["low"].coords(st.codes["low"])[0] - 1.001) < 1e-9)
    page.close()
    page2.close()


def test_loopback_default_and_warning_for_other_hosts(model_g0, tmp_path, monkeypatch):
    from spectralmesh.studio import server as studio_mod
    from spectralmesh.studio.state import StudioState

    assert studio_mod.is_loopback("127.0.0.1") and studio_mod.is_loopback("::1")
    assert not studio_mod.is_loopback("0.0.0.0") and not studio_mod.is_loopback("192.168.1.5")
    made = []

    class FakeStudio:
        def __init__(self, state, host, port, heatmap):
            made.append(host)
            self.port = 8080
            self.url = f"http://{host}:{port}"

    monkeypatch.setattr(studio_mod, "Studio", FakeStudio)
    st = StudioState(model_g0, prepared=None, out=tmp_path)
    said = []
    studio_mod.run_studio(st, host="0.0.0.0", port=8080, announce=said.append)
    assert made == ["0.0.0.0"] and "WARNING" in said[0] and "0.0.0.0" in said[0]
    said.clear()
    studio_mod.run_studio(st, host="127.0.0.1", port=8080, announce=said.append)
    assert not any("WARNING" in s for s in said)
    # the command's default host is loopback
    import argparse

    from spectralmesh.cli import studio as cli_studio

    p = argparse.ArgumentParser()
    cli_studio.register(p.add_subparsers())
    args = p.parse_args(["studio", "--model", "RUN"])
    assert args.host == "127.0.0.1" and args.port == 8080 and args.out == "studio_exports"


def test_three_band_studio_has_a_group_and_a_blend_weight_per_band(three_band, tmp_path, caplog):
    """The page of a three-band model: a slider group per band, and the middle band's blend weight
    moves its code to B's (over the websocket, as the page sends it); a bad weight is ignored."""
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    st = StudioState(three_band["model"], prepared=three_band["prep"], out=tmp_path / "exports", n_directions=2)
    s = Studio(st, port=0)
    try:
        assert s.wait_rendered(0, timeout=60)
        assert set(s.sliders) == {"high", "mid", "low"} and set(s.mid_sliders) == {"mid"}
        page = PageClient(s.port)
        assert _wait(lambda: page.frames > 0)
        b_codes = st._entry_codes(st.library[st.blend_b])
        with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
            page.update(s.mid_sliders["mid"]._impl.uuid, 1.5)
            assert _wait(lambda: any("mid weight" in r.getMessage() for r in caplog.records), 20)
            page.update(s.mid_sliders["mid"]._impl.uuid, 1.0)
            assert _wait(lambda: st.mid_weights["mid"] == 1.0 and np.array_equal(st.codes["mid"], b_codes["mid"]), 20)
        assert not np.array_equal(st.codes["low"], b_codes["low"])  # the low band stays A's
        page.close()
    finally:
        s.stop()
