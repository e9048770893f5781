"""The spectral k criteria (issue 22, item 2): energy share and knee of E(k), on known spectra.

The contexts here are built by hand (no alignment, no prepare): the training mean is the mesh
itself and every deformation a known combination of its exact eigenvectors, so E(k) is known in
closed form and the chosen k must be exactly the index where the share is crossed.
"""
from __future__ import annotations

import numpy as np
import pytest

from spectralmesh.errors import SpectralMeshError
from spectralmesh.spectral import compute_basis
from spectralmesh.spectral.energy import energy_spectrum, knee_index, smallest_k_reaching
from spectralmesh.spectral.k_criteria import K_CRITERIA, KContext, get_k_criterion

from .conftest import bumpy_ellipsoid


@pytest.fixture(scope="module")
def exact():
    V, F = bumpy_ellipsoid(2)  # 162 vertices: dense, exact eigenvectors
    return V, F, compute_basis(V, F, k=40, method="dense")


def _context(V, F, basis, D, k_basis=40):
    def chunks():
        for i in range(0, len(D), 3):  # several chunks: the streamed sums must add up
            yield V + D[i:i + 3]

    return KContext(n_vertices=len(V), faces=F, mean=V, train_chunks=chunks,
                    basis_of=lambda k: basis if k == k_basis else compute_basis(V, F, k=k, method="dense"),
                    files={}, split={"train": [f"m{i}" for i in range(len(D))], "val": []}, bands_at=lambda k: [])


def _deformations(basis, energies: dict[int, float], n=7, seed=0):
    """Deformations whose energy on eigenvector j (0-based) is exactly energies[j] (summed over meshes)."""
    rng = np.random.default_rng(seed)
    D = np.zeros((n, basis.n_vertices, 3))
    for j, e in energies.items():
        c = rng.standard_normal((n, 3))
        c *= np.sqrt(e / (c ** 2).sum())  # sum_b ||c_b||^2 = e exactly
        D += np.einsum("n,bc->bnc", basis.U[:, j], c)
    return D


def test_energy_criterion_is_the_crossing_index(exact):
    V, F, basis = exact
    energies = {2: 4.0, 5: 3.0, 9: 2.0, 17: 0.5, 30: 0.5}  # total 10: E(k) = 0.4 from k=3, 0.7 from 6, 0.9 from 10 ...
    D = _deformations(basis, energies)
    ctx = _context(V, F, basis, D)
    E = ctx.energy(40)
    expected = np.cumsum([energies.get(j, 0.0) for j in range(40)]) / 10.0
    np.testing.assert_allclose(E, expected, atol=1e-10)
    crit = get_k_criterion("energy")
    for share, k in [(0.4, 3), (0.41, 6), (0.7, 6), (0.85, 10), (0.9, 10), (0.93, 18), (0.96, 31)]:
        opts = crit.options({"energy": share, "k_max": 40}, len(V))
        # shares exactly at a step (0.4, 0.7, 0.9) are reached there: E(k) >= share, the float sum at 1e-15
        if share in (0.4, 0.7, 0.9):
            opts["energy"] = share - 1e-12
        ch = crit.choose(ctx, opts)
        assert ch.k == k, (share, ch.k)
        assert "train deformations' M-norm energy" in ch.reason
        np.testing.assert_allclose(ch.curve["energy"], expected, atol=1e-10)


def test_energy_spectrum_streams_like_one_batch(exact):
    V, F, basis = exact
    D = _deformations(basis, {3: 1.0, 12: 2.0}, n=5) + 1e-3 * np.random.default_rng(2).standard_normal((5, len(V), 3))
    one, t1 = energy_spectrum([D], basis)
    many, t2 = energy_spectrum((V + D[i:i + 2] for i in range(0, 5, 2)), basis, mean=V)
    np.testing.assert_allclose(many, one, rtol=1e-12)
    assert abs(t1 - t2) < 1e-12 * t1


