"""The studio's screenshots in the docs, taken in headless Chromium (docs tooling, not the product).

    python -m tools.docs.studio_pictures --model runs/demo/model_gamma1 --out docs
    python -m tools.docs.studio_pictures --pose-map runs/hand3000_pose128_fixed_world --out docs/anny

Each opens the studio's page, moves one slider to its end as a person with a keyboard would, and
saves the whole page (1280 x 800) once the decode asked for is on screen. Reads a model folder
(``--model``: its prepared directory must still be there, the studio's mesh library) and/or a hand
pose map (``--pose-map``: a ``spectralmesh pose fit`` folder whose model folder is still there),
and writes into ``--out`` (created if missing; files of these names are replaced):

* with ``--model``, both with the heat map of the change from the start mesh (the first training
  mesh): ``studio.png``, the lowest band's first slider at +3 sigma, and ``studio_high.png``, the
  highest band's first slider at +3 sigma (README, "The studio");
* with ``--pose-map``: ``studio_pose.png``, the pose panel with the index finger's base joint
  (``finger2-1.R:flex``) at its maximum and the heat map against the rest pose
  (docs/data_anny.md, "In the studio"), and ``studio_pose_crease.png``, the same pose with the heat
  map "rest pose skinned, fine band only" (the creases).

The page is driven with the studio tests' browser kit (``tests/studio/browser_kit.py``): Debian's
``chromium`` through playwright, and viser. Without them, or without a folder it reads, one line
and exit 2.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from spectralmesh.errors import SpectralMeshError

ROOT = Path(__file__).resolve().parents[2]
PROG = "python -m tools.docs.studio_pictures"
#: the joint bent in the pose pictures: the index finger's knuckle (MCP) flexion
FINGER_DOF = "finger2-1.R:flex"


def _kit():
    """tests/studio/browser_kit.py: how the studio's browser tests drive the page."""
    where = str(ROOT / "tests" / "studio")
    if where not in sys.path:
        sys.path.insert(0, where)
    import browser_kit

    return browser_kit


def _shoot(kit, browser, studio, label: str, share: float, handle, decoded, path: Path):
    """A page on the studio once it shows the heat map's ``label`` and the mesh; End on the slider
    ``handle``; once ``decoded()`` holds and the view has changed, the page saved to ``path``. Returns
    the page (open)."""
    page = kit.open_studio_page(browser, studio.url)
    page.get_by_text(label).first.wait_for(timeout=30_000)
    kit.wait(lambda: kit.drawn(kit.view(page), share), 45, "the mesh on screen")
    before, serial = kit.view(page), studio.state.last.serial
    kit.press(page, handle, "End")
    kit.wait(lambda: decoded() and studio.pushed_serial > serial and studio.pushed_serial >= studio.state.last.serial,
             30, "the decode of the moved slider")
    kit.wait(lambda: kit.changed(before, kit.view(page)), 30, "the change on screen")
    page.screenshot(path=str(path))
    return page


def model_pictures(kit, browser, model, out: Path, scratch: Path) -> list[Path]:
    """``studio.png`` and ``studio_high.png`` of ``model``: its lowest and highest band's first slider
    at +3 sigma (End), the heat map of the change from the start mesh."""
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    written = []
    for band, name in ((model.bands[-1], "studio.png"), (model.bands[0], "studio_high.png")):
        studio = Studio(StudioState(model, out=scratch), port=0, heatmap=True)
        try:
            st = studio.state
            want = st.directions[band].moved(st.codes[band].copy(), 0, 3.0)
            _shoot(kit, browser, studio, "change from the start mesh", 0.05, studio.sliders[band][0],
                   lambda: np.allclose(st.decoded_codes[band], want, atol=1e-9), out / name).close()
        finally:
            studio.stop()
        written.append(out / name)
    return written


