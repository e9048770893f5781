"""What each departure of the DR from the paper's text does when switched off (issue 11, item 4).

On the real high band (eq. 5, k = 500) of ICT heads in the model frame (aligned as ``prepare``
does: frame fitted on the training meshes), for each configuration of
:class:`~spectralmesh.representations.dr.DRRepresentation`:

* ``default``: |c_ij| with a floor of 1e-6 x median, two-ring fallback (flat_tol 1e-4),
  normal-edge fallback (normal_tol 1e-6), one Richardson refinement step of the inverse;
* ``signed weights``: eq. 6's cotangent weights as they are (negative across obtuse pairs);
* ``no two-ring``: flat_tol = 0; ``no normal edge``: normal_tol = 0;
* ``no refinement``: refine = 0 (the plain inverse of sec. 4.5, as in [10, 12]);
* ``paper as written``: all four off at once.

Reported: the round-trip error of the held-out meshes' high band (mean |P' - P_high| in cube
units, alone and after eq. 9's (I - X) projection), its ratio to the default, the number of
vertices each fallback touches, the number of negative-weight edges, the size of the features
(max and 99.9th percentile of |f|: what the fallbacks bound), and whether the inverse system
could be factorised at all.
"""
from __future__ import annotations

import numpy as np

from ..spectral.bands import DEFAULT_K
from .common import record, time_it

CONFIGS = {
    "default": {},
    "signed weights": {"weights": "signed"},
    "no two-ring": {"flat_tol": 0.0},
    "no normal edge": {"normal_tol": 0.0},
    "no refinement": {"refine": 0},
    "paper as written": {"weights": "signed", "flat_tol": 0.0, "normal_tol": 0.0, "refine": 0},
}


#: ``--quick``: 6 heads (4 fit the frame, 2 tested), k = 30
QUICK = {"n": 6, "k": 30}


def add_arguments(p) -> None:
    p.add_argument("--n", type=int, default=40, help="ICT heads (default 40: 30 fit the frame, 10 are tested)")
    p.add_argument("--k", type=int, default=DEFAULT_K)
    p.add_argument("--seed", type=int, default=0)


def run(args) -> list[dict]:
    from ..data.ict import sample_faces
    from ..geometry.alignment import fit_frame
    from ..representations.dr import DRRepresentation
    from ..spectral import BandSplitter, load_or_compute_basis

    V, F, _ = sample_faces(args.n, seed=args.seed)
    n_fit = max(2, int(round(0.75 * args.n)))
    frame = fit_frame(V[:n_fit])
    A, _ = frame.align(V)
    basis = load_or_compute_basis(frame.mean, F, k=args.k)
    split = BandSplitter(basis, [args.k], frame.mean)
    _, high = split.split(A)
    train, test = high[:n_fit], high[n_fit:]
    recs, ref = [], None
    for name, cfg in CONFIGS.items():
        rep = DRRepresentation(**cfg)
        try:
            rep.fit(train, frame.mean, F)
            feats = rep.encode(test)
            back = rep.decode(feats)
            sec, _ = time_it(lambda: rep.decode(feats), repeats=1)
            ok = bool(np.isfinite(back).all())
        except Exception as e:  # an indefinite system may fail to factorise: that is the finding
            recs.append(record("dr_departure", name, V.shape[1], float("nan"), 1, k=args.k, status=f"fails: {e}"))
            continue
        err = float(np.abs(back - test).mean()) if ok else float("nan")
        _, back_high = split.split(back) if ok else (None, back)
        err_proj = float(np.abs(back_high - test).mean()) if ok else float("nan")
        if name == "default":
            ref = err_proj
        s = rep.solver
        recs.append(record(
            "dr_departure", name, V.shape[1], sec, 1, k=args.k, status="ok" if ok else "non-finite output",
            round_trip_cube=err, round_trip_after_projection=err_proj,
            vs_default=(err_proj / ref) if ref and ok else None,
            two_ring_vertices=int(len(s.two_ring)), normal_edge_vertices=int(len(s.normal_edge)),
            singular_vertices=int(len(s.singular)), negative_weight_edges=int(getattr(s, "n_negative_weights", 0)),
            feature_max_abs=float(np.abs(feats).max()), feature_p999_abs=float(np.quantile(np.abs(feats), 0.999)),
            high_band_mean_abs=float(np.abs(test - frame.mean).mean()), n_test=int(len(test))))
    return recs
