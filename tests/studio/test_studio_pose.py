"""The studio's pose panel (``studio --pose-map``, issue 36 item 5): joint and phenotype sliders
that synthesise a pose through a pose map (paper section 8, (P1) of :mod:`spectralmesh.apps.pose`).

On 60 posed hands of ``data anny`` (seed 0), prepared at k = 40, the closed-form model and its
ridge pose map: a finger's flexion moves that finger most (its vertices: those whose largest
skinning weight is on the finger's bones) and the state is ``model.decode(pm.predict(...))``;
the heat map compares with the synthesised rest pose of the same phenotype; page values are
checked like every other studio value; the rest-pose button; ``--model`` beside ``--pose-map``
must be the pose map's model. The page itself: over viser's websocket protocol, and in headless
Chromium (skipped like tests/studio/test_studio_browser.py without Chromium or playwright).
"""
from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

FINGER_DOF = "finger2-1.R:flex"  # the index finger's knuckle (MCP) flexion, 0..90 degrees
from browser_kit import CHROMIUM, LAUNCH_ARGS, browser_missing, open_studio_page
from browser_kit import changed as _changed
from browser_kit import drawn as _drawn
from browser_kit import view as _view
from browser_kit import wait as _wait


@pytest.fixture(scope="module")
def hands(tmp_path_factory):
    """The hand set, its prepared directory, the closed-form model and its ridge pose map."""
    pytest.importorskip("anny", reason="anny not installed: pip install 'spectralmesh[anny]'")
    from spectralmesh.apps.pose import PoseMap
    from spectralmesh.data.articulated import build_anny_dataset
    from spectralmesh.prepare import prepare
    from spectralmesh.train import train
    from spectralmesh.workflows.pose import fit

    root = tmp_path_factory.mktemp("studio_pose")
    data = build_anny_dataset(root / "hands", part="hand", n=60, seed=0, progress=False)
    prep = prepare(data, root / "prep", k=40, cache_dir=root / "cache", progress=False)
    model = root / "model"
    train(prep, model, preset="pca", device="cpu", progress=False, cache_dir=root / "cache", log=lambda s: None)
    fit(model, root / "posemap", data=data, log=lambda s: None)
    pm = PoseMap.load(root / "posemap")
    return {"root": root, "data": data, "model_dir": model, "pose_dir": root / "posemap", "pm": pm,
            "model": pm.load_model()}


@pytest.fixture()
def state(hands, tmp_path):
    from spectralmesh.studio.state import StudioState

    return StudioState(hands["model"], out=tmp_path / "exports", pose_map=hands["pm"])


def _rest(spec) -> np.ndarray:
    return np.array([0.0 if d.lo <= 0 <= d.hi else d.lo for d in spec.dofs])


def _mid_phenotype(spec) -> np.ndarray:
    return np.array([(lo + hi) / 2 for _, lo, hi in spec.phenotypes])


def _synth(hands, angles, phenotype) -> np.ndarray:
    pm = hands["pm"]
    return hands["model"].decode(pm.predict(np.asarray(angles)[None], np.asarray(phenotype)[None]))[0]


def _on_finger(spec, dof_name: str) -> np.ndarray:
    """(N,) True where a vertex's largest skinning weight is on a bone of ``dof_name``'s finger."""
    from spectralmesh.data.anny_rig import rig

    r = rig(spec.name)
    group = spec.dof(dof_name).group
    bones = {d.bone for d in spec.dofs if d.group == group}
    return np.isin(np.asarray(r.bones)[np.argmax(r.weights, axis=1)], sorted(bones))


