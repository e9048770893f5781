"""Data sets with known spectral content for the k-criterion tests (importable as ``k_testdata``).

Every mesh is a bumpy ellipsoid P_0 (no symmetry, so no repeated eigenvalues) plus a deformation
built from the M-orthonormal eigenvectors u_j of P_0 (eq. 1): ``d_b = sum_(j, e) c_bje u_j e^T``
for the (mode j, direction e) pairs of ``modes``, each coefficient drawn with the mode's standard
deviation; the training coefficients are centred, so the training mean is P_0 (up to alignment).
Each (mode, direction) pair is one dimension of the deformations, and its energy is c^2
(u_j^T M u_j = 1), so the energy below k is known in closed form (``expected_energy``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DIRECTIONS = np.eye(3)[[2, 0, 1]]  # z first, then x, y


def base_mesh(subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    V = np.asarray(m.vertices, dtype=np.float64)
    x, y, z = V.T
    r = 1.0 + 0.08 * np.sin(3 * x + 1) * np.cos(2 * y) + 0.05 * np.sin(5 * z + 0.3)
    return V * r[:, None] * np.array([1.0, 1.35, 0.75]), np.asarray(m.faces, dtype=np.int64)


def modal_dataset(folder: Path, modes: list[tuple[int, int, float]], n_train: int, n_val: int, n_test: int,
                  seed: int = 0, subdivisions: int = 3, k_basis: int | None = None) -> dict:
    """Write ``n_train + n_val + n_test`` meshes and split.json to ``folder``.

    ``modes``: (eigenvector index j (0-based), number of directions (1..3), standard deviation).
    Returns {"folder", "V", "F", "basis", "coef": {split: (B, n_dims)}, "dims": [(j, direction)]}.
    """
    from spectralmesh.io import write_mesh
    from spectralmesh.spectral import compute_basis

    V, F = base_mesh(subdivisions)
    k_basis = k_basis or max(j for j, _, _ in modes) + 1
    basis = compute_basis(V, F, k=k_basis, method="dense")
    dims = [(j, d, s) for j, n, s in modes for d in range(n)]
    rng = np.random.default_rng(seed)
    sizes = {"train": n_train, "val": n_val, "test": n_test}
    coef = {s: rng.standard_normal((n, len(dims))) * np.array([sd for _, _, sd in dims]) for s, n in sizes.items()}
    coef["train"] -= coef["train"].mean(axis=0)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    split = {}
    i = 0
    for s in ("train", "val", "test"):
        split[s] = []
        for c in coef[s]:
            D = sum(cc * np.outer(basis.U[:, j], DIRECTIONS[d]) for cc, (j, d, _) in zip(c, dims))
            name = f"m{i:03d}"
            write_mesh(folder / f"{name}.obj", V + D, F)
            split[s].append(name)
            i += 1
    (folder / "split.json").write_text(json.dumps(split))
    return {"folder": folder, "V": V, "F": F, "basis": basis, "coef": coef, "dims": [(j, d) for j, d, _ in dims],
            "split": split}


def expected_energy(info: dict, k_max: int) -> np.ndarray:
    """E(k), k = 1..k_max, of the training deformations in closed form (Parseval: c^2 per dimension)."""
    c2 = (info["coef"]["train"] ** 2).sum(axis=0)
    per_k = np.zeros(k_max)
    for e, (j, _) in zip(c2, info["dims"]):
        if j < k_max:
            per_k[j] += e
    return np.cumsum(per_k) / c2.sum()


def perturb_split(info: dict, split: str, scale: float = 0.05, seed: int = 1) -> None:
    """Rewrite the meshes of one split with extra random (all-frequency) noise."""
    from spectralmesh.io import read_mesh, write_mesh

    rng = np.random.default_rng(seed)
    for name in info["split"][split]:
        p = info["folder"] / f"{name}.obj"
        m = read_mesh(p)
        write_mesh(p, m.vertices + scale * rng.standard_normal(m.vertices.shape), m.faces)
