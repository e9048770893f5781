"""The ``spectrum`` command: plots of a mesh's spectrum and of a data set's deformation energy below
each k (:mod:`spectralmesh.spectral.energy` computes the curve, eq. 5; this job reads the files and
draws it). :func:`plot_energy` marks the chosen k, :func:`spectrum_folder` plots a prepared
directory's recorded curve or a data set's own.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..errors import SpectralMeshError
from ..features import BASIS
from ..prepared import META
from ..spectral.bands import DEFAULT_K
from ..spectral.energy import (deformations_from_mean, energy_below_k, energy_fraction, energy_spectrum, knee_index,
                               smallest_k_reaching)

def _pyplot():
    from ..report.plotting import pyplot

    return pyplot()


def plot_eigenvalues(eigenvalues: np.ndarray, path: str | Path, title: str | None = None,
                     reference: np.ndarray | None = None) -> Path:
    """PNG of lambda_i against i (and an optional reference curve, e.g. Weyl's law)."""
    plt = _pyplot()
    lam = np.asarray(eigenvalues)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    ax.plot(np.arange(1, len(lam) + 1), lam, lw=1.5, label="eigenvalues $\\lambda_i$")
    if reference is not None:
        ax.plot(np.arange(1, len(reference) + 1), reference, "--", lw=1, label="Weyl: $4\\pi i / A$")
    ax.set_xlabel("index i")
    ax.set_ylabel("$\\lambda_i$ of $K u = \\lambda M u$")
    ax.set_title(title or f"Laplace-Beltrami spectrum (k={len(lam)})")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    from ..report.plotting import save_figure

    return save_figure(fig, path)


def plot_energy(fraction: np.ndarray, path: str | Path, title: str | None = None,
                marks: Sequence[float] = (0.9, 0.99, 0.999), chosen: tuple[int, str] | None = None,
                edges: Sequence[int] = ()) -> Path:
    """PNG of E(k) (fraction of deformation energy below k), with the k reaching each mark and,
    with ``chosen = (k, label)``, the chosen k (``prepare --k auto``) marked on both panels;
    ``edges``: the other band edges of a prepared directory of three or more bands (dashed)."""
    plt = _pyplot()
    E = np.asarray(fraction)
    ks = np.arange(1, len(E) + 1)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4), dpi=120)
    ax.plot(ks, E, lw=1.5)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("k (eigenvectors in the low band)")
    ax.set_ylabel("fraction of deformation energy below k")
    ax2.semilogy(ks, np.maximum(1 - E, 1e-16), lw=1.5)
    ax2.set_xlabel("k")
    ax2.set_ylabel("energy above k (1 - E(k))")
    for mk in marks:
        hit = np.flatnonzero(E >= mk)
        if len(hit):
            kk = int(ks[hit[0]])
            ax.axvline(kk, color="gray", lw=0.8, ls=":")
            ax.annotate(f"{mk:g} at k={kk}", (kk, mk), xytext=(5, -12), textcoords="offset points", fontsize=8)
    if chosen is not None:
        kc, label = int(chosen[0]), str(chosen[1])
        for a in (ax, ax2):
            a.axvline(kc, color="tab:red", lw=1.2)
        if 1 <= kc <= len(E):
            ax.plot([kc], [E[kc - 1]], "o", color="tab:red", ms=4)
        ax.annotate(f"chosen k={kc}" + (f" ({label})" if label else ""), (kc, 0.05), xytext=(5, 0),
                    textcoords="offset points", fontsize=8, color="tab:red")
    for e in edges:
        for a in (ax, ax2):
            a.axvline(int(e), color="tab:red", lw=1.0, ls="--")
        if 1 <= int(e) <= len(E):
            ax.annotate(f"band edge k={int(e)} (E = {E[int(e) - 1]:.2%})", (int(e), 0.12), xytext=(5, 0),
                        textcoords="offset points", fontsize=8, color="tab:red")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    fig.suptitle(title or "Deformation energy (M-norm) below each k")
    from ..report.plotting import save_figure

    return save_figure(fig, path)


