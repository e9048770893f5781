"""``knee``: the knee of the energy curve E(k) (the Kneedle rule of Satopaa et al. 2011).

On the curve E(k), k = 1..k_max (:mod:`spectralmesh.spectral.energy`), both axes scaled to [0, 1]
by their ends,

    x_k = (k - 1) / (k_max - 1),   y_k = (E(k) - E(1)) / (E(k_max) - E(1)),
    k* = argmax_k (y_k - x_k)

the point of the (concave, nondecreasing) curve farthest above its chord: where one more
eigenvector stops buying much more energy. The knee depends on k_max (the chord does); a curve
with no bend (y_k <= x_k everywhere, e.g. a straight line) has no knee and is refused.
"""
from __future__ import annotations

from ...errors import SpectralMeshError
from ..energy import knee_index
from .base import KChoice, KContext, KCriterion, register_k_criterion


@register_k_criterion("knee")
class KneeCriterion(KCriterion):
    summary = "knee of the energy curve E(k), k = 1..--k-max (Kneedle: farthest above the chord)"

    def choose(self, ctx: KContext, options: dict) -> KChoice:
        k_max = int(options["k_max"])
        E = ctx.energy(k_max)
        k, gap = knee_index(E)
        if k is None:
            raise SpectralMeshError(f"--k-criterion knee: the energy curve E(k), k <= {k_max} (--k-max), has no knee "
                                    "(it does not bend above its chord); use --k-criterion energy or a fixed --k")
        return KChoice(k=k, reason=f"knee of the train deformations' energy curve E(k), k <= {k_max} (farthest above "
                                   f"its chord; E(k) = {E[k - 1]:.4%})",
                       curve={"energy": E.tolist(), "above_chord": gap.tolist()})
