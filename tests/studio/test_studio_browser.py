"""The studio as a person uses it: headless Chromium opens the page, waits for the mesh, moves a
band slider and the alpha/beta sliders, exports, and looks at the screen.

Asserts (a) the server decoded the codes the page asked for, (b) the exported mesh differs from
the start in the expected band only (gamma = 0: section 5, eq. 9), (c) screenshots are not
blank and change after a move. Needs Debian's ``chromium`` (``apt-get install chromium``; CI's
``.ci/run`` installs it) and ``playwright`` (driving the system browser); skipped with a message
otherwise. The docs' screenshots of the same page (docs/studio.png, docs/studio_high.png) are
written by ``python -m tools.docs.studio_pictures``.
"""
from __future__ import annotations

import numpy as np
import pytest

from browser_kit import CHROMIUM, LAUNCH_ARGS, browser_missing, open_studio_page
from browser_kit import changed as _changed
from browser_kit import drawn as _drawn
from browser_kit import press as _press
from browser_kit import view as _view
from browser_kit import wait as _wait

if browser_missing():
    pytest.skip(browser_missing(), allow_module_level=True)
from playwright.sync_api import sync_playwright  # noqa: E402

pytest.importorskip("viser")






def _band_shares(model, D: np.ndarray) -> dict[str, float]:
    e = {b: float(np.asarray(v).ravel()[0]) for b, v in model.pipeline.band_energy(D[None]).items()}
    tot = sum(e.values())
    return {b: v / tot for b, v in e.items()}


def _open(browser, studio):
    """A page on the studio, once it is ready (connected, panel built, first decode shown, mesh drawn)."""
    page = open_studio_page(browser, studio.url)
    _wait(lambda: _drawn(_view(page)), 45, "the mesh on screen")
    return page


@pytest.fixture()
def studio(model_g0, tmp_path):
    """The studio on the tiny gamma-0 model."""
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    st = StudioState(model_g0, out=tmp_path / "exports")
    s = Studio(st, port=0)
    yield s
    s.stop()


def test_studio_in_headless_chromium(studio):
    from spectralmesh.io import read_mesh

    st, model = studio.state, studio.state.model
    assert st.base_id == "train:0"
    assert st.gamma == 0.0  # gamma = 0: each decoder sees only its band's code (section 5)
    start = st.start.copy()
    low0 = st.codes["low"].copy()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        try:
            page = _open(browser, studio)
            shot0 = _view(page)

            # --- a low-band slider: End = +3 standard deviations along the first direction
            _press(page, studio.sliders["low"][0], "End")
            want = st.directions["low"].moved(low0, 0, 3.0)
            _wait(lambda: st.last is not None and np.allclose(st.decoded_codes["low"], want, atol=1e-9)
                  and studio.pushed_serial >= st.last.serial, 30, "the decode of the moved slider")
            np.testing.assert_array_equal(st.decoded_codes["high"], st.library["train:0"].codes["high"])  # (a)
            _wait(lambda: _changed(shot0, _view(page)), 30, "the mesh to change on screen")
            shot1 = _view(page)
            assert _drawn(shot1)  # (c)

            page.get_by_role("button", name="Export mesh").click()
            _wait(lambda: len(st.exports) == 1, 30, "the export")
            X = read_mesh(st.exports[0]).vertices
            D = X - st.export_frame(start)[0]  # the change, in the export's (data) units
            assert np.abs(D).max() > 1e-3
            share = _band_shares(model, D)
            assert share["low"] > 1 - 1e-6 and share["high"] < 1e-6, share  # (b): the low band only

            # --- the heat map of the change from the start, with its colour bar
            n = studio.frames
            page.get_by_text("heat map of the change").click()
            page.get_by_text("change from the start mesh").first.wait_for(timeout=30_000)
            _wait(lambda: studio.frames > n and studio.heat.visible, 30, "the heat-map frame")
            _wait(lambda: _changed(shot1, _view(page)), 30, "the heat map on screen")
            shot2 = _view(page)
            assert _drawn(shot2)  # (c)

            # --- eq. 10: beta (low band) to 1 takes B's low code and keeps A's high code
            a, b = st.library[st.blend_a], st.library[st.blend_b]
            assert (st.blend_a, st.blend_b) == ("train:0", "train:1")
            _press(page, studio.beta, "End")
            _wait(lambda: st.beta == 1.0 and np.array_equal(st.decoded_codes["low"], b.codes["low"])
                  and studio.pushed_serial >= st.last.serial, 30, "the beta decode")
            np.testing.assert_array_equal(st.decoded_codes["high"], a.codes["high"])  # (a)
            page.get_by_role("button", name="Export mesh").click()
            _wait(lambda: len(st.exports) == 2, 30, "the second export")
            D = read_mesh(st.exports[1]).vertices - st.export_frame(start)[0]
            share = _band_shares(model, D)
            assert share["high"] < 1e-6, share  # (b): A's fine detail kept exactly at gamma 0

            # --- alpha (high band) to 1: both codes are B's
            _press(page, studio.alpha, "End")
            _wait(lambda: st.alpha == 1.0 and np.array_equal(st.decoded_codes["high"], b.codes["high"])
                  and studio.pushed_serial >= st.last.serial, 30, "the alpha decode")
            np.testing.assert_array_equal(st.decoded_codes["low"], b.codes["low"])  # (a)
            np.testing.assert_allclose(st.current, model.decode({k: v[None] for k, v in b.codes.items()})[0],
                                       atol=1e-12, rtol=0)
            _wait(lambda: _changed(shot2, _view(page)), 30, "the blend on screen")
            assert _drawn(_view(page))  # (c)

            assert studio.errors == 0
        finally:
            browser.close()


def test_high_band_slider_moves_the_detail(studio):
    """A high-band slider (issue 20): the decode follows it, the change shows on screen and lies in
    the high band (exactly at gamma = 0)."""
    st, model = studio.state, studio.state.model
    assert st.gamma == 0.0
    high0 = st.codes["high"].copy()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        try:
            page = _open(browser, studio)
            page.get_by_text("heat map of the change").click()
            page.get_by_text("change from the start mesh").first.wait_for(timeout=30_000)
            shot0 = _view(page)
            start = st.current.copy()
            _press(page, studio.sliders["high"][0], "End")
            want = st.directions["high"].moved(high0, 0, 3.0)
            _wait(lambda: st.last is not None and np.allclose(st.decoded_codes["high"], want, atol=1e-9)
                  and studio.pushed_serial >= st.last.serial, 30, "the decode of the moved high slider")
            np.testing.assert_array_equal(st.decoded_codes["low"], st.library["train:0"].codes["low"])
            _wait(lambda: _changed(shot0, _view(page)), 30, "the high-band change on screen")
            D = st.current - start
            assert np.abs(D).max() > 0
            share = _band_shares(model, D)
            assert share["high"] > 1 - 1e-6, share
            assert studio.errors == 0
        finally:
            browser.close()
