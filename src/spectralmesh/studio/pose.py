"""The studio's pose panel (``studio --pose-map``, the paper's section 8 applied).

With a :class:`~spectralmesh.apps.pose.PoseMap` into the studio's model, the panel's joint angles
(degrees) and phenotype values drive every band's code: z = f(x(pose, phenotype)) (P1), the
synthesis shown as the library mesh :data:`POSE_ID`. The heat map then compares with one of
:data:`HEAT_AGAINST`: the synthesised rest pose of the same phenotype, or that rest pose carried
to the current pose by the rig's skinning (the heat is then what the model adds: the creases).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SpectralMeshError
from .checks import check_choice, check_number

#: library id of the pose panel's synthesis (studio --pose-map)
POSE_ID = "pose"
#: slack on a pose or phenotype value at the ends of its range (a page slider's float steps)
POSE_SLACK = 1e-9
#: the pose panel's heat-map references (:meth:`StudioState.set_pose_heat`)
HEAT_AGAINST = ("rest pose", "rest pose, skinned to this pose", "rest pose skinned, fine band only")


class PosePanel:
    """The pose panel's values over a :class:`~spectralmesh.apps.pose.PoseMap` of the studio's model.

    ``angles`` (D,) degrees in the part's table order (:attr:`PartSpec.dofs`), starting at the
    rig's rest pose :attr:`rest` (0 degrees, or ``lo`` for a range without 0); ``phenotype`` (P,)
    starting at the middle of each drawn range (as a pose file that leaves it out). The rest
    pose's decode is kept for the latest phenotype (:attr:`rest_mesh`, set by the state)."""

    def __init__(self, pose_map, model):
        sizes = model.code_sizes()
        if set(pose_map.bands) != set(model.bands) or any(pose_map.code_sizes[b] != sizes[b] for b in model.bands):
            raise SpectralMeshError(f"pose map of codes {pose_map.code_sizes} does not fit the model's {sizes}")
        self.map = pose_map
        self.spec = pose_map.spec
        self.bands = list(model.bands)
        self.rest = np.array([0.0 if d.lo <= 0.0 <= d.hi else d.lo for d in self.spec.dofs])
        self.angles = self.rest.copy()
        self.phenotype = np.array([(lo + hi) / 2 for _, lo, hi in self.spec.phenotypes], dtype=np.float64)
        self.rest_key: bytes | None = None
        self.rest_mesh: np.ndarray | None = None
        #: what the heat map compares the synthesis with: the rest pose, or the rest pose carried to
        #: the current pose by the rig's skinning (then the heat is what the model adds: creases)
        self.heat_against = HEAT_AGAINST[0]

    def codes(self, angles: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """{band: (c,)} = the pose map's prediction at ``angles`` (default the current) and the phenotype."""
        a = self.angles if angles is None else angles
        z = self.map.predict(np.asarray(a, np.float64)[None], self.phenotype[None])
        return {b: np.asarray(z[b][0], np.float64).copy() for b in self.bands}

    def values(self) -> dict[str, float]:
        """Every slider's value: joint name -> degrees, then phenotype name -> value."""
        out = {n: float(a) for n, a in zip(self.spec.dof_names, self.angles)}
        out.update({n: float(v) for n, v in zip(self.spec.phenotype_names, self.phenotype)})
        return out

    def checked(self, name: Any, value: Any, what: str) -> tuple[int, float] | None:
        """(index, value) of a slider from the page, or None (logged): ``what`` is "pose joint" (a
        name of the part's table, degrees) or "phenotype"; the name must be known, the value a
        finite number inside its drawn range (to :data:`POSE_SLACK`, then clipped)."""
        spec = self.spec
        if what == "pose joint":
            names, ranges = spec.dof_names, [(d.lo, d.hi) for d in spec.dofs]
        else:
            names, ranges = spec.phenotype_names, [(lo, hi) for _, lo, hi in spec.phenotypes]
        n = check_choice(name, list(names), what)
        if n is None:
            return None
        k = names.index(n)
        lo, hi = ranges[k]
        v = check_number(value, lo - POSE_SLACK, hi + POSE_SLACK,
                         f"{n} angle" if what == "pose joint" else f"phenotype {n}")
        if v is None:
            return None
        return k, min(max(v, lo), hi)
