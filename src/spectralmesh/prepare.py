"""``prepare``: a registered mesh set -> everything the networks need, cached in one directory.

Steps (paper 4.1): load + validate, seeded 85:5:10 split (or the dataset's split.json),
generalised Procrustes alignment and cube scaling **fitted on the training split only** (val/test
are aligned to that frame, as any new mesh is at inference), mean P̄ of the training meshes,
spectral basis of P̄ (eq. 1, cached by hash), band split (eq. 5), one representation per band
fitted on the training split (standardised Euclidean low band, normalised DR high band),
features of every split. The directory format is owned by :mod:`spectralmesh.prepared`.

Refused before any work (the rules ``data check`` applies too, :func:`check_dataset`): a set
whose train split has fewer than two meshes, or whose training meshes are all identical after
alignment (nothing to model: the normalisation would stretch floating-point noise to [-1, 1]);
an ``out`` that is the data set's own folder. The basis cache (:mod:`spectralmesh.cache`) is
written only when prepare succeeds (``use_cache=False``: not at all).

k from the data: ``k="auto"`` (``prepare --k auto``) asks a k criterion
(:mod:`spectralmesh.spectral.k_criteria`: ``energy``, ``knee``; ``validated`` from
:mod:`spectralmesh.workflows.choose_k`) for the cut between the two bands, on the training split
only (the validated one also scores on the validation split; none sees the test split).
prepared.json records the choice (``k_choice``: criterion, options, k, the one line saying why,
the curve it was read from) and the provenance holds the criterion and its options.

Reuse: prepared.json records the provenance (package version, content digest of the meshes,
split, k, seed, solver, bands and representation options; with ``k="auto"`` the criterion and its
options). A rerun with the same inputs reuses the directory; with other inputs it recomputes, and
then needs ``overwrite`` (the CLI's ``--overwrite``; the demo and evaluation workflows own their
folders and pass it), saying why.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from .errors import SpectralMeshError
from .spectral.bands import DEFAULT_K
from .features import BandSpec, FeaturePipeline
from .prepared import ALIGNMENT, FEATURES, FILES, META, SPLITS, prepared_meta


def _say(msg: str) -> None:
    print(f"[prepare] {msg}", flush=True)


#: training meshes within this distance of their mean after rigid alignment (model-frame units:
#: the frame's largest coordinate is 1) are identical: a millionth of the mesh's size is below any
#: real deformation and above the rounding of float32 files (~6e-8)
IDENTICAL_ATOL = 1e-6


def _max_deviation(V, ids: np.ndarray, frame, chunk: int = 32) -> float:
    """Largest |a - mean| of the meshes ``V[ids]`` rigidly aligned to ``frame`` (model-frame units)."""
    dev = 0.0
    for i in range(0, len(ids), chunk):
        A, _ = frame.align(np.asarray(V[ids[i:i + chunk]]), mode="rigid")
        dev = max(dev, float(np.abs(A - frame.mean).max()))
    return dev


def check_distinct(V, train: np.ndarray, where: str | Path, split_file: Path | None = None, motion: str = "rigid"):
    """The model frame fitted on the training meshes ``V[train]`` (:func:`~spectralmesh.geometry.
    alignment.fit_frame`, section 4.1); refused when they are all identical after alignment
    (within :data:`IDENTICAL_ATOL`): there is no deformation to model."""
    from .geometry.alignment import fit_frame

    train = np.asarray(train, dtype=np.int64)
    frame = fit_frame(V, index=train, motion=motion)
    if _max_deviation(V, train, frame) <= IDENTICAL_ATOL:
        rest = np.setdiff1d(np.arange(len(V)), train)
        if len(rest) == 0 or _max_deviation(V, rest, frame) <= IDENTICAL_ATOL:
            raise SpectralMeshError(f"{where}: all {len(V)} meshes are identical (after alignment): nothing to model")
        raise SpectralMeshError(f"{split_file or where}: all {len(train)} training meshes are identical (after "
                                "alignment): nothing to model; put different meshes in the train split")
    return frame


def check_dataset(ms, dataset: str | Path, seed: int = 0):
    """What ``prepare`` refuses in a loaded, valid :class:`~spectralmesh.data.meshset.MeshSet`
    beyond its files, for ``data check`` to say the same: (split, split file or None, frame).

    The split (:func:`spectralmesh.data.splits.dataset_split`: split.json or the seeded default;
    every name by :func:`~spectralmesh.data.splits.mesh_name`, at least two training meshes) and
    the frame of :func:`check_distinct`."""
    from .data.splits import dataset_split

    split, split_file = dataset_split(ms.names, dataset, seed)
    index = {n: i for i, n in enumerate(ms.names)}
    frame = check_distinct(ms.vertices, np.array([index[n] for n in split["train"]], dtype=np.int64), dataset,
                           split_file)
    return split, split_file, frame


def provenance_of(ms, split: dict[str, list[str]], bands: Sequence[BandSpec], k: int, seed: int, solver: str,
                  k_choice: dict | None = None, align: str = "rigid") -> dict:
    """What a prepared directory is made from (see :mod:`spectralmesh.provenance`); ``k_choice``:
    the criterion and options of ``k="auto"`` (absent for a fixed k); ``align``: the frame's
    motion (:data:`spectralmesh.geometry.alignment.MOTIONS`; recorded only when not rigid)."""
    from .provenance import array_digest, digest, record

    auto = {} if k_choice is None else {"k_choice": k_choice}
    return record(dataset=array_digest([ms.vertices, ms.faces], extra=ms.names), split=digest(split),
                  k=int(k), seed=int(seed), solver=solver, bands=[asdict(b) for b in bands], frame="train", **auto,
                  **({} if align == "rigid" else {"align": align}))


def bands_cut_at(bands: Sequence[BandSpec] | None):
    """``k -> bands`` for ``k="auto"``: the two bands (low from 0, high to the end; default
    :meth:`BandSpec.default`) with their cut moved to k. Anything but two bands has no single
    cut to choose and is refused."""
    from dataclasses import replace

    bands = list(bands) if bands is not None else BandSpec.default(1)
    lows = [b for b in bands if b.k_start == 0 and b.k_stop is not None]
    highs = [b for b in bands if b.k_stop is None and b.k_start > 0]
    if len(bands) != 2 or len(lows) != 1 or len(highs) != 1:
        raise SpectralMeshError(f"--k auto: chooses the cut between a low and a high band; bands "
                                f"{[b.name for b in bands]} have no single cut (not with --single)")
    return lambda k: [replace(b, k_stop=int(k)) if b is lows[0] else replace(b, k_start=int(k)) for b in bands]


def _recorded_k(meta_path: Path) -> int:
    """The k of an existing prepared.json (1 if none): with ``k="auto"``, the same inputs and
    criterion choose the same k again, so the up-to-date check compares against it."""
    from .io.files import read_json

    try:
        k = read_json(meta_path, META).get("k") if meta_path.is_file() else None
    except (SpectralMeshError, AttributeError):
        k = None
    return k if isinstance(k, int) and not isinstance(k, bool) and k >= 1 else 1


def _k_context(ms, split, idx, frame, bands_at, seed, solver, cache_dir, work, say):
    """The :class:`~spectralmesh.spectral.k_criteria.KContext` of a prepare call: the training
    meshes aligned to ``frame``; files of the train and validation meshes only (never test)."""
    from .spectral import load_or_compute_basis
    from .spectral.k_criteria import KContext

    def train_chunks():
        for ids in _chunks(idx["train"]):
            yield frame.align(np.asarray(ms.vertices[ids]), mode="rigid")[0]

    seen = set(split["train"]) | set(split["val"])
    return KContext(n_vertices=ms.n_vertices, faces=ms.faces, mean=frame.mean, train_chunks=train_chunks,
                    basis_of=lambda kk: load_or_compute_basis(frame.mean, ms.faces, k=kk, method=solver,
                                                              cache_dir=cache_dir),
                    files={n: Path(f) for n, f in zip(ms.names, ms.files or []) if n in seen},
                    split={"train": list(split["train"]), "val": list(split["val"])}, bands_at=bands_at,
                    seed=seed, solver=solver, cache_dir=cache_dir, work=work, say=say)


def _bands_with_options(bands: Sequence[BandSpec]) -> list[BandSpec]:
    from .representations import get_representation

    for b in bands:
        get_representation(b.representation)  # unknown names fail before any work
    return list(bands)


#: meshes per chunk: the working memory of prepare is about CHUNK x 5 MB (11k-vertex meshes, DR
#: forward) per worker, whatever the size of the data set
CHUNK = 32


def _chunks(ids: np.ndarray) -> list[np.ndarray]:
    """``ids`` cut into runs of :data:`CHUNK` meshes, in order."""
    return [ids[i:i + CHUNK] for i in range(0, len(ids), CHUNK)]


def prepare(dataset: str | Path, out: str | Path, k: int | str | None = DEFAULT_K, bands: Sequence[BandSpec] | None = None,
            seed: int = 0, solver: str = "auto", cache_dir: str | Path | None = None, force: bool = False,
            progress: bool = True, overwrite: bool = False, say: Callable[[str], None] | None = None,
            workers: int | None = None, use_cache: bool = True, k_criterion: str | None = None,
            k_options: dict | None = None, align: str = "rigid") -> Path:
    """Prepare ``dataset`` (a folder of registered meshes) into ``out``; reuse ``out`` if up to date.

    Streaming: the meshes are read into a memory-mapped staging file, and every later step
    (alignment, band split, representation fits, features) works on chunks of :data:`CHUNK`
    meshes, writing features into a memory-mapped safetensors file; the DR forward and the band
    split of the chunks run on ``workers`` threads (default: every core this process may use,
    :func:`spectralmesh.cpus.core_count`). Peak memory is bounded whatever the number of meshes
    (``spectralmesh bench prepare``).

    The basis cache (``cache_dir``, default :func:`spectralmesh.cache.cache_root`) gains an entry
    only when this call succeeds; ``use_cache=False`` writes none (``prepare --no-cache``).

    ``k=None`` with ``bands``: k is their top edge (``prepare --bands``; messages then name ``--bands``).
    ``k="auto"``: the cut of the two ``bands`` is chosen by the criterion ``k_criterion`` (default
    ``energy``) with ``k_options`` (e.g. ``{"energy": 0.99, "k_max": 1000}``; see
    :mod:`spectralmesh.spectral.k_criteria`), recorded as prepared.json's ``k_choice``.
    ``align``: ``rigid`` (each mesh's centroid and rotation taken out, section 4.1) or ``fixed``
    (the data set's own frame kept, one centre for all; for meshes of a rig with its root fixed;
    :mod:`spectralmesh.geometry.alignment`).
    """
    from .cache import deferred_writes
    from .cpus import core_count

    settings = _Settings(dataset=dataset, out=out, k=k, bands=bands, seed=seed, solver=solver, cache_dir=cache_dir,
                         force=force, progress=progress, overwrite=overwrite, say=say or _say,
                         workers=workers or core_count(), k_criterion=k_criterion, k_options=k_options,
                         align=align)
    with deferred_writes(commit=use_cache):
        return _prepare(settings)


@dataclass(frozen=True)
class _Settings:
    """The arguments of one :func:`prepare` call, as its steps read them (``say`` and ``workers``
    with their defaults filled in)."""

    dataset: str | Path
    out: str | Path
    k: int | str | None
    bands: Sequence[BandSpec] | None
    seed: int
    solver: str
    cache_dir: str | Path | None
    force: bool
    progress: bool
    overwrite: bool
    say: Callable[[str], None]
    workers: int
    k_criterion: str | None
    k_options: dict | None
    align: str = "rigid"


@dataclass
class _Cut:
    """The bands and their cut k as far as they are known: from the arguments
    (:func:`_resolve_bands`), at the data set's size (:func:`_cut_at_data`), then at the criterion's
    choice (:func:`_choose_k`). With ``k="auto"``: the ``criterion``, ``bands_at`` (k -> bands, eq. 5)
    and the criterion's ``k_options``; ``k_request`` is what the provenance records of the choice,
    ``k_choice`` what prepared.json records (None until chosen)."""

    k: int | str
    bands: list[BandSpec]
    from_bands: bool = False
    criterion: Any = None
    bands_at: Callable[[int], list[BandSpec]] | None = None
    k_options: dict | None = None
    k_request: dict | None = None
    k_choice: dict | None = None

    @property
    def auto(self) -> bool:
        return self.criterion is not None

    @property
    def needs_basis(self) -> bool:
        """Whether a band starts above eigenvector 0, so the split needs the spectral basis (eq. 5)."""
        return any(b.k_start > 0 for b in self.bands)


class _Data(NamedTuple):
    """The loaded data set: the mesh set, its split (names per split and the split file, or None)
    and the mesh ids of every split."""

    ms: Any
    split: dict[str, list[str]]
    split_file: Path | None
    idx: dict[str, np.ndarray]


def _prepare(s: _Settings) -> Path:
    """:func:`prepare`, inside its cache transaction: resolve the bands, load and split, reuse an
    up-to-date ``out``, choose k, fit, stream the features, commit (prepared.json last)."""
    import os
    import shutil
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_limits
    from tqdm.auto import tqdm

    from .io.files import TMP_PREFIX, OutputDir, refuse_inputs

    cut = _resolve_bands(s)
    od = OutputDir(s.out)
    out = od.path
    refuse_inputs([out], [s.dataset])  # an input is never an output: not into the data set's own folder
    cut.bands = _bands_with_options(cut.bands)
    needs_basis = cut.needs_basis  # of the bands asked for (k="auto": cut at 1, so a basis is needed)
    created = not out.exists()
    staging = out / f"{TMP_PREFIX}{os.getpid()}-staging"
    ok = False
    try:
        # load, split and every check come first, silently: a refused input prints one line only
        data = _load_and_split(s, staging)
        _cut_at_data(cut, data.ms, out / META, needs_basis)
        if _reusable(s, od, _provenance(s, data, cut), staging):
            ok = True
            return out
        OutputDir(out, overwrite=True).check(list(FILES))  # a directory in a file's place: refused now
        frame = check_distinct(data.ms.vertices, data.idx["train"], s.dataset, data.split_file,  # check_dataset's second half
                               motion=s.align)
        if cut.auto:
            _choose_k(s, cut, data, frame, staging)
        prov = _provenance(s, data, cut)

        steps = ["align", "basis", "fit", "features", "write"]
        bar = tqdm(total=len(steps), desc="prepare", unit="step", disable=not s.progress)
        step = bar.set_postfix_str
        step("align")  # the frame of check_distinct
        bar.update()

        step("basis")
        basis, k_computed, t_basis = _basis(s, cut, frame, data.ms.faces, needs_basis)
        bar.update()

        def aligned(ids: np.ndarray):
            return frame.align(np.asarray(data.ms.vertices[ids]), mode="rigid")

        # each chunk's band split / DR run on one BLAS thread per worker: the workers share the cores
        with ThreadPoolExecutor(max_workers=s.workers) as pool, \
                threadpool_limits(limits=1 if s.workers > 1 else None):
            step("fit")
            pipe = _fit(pool, FeaturePipeline(cut.bands, data.ms.faces, frame, basis), data.idx["train"], aligned)
            bar.update()

            step("features")
            poses = _stream_features(s.dataset, pool, pipe, data, aligned, staging / FEATURES)
            bar.update()

        step("write")
        meta = _meta(s, cut, data, prov, pipe, frame, needs_basis, k_computed, t_basis)
        _commit(od, staging, pipe, poses, len(data.ms), meta)
        bar.update()
        bar.close()
        ok = True
        return out
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if not ok and created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a refused prepare leaves no empty --out behind


def _resolve_bands(s: _Settings) -> _Cut:
    """The bands and k of the arguments, checked before anything is read: a fixed k (positive, no
    criterion options), k from the top edge of ``bands`` (``k=None``), or ``k="auto"`` with the
    criterion's options checked and the two bands cut at 1 for now (:func:`bands_cut_at`)."""
    from .spectral.k_criteria import DEFAULT_CRITERION, get_k_criterion, option_flag

    k, bands, k_options = s.k, s.bands, s.k_options
    from_bands = k is None and bands is not None  # k is the top edge of the given bands (prepare --bands)
    if from_bands:
        k = max([b.k_start for b in bands] + [1])
    auto = isinstance(k, str) and k == "auto"
    if not auto and (isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1):
        raise SpectralMeshError(f"--k {k!r}: must be a positive integer or 'auto'")
    if not auto and (s.k_criterion is not None or any(v is not None for v in (k_options or {}).values())):
        given = "criterion" if s.k_criterion is not None else next(o for o, v in k_options.items() if v is not None)
        raise SpectralMeshError(f"{option_flag(given)}: only with --k auto (k is fixed at {k})")
    if not auto:
        return _Cut(k=k, bands=list(bands) if bands is not None else BandSpec.default(k), from_bands=from_bands)
    criterion = get_k_criterion(s.k_criterion or DEFAULT_CRITERION)
    criterion.options(k_options, n_vertices=2 ** 62)  # bad values fail before the meshes are read
    bands_at = bands_cut_at(bands)
    # the cut is chosen once the data set is loaded (_choose_k)
    return _Cut(k=k, bands=bands_at(1), from_bands=from_bands, criterion=criterion, bands_at=bands_at,
                k_options=k_options)


def _load_and_split(s: _Settings, staging: Path) -> _Data:
    """The meshes of ``s.dataset`` (a folder or one file) read into a memory-mapped staging file,
    and their split (:func:`~spectralmesh.data.splits.dataset_split`: :func:`check_dataset`'s first half)."""
    from .data.meshset import MeshSet
    from .data.splits import dataset_split

    if Path(s.dataset).is_dir():
        files = MeshSet.list_files(s.dataset)
    elif Path(s.dataset).is_file():
        files = [Path(s.dataset)]
    else:
        raise SpectralMeshError(f"{s.dataset}: no such file or directory")
    staging.mkdir(parents=True, exist_ok=True)
    ms = MeshSet.from_files(files, memmap=staging / "vertices.npy")
    ms.source = str(s.dataset)
    split, split_file = dataset_split(ms.names, s.dataset, s.seed)
    index = {n: i for i, n in enumerate(ms.names)}
    idx = {name: np.array([index[n] for n in split[name]], dtype=np.int64) for name in SPLITS}
    return _Data(ms, split, split_file, idx)


def _cut_at_data(cut: _Cut, ms, meta_path: Path, needs_basis: bool) -> None:
    """``cut`` at the data set's vertex count: with ``k="auto"`` the criterion's options for it and,
    until the criterion runs, the k recorded last time (the same data and criterion choose it again,
    so the up-to-date check compares against it); every band edge must be below the vertex count."""
    if cut.auto:
        cut.k_options = cut.criterion.options(cut.k_options, ms.n_vertices)
        cut.k_request = {"criterion": cut.criterion.name, **cut.k_options}
        cut.k = min(_recorded_k(meta_path), cut.k_options["k_max"])
        cut.bands = _bands_with_options(cut.bands_at(cut.k))
    if needs_basis and max(b.k_start for b in cut.bands) >= ms.n_vertices:
        edges = sorted(b.k_start for b in cut.bands if b.k_start > 0)
        flag = f"--k {cut.k}" if len(edges) == 1 and not cut.from_bands else f"--bands {','.join(map(str, edges))}"
        raise SpectralMeshError(f"{flag}: must be below the vertex count ({ms.n_vertices})")


def _provenance(s: _Settings, data: _Data, cut: _Cut) -> dict:
    """:func:`provenance_of` the call's data set, split and cut."""
    return provenance_of(data.ms, data.split, cut.bands, cut.k, s.seed, s.solver, k_choice=cut.k_request, align=s.align)


def _reusable(s: _Settings, od, prov: dict, staging: Path) -> bool:
    """True when ``out`` already holds this preparation (same provenance, features written, no
    ``force``). Otherwise an ``out`` holding another preparation needs ``overwrite`` or ``force``
    (and is then said to be prepared again), and any other ``out`` must be empty unless ``overwrite``."""
    from .io.files import read_json
    from .provenance import mismatch

    out = od.path
    meta_path = out / META
    if not meta_path.is_file():
        if not s.overwrite:
            od.check_empty(allowed=[staging.name])
        return False
    try:
        old = read_json(meta_path, META)
    except SpectralMeshError:
        old = {}
    why = mismatch(old.get("provenance") if isinstance(old, dict) else None, prov)
    if why is None and not s.force and (out / FEATURES).is_file():
        return True
    if not (s.overwrite or s.force):
        raise SpectralMeshError(f"{out}: holds a prepared directory {why or 'that --force would recompute'}; "
                                "pass --overwrite to replace it, or choose another --out")
    s.say(f"{out.name}: {why or 'recomputing (--force)'}, preparing again")
    return False


def _choose_k(s: _Settings, cut: _Cut, data: _Data, frame, staging: Path) -> None:
    """``k="auto"``: the criterion's k (:mod:`spectralmesh.spectral.k_criteria`, on the training
    split in ``frame``), the bands cut there and prepared.json's ``k_choice``, set on ``cut``."""
    ctx = _k_context(data.ms, data.split, data.idx, frame, cut.bands_at, s.seed, s.solver, s.cache_dir,
                     staging / "k-criterion", s.say)
    choice = cut.criterion.choose(ctx, cut.k_options)
    k = int(choice.k)
    if not 1 <= k <= cut.k_options["k_max"]:
        raise SpectralMeshError(f"--k-criterion {cut.criterion.name}: chose k = {k}, "
                                f"outside 1..{cut.k_options['k_max']}")
    cut.k = k
    cut.bands = _bands_with_options(cut.bands_at(k))
    name = cut.criterion.name
    cut.k_choice = {"criterion": name, "options": cut.k_options, "k": k, "reason": choice.reason,
                    "line": f"k = {k} ({name} criterion): {choice.reason}", "curve": choice.curve}


def _basis(s: _Settings, cut: _Cut, frame, faces: np.ndarray, needs_basis: bool):
    """(basis, its k, seconds): the first eigenpairs of the training mean (eq. 1) up to the highest
    band edge, from the basis cache or computed; (None, None, seconds) when no band needs them."""
    from .spectral import load_or_compute_basis

    t0 = time.perf_counter()
    basis = k_computed = None
    if needs_basis:
        basis = load_or_compute_basis(frame.mean, faces, k=max(b.k_start for b in cut.bands), method=s.solver,
                                      cache_dir=s.cache_dir)
        k_computed = int(basis.U.shape[1])
    return basis, k_computed, time.perf_counter() - t0


def _fit(pool, pipe: FeaturePipeline, train: np.ndarray, aligned) -> FeaturePipeline:
    """``pipe``'s band representations fitted on the training meshes ``train``, chunk by chunk: each
    chunk prepared on the ``pool``'s threads, folded in in order (the statistics do not depend on
    the thread timing)."""
    pipe = pipe.begin_fit()
    for prepared in pool.map(lambda ids: pipe.prepare_fit(aligned(ids)[0]), _chunks(train)):
        pipe.fold_fit(prepared)
    pipe.end_fit()
    return pipe


def _stream_features(dataset, pool, pipe: FeaturePipeline, data: _Data, aligned, path: Path) -> dict:
    """Write the features file (see :mod:`spectralmesh.prepared`) at ``path``: every split's aligned
    meshes and band features (chunks encoded on the ``pool``'s threads, each written in place) and
    each band's physical affine; returns the pose of every mesh by id. A feature that is NaN or
    Inf is refused."""
    from .io.tensors import StreamingTensorFile

    N, idx = data.ms.n_vertices, data.idx
    specs = {}
    for s in SPLITS:
        if len(idx[s]):
            specs[f"aligned/{s}"] = ("float64", (len(idx[s]), N, 3))
            for b in pipe.bands:
                specs[f"{b.name}/{s}"] = ("float32", (len(idx[s]), N, pipe.reps[b.name].channels))
    for b in pipe.band_names:
        specs[f"{b}/scale"] = ("float32", (N, pipe.reps[b].channels))
        specs[f"{b}/offset"] = ("float32", (N, pipe.reps[b].channels))
    feats_file = StreamingTensorFile(path, specs)

    def encode(job):
        s, start, ids = job
        A, pose = aligned(ids)
        f = pipe.encode(A)
        for b, x in f.items():
            if not np.isfinite(x).all():
                raise SpectralMeshError(f"{dataset}: the {b} band features of split {s!r} hold NaN or Inf "
                                        "(degenerate mesh?)")
            feats_file[f"{b}/{s}"][start:start + len(ids)] = x
        feats_file[f"aligned/{s}"][start:start + len(ids)] = A
        return ids, pose

    poses = {}
    jobs = [(s, i, ids) for s in SPLITS for i, ids in zip(range(0, len(idx[s]), CHUNK), _chunks(idx[s]))]
    for ids, pose in pool.map(encode, jobs):
        for j, i in enumerate(ids):
            poses[int(i)] = pose.take(j)
    for b in pipe.band_names:
        sc, of = pipe.affine(b)
        feats_file[f"{b}/scale"][:] = sc
        feats_file[f"{b}/offset"][:] = of
    feats_file.close()
    return poses


def _meta(s: _Settings, cut: _Cut, data: _Data, prov: dict, pipe: FeaturePipeline, frame, needs_basis: bool,
          k_computed: int | None, t_basis: float) -> dict:
    """The content of prepared.json (:func:`spectralmesh.prepared.prepared_meta`, the format's owner)."""
    from .provenance import digest

    ms = data.ms
    bands = [{"name": b.name, "representation": b.representation, "channels": pipe.reps[b.name].channels,
              "options": pipe.reps[b.name].config, "k_start": b.k_start, "k_stop": b.k_stop} for b in cut.bands]
    return prepared_meta(key=digest(prov), provenance=prov, dataset=str(s.dataset), n_meshes=len(ms),
                         n_vertices=ms.n_vertices, n_faces=int(len(ms.faces)), k=cut.k if needs_basis else None,
                         k_computed=k_computed, seed=s.seed, solver=s.solver, basis_seconds=t_basis, bands=bands,
                         splits=data.split, names=ms.names, frame=frame.to_dict(), warnings=list(ms.warnings),
                         k_choice=cut.k_choice)


def _commit(od, staging: Path, pipe: FeaturePipeline, poses: dict, n_meshes: int, meta: dict) -> None:
    """Move the staged preparation into ``od``'s folder: the pipeline, the features, the poses in
    mesh order, and prepared.json, the commit point, written last (removed first)."""
    import os

    from .io.files import remove_stale_temporaries, write_json
    from .io.tensors import save_numpy

    out = od.path
    od.mkdir()
    remove_stale_temporaries(out)
    (out / META).unlink(missing_ok=True)
    pipe.save(out)
    os.replace(staging / FEATURES, out / FEATURES)
    order = [poses[i] for i in range(n_meshes)]
    save_numpy(out / ALIGNMENT, {key: np.concatenate([getattr(p, key) for p in order])
                                 for key in ("rotations", "centroids", "scales", "relative_size")}
               | {"similarity": np.concatenate([p.similarity for p in order]).astype(np.uint8)})
    write_json(out / META, meta)
