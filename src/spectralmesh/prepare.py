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
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import SpectralMeshError
from .features import BandSpec, FeaturePipeline
from .prepared import ALIGNMENT, FEATURES, FORMAT, META, SPLITS, TEMPLATE, VERSION


def _say(msg: str) -> None:
    print(f"[prepare] {msg}", flush=True)


#: training meshes within this distance of their mean after rigid alignment (model-frame units:
#: the frame's largest coordinate is 1) are identical: a millionth of the mesh's size is below any
#: real deformation and above the rounding of float32 files (~6e-8)
IDENTICAL_ATOL = 1e-6
#: the files a prepared directory is made of (each checked to be writable before any work)
_WRITES = (META, FEATURES, ALIGNMENT, TEMPLATE, "pipeline.json", "basis.safetensors", "representations.safetensors")


def _max_deviation(V, ids: np.ndarray, frame, chunk: int = 32) -> float:
    """Largest |a - mean| of the meshes ``V[ids]`` rigidly aligned to ``frame`` (model-frame units)."""
    dev = 0.0
    for i in range(0, len(ids), chunk):
        A, _ = frame.align(np.asarray(V[ids[i:i + chunk]]), mode="rigid")
        dev = max(dev, float(np.abs(A - frame.mean).max()))
    return dev


def check_distinct(V, train: np.ndarray, where: str | Path, split_file: Path | None = None):
    """The model frame fitted on the training meshes ``V[train]`` (:func:`~spectralmesh.geometry.
    alignment.fit_frame`, section 4.1); refused when they are all identical after alignment
    (within :data:`IDENTICAL_ATOL`): there is no deformation to model."""
    from .geometry.alignment import fit_frame

    train = np.asarray(train, dtype=np.int64)
    frame = fit_frame(V, index=train)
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
                  k_choice: dict | None = None) -> dict:
    """What a prepared directory is made from (see :mod:`spectralmesh.provenance`); ``k_choice``:
    the criterion and options of ``k="auto"`` (absent for a fixed k)."""
    from .provenance import array_digest, digest, record

    auto = {} if k_choice is None else {"k_choice": k_choice}
    return record(dataset=array_digest([ms.vertices, ms.faces], extra=ms.names), split=digest(split),
                  k=int(k), seed=int(seed), solver=solver, bands=[asdict(b) for b in bands], frame="train", **auto)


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
        k = read_json(meta_path, "prepared.json").get("k") if meta_path.is_file() else None
    except (SpectralMeshError, AttributeError):
        k = None
    return k if isinstance(k, int) and not isinstance(k, bool) and k >= 1 else 1


def _k_context(ms, split, idx, frame, bands_at, seed, solver, cache_dir, work, say):
    """The :class:`~spectralmesh.spectral.k_criteria.KContext` of a prepare call: the training
    meshes aligned to ``frame``; files of the train and validation meshes only (never test)."""
    from .spectral import load_or_compute_basis
    from .spectral.k_criteria import KContext

    def train_chunks():
        ids = idx["train"]
        for i in range(0, len(ids), CHUNK):
            yield frame.align(np.asarray(ms.vertices[ids[i:i + CHUNK]]), mode="rigid")[0]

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


def _workers() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def prepare(dataset: str | Path, out: str | Path, k: int | str | None = 500, bands: Sequence[BandSpec] | None = None,
            seed: int = 0, solver: str = "auto", cache_dir: str | Path | None = None, force: bool = False,
            progress: bool = True, overwrite: bool = False, say: Callable[[str], None] | None = None,
            workers: int | None = None, use_cache: bool = True, k_criterion: str | None = None,
            k_options: dict | None = None) -> Path:
    """Prepare ``dataset`` (a folder of registered meshes) into ``out``; reuse ``out`` if up to date.

    Streaming: the meshes are read into a memory-mapped staging file, and every later step
    (alignment, band split, representation fits, features) works on chunks of :data:`CHUNK`
    meshes, writing features into a memory-mapped safetensors file; the DR forward and the band
    split of the chunks run on ``workers`` threads (default: every core this process may use).
    Peak memory is bounded whatever the number of meshes (``spectralmesh bench prepare``).

    The basis cache (``cache_dir``, default :func:`spectralmesh.cache.cache_root`) gains an entry
    only when this call succeeds; ``use_cache=False`` writes none (``prepare --no-cache``).

    ``k=None`` with ``bands``: k is their top edge (``prepare --bands``; messages then name ``--bands``).
    ``k="auto"``: the cut of the two ``bands`` is chosen by the criterion ``k_criterion`` (default
    ``energy``) with ``k_options`` (e.g. ``{"energy": 0.99, "k_max": 1000}``; see
    :mod:`spectralmesh.spectral.k_criteria`), recorded as prepared.json's ``k_choice``.
    """
    from .cache import deferred_writes

    with deferred_writes(commit=use_cache):
        return _prepare(dataset, out, k, bands, seed, solver, cache_dir, force, progress, overwrite, say, workers,
                        k_criterion, k_options)


