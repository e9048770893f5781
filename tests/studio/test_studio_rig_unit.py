"""One unit for "one sigma" (issue 37, item 4): the studio's band sliders and the exported
blend-shape rig's shapes are the same principal directions of each band's code covariance in the
same unit, so slider j of band b at w (from the code's mean) is the rig at weight w on shape b_j."""
from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def pca_rig(three_band):
    from spectralmesh.apps.export import build_rig

    m = three_band["model"]
    return m, build_rig(m)


def test_slider_is_the_rig_weight(pca_rig, tmp_path):
    from spectralmesh.studio.state import StudioState

    m, rig = pca_rig
    st = StudioState(m, out=tmp_path, prepared=None)
    assert rig.info["exact"]  # the closed-form model: the rig is the model
    worst = 0.0
    for b, j, w in (("low", 0, 1.0), ("low", 3, -2.5), ("mid", 1, 0.7), ("high", 5, 3.0)):
        d = st.directions[b]
        np.testing.assert_allclose(d.vectors[j], rig.axes[b][j], atol=1e-12)  # the same directions
        np.testing.assert_allclose(d.std[j], rig.sigma[b][j], rtol=1e-12)  # in the same unit
        np.testing.assert_allclose(d.mean, rig.mean[b], atol=1e-12)
        st.codes = {k: rig.mean[k].copy() for k in m.bands}  # every slider at 0
        assert st.set_slider(b, j, w)
        studio_mesh = m.to_data_units(st.current[None])[0]
        W = np.zeros(rig.n_targets)
        W[rig.names.index(f"{b}_{j:02d}")] = w
        got = rig.evaluate(W)
        size = float(np.ptp(got, axis=0).max())
        worst = max(worst, float(np.abs(got - studio_mesh).max()) / size)
        assert np.abs(got - studio_mesh).max() < 1e-7 * size  # float32 features (measured 1.5e-9)
        # and the rig's weights of the studio's codes are the sliders' values
        wts = rig.weights_of({k: v[None] for k, v in st.codes.items()})[0]
        assert wts[rig.names.index(f"{b}_{j:02d}")] == pytest.approx(w, abs=1e-9)
        assert np.allclose(np.delete(wts, rig.names.index(f"{b}_{j:02d}")), 0, atol=1e-9)
    print(f"largest |rig - studio| / mesh size: {worst:.2e}")


def test_directions_of_a_correlated_covariance():
    """Where the code covariance is not diagonal the unit is along its principal directions, not
    along the code elements: the rig's weights of the training codes are uncorrelated."""
    from spectralmesh.linalg import covariance_axes
    from spectralmesh.studio.directions import directions_from_gaussian

    rng = np.random.default_rng(1)
    Z = rng.standard_normal((500, 4)) @ np.array([[2.0, 1.0, 0, 0], [0, 1.0, 0.5, 0], [0, 0, 0.3, 0], [0, 0, 0, 0.0]])
    C = np.cov(Z.T)
    A, sigma = covariance_axes(C)
    np.testing.assert_allclose(A @ A.T, np.eye(4), atol=1e-12)
    assert sigma[-1] == 0 and np.all(np.diff(sigma) <= 0)
    W = (Z - Z.mean(0)) @ A[:3].T / sigma[:3]
    np.testing.assert_allclose(np.cov(W.T), np.eye(3), atol=1e-9)
    d = directions_from_gaussian(Z.mean(0), C, 6, "t")
    assert d.n == 3 and np.allclose(d.vectors, A[:3]) and np.allclose(d.std, sigma[:3])
