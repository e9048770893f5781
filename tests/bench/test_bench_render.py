"""bench render's overdraw (issue 28: a render's cost follows the fragments drawn), checked against
the numpy rasteriser's own coverage; its option checks."""
import argparse

import numpy as np
import pytest

from spectralmesh.bench.render import _check, overdraw
from spectralmesh.errors import SpectralMeshError
from spectralmesh.render import Framing
from spectralmesh.render.backends import _rasterise


def _grid(n=12):
    """A flat n x n grid of squares in the z = 0 plane (no triangle hides another)."""
    x, y = np.meshgrid(np.linspace(-1, 1, n + 1), np.linspace(-1, 1, n + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = np.arange(n * n).reshape(n, n) + np.arange(n)[:, None]
    F = np.concatenate([np.c_[i.ravel(), i.ravel() + 1, i.ravel() + n + 2], np.c_[i.ravel(), i.ravel() + n + 2, i.ravel() + n + 1]])
    return V, F


def test_overdraw_is_the_covered_share_and_doubles_with_a_copy():
    V, F = _grid()
    size = (80, 64)
    fr = Framing.from_meshes([V], view="front", aspect=size[0] / size[1])
    px, depth = fr.project(V, *size)
    hit, _, _ = _rasterise(px, depth, F, size[0], size[1], fr.znear * 0.5)
    covered = len(hit) / (size[0] * size[1])  # pixel centres inside: the rasteriser's own count
    od = overdraw(V, F, fr, size)
    assert 0.1 < covered < 1 and od == pytest.approx(covered, rel=0.05)
    assert overdraw(V, np.concatenate([F, F]), fr, size) == pytest.approx(2 * od)  # drawn twice
    rng = np.random.default_rng(0)
    crumpled = V + rng.normal(scale=0.3, size=V.shape) * [1, 1, 0]  # the same grid, noisy in the plane
    assert overdraw(crumpled, F, fr, size) > 2 * od


@pytest.mark.parametrize("bad, name", [({"tile": (4, 240)}, "--tile"), ({"repeats": 0}, "--repeats"),
                                       ({"heads": 5}, "--heads"), ({"noise": 0.0}, "--noise")])
def test_bad_options_are_one_line_naming_the_option(bad, name):
    args = argparse.Namespace(**{"tile": (200, 240), "repeats": 6, "heads": 10, "noise": 0.04, **bad})
    with pytest.raises(SpectralMeshError, match=f"^{name} ") as e:
        _check(args)
    assert "\n" not in str(e.value)