def spectrum_report(mesh: str | Path, k: int, out: str | Path, dataset: Sequence[str | Path] | None = None,
                    method: str = "auto", cache_dir: str | Path | None = None, threads: int | None = None,
                    overwrite: bool = False, share: float = 0.99) -> dict[str, Any]:
    """Basis of ``mesh`` written to ``out`` (basis.safetensors, eigenvalues.png, summary.json) and,
    with a data set of registered meshes, energy.png: E(k) of their deformations from their mean,
    with the k of the ``energy`` criterion (the smallest k with E(k) >= ``share``) marked when
    k reaches it. (A folder, prepared or of meshes: :func:`spectrum_folder`.)

    ``dataset``: mesh files or folders of .obj/.ply files sharing the mesh's connectivity.
    """
    from ..io import read_mesh
    from ..io.files import OutputDir, write_json
    from ..spectral.basis import compute_basis
    from ..spectral.solvers import weyl_estimate

    od = OutputDir(out, overwrite=overwrite)
    out = od.path
    base = read_mesh(mesh)
    V, F = base.vertices, base.faces
    files = _dataset_files(dataset or [])
    shapes = []
    for f in files:
        mesh_b = read_mesh(f)
        if mesh_b.vertices.shape != V.shape:
            raise SpectralMeshError(f"{f}: {len(mesh_b.vertices)} vertices, {mesh} has {len(V)}: not registered")
        shapes.append(mesh_b.vertices)
    od.plan(["basis.safetensors", "eigenvalues.png", "summary.json"] + (["energy.png"] if files else []))
    if not 1 <= k < len(V):
        raise SpectralMeshError(f"--k {k}: must be between 1 and the vertex count - 1 ({len(V) - 1})")
    od.mkdir()
    basis = compute_basis(V, F, k=k, method=method, cache_dir=cache_dir, threads=threads)
    basis_path = basis.save(out / "basis.safetensors")
    weyl = np.array([weyl_estimate(basis.mass, i) for i in range(basis.k)])
    eig_png = plot_eigenvalues(basis.eigenvalues, out / "eigenvalues.png",
                               title=f"{Path(mesh).name}: first {basis.k} eigenvalues", reference=weyl)
    summary: dict[str, Any] = {
        "mesh": str(mesh), "n_vertices": int(len(V)), "k": basis.k, "method": basis.info.get("method"),
        "seconds": basis.info.get("total_seconds"), "lambda_k": float(basis.eigenvalues[-1]),
        "cut_gap": basis.info.get("cut_gap"), "basis": str(basis_path), "eigenvalues_png": str(eig_png),
    }
    if files:
        D, _ = deformations_from_mean(np.stack(shapes))
        E = energy_below_k(D, basis)
        k_energy = smallest_k_reaching(E, share)
        energy_png = plot_energy(E, out / "energy.png", title=f"{len(files)} meshes: deformation energy below k",
                                 chosen=None if k_energy is None else (k_energy, f"energy {share:.1%}"))
        summary.update(n_dataset=len(files), energy_png=str(energy_png), energy_at_k=float(E[-1]),
                       share=share, k_energy=k_energy, energy=E.tolist())
    else:
        summary["energy_note"] = ("deformation energy needs a data set of registered meshes: "
                                  "pass --dataset DIR_OR_FILES or several MESH files")
    write_json(out / "summary.json", summary)
    return summary


def _dataset_files(items: Sequence[str | Path]) -> list[Path]:
    files: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in (".obj", ".ply"))
            if not found:
                raise SpectralMeshError(f"{p}: no .obj or .ply meshes in this folder")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise SpectralMeshError(f"{p}: no such mesh file or folder")
    return files


def spectrum_folder(folder: str | Path, out: str | Path, k: int = DEFAULT_K, share: float = 0.99, seed: int = 0,
                    method: str = "auto", cache_dir: str | Path | None = None, threads: int | None = None,
                    overwrite: bool = False) -> dict[str, Any]:
    """energy.png (E(k) with the chosen k marked), eigenvalues.png and summary.json of a folder.

    * a **prepared directory** (prepared.json): made with ``prepare --k auto``, the recorded curve
      and the k its criterion chose (prepared.json's ``k_choice``; nothing is recomputed); made
      with a fixed k, E(k) for k = 1..that k from its training meshes and basis, that k marked.
    * a **data set folder** of registered meshes: as ``prepare`` would see it, the training split
      (split.json, else the seeded split) aligned to its mean (section 4.1), the basis of the
      mean with ``k`` vectors, and the k of the ``energy`` criterion (the smallest k with
      E(k) >= ``share``) and of the ``knee`` criterion; validation and test meshes are not read.
    """
    from ..io.files import OutputDir, write_json

    folder = Path(folder)
    if not folder.is_dir():
        raise SpectralMeshError(f"{folder}: no such folder")
    if not (isinstance(share, float) and 0 < share < 1):
        raise SpectralMeshError(f"--k-energy {share!r}: must be a number strictly between 0 and 1")
    od = OutputDir(out, overwrite=overwrite)
    od.plan(["energy.png", "eigenvalues.png", "summary.json"])
    if (folder / META).is_file():
        E, basis, chosen, summary = _prepared_energy(folder)
    else:
        E, basis, chosen, summary = _dataset_energy(folder, k, share, seed, method, cache_dir, threads)
    od.mkdir()
    summary["energy_png"] = str(plot_energy(E, od.path / "energy.png", chosen=chosen,
                                            edges=[e for e in summary.get("band_edges", []) if e != chosen[0]],
                                            title=f"{folder.name}: deformation energy below k"))
    summary["eigenvalues_png"] = str(plot_eigenvalues(basis.eigenvalues, od.path / "eigenvalues.png",
                                                      title=f"{folder.name}: first {basis.k} eigenvalues"))
    summary.update(k_chosen=int(chosen[0]), chosen_by=chosen[1], energy_at_chosen=float(E[chosen[0] - 1]),
                   energy=E.tolist())
    write_json(od.path / "summary.json", summary)
    return summary


