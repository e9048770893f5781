"""Scores of reconstructions as every table of the package reports them (paper 7.1.1).

For reconstructions R of model-frame meshes A (both (B,N,3), faces F):

* ``l1_x1e3``: mean absolute coordinate error in the [-1,1] cube, x 10^3 (:func:`~.l1.l1_error`);
* ``dame_x1e2``: DAME with **this package's** masking term (theta_m = 0.5 rad; the constants of
  Vasa & Rus 2012 are not available, see docs/metrics.md), x 10^2: comparable within this
  package only, not digit for digit with the paper's tables;
* ``dihedral_x1e2``: the unmasked, area-weighted mean |Δ oriented dihedral angle| (radians,
  x 10^2), ``sum_e w_e |theta_e(R) - theta_e(A)| / sum_e w_e`` with w_e the reference areas of
  the edge's two faces: no free constant, reproducible by anyone from the formula alone.

Each comes as the mean over the meshes and per mesh.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpectralMeshError
from .dame import DameConstants, dame
from .l1 import l1_error

#: the unmasked variant: area-weighted |Δθ| with oriented angles and no masking constant
UNMASKED = DameConstants(masking=False)
#: the scores every table reports, in their order
METRICS = ("l1_x1e3", "dame_x1e2", "dihedral_x1e2")
#: each score's heading in tables and reports (plain text; :func:`heading` escapes it for markdown)
LABELS = {
    "l1_x1e3": "L1 x1e-3",
    "dame_x1e2": "DAME* x1e-2",
    "dihedral_x1e2": "|Δθ| x1e-2",
}
#: the format of a score in a table cell
CELL = ".3f"


def heading(key: str, *, markdown: bool = False) -> str:
    """The heading of score ``key`` (:data:`LABELS`); ``markdown`` escapes ``|`` for a table cell."""
    return LABELS[key].replace("|", "\\|") if markdown else LABELS[key]


def cell(value: float) -> str:
    """A score as a table cell (:data:`CELL`: three decimals of the scaled value)."""
    return format(value, CELL)
NOTE = ("L1: mean |coordinate error| in the [-1,1] model frame. DAME*: DAME with this package's masking "
        "(theta_m = 0.5 rad; comparable within spectralmesh only, not with the paper's digits). "
        "|Δθ|: unmasked area-weighted mean |Δ dihedral angle| (radians; no free constants).")


def score_reconstructions(R: np.ndarray, A: np.ndarray, F: np.ndarray) -> dict:
    """Means and per-mesh values of L1 (x1e3), DAME* (x1e2) and |Δθ| (x1e2); ``n`` meshes."""
    R = np.asarray(R, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    if R.shape != A.shape:
        raise SpectralMeshError(f"reconstructions {R.shape} and references {A.shape} differ in shape")
    if not np.isfinite(R).all():
        raise SpectralMeshError("reconstructions hold NaN or Inf; the model's output is not usable")
    l1 = np.atleast_1d(l1_error(R, A))
    dm = np.atleast_1d(dame(R, A, F))
    da = np.atleast_1d(dame(R, A, F, UNMASKED))
    out = {"n": int(len(A))}
    for key, v in zip(METRICS, (l1 * 1e3, dm * 1e2, da * 1e2)):
        out[key] = float(v.mean())
        out[f"per_mesh_{key}"] = v.tolist()
    return out
