"""The paired crease share of research.bend_curve: controls and the linear-model case."""
import numpy as np

from research.bend_curve import paired_crease_share


def test_paired_crease_share_controls_and_a_projection():
    rng = np.random.default_rng(0)
    T0 = rng.standard_normal((5, 40, 3))
    d = 0.01 * rng.standard_normal(T0.shape)
    T = T0 + d
    assert abs(paired_crease_share(T, T0, T, T0) - 1.0) < 1e-12  # the identity map: all of it
    E = rng.standard_normal(T0.shape)  # an error common to both meshes of a pair cancels
    assert abs(paired_crease_share(T + E, T0 + E, T, T0) - 1.0) < 1e-12
    assert paired_crease_share(T0 + E, T0 + E, T, T0) == 0.0  # a map blind to the creases: none
    # a linear map X = P (orthogonal projection on a subspace): the share is ||P d||^2 / ||d||^2
    Q, _ = np.linalg.qr(rng.standard_normal((120, 30)))
    P = Q @ Q.T
    proj = lambda A: (A.reshape(len(A), -1) @ P).reshape(A.shape)  # noqa: E731
    dd = d.reshape(len(d), -1)
    want = float(np.sum((dd @ P) ** 2) / np.sum(dd ** 2))
    assert abs(paired_crease_share(proj(T), proj(T0), T, T0) - want) < 1e-12
