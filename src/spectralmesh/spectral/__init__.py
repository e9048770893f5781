"""Spectral basis of a mesh (eq. 1, 4), its cache, and frequency band split / assembly (eq. 2-5, 9).

    basis = compute_basis(V, F, k=500)                    # or load_or_compute_basis(V, F, k, cache_dir)
    bs = BandSplitter(basis, cuts=[500], mean=P_bar)      # numpy or torch, float32 or float64
    P_low, P_high = bs.split(P)                           # eq. 5 (batched: (B, N, 3))
    P = bs.assemble([P_low, P_high])                      # eq. 9
"""
from .bands import DEFAULT_K, BandSplitter, assemble, split
from .basis import (SpectralBasis, SpectralWarning, basis_key, compute_basis, default_cache_dir,
                    laplace_operators, load_or_compute_basis)
from .energy import energy_below_k
from .solvers import SOLVERS, SolverResult, get_solver, m_orthonormality_error, register_solver

__all__ = [
    "DEFAULT_K", "BandSplitter", "split", "assemble",
    "SpectralBasis", "SpectralWarning", "compute_basis", "load_or_compute_basis", "basis_key",
    "default_cache_dir", "laplace_operators",
    "energy_below_k",
    "SOLVERS", "SolverResult", "get_solver", "register_solver", "m_orthonormality_error",
]
