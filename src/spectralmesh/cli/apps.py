"""Inference commands over a trained model: reconstruct, encode, decode, interpolate, edit, sample.

Frames of the meshes written (``--frame``): ``input`` (default) maps results back to each input
mesh's units and pose (for ``decode``: the poses stored by ``encode``, else the training data's
units); ``data`` is the training data's units in the model's orientation; ``model`` is the
[-1,1] cube frame. Every output line says which.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from .options import add_overwrite, at_least_two, nonneg_int, positive_int, warn

FRAMES = ("input", "data", "model")
#: ``interpolate --steps`` without a value: a 5 x 5 grid
GRID_STEPS = 5


def _load(args):
    from ..apps.model import MeshModel

    return MeshModel.load(args.model, device=getattr(args, "device", "cpu"))


def _read_meshes(paths, model) -> tuple[np.ndarray, list[str]]:
    """Vertices (B,N,3) of mesh files registered to the model, checked as every app's input
    (:meth:`~spectralmesh.apps.model.MeshModel.check_inputs`: a stray vertex, a mirror image), and
    unique names (stems)."""
    from ..io import read_mesh
    from ..io.files import unique_names

    verts, names = [], []
    for p in paths:
        m = read_mesh(p)
        if len(m.vertices) != model.n_vertices:
            raise SpectralMeshError(f"{p}: {len(m.vertices)} vertices, the model expects {model.n_vertices}")
        if not np.array_equal(m.faces, model.faces):
            raise SpectralMeshError(f"{p}: face table differs from the model's template")
        if len(m.vertices) and not np.ptp(m.vertices, axis=0).any():
            raise SpectralMeshError(f"{p}: all vertices coincide (collapsed mesh)")
        verts.append(m.vertices)
        names.append(Path(p).stem)
    P = model.check_inputs(np.stack(verts), list(paths))
    unique = unique_names(names)
    for p, a, b in zip(paths, names, unique):
        if a != b:
            warn(f"{p}: another input is also named {a!r}; its outputs are named {b!r}")
    return P, unique


def _align(model, P, names, mode):
    A, pose = model.align(P, mode=mode)
    for line in model.frame.size_note(pose, names):
        warn(line)
    return A, pose


def _to_frame(model, A: np.ndarray, frame: str, pose=None) -> tuple[np.ndarray, str]:
    """Meshes in the asked frame and the words for it."""
    if frame == "model":
        return A, "model frame, [-1,1] cube units"
    if frame == "input" and pose is not None:
        return model.unalign(A, pose), "each input's units and pose"
    return model.to_data_units(A), "the training data's units, model orientation"


def _write_all(out, names: list[str], meshes: np.ndarray, faces: np.ndarray, fmt: str, extra: list[str] = ()) -> list:
    """Reserve every output file first (names, clashes, existing files), then write them."""
    from ..io import write_mesh

    paths = out.plan([f"{n}.{fmt}" for n in names] + list(extra))
    for p, V in zip(paths, meshes):
        write_mesh(p, V, faces)
    return paths[len(names):]


def _inputs(args) -> list:
    """Every file the command reads (meshes, codes): never one of its outputs (io.files.refuse_inputs)."""
    many = [p for k in ("meshes", "shape", "detail") for p in (getattr(args, k, None) or ())]
    return many + [getattr(args, k, None) for k in ("a", "b", "mesh", "base", "codes")]


def _outdir(args):
    from ..io.files import OutputDir

    return OutputDir(args.out, overwrite=args.overwrite, inputs=_inputs(args))


def _reconstruct(args) -> int:
    from ..apps.reconstruct import reconstruct
    from ..io.files import write_json

    model = _load(args)
    P, names = _read_meshes(args.meshes, model)
    out = _outdir(args)
    out.check([f"{n}_rec.{args.format}" for n in names] + ["metrics.json"])  # refuse before any work
    r = reconstruct(model, P, mode=args.align)
    for line in model.frame.size_note(r.pose, names):
        warn(line)
    meshes, words = _to_frame(model, r.aligned, args.frame, r.pose)
    out.mkdir()
    (metrics_path,) = _write_all(out, [f"{n}_rec" for n in names], meshes, model.faces, args.format, ["metrics.json"])
    rows = []
    for i, n in enumerate(names):
        rows.append({"mesh": n, "l1_x1e3": r.l1[i] * 1e3, "dame_x1e2": r.dame[i] * 1e2,
                     "dihedral_x1e2": r.dihedral[i] * 1e2, "similarity_aligned": bool(r.pose.similarity[i])})
        print(f"{n}: L1 {r.l1[i] * 1e3:.6f}e-3  DAME* {r.dame[i] * 1e2:.4f}e-2  |Δθ| {r.dihedral[i] * 1e2:.4f}e-2")
    from ..metrics.scoring import NOTE

    write_json(metrics_path, {"model": str(args.model), "preset": model.preset, "metrics": NOTE, "meshes": rows,
                              "frame": words, "mean_l1_x1e3": float(r.l1.mean() * 1e3),
                              "mean_dame_x1e2": float(r.dame.mean() * 1e2),
                              "mean_dihedral_x1e2": float(r.dihedral.mean() * 1e2)})
    print(f"wrote {len(names)} reconstructions ({words}) and metrics.json to {out.path}")
    return 0


def _encode(args) -> int:
    from ..apps.codes_io import save_codes
    from ..io.files import output_file

    model = _load(args)
    path = output_file(args.out, overwrite=args.overwrite, inputs=_inputs(args))
    if path.suffix.lower() not in (".json", ".npz"):
        raise SpectralMeshError(f"--out {path}: codes file must end in .json or .npz")
    P, names = _read_meshes(args.meshes, model)
    A, pose = _align(model, P, names, args.align)
    codes = model.encode(A)
    save_codes(path, codes, names, pose)
    print(f"wrote codes of {len(names)} meshes ({', '.join(f'{b}: {model.code_size(b)}' for b in model.bands)}; "
          f"with their poses) to {path}")
    return 0


def _decode(args) -> int:
    from ..apps.codes_io import load_codes_with_pose
    from ..io.files import unique_names

    model = _load(args)
    codes, names, pose = load_codes_with_pose(args.codes, model.code_sizes())
    n = len(next(iter(codes.values())))
    names = unique_names(names) if names else [f"decoded_{i:03d}" for i in range(n)]
    out = _outdir(args)
    out.check([f"{x}.{args.format}" for x in names])
    A = model.decode(codes)
    meshes, words = _to_frame(model, A, args.frame, pose)
    out.mkdir()
    _write_all(out, names, meshes, model.faces, args.format)
    print(f"wrote {n} meshes ({words}) to {out.path}")
    return 0


def _blend(args, model) -> int:
    """``interpolate --weights``: one mesh per weight set (eq. 10, a weight per band)."""
    from ..apps.interpolate import blend, check_weights

    sets = [check_weights(model, w) for w in args.weights]  # refused before any mesh is read
    P, names = _read_meshes([args.a, args.b], model)
    A, pose = _align(model, P, names, args.align)
    out = _outdir(args)
    from ..io.files import unique_names

    out_names = unique_names(["interp_" + "_".join(f"{b}{w[b]:.2f}" for b in model.bands) for w in sets])
    out.check([f"{x}.{args.format}" for x in out_names])
    M = blend(model, A[0], A[1], sets)
    meshes, words = _to_frame(model, M, args.frame, pose.take(np.zeros(len(M), int)))
    out.mkdir()
    _write_all(out, out_names, meshes, model.faces, args.format)
    frame_words = f"{names[0]}'s units and pose" if args.frame == "input" else words
    print(f"wrote {len(M)} eq. 10 meshes, per band the weight of {names[1]}'s code "
          f"({'; '.join(', '.join(f'{b} {w[b]:g}' for b in model.bands) for w in sets)}; {frame_words}) to {out.path}")
    return 0


def _interpolate(args) -> int:
    from ..apps.interpolate import interpolation_grid, vertex_interpolation

    model = _load(args)
    if args.weights:
        for flag, given in (("--render", args.render), ("--steps", args.steps is not None)):
            if given:
                raise SpectralMeshError(f"{flag}: belongs to the alpha x beta grid, not to --weights meshes "
                                        "(one mesh per weight set)")
        return _blend(args, model)
    args.steps = args.steps or GRID_STEPS
    P, names = _read_meshes([args.a, args.b], model)
    A, pose = _align(model, P, names, args.align)
    out = _outdir(args)
    grid_names = []
    from ..apps.interpolate import grid_weights

    alphas, betas = grid_weights(args.steps)
    for b in betas:
        for a in alphas:
            grid_names.append(f"interp_beta{b:.2f}_alpha{a:.2f}")
    lin_names = [f"vertex_delta{d:.2f}" for d in alphas]
    extra = ["grid.png"] if args.render else []
    out.check([f"{x}.{args.format}" for x in grid_names + lin_names] + extra)
    grid, alphas, betas = interpolation_grid(model, A[0], A[1], steps=args.steps)
    lin = vertex_interpolation(A[0], A[1], args.steps)
    flat = np.concatenate([grid.reshape(-1, *grid.shape[2:]), lin])
    meshes, words = _to_frame(model, flat, args.frame, pose.take(np.zeros(len(flat), int)))
    out.mkdir()
    _write_all(out, grid_names + lin_names, meshes, model.faces, args.format)
    if args.render:
        from ..render import Framing, figure_interpolation_grid

        fr = Framing.from_meshes([A[0], A[1]], view="front")
        figure_interpolation_grid([list(r) for r in grid], model.faces, alphas, betas, framing=fr,
                                  path=out.path / "grid.png", title=f"eq. 10 grid: {names[0]} -> {names[1]}")
    frame_words = f"{names[0]}'s units and pose" if args.frame == "input" else words
    held = [b for b in model.bands if b not in ("high", "low")]
    note = f"; {', '.join(held)} kept at {names[0]}'s code (--weights for a weight per band)" if held else ""
    print(f"wrote {args.steps}x{args.steps} eq. 10 grid and {args.steps} eq. 11 meshes ({frame_words}{note}) "
          f"to {out.path}")
    return 0


def _edit(args) -> int:
    from ..apps.edit import edit, parse_assignments

    if not (args.set or args.add or args.resample):
        raise SpectralMeshError("nothing to edit: give --set, --add or --resample")
    set_dims, add_dims = parse_assignments(args.set, "--set"), parse_assignments(args.add, "--add")
    model = _load(args)
    P, names = _read_meshes([args.mesh], model)
    n = args.n if args.resample else 1
    out = _outdir(args)
    out_names = [f"{names[0]}_edit_{args.band}_{i:02d}" for i in range(n)]
    out.check([f"{x}.{args.format}" for x in out_names])
    A, pose = _align(model, P, names, args.align)
    E = edit(model, A[0], args.band, set_dims=set_dims, add_dims=add_dims, resample=args.resample, seed=args.seed,
             n=n, prior=args.prior)
    meshes, words = _to_frame(model, E, args.frame, pose.repeat(len(E)))
    out.mkdir()
    _write_all(out, out_names, meshes, model.faces, args.format)
    print(f"wrote {len(E)} edited meshes ({args.band} band changed; {words}) to {out.path}")
    return 0


def _sample(args) -> int:
    from ..apps.sample import sample

    model = _load(args)
    base, pose = None, None
    if args.base and not args.band:
        raise SpectralMeshError("--base needs --band (the band to draw; the others come from the base mesh)")
    if args.band and args.base:
        P, names = _read_meshes([args.base], model)
        A, pose = _align(model, P, names, args.align)
        base = model.encode(A)
    out = _outdir(args)
    out_names = [f"sample_{i:03d}" for i in range(args.n)]
    out.check([f"{x}.{args.format}" for x in out_names])
    S = sample(model, args.n, seed=args.seed, band=args.band, base=base, prior=args.prior)
    meshes, words = _to_frame(model, S, args.frame, None if pose is None else pose.repeat(len(S)))
    out.mkdir()
    _write_all(out, out_names, meshes, model.faces, args.format)
    src = "the prior N(0, I)" if args.prior or model.code_distribution(args.band or model.bands[0]) is None else \
        "the training codes' Gaussian"
    print(f"wrote {len(S)} samples (codes from {src}; {words}) to {out.path}")
    return 0


def _transfer(args) -> int:
    from ..apps.transfer import transfer

    model = _load(args)
    if len(args.shape) != len(args.detail) and len(args.detail) != 1:
        raise SpectralMeshError(f"--shape has {len(args.shape)} meshes, --detail {len(args.detail)}: give as many, "
                                "or one detail mesh for all")
    P, names = _read_meshes(list(args.shape), model)
    D, dnames = _read_meshes(list(args.detail), model)
    if len(D) == 1 and len(P) > 1:
        D, dnames = np.repeat(D, len(P), 0), dnames * len(P)
    out = _outdir(args)
    out_names = [f"{a}_with_{b}_detail" for a, b in zip(names, dnames)]
    out.check([f"{x}.{args.format}" for x in out_names])
    from ..apps.transfer import check_transfer_bands

    bands = check_transfer_bands(model, args.bands)  # refused before any mesh is aligned
    A, pose = _align(model, P, names, args.align)
    B, _ = _align(model, D, dnames, args.align)
    S = transfer(model, A, B, bands)
    meshes, words = _to_frame(model, S, args.frame, pose)
    out.mkdir()
    _write_all(out, out_names, meshes, model.faces, args.format)
    kept = [b for b in model.bands if b not in bands]
    print(f"wrote {len(S)} meshes: {', '.join(kept)} band{'s' * (len(kept) > 1)} of --shape, {', '.join(bands)} "
          f"band{'s' * (len(bands) > 1)} of --detail (gamma {model.gamma:g}; {words}) to {out.path}")
    return 0


def band_list(text: str) -> list[str]:
    """``--bands``: band names, comma separated."""
    names = [t.strip() for t in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"must be band names separated by commas, got {text!r}")
    return names


def band_weights(text: str) -> dict[str, float]:
    """``--weights``: ``BAND=W`` pairs, comma separated, each W in [0, 1] (eq. 10)."""
    from .options import name_value_pairs, unit_float

    return name_value_pairs(text, unit_float, "WEIGHT")


def register(sub: argparse._SubParsersAction) -> None:
    def common(p, frame_default="input"):
        p.add_argument("--model", required=True, help="trained model directory (spectralmesh train --out)")
        p.add_argument("--out", required=True, help="output folder")
        p.add_argument("--format", default="ply", choices=["ply", "obj"], help="mesh file format (default ply)")
        p.add_argument("--frame", default=frame_default, choices=FRAMES,
                       help=f"frame of the written meshes (default {frame_default}; see `spectralmesh --help`)")
        add_overwrite(p)

    def align_opt(p):
        p.add_argument("--align", default="auto", choices=["auto", "rigid", "similarity"],
                       help="bring inputs into the model frame rigidly (training units), by a similarity "
                            "transform (any units), or auto: similarity only for meshes far from the training sizes")

    p = sub.add_parser("reconstruct", help="encode and decode meshes; write reconstructions and L1/DAME")
    common(p)
    align_opt(p)
    p.add_argument("meshes", nargs="+", help="mesh files registered to the model's template")
    p.set_defaults(func=_reconstruct)

    p = sub.add_parser("encode", help="latent codes (per band) of meshes to JSON or NPZ")
    p.add_argument("--model", required=True)
    p.add_argument("meshes", nargs="+")
    p.add_argument("--out", required=True, help="codes file (.json or .npz)")
    align_opt(p)
    add_overwrite(p)
    p.set_defaults(func=_encode)

    p = sub.add_parser("decode", help="meshes from latent codes (JSON or NPZ)")
    common(p)
    p.add_argument("codes", help="codes file written by `encode` (.json or .npz)")
    p.set_defaults(func=_decode)

    p = sub.add_parser("interpolate", help="eq. 10 grid over alpha (high) x beta (low), and eq. 11")
    common(p)
    align_opt(p)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--steps", type=at_least_two, default=None,
                   help=f"values of alpha and of beta in the grid, and eq. 11 meshes (default {GRID_STEPS}; not with "
                        "--weights)")
    p.add_argument("--render", action="store_true", help="also render the grid to grid.png")
    p.add_argument("--weights", type=band_weights, action="append", default=None, metavar="BAND=W,...",
                   help="instead of the grid: one mesh with these per-band weights of B's code (eq. 10 with a "
                        "weight per band; bands not named keep A's code), e.g. low=0,mid=0.5,high=1; repeat for more")
    p.set_defaults(func=_interpolate)

    p = sub.add_parser("edit", help="change one band's latent code while the other stays")
    common(p)
    align_opt(p)
    p.add_argument("mesh")
    p.add_argument("--band", required=True, help="band to edit (e.g. low or high)")
    p.add_argument("--set", default=None, metavar="DIMS=VALUES", help="e.g. 0=1.5,3=-2")
    p.add_argument("--add", default=None, metavar="DIMS=VALUES", help="e.g. 0=0.5")
    p.add_argument("--resample", action="store_true", help="draw the band's code anew (training codes' Gaussian)")
    p.add_argument("--prior", action="store_true", help="with --resample: draw from N(0, I) instead")
    p.add_argument("--n", type=positive_int, default=4, help="number of resampled edits")
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.set_defaults(func=_edit)

    p = sub.add_parser("transfer", help="detail transfer: the shape's low band with the detail mesh's high band")
    common(p)
    align_opt(p)
    p.add_argument("--shape", nargs="+", required=True, help="mesh(es) whose overall shape (low band) is kept")
    p.add_argument("--detail", nargs="+", required=True, help="mesh(es) whose fine detail (high band) is taken")
    p.add_argument("--bands", type=band_list, default=None, metavar="NAMES",
                   help="the bands taken from --detail, comma separated (default: the top band, high); e.g. mid,high "
                        "for a three-band model")
    p.set_defaults(func=_transfer)

    p = sub.add_parser("sample", help="new meshes: codes from the training codes' Gaussian (or N(0, I))")
    common(p, frame_default="data")
    align_opt(p)
    p.add_argument("--n", type=positive_int, default=10)
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--band", default=None, help="draw only this band (others: the distribution's mean or --base)")
    p.add_argument("--base", default=None, help="mesh whose codes fix the other bands (with --band)")
    p.add_argument("--prior", action="store_true", help="draw from the prior N(0, I), not the fitted Gaussian")
    p.set_defaults(func=_sample)