def test_energy_criterion_refuses_a_share_k_max_does_not_reach(exact):
    V, F, basis = exact
    ctx = _context(V, F, basis, _deformations(basis, {2: 1.0, 30: 1.0}))  # E = 0.5 up to k = 30
    crit = get_k_criterion("energy")
    with pytest.raises(SpectralMeshError, match=r"--k-energy 0\.9: even k = 20 \(--k-max\) holds only 50\.0000%"):
        crit.choose(ctx, crit.options({"energy": 0.9, "k_max": 20}, len(V)))


def test_knee_of_a_curve_with_a_known_corner():
    """Piecewise linear: steep to 0.9 at k0, then slowly to 1: the knee is exactly k0."""
    n = 200
    for k0 in (7, 40, 120):
        k = np.arange(1, n + 1)
        E = np.where(k <= k0, 0.9 * (k - 1) / (k0 - 1), 0.9 + 0.1 * (k - k0) / (n - k0))
        assert knee_index(E)[0] == k0
    # a smooth saturating curve E = 1 - exp(-k / tau): d(y - x)/dk = 0 where
    # exp(-k / tau) / (tau (E(n) - E(1))) = 1 / (n - 1)
    tau, n = 20.0, 1000
    E = 1 - np.exp(-np.arange(1, n + 1) / tau)
    k_star, _ = knee_index(E)
    assert abs(k_star - tau * np.log((n - 1) / (tau * (E[-1] - E[0])))) <= 1.0
    # no bend: a straight line (and a flat curve) has no knee
    assert knee_index(np.linspace(0.1, 1.0, 50))[0] is None
    assert knee_index(np.ones(50))[0] is None


def test_knee_criterion_on_a_known_spectrum(exact):
    V, F, basis = exact
    # energy 0.9 spread evenly over eigenvectors 1..8, then 0.1 evenly over 9..39: a corner at k = 9
    energies = {j: 0.9 / 8 for j in range(1, 9)} | {j: 0.1 / 31 for j in range(9, 40)}
    ctx = _context(V, F, basis, _deformations(basis, energies, n=9))
    ch = get_k_criterion("knee").choose(ctx, get_k_criterion("knee").options({"k_max": 40}, len(V)))
    assert ch.k == 9 and "knee" in ch.reason
    # a straight E(k) (equal energy on every eigenvector) is refused, naming the criterion
    flat = _context(V, F, basis, _deformations(basis, {j: 1.0 for j in range(40)}, n=9))
    with pytest.raises(SpectralMeshError, match="has no knee"):
        get_k_criterion("knee").choose(flat, {"k_max": 40})


def test_smallest_k_reaching():
    E = np.array([0.2, 0.5, 0.5, 0.9, 1.0])
    assert smallest_k_reaching(E, 0.5) == 2 and smallest_k_reaching(E, 0.51) == 4
    assert smallest_k_reaching(E, 1.0) == 5 and smallest_k_reaching(E[:3], 0.9) is None


def test_options_are_checked():
    assert {"energy", "knee"} <= set(K_CRITERIA.names())
    e = get_k_criterion("energy")
    assert e.options(None, 642) == {"k_max": 641, "energy": 0.99}
    assert e.options({"k_max": None, "energy": None}, 5000) == {"k_max": 1000, "energy": 0.99}
    for given, says in [({"energy": 1.5}, "--k-energy 1.5: must be a number strictly between 0 and 1"),
                        ({"energy": 0.0}, "--k-energy"), ({"energy": float("nan")}, "--k-energy"),
                        ({"energy": True}, "--k-energy"),
                        ({"k_max": 0}, "--k-max 0: must be a positive integer"),
                        ({"k_max": 642}, "--k-max 642: must be below the vertex count (642)"),
                        ({"sweep": [1]}, "--k-sweep: not an option of --k-criterion energy")]:
        with pytest.raises(SpectralMeshError, match=says.replace("(", r"\(").replace(")", r"\)")):
            e.options(given, 642)
    with pytest.raises(SpectralMeshError, match="--k-energy: not an option of --k-criterion knee"):
        get_k_criterion("knee").options({"energy": 0.9}, 642)
    with pytest.raises(SpectralMeshError, match=r"--k-criterion 'nope': unknown k criterion \(choose from .*energy"):
        get_k_criterion("nope")