def test_finger_flex_moves_that_finger_and_is_the_synthesis(state, hands):
    st, pm, model = state, hands["pm"], hands["model"]
    spec = pm.spec
    assert spec.groups == ("wrist", "thumb", "index", "middle", "ring", "little")
    rest, ph = _rest(spec), _mid_phenotype(spec)
    # the studio opens on the synthesised rest pose, the blend's A
    assert st.base_id == "pose" and st.blend_a == "pose" and st.library["pose"].kind == "pose"
    np.testing.assert_array_equal(st.pose.angles, rest)
    np.testing.assert_array_equal(st.pose.phenotype, ph)
    rest_mesh = st.current.copy()
    np.testing.assert_allclose(rest_mesh, _synth(hands, rest, ph), atol=1e-12, rtol=0)
    ref, label = st.heat_reference()
    assert "rest pose" in label
    np.testing.assert_allclose(ref, rest_mesh, atol=1e-12, rtol=0)

    d = spec.dof(FINGER_DOF)
    assert d.group == "index" and st.set_pose(FINGER_DOF, d.hi)
    angles = rest.copy()
    angles[spec.dof_names.index(FINGER_DOF)] = d.hi
    want = pm.predict(angles[None], ph[None])
    for b in st.bands:
        np.testing.assert_array_equal(st.codes[b], want[b][0])
    np.testing.assert_allclose(st.current, model.decode(want)[0], atol=1e-12, rtol=0)
    # the bent finger moved most: its vertices, and the one that moved farthest
    change = np.linalg.norm(st.current - rest_mesh, axis=1)
    on = _on_finger(spec, FINGER_DOF)
    assert 100 < on.sum() < len(on) / 3
    assert change[on].mean() > 2.0 * change[~on].mean(), (change[on].mean(), change[~on].mean())
    assert on[np.argmax(change)]
    # the heat map's reference stays the rest pose of the same phenotype (the start is the bent pose)
    ref, _ = st.heat_reference()
    np.testing.assert_allclose(ref, rest_mesh, atol=1e-12, rtol=0)
    np.testing.assert_allclose(st.start, st.current, atol=1e-12, rtol=0)

    # the band sliders move from the synthesis as from any mesh; "reset band" goes back to it
    assert st.set_slider("low", 0, 1.5)
    assert st.directions["low"].coords(st.codes["low"])[0] == pytest.approx(1.5, abs=1e-9)
    np.testing.assert_array_equal(st.codes["high"], want["high"][0])
    assert st.base_id == "pose"
    assert st.reset_band("low")
    np.testing.assert_array_equal(st.codes["low"], want["low"][0])

    # another phenotype: the synthesis and the heat map's rest pose both follow it
    assert st.set_phenotype("weight", 1.0)
    ph2 = ph.copy()
    ph2[spec.phenotype_names.index("weight")] = 1.0
    np.testing.assert_allclose(st.current, _synth(hands, angles, ph2), atol=1e-12, rtol=0)
    ref, _ = st.heat_reference()
    np.testing.assert_allclose(ref, _synth(hands, rest, ph2), atol=1e-12, rtol=0)
    assert np.abs(ref - rest_mesh).max() > 1e-4
    # a value a slider's float steps put a hair outside its range is taken, at the end of the range
    assert st.set_pose(FINGER_DOF, d.hi + 1e-12) and st.pose.angles[spec.dof_names.index(FINGER_DOF)] == d.hi


BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e308, "45", None, True, [], {"v": 1}, "x" * 1_000_000,
              object(), np.array([1.0, 2.0])]
BAD_NAMES = ["nope", "", None, 3, 1.5, float("nan"), [FINGER_DOF], FINGER_DOF * 100, "x" * 1_000_000,
             "finger2-1.R", "finger2-1.R:twist"]