def _prepared_energy(folder: Path):
    """(E, basis, (k, label), summary) of a prepared directory (:func:`spectrum_folder`)."""
    from ..io.files import read_json
    from ..io.schema import field, list_of
    from ..io.tensors import open_tensors, read_tensors
    from ..spectral.basis import SpectralBasis

    mf = folder / META
    meta = read_json(mf, META)
    k = field(meta, "k", "int", mf, required=False, nullable=True)
    if k is None or not (folder / BASIS).is_file():
        raise SpectralMeshError(f"{mf}: a single band (no k, no spectral basis): no energy below k to plot")
    b = read_tensors(folder / BASIS, required=("U", "eigenvalues", "mass"))
    basis = SpectralBasis(U=b["U"], eigenvalues=b["eigenvalues"], mass=b["mass"])
    kc = field(meta, "k_choice", "dict", mf, required=False)
    summary: dict[str, Any] = {"prepared": str(folder), "k": k}
    bands = field(meta, "bands", "list", mf, required=False) or []
    starts = sorted({int(b["k_start"]) for b in bands if isinstance(b, dict) and isinstance(b.get("k_start"), int)
                     and not isinstance(b.get("k_start"), bool) and 0 < b["k_start"] < k})
    if starts:
        summary["band_edges"] = starts + [k]  # three or more bands: every edge is marked
    if kc is not None:
        name = field(kc, "criterion", "str", mf, "k_choice")
        E = np.asarray(list_of(field(kc, "curve", "dict", mf, "k_choice"), "energy", "number", mf, "k_choice.curve",
                               min_len=1), dtype=np.float64)
        if field(kc, "k", "int", mf, "k_choice") != k or not 1 <= k <= len(E):
            raise SpectralMeshError(f"{mf}: field 'k_choice' does not match k = {k}")
        summary["k_choice"] = {"criterion": name, "line": kc.get("line"), "options": kc.get("options")}
        return E, basis, (k, f"{name} criterion"), summary
    with open_tensors(folder / "features.safetensors") as f:
        A = f.get("aligned/train")
    mean = read_tensors(folder / "template.safetensors", required=("mean",))["mean"]
    E = energy_fraction(*energy_spectrum([A], basis, mean=mean))
    return E, basis, (k, "prepare --k"), summary


def _dataset_energy(folder: Path, k: int, share: float, seed: int, method: str, cache_dir, threads):
    """(E, basis, (k, label), summary) of a data set folder's training split (:func:`spectrum_folder`)."""
    from ..data.meshset import MeshSet
    from ..data.splits import dataset_split, mesh_name
    from ..geometry.alignment import fit_frame
    from ..spectral.basis import compute_basis

    files = MeshSet.list_files(folder)
    names = [mesh_name(p.stem, f"{p}: mesh name") for p in files]
    split, _ = dataset_split(names, folder, seed)
    by_name = dict(zip(names, files))
    ms = MeshSet.from_files([by_name[n] for n in split["train"]])  # in prepare's order; val/test unread
    if not 1 <= k < ms.n_vertices:
        raise SpectralMeshError(f"--k {k}: must be between 1 and the vertex count - 1 ({ms.n_vertices - 1})")
    frame = fit_frame(ms.vertices)
    A, _ = frame.align(ms.vertices, mode="rigid")
    basis = compute_basis(frame.mean, ms.faces, k=k, method=method, cache_dir=cache_dir, threads=threads)
    E = energy_fraction(*energy_spectrum([A], basis, mean=frame.mean))
    k_energy = smallest_k_reaching(E, share)
    k_knee, _ = knee_index(E)
    summary: dict[str, Any] = {"dataset": str(folder), "n_train": len(ms), "k": basis.k, "share": share,
                               "k_energy": k_energy, "k_knee": k_knee}
    if k_energy is not None:
        return E, basis, (k_energy, f"energy {share:.1%}"), summary
    # the share is not reached below --k: the curve is still worth seeing; mark its knee (or k) and say so
    summary["note"] = (f"--k-energy {share:g}: even k = {basis.k} holds only {E[-1]:.4%} of the train deformations' "
                       "M-norm energy (raise --k to find the energy criterion's k)")
    if k_knee is not None:
        return E, basis, (k_knee, f"knee; {share:.1%} not reached below k = {basis.k}"), summary
    return E, basis, (basis.k, f"k; {share:.1%} not reached"), summary