def _prepare(dataset, out, k, bands, seed, solver, cache_dir, force, progress, overwrite, say, workers,
             k_criterion=None, k_options=None) -> Path:
    """:func:`prepare`, inside its cache transaction."""
    import os
    import shutil
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_limits
    from tqdm.auto import tqdm

    from .data.meshset import MeshSet
    from .data.splits import dataset_split
    from .io.files import TMP_PREFIX, OutputDir, read_json, refuse_inputs, remove_stale_temporaries, write_json
    from .io.tensors import StreamingTensorFile, save_numpy
    from .provenance import digest, mismatch
    from .spectral import load_or_compute_basis

    from .spectral.k_criteria import DEFAULT_CRITERION, get_k_criterion, option_flag

    say = say or _say
    from_bands = k is None and bands is not None  # k is the top edge of the given bands (prepare --bands)
    if from_bands:
        k = max([b.k_start for b in bands] + [1])
    auto = isinstance(k, str) and k == "auto"
    if not auto and (isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1):
        raise SpectralMeshError(f"--k {k!r}: must be a positive integer or 'auto'")
    if not auto and (k_criterion is not None or any(v is not None for v in (k_options or {}).values())):
        given = "criterion" if k_criterion is not None else next(o for o, v in k_options.items() if v is not None)
        raise SpectralMeshError(f"{option_flag(given)}: only with --k auto (k is fixed at {k})")
    criterion = bands_at = None
    if auto:
        criterion = get_k_criterion(k_criterion or DEFAULT_CRITERION)
        criterion.options(k_options, n_vertices=2 ** 62)  # bad values fail before the meshes are read
        bands_at = bands_cut_at(bands)
        bands = bands_at(1)  # the cut is chosen below, once the data set is loaded
    od = OutputDir(out)
    out = od.path
    refuse_inputs([out], [dataset])  # an input is never an output: not into the data set's own folder
    bands = _bands_with_options(bands if bands is not None else BandSpec.default(k))
    needs_basis = any(b.k_start > 0 for b in bands)
    workers = workers or _workers()
    created = not out.exists()
    staging = out / f"{TMP_PREFIX}{os.getpid()}-staging"
    ok = False
    try:
        # load, split and every check come first, silently: a refused input prints one line only
        if Path(dataset).is_dir():
            files = MeshSet.list_files(dataset)
        elif Path(dataset).is_file():
            files = [Path(dataset)]
        else:
            raise SpectralMeshError(f"{dataset}: no such file or directory")
        staging.mkdir(parents=True, exist_ok=True)
        ms = MeshSet.from_files(files, memmap=staging / "vertices.npy")
        ms.source = str(dataset)
        split, split_file = dataset_split(ms.names, dataset, seed)  # check_dataset's first half
        index = {n: i for i, n in enumerate(ms.names)}
        idx = {s: np.array([index[n] for n in split[s]], dtype=np.int64) for s in SPLITS}
        meta_path = out / META
        k_request = None
        if auto:  # the same data and criterion choose the k recorded last time: compare against it
            k_options = criterion.options(k_options, ms.n_vertices)
            k_request = {"criterion": criterion.name, **k_options}
            k = min(_recorded_k(meta_path), k_options["k_max"])
            bands = _bands_with_options(bands_at(k))
        if needs_basis and max(b.k_start for b in bands) >= ms.n_vertices:
            edges = sorted(b.k_start for b in bands if b.k_start > 0)
            flag = f"--k {k}" if len(edges) == 1 and not from_bands else f"--bands {','.join(map(str, edges))}"
            raise SpectralMeshError(f"{flag}: must be below the vertex count ({ms.n_vertices})")

        prov = provenance_of(ms, split, bands, k, seed, solver, k_choice=k_request)
        if meta_path.is_file():
            try:
                old = read_json(meta_path, "prepared.json")
            except SpectralMeshError:
                old = {}
            why = mismatch(old.get("provenance") if isinstance(old, dict) else None, prov)
            if why is None and not force and (out / FEATURES).is_file():
                ok = True
                return out
            if not (overwrite or force):
                raise SpectralMeshError(f"{out}: holds a prepared directory {why or 'that --force would recompute'}; "
                                        "pass --overwrite to replace it, or choose another --out")
            say(f"{out.name}: {why or 'recomputing (--force)'}, preparing again")
        elif not overwrite:
            od.check_empty(allowed=[staging.name])
        OutputDir(out, overwrite=True).check(list(_WRITES))  # a directory in a file's place: refused now
        V = ms.vertices
        frame = check_distinct(V, idx["train"], dataset, split_file)  # check_dataset's second half
        k_choice = None
        if auto:
            ctx = _k_context(ms, split, idx, frame, bands_at, seed, solver, cache_dir, staging / "k-criterion", say)
            choice = criterion.choose(ctx, k_options)
            k = int(choice.k)
            if not 1 <= k <= k_options["k_max"]:
                raise SpectralMeshError(f"--k-criterion {criterion.name}: chose k = {k}, "
                                        f"outside 1..{k_options['k_max']}")
            bands = _bands_with_options(bands_at(k))
            prov = provenance_of(ms, split, bands, k, seed, solver, k_choice=k_request)
            k_choice = {"criterion": criterion.name, "options": k_options, "k": k, "reason": choice.reason,
                        "line": f"k = {k} ({criterion.name} criterion): {choice.reason}", "curve": choice.curve}

        steps = ["align", "basis", "fit", "features", "write"]
        bar = tqdm(total=len(steps), desc="prepare", unit="step", disable=not progress)

        step = bar.set_postfix_str
        step("align")  # the frame of check_distinct
        bar.update()

        step("basis")
        t0 = time.perf_counter()
        basis = None
        k_computed = None
        if needs_basis:
            kmax = max(b.k_start for b in bands)
            basis = load_or_compute_basis(frame.mean, ms.faces, k=kmax, method=solver, cache_dir=cache_dir)
            k_computed = int(basis.U.shape[1])
        t_basis = time.perf_counter() - t0
        bar.update()

        def chunks(ids: np.ndarray) -> list[np.ndarray]:
            return [ids[i:i + CHUNK] for i in range(0, len(ids), CHUNK)]

        def aligned(ids: np.ndarray):
            return frame.align(np.asarray(V[ids]), mode="rigid")

        # each chunk's band split / DR run on one BLAS thread per worker: the workers share the cores
        with ThreadPoolExecutor(max_workers=workers) as pool, \
                threadpool_limits(limits=1 if workers > 1 else None):
            step("fit")
            pipe = FeaturePipeline(bands, ms.faces, frame, basis).begin_fit()
            for prepared in pool.map(lambda ids: pipe.prepare_fit(aligned(ids)[0]), chunks(idx["train"])):
                pipe.fold_fit(prepared)  # in order: the statistics do not depend on the thread timing
            pipe.end_fit()
            bar.update()

            step("features")
            N = ms.n_vertices
            specs = {}
            for s in SPLITS:
                if len(idx[s]):
                    specs[f"aligned/{s}"] = ("float64", (len(idx[s]), N, 3))
                    for b in pipe.bands:
                        specs[f"{b.name}/{s}"] = ("float32", (len(idx[s]), N, pipe.reps[b.name].channels))
            for b in pipe.band_names:
                specs[f"{b}/scale"] = ("float32", (N, pipe.reps[b].channels))
                specs[f"{b}/offset"] = ("float32", (N, pipe.reps[b].channels))
            feats_file = StreamingTensorFile(staging / FEATURES, specs)
            poses = {}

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

            jobs = [(s, i, ids) for s in SPLITS for i, ids in zip(range(0, len(idx[s]), CHUNK), chunks(idx[s]))]
            for ids, pose in pool.map(encode, jobs):
                for j, i in enumerate(ids):
                    poses[int(i)] = pose.take(j)
            for b in pipe.band_names:
                sc, of = pipe.affine(b)
                feats_file[f"{b}/scale"][:] = sc
                feats_file[f"{b}/offset"][:] = of
            feats_file.close()
            bar.update()

        step("write")
        od.mkdir()
        remove_stale_temporaries(out)
        meta_path.unlink(missing_ok=True)  # prepared.json is the commit point: written last
        pipe.save(out)
        os.replace(staging / FEATURES, out / FEATURES)
        order = [poses[i] for i in range(len(ms))]
        save_numpy(out / ALIGNMENT, {k2: np.concatenate([getattr(p_, k2) for p_ in order])
                                     for k2 in ("rotations", "centroids", "scales", "relative_size")}
                   | {"similarity": np.concatenate([p_.similarity for p_ in order]).astype(np.uint8)})
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "key": digest(prov),
            "provenance": prov,
            "dataset": str(dataset),
            "n_meshes": len(ms),
            "n_vertices": ms.n_vertices,
            "n_faces": int(len(ms.faces)),
            "k": k if needs_basis else None,
            "k_computed": k_computed,
            "seed": seed,
            "solver": solver,
            "basis_seconds": t_basis,
            "bands": [{"name": b.name, "representation": b.representation, "channels": pipe.reps[b.name].channels,
                       "options": pipe.reps[b.name].config, "k_start": b.k_start, "k_stop": b.k_stop} for b in bands],
            "splits": split,
            "names": ms.names,
            "frame": frame.to_dict(),
            "warnings": list(ms.warnings),
            **({"k_choice": k_choice} if k_choice is not None else {}),
            "units": "model frame: aligned to the training mean, scaled into [-1,1]^3 (input units = cube units / frame.scale)",
        }
        write_json(meta_path, meta)
        bar.update()
        bar.close()
        ok = True
        return out
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if not ok and created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a refused prepare leaves no empty --out behind


def load_prepared_meta(folder: str | Path) -> dict:
    """prepared.json of a prepared directory, validated (:func:`spectralmesh.prepared.read_prepared_meta`)."""
    from .prepared import read_prepared_meta

    return read_prepared_meta(folder)


def load_aligned(folder: str | Path, split: str) -> np.ndarray:
    """Ground-truth model-frame meshes of one split (:func:`spectralmesh.prepared.load_aligned`)."""
    from .prepared import load_aligned as _load

    return _load(folder, split)