def test_bad_pose_values_are_ignored_with_one_logged_line(state, hands, caplog):
    from spectralmesh.studio.state import StudioState

    st, spec = state, hands["pm"].spec
    assert st.set_pose("wrist.R:flex", 20.0) and st.pick("train:0")  # a pose, then another mesh
    snap = ({b: v.copy() for b, v in st.codes.items()}, st.pose.angles.copy(), st.pose.phenotype.copy(),
            st.base_id, {b: v.copy() for b, v in st.library["pose"].codes.items()})
    d = spec.dof(FINGER_DOF)
    calls = []
    for v in BAD_VALUES + [d.hi + 0.5, d.lo - 0.5]:
        calls.append(lambda v=v: st.set_pose(FINGER_DOF, v))
    for v in BAD_VALUES + [0.5, 1.01, -0.01]:  # anny's age is drawn in [0.6, 1]
        calls.append(lambda v=v: st.set_phenotype("age", v))
    for n in BAD_NAMES:
        calls += [lambda n=n: st.set_pose(n, 10.0), lambda n=n: st.set_phenotype(n, 0.7)]
    calls.append(lambda: st.set_phenotype(FINGER_DOF, 0.7))  # a joint is no phenotype, and the reverse
    calls.append(lambda: st.set_pose("age", 0.7))
    for i, call in enumerate(calls):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
            assert call() is False, i
        lines = [r.getMessage() for r in caplog.records if r.name == "spectralmesh.studio"]
        assert len(lines) == 1 and "ignored" in lines[0] and len(lines[0]) < 300, (i, lines)
    codes, angles, phen, base, pose_codes = snap
    for b in st.bands:
        np.testing.assert_array_equal(st.codes[b], codes[b])
        np.testing.assert_array_equal(st.library["pose"].codes[b], pose_codes[b])
    np.testing.assert_array_equal(st.pose.angles, angles)
    np.testing.assert_array_equal(st.pose.phenotype, phen)
    assert st.base_id == base == "train:0"
    # a studio without a pose map refuses the pose actions the same way
    plain = StudioState(hands["model"], prepared=None, out=st.out)
    for call in (lambda: plain.set_pose(FINGER_DOF, 10.0), lambda: plain.set_phenotype("age", 0.7), plain.reset_pose):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
            assert call() is False
        assert sum("no pose map" in r.getMessage() for r in caplog.records) == 1
    assert plain.pose is None and "pose" not in plain.library


def test_rest_pose_button_restores_the_rest_pose(state, hands):
    st, spec = state, hands["pm"].spec
    rest_mesh = st.current.copy()
    assert st.set_pose(FINGER_DOF, 60.0) and st.set_pose("finger1-1.R:abduct", -10.0)
    assert st.set_pose("wrist.R:flex", -50.0) and st.set_slider("high", 1, -2.0)
    assert np.abs(st.current - rest_mesh).max() > 1e-3
    assert st.pick("test:0")  # away from the pose panel: the heat map compares with the start again
    ref, label = st.heat_reference()
    assert label == "the start mesh"
    np.testing.assert_array_equal(ref, st.start)
    assert st.reset_pose()
    np.testing.assert_array_equal(st.pose.angles, _rest(spec))
    assert st.base_id == "pose" and st.blend_a == "pose"
    np.testing.assert_allclose(st.current, rest_mesh, atol=1e-12, rtol=0)
    ref, _ = st.heat_reference()
    np.testing.assert_allclose(np.linalg.norm(st.current - ref, axis=1), 0.0, atol=1e-12)
    # the pose synthesis is a library mesh like the others: blended, exported
    assert st.set_blend(a="pose", b="train:0", alpha=0.5)
    p = st.export_mesh("ply")
    assert p is not None and p.name == "studio_pose_synthesis.ply"


@pytest.fixture()
def torch_threads():
    """The studio command sets torch's thread count (its --threads); put it back after the test."""
    import torch

    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


