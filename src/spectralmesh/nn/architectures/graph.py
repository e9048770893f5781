"""Shared machinery of the architectures that pool on the hierarchy with fixed sampling matrices.

SpiralNet++, Neural 3DMM and FeaStNet all run "convolve on ``G_l``, then down-sample" in the
encoder and "up-sample, then convolve" in the decoder (:class:`~spectralmesh.nn.vae.PooledEncoder`,
:class:`~spectralmesh.nn.vae.PooledDecoder`). Their originals pool with COMA's quadric-edge-
collapse matrices (psbody-mesh); here they all use the project's hierarchy (Deep Spectral
Meshes 4.3) — the common deviation from the originals — with the fixed down/up-sampling of
:mod:`spectralmesh.nn.resample`. The latent level is the hierarchy's last one (``n_latent``
vertices, 8), so the code is ``Z`` on 8 vertices as for the paper's model (4.2) instead of the
originals' fully connected bottleneck: the comparison changes the convolution, not the code.

:class:`GraphArtifacts` holds, per level ``l`` (``G_0`` = the template's mesh graph,
``G_{l+1}`` = the coarse graph of level ``l``): the edges of ``G_l``, ``D_l`` and ``U_l`` and,
for the spiral nets, the spiral index tables. Files: ``hierarchy.safetensors`` (as vcconv) and
``architecture.safetensors`` (the tables; JSON metadata with the architecture, its table
options, the key and the hierarchy's key). The cache holds the tables under
``<cache>/architecture/<key>.safetensors``.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from torch import nn

from ...cache import cached
from ...errors import SpectralMeshError
from ..hierarchy import Hierarchy, default_cache_dir, get_hierarchy, load_hierarchy, save_hierarchy
from ..resample import DOWN_RULES, UP_RULES, Resample, Sampling, down_sampling, up_sampling
from ..spiral import mesh_edges
from ..vae import PooledDecoder, PooledEncoder
from .base import Architecture

ARTIFACT_VERSION = 1
FORMAT = "spectralmesh.architecture/1"
HIERARCHY_FILE = "hierarchy.safetensors"
TABLES_FILE = "architecture.safetensors"


@dataclass
class GraphArtifacts:
    """Template tables of a hierarchy-pooled architecture (see the module docstring).

    ``edges[l]`` (E_l, 2) int64 undirected edges of ``G_l``; ``down[l]`` (sizes[l+1] x sizes[l]);
    ``up[l]`` (sizes[l] x sizes[l+1]); ``spirals[l]`` (sizes[l], L_l) int64 with the padding
    index ``sizes[l]``, or ``None``. ``params``: what made them (architecture, table options,
    hierarchy key, version); ``key``: sha256 of ``params`` (and the vertex positions where used).
    """

    architecture: str
    hierarchy: Hierarchy
    edges: list[np.ndarray]
    down: list[Sampling]
    up: list[Sampling]
    spirals: list[np.ndarray] | None = None
    params: dict = field(default_factory=dict)
    key: str = ""

    @property
    def sizes(self) -> list[int]:
        return self.hierarchy.sizes

    @property
    def n_levels(self) -> int:
        return len(self.hierarchy.levels)


def per_level(value, n: int, name: str) -> list:
    """An option per level: a scalar for all, or a list for the finest levels (the last value
    repeats on the coarser ones; entries beyond ``n`` are ignored)."""
    if isinstance(value, (list, tuple)):
        if not value:
            raise SpectralMeshError(f"option {name!r}: empty list")
        vals = list(value)[:n]
        return vals + [vals[-1]] * (n - len(vals))
    return [value] * n


def _save_tables(art: GraphArtifacts, path: Path) -> None:
    from ...io.tensors import save_numpy

    tensors: dict[str, np.ndarray] = {}
    meta = {"format": FORMAT, "architecture": art.architecture, "params": art.params, "key": art.key,
            "hierarchy_key": art.hierarchy.key, "n_levels": art.n_levels, "down": [], "up": [],
            "spirals": art.spirals is not None}
    for l in range(art.n_levels):
        tensors[f"edges/{l}"] = np.ascontiguousarray(art.edges[l], dtype=np.int64).reshape(-1, 2)
        for kind, S in (("down", art.down[l]), ("up", art.up[l])):
            tensors[f"{kind}/{l}/rows"] = np.ascontiguousarray(S.rows, dtype=np.int64)
            tensors[f"{kind}/{l}/cols"] = np.ascontiguousarray(S.cols, dtype=np.int64)
            tensors[f"{kind}/{l}/weights"] = np.ascontiguousarray(S.weights, dtype=np.float64)
            meta[kind].append([S.n_out, S.n_in])
        if art.spirals is not None:
            tensors[f"spirals/{l}"] = np.ascontiguousarray(art.spirals[l], dtype=np.int64)
    save_numpy(path, tensors, metadata={"architecture": json.dumps(meta)})


def _load_tables(path: Path, hierarchy: Hierarchy) -> GraphArtifacts:
    from safetensors import safe_open

    if not path.is_file():
        raise SpectralMeshError(f"{path}: architecture tables missing")
    with safe_open(str(path), framework="numpy") as f:
        raw = (f.metadata() or {}).get("architecture")
        if raw is None:
            raise SpectralMeshError(f"{path}: no architecture metadata")
        meta = json.loads(raw)
        if meta.get("format") != FORMAT:
            raise SpectralMeshError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
        if meta["hierarchy_key"] != hierarchy.key:
            raise SpectralMeshError(f"{path}: tables were built on another hierarchy")
        n = int(meta["n_levels"])
        edges, down, up, spirals = [], [], [], [] if meta["spirals"] else None
        for l in range(n):
            edges.append(f.get_tensor(f"edges/{l}"))
            for kind, store in (("down", down), ("up", up)):
                n_out, n_in = meta[kind][l]
                store.append(Sampling(n_out=int(n_out), n_in=int(n_in), rows=f.get_tensor(f"{kind}/{l}/rows"),
                                      cols=f.get_tensor(f"{kind}/{l}/cols"),
                                      weights=f.get_tensor(f"{kind}/{l}/weights")))
            if spirals is not None:
                spirals.append(f.get_tensor(f"spirals/{l}"))
    return GraphArtifacts(architecture=meta["architecture"], hierarchy=hierarchy, edges=edges, down=down, up=up,
                          spirals=spirals, params=meta["params"], key=meta["key"])


class PooledArchitecture(Architecture):
    """An :class:`~.base.Architecture` = a convolution on each level's graph + the fixed sampling.

    Subclasses set ``defaults`` (``stride``, ``radius``, ``down``, ``up`` and their own),
    ``table_options`` (the options that change the tables, part of the key), and implement
    :meth:`conv` (and :meth:`build_spirals` where they use spirals).
    """

    defaults: ClassVar[dict] = {"stride": 2, "radius": 2, "down": "mean", "up": "nearest"}
    table_options: ClassVar[tuple[str, ...]] = ("down", "up")

    # --- options ---------------------------------------------------------------------
    def validate_options(self, o: dict) -> None:
        for k in ("stride", "radius"):
            if not isinstance(o[k], int) or isinstance(o[k], bool) or o[k] < 1:
                raise SpectralMeshError(f"architecture {self.name!r}: {k} must be a positive integer, got {o[k]!r}")
        if o["down"] not in DOWN_RULES:
            raise SpectralMeshError(f"architecture {self.name!r}: down must be one of {DOWN_RULES}, got {o['down']!r}")
        if o["up"] not in UP_RULES:
            raise SpectralMeshError(f"architecture {self.name!r}: up must be one of {UP_RULES}, got {o['up']!r}")

    # --- artefacts -------------------------------------------------------------------
    def build_artifacts(self, faces, n_vertices, config, cache_dir=None, vertices=None,
                        use_cache: bool = True) -> GraphArtifacts:
        o = self.options(config.arch_options)
        faces = np.asarray(faces, dtype=np.int64)
        v = self._need_vertices(vertices, n_vertices) if self.needs_vertices else None
        h = get_hierarchy(faces, n_vertices, n_levels=config.n_levels, n_latent=config.n_latent,
                          stride=o["stride"], radius=o["radius"], cache_dir=cache_dir, use_cache=use_cache)
        params = {"architecture": self.name, "hierarchy_key": h.key, "version": ARTIFACT_VERSION,
                  "options": {k: o[k] for k in self.table_options}}
        hs = hashlib.sha256(json.dumps(params, sort_keys=True).encode())
        if v is not None:
            hs.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())
        key = hs.hexdigest()
        path = Path(cache_dir or default_cache_dir()) / "architecture" / f"{key}.safetensors"
        def build() -> GraphArtifacts:
            edges = [mesh_edges(faces)] + [lv.coarse_edges for lv in h.levels[:-1]]
            art = GraphArtifacts(architecture=self.name, hierarchy=h, edges=edges,
                                 down=[down_sampling(lv, o["down"]) for lv in h.levels],
                                 up=[up_sampling(lv, o["up"]) for lv in h.levels], params=params, key=key)
            art.spirals = self.build_spirals(art, faces, v, o)
            return art

        return cached(path, build=build, load=lambda p: _load_tables(p, h), save=_save_tables,
                      valid=lambda art: art.key == key and art.architecture == self.name, use_cache=use_cache)

    def build_spirals(self, art: GraphArtifacts, faces: np.ndarray, vertices: np.ndarray | None,
                      options: dict) -> list[np.ndarray] | None:
        """Spiral tables per level (spiral architectures); ``None`` otherwise."""
        return None

    def save_artifacts(self, artifacts: GraphArtifacts, folder) -> None:
        art = self._art(artifacts)
        folder = Path(folder)
        save_hierarchy(art.hierarchy, folder / HIERARCHY_FILE)
        _save_tables(art, folder / TABLES_FILE)

    def load_artifacts(self, folder) -> GraphArtifacts:
        folder = Path(folder)
        art = _load_tables(folder / TABLES_FILE, load_hierarchy(folder / HIERARCHY_FILE))
        if art.architecture != self.name:
            raise SpectralMeshError(f"{folder / TABLES_FILE}: tables of {art.architecture!r}, not {self.name!r}")
        return art

    def check_artifacts(self, artifacts, config) -> None:
        art = self._art(artifacts)
        super().check_artifacts(art, config)
        o = self.options(config.arch_options)
        built = art.params.get("options", {})
        for k in self.table_options:
            if built.get(k) != o[k]:
                raise SpectralMeshError(f"architecture {self.name!r}: artefacts built with {k}={built.get(k)!r}, "
                                        f"the config asks for {o[k]!r}")

    def _art(self, artifacts) -> GraphArtifacts:
        if not isinstance(artifacts, GraphArtifacts) or artifacts.architecture != self.name:
            what = getattr(artifacts, "architecture", type(artifacts).__name__)
            raise SpectralMeshError(f"architecture {self.name!r} needs its own artefacts "
                                    f"(get_architecture({self.name!r}).build_artifacts(...)), got {what}")
        return artifacts

    # --- networks --------------------------------------------------------------------
    def conv(self, art: GraphArtifacts, level: int, c_in: int, c_out: int, options: dict,
             zero_init: bool = False) -> nn.Module:
        """The convolution on ``G_level``: (sizes[level], B, c_in) -> (sizes[level], B, c_out)."""
        raise NotImplementedError

    def encoder(self, artifacts, in_channels, latent_channels, hidden, options):
        art, o = self._art(artifacts), self.options(options)
        ch = [in_channels, *hidden, 2 * latent_channels]
        n = len(ch) - 1
        if n != art.n_levels:
            raise SpectralMeshError(f"{n} blocks need as many hierarchy levels, got {art.n_levels}")
        convs = [self.conv(art, l, ch[l], ch[l + 1], o) for l in range(n)]
        return PooledEncoder(convs, [Resample(art.down[l]) for l in range(n)], latent_channels)

    def decoder(self, artifacts, code_channels, out_channels, hidden, options, vertex_bias):
        art, o = self._art(artifacts), self.options(options)
        ch = [code_channels, *reversed(list(hidden)), out_channels]
        n = len(ch) - 1
        if n != art.n_levels:
            raise SpectralMeshError(f"{n} blocks need as many hierarchy levels, got {art.n_levels}")
        levels = list(reversed(range(n)))  # coarse to fine
        ups = [Resample(art.up[l]) for l in levels]
        convs = [self.conv(art, l, ch[k], ch[k + 1], o, zero_init=bool(vertex_bias) and k == n - 1)
                 for k, l in enumerate(levels)]
        return PooledDecoder(ups, convs, art.sizes[0], out_channels, bool(vertex_bias))

    def summary(self, artifacts) -> dict:
        art = self._art(artifacts)
        out = {"architecture": self.name, "sizes": art.sizes, "key": art.key, "hierarchy_key": art.hierarchy.key,
               "edges": [int(len(e)) for e in art.edges], "down_nnz": [S.nnz for S in art.down],
               "up_nnz": [S.nnz for S in art.up]}
        if art.spirals is not None:
            out["spiral_lengths"] = [int(s.shape[1]) for s in art.spirals]
            out["spiral_padding"] = [round(float((s == len(s)).mean()), 4) for s in art.spirals]
        return out