def pose_pictures(kit, browser, pose_map, out: Path, scratch: Path) -> list[Path]:
    """``studio_pose.png`` and ``studio_pose_crease.png`` of a hand pose map: :data:`FINGER_DOF` at its
    maximum, the heat map against the rest pose, then the fine band of the heat against the rest pose
    skinned to this pose (the creases)."""
    from spectralmesh.studio.pose import HEAT_AGAINST
    from spectralmesh.studio.server import Studio
    from spectralmesh.studio.state import StudioState

    spec = pose_map.spec
    if FINGER_DOF not in spec.dof_names:
        raise SpectralMeshError(f"--pose-map: a pose map of part {spec.name!r}, not of a hand (no joint {FINGER_DOF})")
    studio = Studio(StudioState(pose_map.load_model(), out=scratch, pose_map=pose_map), port=0, heatmap=True)
    try:
        st, k, top = studio.state, spec.dof_names.index(FINGER_DOF), spec.dof(FINGER_DOF).hi
        page = _shoot(kit, browser, studio, "change from the rest pose", 0.02, studio.pose_sliders[FINGER_DOF],
                      lambda: st.pose.angles[k] == top, out / "studio_pose.png")
        before, frames = kit.view(page), studio.frames
        st.set_pose_heat(HEAT_AGAINST[2])  # the fine band of the heat against the rest pose skinned to this pose
        studio.request()
        page.get_by_text("fine band only").first.wait_for(timeout=30_000)
        kit.wait(lambda: studio.frames > frames and kit.changed(before, kit.view(page)), 30, "the crease view on screen")
        page.screenshot(path=str(out / "studio_pose_crease.png"))
        page.close()
    finally:
        studio.stop()
    return [out / "studio_pose.png", out / "studio_pose_crease.png"]


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    ap.add_argument("--model", help="a model folder (its prepared directory still there): studio.png, studio_high.png")
    ap.add_argument("--pose-map", help="a hand pose map folder (pose fit): studio_pose.png, studio_pose_crease.png")
    ap.add_argument("--out", required=True, help="the folder to write the pictures into (docs, docs/anny)")
    return ap


def _inputs(a: argparse.Namespace):
    """The model and the pose map asked for (None where not), loaded; a bad folder is SpectralMeshError."""
    from spectralmesh.apps.model import MeshModel
    from spectralmesh.apps.pose import PoseMap

    for flag, folder, what in (("--model", a.model, "model"), ("--pose-map", a.pose_map, "pose map")):
        if folder is not None and not Path(folder).is_dir():
            raise SpectralMeshError(f"{flag} {folder}: no such {what} folder")
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise SpectralMeshError(f"--out {out}: exists and is not a directory")
    return (None if a.model is None else MeshModel.load(a.model)), (None if a.pose_map is None else PoseMap.load(a.pose_map))


def _check_browser(kit) -> None:
    """SpectralMeshError saying why the page cannot be driven here (no Chromium, playwright or viser)."""
    missing = kit.browser_missing()
    if missing is None:
        try:
            import viser  # noqa: F401
        except ImportError:
            missing = "the Python package viser is not installed (pip install viser)"
    if missing is not None:
        raise SpectralMeshError(missing)


def write_pictures(kit, model, pose_map, out: Path) -> list[Path]:
    """The pictures of ``model`` and of ``pose_map`` (either may be None) in ``out``; a page that does
    not show what was asked in time raises RuntimeError (its first line)."""
    from playwright.sync_api import Error as PlaywrightError
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    written = []
    try:
        with tempfile.TemporaryDirectory() as scratch, sync_playwright() as p:
            browser = p.chromium.launch(executable_path=kit.CHROMIUM, args=kit.LAUNCH_ARGS)
            try:
                if model is not None:
                    written += model_pictures(kit, browser, model, out, Path(scratch))
                if pose_map is not None:
                    written += pose_pictures(kit, browser, pose_map, out, Path(scratch))
            finally:
                browser.close()
    except (AssertionError, PlaywrightError) as e:  # kit.wait timed out, or playwright did
        raise RuntimeError(str(e).splitlines()[0]) from None
    return written


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    a = ap.parse_args(argv)
    if a.model is None and a.pose_map is None:
        ap.error("give --model, --pose-map or both")
    try:
        model, pose_map = _inputs(a)
        kit = _kit()
        _check_browser(kit)
        for w in write_pictures(kit, model, pose_map, Path(a.out)):
            print(f"wrote {w}")
    except (SpectralMeshError, RuntimeError) as e:  # bad input (exit 2), or a page that did not show what was asked (1)
        print(f"spectralmesh: error: {e}", file=sys.stderr)
        return 2 if isinstance(e, SpectralMeshError) else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
