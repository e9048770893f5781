"""``energy``: the smallest k whose low band holds a given share of the training deformations' energy.

With E(k) the fraction of the M-norm energy of the training deformations d_b = P_b - P_bar that
the low band of eq. 5 keeps (:mod:`spectralmesh.spectral.energy`: Parseval over the
M-orthonormal eigenvectors of eq. 1),

    k* = min { k <= k_max : E(k) >= share }

(option ``energy``, default 0.99). When even k_max keeps less, the choice is refused (one line
naming E(k_max)): raise ``--k-max`` or lower ``--k-energy``; a silent k_max would not be what
was asked for.
"""
from __future__ import annotations

from ...errors import SpectralMeshError
from ..energy import smallest_k_reaching
from .base import KChoice, KContext, KCriterion, check_fraction, register_k_criterion

#: the share of the training deformations' energy the low band must hold by default
DEFAULT_SHARE = 0.99


@register_k_criterion("energy")
class EnergyCriterion(KCriterion):
    summary = "smallest k whose low band holds --k-energy (default 0.99) of the train deformations' M-norm energy"

    def defaults(self) -> dict:
        return {"energy": DEFAULT_SHARE}

    def check(self, options: dict, n_vertices: int) -> None:
        check_fraction(options, "energy")

    def choose(self, ctx: KContext, options: dict) -> KChoice:
        share, k_max = float(options["energy"]), int(options["k_max"])
        E = ctx.energy(k_max)
        k = smallest_k_reaching(E, share)
        n = len(ctx.split["train"])
        if k is None:
            raise SpectralMeshError(f"--k-energy {share:g}: even k = {k_max} (--k-max) holds only {E[-1]:.4%} of the "
                                    f"train deformations' M-norm energy; raise --k-max or lower --k-energy")
        return KChoice(k=k, reason=f"smallest k whose low band holds {share:.1%} of the train deformations' "
                                   f"M-norm energy (E(k) = {E[k - 1]:.4%}; {n} train meshes, k <= {k_max})",
                       curve={"energy": E.tolist()})
