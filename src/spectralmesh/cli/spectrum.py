"""``spectralmesh spectrum MESH_OR_FOLDER --k K --out DIR``: basis, eigenvalue plot, deformation
energy plot (a prepared folder: its recorded energy curve with the chosen k marked)."""
from __future__ import annotations

import argparse

from ..spectral.bands import DEFAULT_K
from .options import add_overwrite, add_threads, finite_float, nonneg_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "spectrum",
        help="compute a mesh's spectral basis and plot its eigenvalues and a data set's energy below k",
        description="Compute the first K eigenpairs of the mesh Laplacian (paper eq. 1, 4), write the "
                    "basis (basis.safetensors), eigenvalues.png and summary.json to DIR. With a data set "
                    "of registered meshes (--dataset, or several MESH files) also energy.png: the "
                    "fraction of their deformation energy from their mean (M-norm) below each k, with the "
                    "smallest k holding --k-energy of it marked. A FOLDER instead of MESH: a prepared directory "
                    "(energy.png of its recorded curve with the k `prepare --k auto` chose marked; made with a "
                    "fixed k, the curve up to that k) or a data set folder (its training split aligned to its "
                    "mean, as prepare sees it, and the k of the energy criterion marked).",
    )
    p.add_argument("mesh", nargs="+", metavar="MESH_OR_FOLDER",
                   help="mesh file (.obj/.ply); the basis is computed on the first; several files also "
                        "form the data set for the energy plot; or one folder (prepared or of meshes)")
    p.add_argument("--k", type=positive_int, default=DEFAULT_K, help=f"number of eigenpairs (default {DEFAULT_K})")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--dataset", nargs="+", metavar="DIR_OR_FILES",
                   help="registered meshes (files or folders of .obj/.ply) for the energy plot")
    p.add_argument("--method", default="auto", help="eigen solver: auto, rational, eigsh, dense")
    p.add_argument("--cache", default=None, help="basis cache folder (default: no cache)")
    add_threads(p, "BLAS threads for the solver")
    p.add_argument("--k-energy", type=finite_float, default=0.99, metavar="SHARE",
                   help="mark the smallest k holding this share of the energy, in (0, 1) (default 0.99)")
    p.add_argument("--seed", type=nonneg_int, default=0,
                   help="a data set folder without split.json: the seed of prepare's split (default 0)")
    add_overwrite(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import SpectralMeshError
    from ..workflows.spectrum import spectrum_folder, spectrum_report

    if not 0 < args.k_energy < 1:
        raise SpectralMeshError(f"--k-energy {args.k_energy:g}: must be a number strictly between 0 and 1")
    if Path(args.mesh[0]).is_dir():
        if len(args.mesh) > 1 or args.dataset:
            raise SpectralMeshError(f"{args.mesh[0]}: a folder is given alone (no more MESH files, no --dataset)")
        s = spectrum_folder(args.mesh[0], args.out, k=args.k, share=args.k_energy, seed=args.seed,
                            method=args.method, cache_dir=args.cache, threads=args.threads, overwrite=args.overwrite)
        line = (s.get("k_choice") or {}).get("line")
        print(f"wrote {s['energy_png']}: k = {s['k_chosen']} ({s['chosen_by']}) marked, "
              f"E(k) = {s['energy_at_chosen']:.4%}" + (f"; {line}" if line else ""))
        if len(s.get("band_edges", [])) > 1:
            print(f"band edges {', '.join(map(str, s['band_edges']))} marked: E = "
                  + ", ".join(f"{s['energy'][e - 1]:.4%}" for e in s["band_edges"]))
        print(f"wrote {s['eigenvalues_png']}")
        if s.get("note"):
            print(f"note: {s['note']}")
        return 0
    dataset = list(args.dataset or [])
    if not dataset and len(args.mesh) > 1:
        dataset = list(args.mesh)
    s = spectrum_report(args.mesh[0], args.k, args.out, dataset=dataset or None, method=args.method,
                        cache_dir=args.cache, threads=args.threads, overwrite=args.overwrite, share=args.k_energy)
    print(f"{s['mesh']}: {s['n_vertices']} vertices, k={s['k']} ({s['method']}, {s['seconds']:.2f} s), "
          f"lambda_k={s['lambda_k']:.6g}")
    print(f"wrote {s['basis']}")
    print(f"wrote {s['eigenvalues_png']}")
    if "energy_png" in s:
        print(f"wrote {s['energy_png']}: {s['energy_at_k']:.4%} of the deformation energy of "
              f"{s['n_dataset']} meshes lies below k={s['k']}")
    else:
        print(f"note: {s['energy_note']}")
    return 0
