"""What the studio's browser tests share (importable as ``browser_kit``): the system Chromium,
why a browser test must skip, waiting, moving a slider, and reading the 3D view off the screen.
The docs' studio screenshots (``python -m tools.docs.studio_pictures``) drive the page with it too."""
from __future__ import annotations

import io
import os
import time

import numpy as np

CHROMIUM = os.environ.get("SPECTRALMESH_CHROMIUM", "/usr/bin/chromium")
LAUNCH_ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]


def browser_missing() -> str | None:
    """Why a browser test cannot run here (no Chromium, no playwright), or None."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        return (f"studio browser test skipped: no Chromium at {CHROMIUM} (install the Debian package: "
                "apt-get install chromium; .ci/run does this in CI)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return ("studio browser test skipped: the Python package playwright is not installed "
                "(pip install playwright; the system Chromium is used, no browser download)")
    return None


def wait(cond, timeout: float = 30.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def view(page) -> np.ndarray:
    """The 3D view (left part of the page, outside the control panel) as an RGB array."""
    from PIL import Image

    png = page.screenshot(clip={"x": 0, "y": 160, "width": 840, "height": 620})
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)


def drawn(img: np.ndarray, share: float = 0.05) -> bool:
    """Not blank: more than ``share`` of the view differs from the background colour."""
    bg = np.median(img.reshape(-1, 3), axis=0)
    return float((np.abs(img - bg).sum(axis=2) > 30).mean()) > share


def changed(a: np.ndarray, b: np.ndarray) -> bool:
    return float((np.abs(a - b).sum(axis=2) > 24).mean()) > 0.002


def press(page, handle, key: str) -> None:
    """Move a viser (Mantine) slider ``handle`` as a person with a keyboard would (``End``: its maximum)."""
    thumb = page.locator(f'[id="{handle._impl.uuid}"] [role=slider]')
    thumb.focus()
    page.keyboard.press(key)


def open_studio_page(browser, url: str):
    """A page on the studio at ``url`` once it is connected and has shown its first decode, with
    the software-WebGL notice (no GPU) dismissed."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(url)
    page.get_by_text("decode #").first.wait_for(timeout=45_000)
    note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    try:
        note.first.wait_for(timeout=5_000)
        note.first.locator("button").first.click()
        note.first.wait_for(state="hidden", timeout=5_000)
    except Exception:
        pass  # no software-rendering notice (a GPU), or already gone
    return page
