"""Pose-map scores (spectralmesh.eval.pose): the crease share's controls, the frame helper, a scored fit."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import requires_anny

pytestmark = requires_anny


def test_crease_share_controls_on_the_generator():
    """Positive control: the truth gives 1; negative: the truth without creases gives 0."""
    from spectralmesh.data.articulated import sample_factors, synthesize
    from spectralmesh.eval.pose import crease_share

    f = sample_factors("hand", 5, seed=7)
    T, _ = synthesize(f)
    T0, _ = synthesize(f.replace(crease_gain=np.zeros(5)))
    assert crease_share(T, T0, T) == pytest.approx(1.0, abs=1e-12)
    assert crease_share(T0, T0, T) == 0.0
    half, _ = synthesize(f.replace(crease_gain=f.crease_gain / 2))
    assert crease_share(half, T0, T) == pytest.approx(0.5, abs=1e-9)  # creases are linear in their gain
    assert np.isnan(crease_share(T0, T0, T0))


def test_to_frame_inverts_unalign():
    from spectralmesh.eval.pose import to_frame
    from spectralmesh.geometry.alignment import fit_frame

    rng = np.random.default_rng(0)
    X = rng.normal(size=(4, 30, 3))
    fr = fit_frame(X)
    A, pose = fr.align(X)
    np.testing.assert_allclose(to_frame(fr, pose, X), A, atol=1e-12)
    Y = X + rng.normal(scale=0.01, size=X.shape)
    np.testing.assert_allclose(fr.unalign(to_frame(fr, pose, Y), pose), Y, atol=1e-12)


def test_scores_of_a_fitted_map_hold_every_row(anny_hands):
    """On the fixture's 51 training hands only the ceiling's share is meaningful: the synthesis and
    the floor are several mm off, and that shape error lands along the creases too (the floor, which
    has no creases, is the size of that contamination); docs/data_anny.md has the figures at n >= 300."""
    import json

    doc = json.loads((anny_hands["pose"] / "pose_map.json").read_text())
    s = doc["scores"]
    assert s["controls"] == {"truth": pytest.approx(1.0), "no_crease": 0.0}
    assert s["ceiling"]["l1_x1e3"] < s["synthesis"]["l1_x1e3"]
    assert 0.3 < s["ceiling"]["crease_share"] < 1.1 and 0.3 < s["ceiling"]["crease_share_high"] < 1.1
    for row in ("synthesis", "ceiling", "floor"):
        assert all(np.isfinite(v) for v in s[row].values())
    assert all(0.0 < r <= 1.0 for r in s["code_r2"].values()) and s["high_band"] == "high"
