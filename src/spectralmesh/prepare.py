"""``prepare``: a registered mesh set -> everything the networks need, cached in one directory.

Steps (paper 4.1): load + validate, seeded 85:5:10 split (or the dataset's split.json),
generalised Procrustes alignment and cube scaling **fitted on the training split only** (val/test
are aligned to that frame, as any new mesh is at inference), mean P̄ of the training meshes,
spectral basis of P̄ (eq. 1, cached by hash), band split (eq. 5), one representation per band
fitted on the training split (standardised Euclidean low band, normalised DR high band),
features of every split. The directory format is owned by :mod:`spectralmesh.prepared`.

Reuse: prepared.json records the provenance (package version, content digest of the meshes,
split, k, seed, solver, bands and representation options). A rerun with the same inputs reuses
the directory; with other inputs it recomputes, and then needs ``overwrite`` (the CLI's
``--overwrite``; the demo and evaluation workflows own their folders and pass it), saying why.
"""
from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .errors import SpectralMeshError
from .features import BandSpec, FeaturePipeline
from .prepared import ALIGNMENT, FEATURES, FORMAT, META, SPLITS, VERSION


def _say(msg: str) -> None:
    print(f"[prepare] {msg}", flush=True)


def provenance_of(ms, split: dict[str, list[str]], bands: Sequence[BandSpec], k: int, seed: int, solver: str) -> dict:
    """What a prepared directory is made from (see :mod:`spectralmesh.provenance`)."""
    from .provenance import array_digest, digest, record

    return record(dataset=array_digest([ms.vertices, ms.faces], extra=ms.names), split=digest(split),
                  k=int(k), seed=int(seed), solver=solver, bands=[asdict(b) for b in bands], frame="train")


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


def prepare(dataset: str | Path, out: str | Path, k: int = 500, bands: Sequence[BandSpec] | None = None,
            seed: int = 0, solver: str = "auto", cache_dir: str | Path | None = None, force: bool = False,
            progress: bool = True, overwrite: bool = False, say: Callable[[str], None] | None = None,
            workers: int | None = None) -> Path:
    """Prepare ``dataset`` (a folder of registered meshes) into ``out``; reuse ``out`` if up to date.

    Streaming: the meshes are read into a memory-mapped staging file, and every later step
    (alignment, band split, representation fits, features) works on chunks of :data:`CHUNK`
    meshes, writing features into a memory-mapped safetensors file; the DR forward and the band
    split of the chunks run on ``workers`` threads (default: every core this process may use).
    Peak memory is bounded whatever the number of meshes (``spectralmesh bench prepare``).
    """
    import os
    import shutil
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_limits
    from tqdm.auto import tqdm

    from .data.meshset import MeshSet
    from .data.splits import load_split, make_split
    from .geometry.alignment import fit_frame
    from .io.files import TMP_PREFIX, OutputDir, read_json, remove_stale_temporaries, write_json
    from .io.tensors import StreamingTensorFile, save_numpy
    from .provenance import digest, mismatch
    from .spectral import load_or_compute_basis

    say = say or _say
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise SpectralMeshError(f"--k {k!r}: must be a positive integer")
    od = OutputDir(out)
    out = od.path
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
        split_file = Path(dataset) / "split.json" if Path(dataset).is_dir() else None
        if split_file is not None and split_file.is_file():
            split = load_split(split_file, ms.names)
        else:
            split = make_split(ms.names, seed=seed)
        index = {n: i for i, n in enumerate(ms.names)}
        idx = {s: np.array([index[n] for n in split[s]], dtype=np.int64) for s in SPLITS}
        if needs_basis and max(b.k_start for b in bands) >= ms.n_vertices:
            raise SpectralMeshError(f"--k {k}: must be below the vertex count ({ms.n_vertices})")

        prov = provenance_of(ms, split, bands, k, seed, solver)
        meta_path = out / META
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

        steps = ["align", "basis", "fit", "features", "write"]
        bar = tqdm(total=len(steps), desc="prepare", unit="step", disable=not progress)
        V = ms.vertices

        step = bar.set_postfix_str
        step("align")
        frame = fit_frame(V, index=idx["train"])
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
