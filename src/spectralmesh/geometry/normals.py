"""Area-weighted vertex normals: the one rule of the package (data generators, spirals, renderer).

    n_v = normalise(sum over the faces at v of (b - a) x (c - a))

(each face's un-normalised normal is twice its area times its unit normal; a vertex whose sum is
zero gets the zero vector). numpy and scipy only, like :mod:`.topology`, so the data layer may
use it as it uses :func:`.topology.submesh`.
"""
from __future__ import annotations

import numpy as np


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit vertex normals of one mesh (N, 3) -> (N, 3), or of a stack (n, N, 3) -> (n, N, 3), float64.

    A stack is laid out (N, 3, n) so that gathering a face's corners reads contiguous rows, and
    the sum over faces is one sparse vertex-face incidence product for all meshes at once.
    """
    import scipy.sparse as sp

    V = np.asarray(V, dtype=np.float64)
    single = V.ndim == 2
    if single:
        V = V[None]
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    n, N, _ = V.shape
    X = np.ascontiguousarray(V.transpose(1, 2, 0))  # (N, 3, n)
    a = X[F[:, 0]]
    e1 = X[F[:, 1]] - a
    e2 = X[F[:, 2]] - a
    fn = np.empty_like(e1)
    fn[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    fn[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    fn[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    rows = F.T.ravel()
    cols = np.tile(np.arange(len(F)), 3)
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(N, len(F)))
    vn = (A @ fn.reshape(len(F), 3 * n)).reshape(N, 3, n)
    norm = np.sqrt(np.einsum("ncb,ncb->nb", vn, vn))[:, None]
    vn = (vn / np.where(norm > 0, norm, 1.0)).transpose(2, 0, 1)
    return vn[0] if single else vn