def test_cli_model_must_be_the_pose_maps(hands, tmp_path, capsys, monkeypatch, torch_threads):
    from spectralmesh.cli import main
    from spectralmesh.cli.studio import pose_model_dir
    from spectralmesh.studio import server as studio_mod

    other = tmp_path / "other_model"
    shutil.copytree(hands["model_dir"], other)  # the same files, another folder
    pose = str(hands["pose_dir"])
    assert main(["studio", "--model", str(other), "--pose-map", pose, "--port", "0",
                 "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(other) in err[0] and str(hands["model_dir"].resolve()) in err[0], err
    assert "pose map" in err[0]
    assert main(["studio", "--port", "0"]) == 2  # neither --model nor --pose-map
    assert "--model" in capsys.readouterr().err
    # the same model by another spelling of its path is the pose map's model
    monkeypatch.chdir(hands["model_dir"].parent)
    assert Path(pose_model_dir(hands["pm"], pose, f"./{hands['model_dir'].name}")).resolve() == \
        hands["model_dir"].resolve()
    # --pose-map alone opens its model with the pose panel (the server faked: no port is opened)
    made = []

    class FakeStudio:
        def serve_forever(self):
            pass

    def fake_run(state, host, port, heatmap, announce):
        made.append(state)
        return FakeStudio()

    monkeypatch.setattr(studio_mod, "run_studio", fake_run)
    assert main(["studio", "--pose-map", pose, "--port", "0", "--out", str(tmp_path / "e")]) == 0
    assert "pose panel" in capsys.readouterr().out
    st = made[0]
    assert st.pose is not None and Path(st.model.path).resolve() == hands["model_dir"].resolve()
    assert st.base_id == "pose"


# ----------------------------------------------------------------------------- the page


@pytest.fixture()
def studio(state):
    pytest.importorskip("viser")
    from spectralmesh.studio.server import Studio

    s = Studio(state, port=0, heatmap=True)
    yield s
    s.stop()


def test_pose_sliders_over_the_websocket(studio, hands, caplog):
    """What the page sends: a bad angle is ignored (logged, the slider put back), a good one is
    synthesised and pushed; the page's widgets are one folder per joint group."""
    pytest.importorskip("websockets.sync.client")
    pytest.importorskip("msgspec")
    pytest.importorskip("zstandard")
    from spectralmesh.bench.studio import PageClient

    st, spec = studio.state, hands["pm"].spec
    assert set(studio.pose_sliders) == set(spec.dof_names) and set(studio.phenotype_sliders) == set(spec.phenotype_names)
    assert studio.wait_rendered(0, timeout=60)
    k = spec.dof_names.index(FINGER_DOF)
    uuid = studio.pose_sliders[FINGER_DOF]._impl.uuid
    page = PageClient(studio.port, open_timeout=20)
    try:
        _wait(lambda: page.frames > 0, 20, "the page's first frames")
        with caplog.at_level(logging.WARNING, logger="spectralmesh.studio"):
            for v in (float("nan"), 95.0, -1.0):
                n = len(caplog.records)
                page.update(uuid, v)
                _wait(lambda: len(caplog.records) > n, 20, f"the rejection of {v}")
            _wait(lambda: studio.pose_sliders[FINGER_DOF].value == 0.0, 20, "the slider put back")
        assert st.pose.angles[k] == 0.0
        serial = st.last.serial
        page.update(uuid, 45.0)
        _wait(lambda: st.pose.angles[k] == 45.0 and studio.pushed_serial > serial
              and studio.pushed_serial >= st.last.serial, 30, "the decode of the pose")
        want = hands["pm"].predict(st.pose.angles[None], st.pose.phenotype[None])
        for b in st.bands:
            np.testing.assert_array_equal(st.decoded_codes[b], want[b][0])
        assert studio.errors == 0
    finally:
        page.close()






@pytest.fixture()
def page_studio(hands, tmp_path):
    """The studio (heat map on) on the module's pose map."""
    pytest.importorskip("viser")
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    pm, model = hands["pm"], hands["model"]
    s = Studio(StudioState(model, out=tmp_path / "exports", pose_map=pm), port=0, heatmap=True)
    yield s
    s.stop()


@pytest.mark.skipif(browser_missing() is not None, reason=str(browser_missing()))
def test_finger_slider_in_headless_chromium(page_studio):
    """Headless Chromium: the pose panel is on the page, End on the index finger's flexion slider
    bends the finger (the server decodes the pose map's codes and pushes them; the view changes)."""
    from playwright.sync_api import sync_playwright

    studio = page_studio
    st, spec, pm = studio.state, studio.state.pose.spec, studio.state.pose.map
    k = spec.dof_names.index(FINGER_DOF)
    rest_mesh = st.current.copy()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        try:
            page = open_studio_page(browser, studio.url)
            page.get_by_text("Rest pose").first.wait_for(timeout=30_000)
            page.get_by_text("change from the rest pose").first.wait_for(timeout=30_000)
            _wait(lambda: _drawn(_view(page), 0.02), 45, "the hand on screen")
            shot0 = _view(page)
            serial = st.last.serial
            thumb = page.locator(f'[id="{studio.pose_sliders[FINGER_DOF]._impl.uuid}"] [role=slider]')
            thumb.focus()
            page.keyboard.press("End")  # the slider's maximum: 90 degrees
            _wait(lambda: st.pose.angles[k] == spec.dof(FINGER_DOF).hi and studio.pushed_serial > serial
                  and studio.pushed_serial >= st.last.serial, 30, "the decode of the bent finger")
            want = pm.predict(st.pose.angles[None], st.pose.phenotype[None])
            for b in st.bands:
                np.testing.assert_array_equal(st.decoded_codes[b], want[b][0])
            moved = np.linalg.norm(st.last.vertices - rest_mesh, axis=1)
            on = _on_finger(spec, FINGER_DOF)
            assert moved[on].mean() > 2.0 * moved[~on].mean()
            _wait(lambda: _changed(shot0, _view(page)), 30, "the bent finger on screen")
            assert _drawn(_view(page), 0.02) and studio.errors == 0
            # the crease view: the heat against the rest pose skinned to this pose (what the model adds)
            from spectralmesh.studio.pose import HEAT_AGAINST

            shot1, frames = _view(page), studio.frames
            assert st.set_pose_heat(HEAT_AGAINST[1])
            studio.request()
            page.get_by_text("skinned to this pose").first.wait_for(timeout=30_000)
            _wait(lambda: studio.frames > frames and _changed(shot1, _view(page)), 30, "the crease view on screen")
            assert studio.errors == 0
        finally:
            browser.close()


def test_crease_view_is_the_change_beyond_skinning(state, hands):
    """``heat map against: rest pose, skinned to this pose``: the reference is the rest synthesis
    carried by the rig's skinning (spectralmesh.apps.pose.skinned_like), so bending a finger shows
    what the model adds beyond the bones' motion; bad choices are refused, state unchanged."""
    from spectralmesh.apps.pose import skinned_like
    from spectralmesh.studio.pose import HEAT_AGAINST

    st, spec = state, hands["pm"].spec
    assert not st.set_pose_heat("nothing") and not st.set_pose_heat(3) and st.pose.heat_against == HEAT_AGAINST[0]
    assert st.set_pose(FINGER_DOF, spec.dof(FINGER_DOF).hi)
    plain, _ = st.heat_reference()
    assert st.set_pose_heat(HEAT_AGAINST[1])
    ref, label = st.heat_reference()
    assert "skinned" in label
    want = skinned_like(st.pose.map, plain, st.pose.rest, st.pose.angles, st.pose.phenotype, fit_to=st.current)
    np.testing.assert_allclose(ref, want, atol=1e-12, rtol=0)
    # (on the fixture's 51 hands the ridge map bends the finger badly, so what it adds beyond skinning
    # is mostly its error; docs/data_anny.md measures the view on the 2,550-hand MLP map)
    # the fine band only: the current mesh less the top band of its difference from that reference
    assert st.set_pose_heat(HEAT_AGAINST[2])
    fine, label = st.heat_reference()
    assert "fine band" in label
    top = max(st.model.pipeline.bands, key=lambda b: b.k_start).name
    H = st.model.pipeline.split(np.stack([st.current, want]))[top]
    np.testing.assert_allclose(st.current - fine, H[0] - H[1], atol=1e-12, rtol=0)
    low = [b.name for b in st.model.pipeline.bands if b.name != top]
    L = st.model.pipeline.split(np.stack([st.current - fine, np.zeros_like(fine)]))
    assert all(np.abs(L[b][0] - L[b][1]).max() < 1e-9 for b in low)  # nothing of the heat in the lower bands
    assert st.set_pose_heat(HEAT_AGAINST[0]) and st.heat_reference()[1] == "the rest pose (same phenotype)"
