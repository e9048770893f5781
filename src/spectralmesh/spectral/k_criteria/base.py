"""Choosing k, the size of the low band (eq. 5), from the data: the registry of k criteria.

The paper fixes k = 500 (section 6) and names "an objective function relating the quality of
generated meshes to parameter k" as future work (section 8). ``prepare --k auto`` asks one
registered :class:`KCriterion` for k. A criterion sees a :class:`KContext`: the training split
only (its meshes aligned into the model frame, section 4.1, and the basis of their mean), plus,
for criteria that fit models (``validated``, :mod:`spectralmesh.workflows.choose_k`), the files of
the train and validation meshes. The test split is never handed to a criterion.

A plug-in is one module with a subclass of :class:`KCriterion` decorated
``@register_k_criterion("name")``; it implements :meth:`KCriterion.defaults` (its options and
their defaults), optionally :meth:`KCriterion.check` (refuse bad values, one line naming the
option) and :meth:`KCriterion.choose` (the context -> a :class:`KChoice`: k, the one line saying
why, and the curve it was read from, recorded in prepared.json). The spectral criteria
(``energy``, ``knee``) are registered by :mod:`spectralmesh.spectral.k_criteria`; ``validated``
lives above training (:mod:`spectralmesh.workflows.choose_k`) and is declared there
(:meth:`~spectralmesh.registry.Registry.declare`): imported on its first lookup, so
``prepare(k="auto", k_criterion="validated")`` takes it from Python too.

Options common to every criterion: ``k_max``, the largest k considered (default
``min(1000, N - 1)``; the energy curve E(k) is computed for k = 1..k_max).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ...errors import SpectralMeshError
from ...registry import Registry

__all__ = ["K_CRITERIA", "KChoice", "KContext", "KCriterion", "register_k_criterion", "get_k_criterion",
           "DEFAULT_K_MAX", "DEFAULT_CRITERION", "option_flag"]

K_CRITERIA: Registry = Registry("k criterion")
register_k_criterion = K_CRITERIA.register
#: the largest k considered without ``k_max`` (clipped to N - 1); the paper's k = 500 is half of it
DEFAULT_K_MAX = 1000
#: the criterion of ``prepare --k auto`` without ``--k-criterion``
DEFAULT_CRITERION = "energy"


def option_flag(key: str) -> str:
    """The command-line spelling of a criterion option (``k_max`` -> ``--k-max``, ``energy`` -> ``--k-energy``)."""
    return "--" + key.replace("_", "-") if key.startswith("k_") else "--k-" + key.replace("_", "-")


def get_k_criterion(name: str) -> "KCriterion":
    """The criterion registered as ``name``; an unknown name is one line naming ``--k-criterion``."""
    cls = K_CRITERIA.find(name)
    if cls is None:
        known = ", ".join(K_CRITERIA.names())
        raise SpectralMeshError(f"--k-criterion {name!r}: unknown k criterion (choose from {known})")
    return cls()


@dataclass
class KChoice:
    """What a criterion chose: ``k``, ``reason`` (the rest of the one line prepare prints,
    ``k = 180 (energy criterion): <reason>``) and ``curve``: the JSON-able values it was read from
    (``energy``: E(k) for k = 1..k_max; a criterion's own lists beside it)."""

    k: int
    reason: str
    curve: dict[str, Any] = field(default_factory=dict)


@dataclass
class KContext:
    """What a criterion may look at (every field describes the training split unless named otherwise).

    ``n_vertices``, ``faces``; ``mean``: the training mean P_bar in the model frame (the mesh the
    basis is computed on, eq. 1); ``train_chunks()``: the aligned training meshes, a chunk at a
    time; ``basis_of(k)``: the basis of ``mean`` with k vectors (cached); ``files``: mesh name ->
    file of the **train and validation** meshes only, with ``split`` their names (test: none) for
    criteria that prepare and fit models; ``bands_at(k)``: the band list of the prepare call with
    its cut at k; ``seed``, ``solver``, ``cache_dir``; ``work``: a scratch folder inside the
    output's staging area (removed afterwards); ``say``: progress lines.
    """

    n_vertices: int
    faces: np.ndarray
    mean: np.ndarray
    train_chunks: Callable[[], Iterator[np.ndarray]]
    basis_of: Callable[[int], Any]
    files: dict[str, Path]
    split: dict[str, list[str]]
    bands_at: Callable[[int], list]
    seed: int = 0
    solver: str = "auto"
    cache_dir: str | Path | None = None
    work: Path | None = None
    say: Callable[[str], None] = lambda s: None
    _energy: dict = field(default_factory=dict, repr=False)

    def energy(self, k_max: int) -> np.ndarray:
        """E(k) for k = 1..k_max of the training deformations d_b = P_b - P_bar (M norm;
        :func:`spectralmesh.spectral.energy.energy_spectrum`), computed once per k_max."""
        if k_max not in self._energy:
            from ..energy import energy_fraction, energy_spectrum

            per_k, total = energy_spectrum(self.train_chunks(), self.basis_of(k_max), mean=self.mean)
            self._energy[k_max] = energy_fraction(per_k, total)
        return self._energy[k_max]


class KCriterion:
    """One way of choosing k (module docstring). ``name`` is set by the registry."""

    name: str = ""
    #: one line for ``--help`` and the docs
    summary: str = ""

    def defaults(self) -> dict[str, Any]:
        """This criterion's own options and their defaults (``k_max`` is common to all)."""
        return {}

    def check(self, options: dict[str, Any], n_vertices: int) -> None:
        """Refuse bad option values (one line naming the option, :func:`option_flag`)."""

    def options(self, given: dict[str, Any] | None, n_vertices: int) -> dict[str, Any]:
        """``given`` with every default filled in (``k_max``: ``min(DEFAULT_K_MAX, N - 1)``), checked;
        an option this criterion does not have is refused. The result is what the prepared
        directory's provenance records, so the same options always choose the same k."""
        given = {k: v for k, v in (given or {}).items() if v is not None}  # None: not given
        own = self.defaults()
        unknown = sorted(set(given) - set(own) - {"k_max"})
        if unknown:
            raise SpectralMeshError(f"{option_flag(unknown[0])}: not an option of --k-criterion {self.name} "
                                    f"({', '.join(option_flag(o) for o in ['k_max', *own]) or 'none'})")
        k_max = given.pop("k_max", None)
        if k_max is None:
            k_max = min(DEFAULT_K_MAX, n_vertices - 1)
        if isinstance(k_max, bool) or not isinstance(k_max, (int, np.integer)) or k_max < 1:
            raise SpectralMeshError(f"--k-max {k_max!r}: must be a positive integer")
        if k_max >= n_vertices:
            raise SpectralMeshError(f"--k-max {k_max}: must be below the vertex count ({n_vertices})")
        opts = {"k_max": int(k_max), **own, **given}
        self.check(opts, n_vertices)
        return opts

    def choose(self, ctx: KContext, options: dict[str, Any]) -> KChoice:
        raise NotImplementedError


def check_fraction(options: dict, key: str) -> float:
    """``options[key]`` as a number strictly between 0 and 1 (else one line naming the option)."""
    v = options[key]
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v) or not 0 < v < 1:
        raise SpectralMeshError(f"{option_flag(key)} {v!r}: must be a number strictly between 0 and 1")
    return float(v)
