"""Frequency bands of per-vertex signals: split (eq. 2, 5) and final assembly (eq. 3, 9).

With the first k_n eigenvectors U (N, k_n) of a :class:`~spectralmesh.spectral.basis.SpectralBasis`
and cut indices 0 < k_1 < ... < k_n, band i (i < n) is the projection onto U_i = U[:, k_{i-1}:k_i]
(k_0 = 0) and the last band is the remainder:

    Pi_i = U_i U_i^T M  (eq. 2),   Pi_n = I - U U^T M,   sum_i Pi_i = I.

With one cut k this is the paper's pair X = U_(k) U_(k)^T M, P_low = X P_hat + P_bar,
P_high = (I - X) P_hat + P_bar (eq. 5). Assembly is P' = sum_i Pi_i P'_i (eq. 3), for two bands
P' = (I - X) P'_high + X P'_low (eq. 9). Because the Pi_i sum to I, assembly gives the same
result whether or not each band carries the mean P_bar, so it needs no mean.

X (N x N) is never formed: Pi_i P = U_i (U_i^T (M P)), two thin matrix products. Batches of
meshes (..., N, C) are stacked along columns (N, B*C) so each product is one GEMM.
Works on numpy arrays and torch tensors (float32 or float64; torch keeps autograd).

Single meshes (the narrow path). With only C = 3 columns the two products are matrix-vector
products, bound by reading U (11,248 x 500: 22.5 MB float32, 45 MB float64) once per product.
numpy's OpenBLAS streamed U at ~11 GB/s on one core, reading U and (M U)^T (an eq. 9 assembly
of the head took 5.3 ms in float32, 16 ms in float64); MKL's skinny GEMM (reached through torch,
already a dependency) streams it about twice as fast. So numpy inputs with at most
:data:`NARROW_COLUMNS` columns are computed as row products on one cached, C-contiguous
U^T (k_n, N) in the input's dtype -- one matrix for both products, the mass applied to the few
columns instead of a second (M U)^T copy:

    coef^T = (M P)^T U_i        (C x N) @ (N x k):  rows a..b of U^T, read once
    corr^T = coef^T U_i^T       (C x k) @ (k x N)

float64 stays float64 (equal to the dense X to ~1e-15); float32 stays float32. Measured on the
head (``spectralmesh bench studio``, one thread): assembly 2.0 ms float32, 4.0 ms float64; split +
assembly 3.9 / 7.9 ms (before: 10.4 / 32 ms). The products run
on :data:`NARROW_THREADS` torch thread(s) (torch's thread count is set for the call and restored;
``BandSplitter(..., narrow="numpy")`` keeps the plain numpy path).
"""
from __future__ import annotations

import contextlib
from typing import Any, Sequence

import numpy as np

from ..errors import SpectralMeshError
from .threads import numpy_blas_threads

#: the default band cut k: the low band is the first k eigenvectors (the paper's k = 500, section 6),
#: and the number of eigenpairs a basis holds unless told otherwise
DEFAULT_K = 500

#: up to this many columns (meshes x channels) the products run on one BLAS thread: they are
#: memory-bound, and two-thread OpenBLAS took 2x longer for a (k x N) @ (N x 3) product
NARROW_COLUMNS = 24


#: threads of the narrow (single-mesh) torch/MKL products: on the shared 2-core machine one
#: thread took 1.8 ms per float32 assembly in every run, two took 1.0 ms when quiet but had a
#: p90 of 20 ms with one other busy process
NARROW_THREADS = 1


@contextlib.contextmanager
def _torch_threads(n: int):
    """torch with ``n`` intra-op threads for the block (process-wide setting, restored)."""
    import torch

    old = torch.get_num_threads()
    if old != n:
        torch.set_num_threads(n)
    try:
        yield torch
    finally:
        if old != n:
            torch.set_num_threads(old)


def _torch_available() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:  # pragma: no cover - torch is a dependency of the package
        return False
    return True


def _threads_for(x: Any):
    """A context that keeps narrow numpy products single-threaded (no-op for torch / wide)."""
    if _is_torch(x) or x.shape[-1] > NARROW_COLUMNS:
        return contextlib.nullcontext()
    return numpy_blas_threads(1)


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


class BandSplitter:
    """Band split / assembly for one basis, one set of cuts and (optionally) a mean shape.

    ``cuts``: increasing band ends in eigenvector count (default ``[basis.k]``: the paper's low
    and high band). ``mean``: P_bar (N, C), added back to every band by :meth:`split`
    (eq. 5 convention); None means zero. U and (M U)^T are kept per dtype/device on first use
    (float32: 2 x 22.5 MB at N = 11,248, k = 500).

    ``narrow``: how numpy inputs of at most :data:`NARROW_COLUMNS` columns (one mesh, a few
    meshes) are computed: ``"auto"``/``"torch"`` on one cached U^T (k_n, N) with torch's BLAS
    (module docstring; float32: 22.5 MB, float64: 45 MB), ``"numpy"`` like wide inputs.
    """

    def __init__(self, basis: Any, cuts: int | Sequence[int] | None = None, mean: Any = None,
                 narrow: str = "auto"):
        U = np.asarray(basis.U)
        if cuts is None:
            cuts = [U.shape[1]]
        elif isinstance(cuts, (int, np.integer)):
            cuts = [int(cuts)]
        cuts = [int(c) for c in cuts]
        if not cuts or any(b <= a for a, b in zip([0] + cuts, cuts)) or cuts[-1] > U.shape[1]:
            raise SpectralMeshError(f"band cuts must increase within 1..{U.shape[1]} (basis size), got {cuts}")
        self.cuts = tuple(cuts)
        self.n_vertices = U.shape[0]
        self._U64 = np.ascontiguousarray(U[:, : cuts[-1]], dtype=np.float64)
        self._mass64 = np.asarray(basis.mass, dtype=np.float64).ravel()
        self._cache: dict[tuple, tuple] = {}
        if narrow not in ("auto", "torch", "numpy"):
            raise SpectralMeshError(f"narrow must be 'auto', 'torch' or 'numpy', got {narrow!r}")
        self.narrow = "numpy" if narrow == "numpy" or not _torch_available() else "torch"
        self.mean = None
        if mean is not None:
            if _is_torch(mean):
                mean = mean.detach().cpu().numpy()
            mean = np.asarray(mean, dtype=np.float64)
            if mean.shape[0] != self.n_vertices:
                raise SpectralMeshError(f"mean has {mean.shape[0]} vertices, basis has {self.n_vertices}")
            self.mean = mean

    @property
    def n_bands(self) -> int:
        return len(self.cuts) + 1

    @property
    def ranges(self) -> list[tuple[int, int | None]]:
        """Eigenvector index range [a, b) of each band; the last band is (k_n, None)."""
        edges = [0, *self.cuts]
        return [(edges[i], edges[i + 1]) for i in range(len(self.cuts))] + [(self.cuts[-1], None)]

    # ---- operands in the caller's array type ------------------------------------------------
    def _ops(self, x: Any) -> tuple[Any, Any, Any]:
        """(U (N,K), (M U)^T (K,N), mean or None) in the dtype/device of x, both C-contiguous."""
        if _is_torch(x):
            import torch

            key = ("torch", x.dtype, x.device)
            if key not in self._cache:
                U = torch.from_numpy(self._U64).to(device=x.device, dtype=x.dtype)
                MUt = torch.from_numpy(np.ascontiguousarray((self._U64 * self._mass64[:, None]).T)).to(
                    device=x.device, dtype=x.dtype)
                mean = None if self.mean is None else torch.from_numpy(self.mean).to(device=x.device, dtype=x.dtype)
                self._cache[key] = (U, MUt, mean)
            return self._cache[key]
        key = ("numpy", np.dtype(x.dtype))
        if key not in self._cache:
            dt = np.dtype(x.dtype)
            U = self._U64 if dt == np.float64 else self._U64.astype(dt)
            MUt = np.ascontiguousarray((self._U64 * self._mass64[:, None]).T, dtype=dt)
            mean = None if self.mean is None else self.mean.astype(dt)
            self._cache[key] = (U, MUt, mean)
        return self._cache[key]

    def _mean_for(self, x: Any) -> Any:
        """P_bar in the dtype/device of x (None without a mean)."""
        if self.mean is None:
            return None
        if _is_torch(x):
            return self._ops(x)[2]
        key = ("mean", np.dtype(x.dtype))
        if key not in self._cache:
            self._cache[key] = (self.mean.astype(x.dtype),)
        return self._cache[key][0]

    def _use_narrow(self, x: Any, n_cols: int) -> bool:
        """Whether a numpy signal with ``n_cols`` columns (meshes x channels) takes the narrow path."""
        return self.narrow == "torch" and not _is_torch(x) and n_cols <= NARROW_COLUMNS

    def _n_cols(self, shape: tuple) -> int:
        return int(np.prod(shape[:-2], dtype=np.int64)) * shape[-1] if len(shape) >= 2 else 1

    def _narrow_ops(self, dtype: Any) -> tuple[Any, Any]:
        """(U^T (k_n, N) C-contiguous, mass (N,)) as torch CPU tensors of ``dtype``, cached."""
        key = ("narrow", np.dtype(dtype))
        if key not in self._cache:
            import torch

            UT = np.ascontiguousarray(self._U64.T, dtype=dtype)
            self._cache[key] = (torch.from_numpy(UT), torch.from_numpy(self._mass64.astype(dtype)))
        return self._cache[key]

    def _narrow_coef(self, torch: Any, cols: np.ndarray, a: int, b: int) -> Any:
        """(U_[a:b]^T M cols)^T as a torch (c, b - a) tensor: one read of rows a..b of U^T."""
        UT, m = self._narrow_ops(cols.dtype)
        if not (cols.flags.c_contiguous and cols.flags.writeable):
            cols = np.array(cols, order="C")  # torch.from_numpy wants a writeable array
        w = (torch.from_numpy(cols).T * m).contiguous()  # (c, N) = (M cols)^T
        return w @ UT[a:b].T

    def _narrow_expand(self, coefT: Any, a: int, b: int, dtype: Any) -> np.ndarray:
        """U_[a:b] coef as a C-contiguous numpy (N, c), from the (c, N) product coef^T U_[a:b]^T."""
        UT, _ = self._narrow_ops(dtype)
        return np.ascontiguousarray((coefT @ UT[a:b]).numpy().T)

    def _as_array(self, P: Any) -> Any:
        if _is_torch(P):
            import torch

            return P if P.dtype in (torch.float32, torch.float64) else P.to(torch.float64)
        P = np.asarray(P)
        return P if P.dtype in (np.float32, np.float64) else P.astype(np.float64)

    def _check(self, P: Any) -> tuple:
        shape = tuple(P.shape)
        n_axis = shape[0] if len(shape) == 1 else (shape[-2] if len(shape) >= 2 else None)
        if n_axis != self.n_vertices:
            raise SpectralMeshError(f"signal of shape {shape} does not have {self.n_vertices} vertices on axis -2")
        return shape

    def _cols(self, P: Any, sub: Any = None) -> Any:
        """(..., N, C) or (N,) -> columns (N, B*C) minus ``sub`` ((N, C) mean or an array like P).

        Meshes are stacked along columns so that each product with U is one GEMM; the
        transpose and the subtraction are one pass.
        """
        shape = self._check(P)
        n = self.n_vertices
        if len(shape) <= 2:
            x = P if sub is None else P - sub
            return x.reshape(n, -1)
        c = shape[-1]
        view = P.reshape(-1, n, c)
        if _is_torch(P):
            view = view.permute(1, 0, 2)
            if sub is not None:
                view = view - (sub[:, None, :] if sub.ndim == 2 else sub.reshape(-1, n, c).permute(1, 0, 2))
            return view.contiguous().reshape(n, -1)
        view = view.transpose(1, 0, 2)
        out = np.empty(view.shape, dtype=P.dtype)
        if sub is None:
            np.copyto(out, view)
        else:
            np.subtract(view, sub[:, None, :] if sub.ndim == 2 else sub.reshape(-1, n, c).transpose(1, 0, 2),
                        out=out)
        return out.reshape(n, -1)

    def _uncols(self, cols: Any, shape: tuple, add: Any = None) -> Any:
        """Columns (N, B*C) -> shape (..., N, C), plus ``add`` ((N, C) mean or an array of that shape)."""
        if len(shape) <= 2:
            x = cols.reshape(shape)
            return x if add is None else x + add
        n, c = shape[-2], shape[-1]
        if _is_torch(cols):
            view = cols.reshape(n, -1, c).permute(1, 0, 2)
            out = view.contiguous() if add is None else view + (add if add.ndim == 2 else add.reshape(-1, n, c))
            return out.contiguous().reshape(shape)
        view = cols.reshape(n, -1, c).transpose(1, 0, 2)
        out = np.empty(view.shape, dtype=cols.dtype)
        if add is None:
            np.copyto(out, view)
        else:
            np.add(view, add if add.ndim == 2 else add.reshape(-1, n, c), out=out)
        return out.reshape(shape)

    # ---- the operations ----------------------------------------------------------------------
    def coefficients(self, P: Any) -> Any:
        """Spectral coefficients U^T M P for the first k_n eigenvectors: (k_n, C) or (B.., k_n, C)."""
        P = self._as_array(P)
        shape = self._check(P)
        cols = self._cols(P)
        kk = self.cuts[-1]
        if self._use_narrow(cols, cols.shape[1]):
            with _torch_threads(NARROW_THREADS) as torch:
                coef = np.ascontiguousarray(self._narrow_coef(torch, cols, 0, kk).numpy().T)
        else:
            _, MUt, _ = self._ops(P)
            with _threads_for(cols):
                coef = MUt @ cols
        if len(shape) <= 2:
            return coef.reshape((kk,) + shape[1:])
        out = coef.reshape(kk, -1, shape[-1])
        out = out.permute(1, 0, 2) if _is_torch(out) else out.transpose(1, 0, 2)
        return out.reshape(shape[:-2] + (kk, shape[-1]))

    def project(self, P: Any, band: int) -> Any:
        """Pi_band P (eq. 2; the last band is I - U U^T M). Linear, no mean; idempotent."""
        i = self._band_index(band)
        P = self._as_array(P)
        cols = self._cols(P)
        a, b = self.ranges[i]
        if self._use_narrow(cols, cols.shape[1]):
            lo, hi = (0, self.cuts[-1]) if b is None else (a, b)
            with _torch_threads(NARROW_THREADS) as torch:
                part = self._narrow_expand(self._narrow_coef(torch, cols, lo, hi), lo, hi, cols.dtype)
            return self._uncols(cols - part if b is None else part, tuple(P.shape))
        U, MUt, _ = self._ops(P)
        with _threads_for(cols):
            if b is None:
                out = cols - U @ (MUt @ cols)
            else:
                out = U[:, a:b] @ (MUt[a:b] @ cols)
        return self._uncols(out, tuple(P.shape))

    def split(self, P: Any, with_mean: bool = True) -> list[Any]:
        """Bands of P (N, C) or (..., N, C): [Pi_1 P_hat + P_bar, ..., Pi_n P_hat + P_bar] (eq. 5).

        P_hat = P - P_bar. ``with_mean=False`` returns the deformation bands Pi_i P_hat, which
        sum to P_hat (to P when there is no mean).
        """
        P = self._as_array(P)
        mean = self._mean_for(P)
        shape = self._check(P)
        cols = self._cols(P, mean)  # P_hat
        parts = []
        if self._use_narrow(cols, cols.shape[1]):
            with _torch_threads(NARROW_THREADS) as torch:
                coefT = self._narrow_coef(torch, cols, 0, self.cuts[-1])  # (c, k_n): one read of U^T
                for a, b in self.ranges[:-1]:
                    part = self._narrow_expand(coefT[:, a:b], a, b, cols.dtype)
                    cols = cols - part
                    parts.append(part)
        else:
            U, MUt, _ = self._ops(P)
            with _threads_for(cols):
                coef = MUt @ cols
                for a, b in self.ranges[:-1]:
                    part = U @ coef if (a, b) == (0, U.shape[1]) else U[:, a:b] @ coef[a:b]
                    cols = cols - part
                    parts.append(part)
        parts.append(cols)  # the remainder (I - U U^T M) P_hat
        add = mean if with_mean else None
        return [self._uncols(x, shape, add) for x in parts]

    def assemble(self, bands: Sequence[Any]) -> Any:
        """P' = sum_i Pi_i P'_i (eq. 3); for two bands (I - X) P'_high + X P'_low (eq. 9).

        Computed as P'_n + U [U_i^T M (P'_i - P'_n)]_i: two thin products for any number of bands.
        Bands may all carry the mean or all not; the result follows them. A single numpy mesh
        (at most :data:`NARROW_COLUMNS` columns, all bands of one dtype) takes the narrow path
        of the module docstring.
        """
        if len(bands) != self.n_bands:
            raise SpectralMeshError(f"assemble needs {self.n_bands} bands, got {len(bands)}")
        bands = [self._as_array(x) for x in bands]
        last = bands[-1]
        shape = self._check(last)
        for Pi in bands[:-1]:
            if tuple(Pi.shape) != shape:
                raise SpectralMeshError(f"band shapes differ: {tuple(Pi.shape)} vs {shape}")
        if (self._use_narrow(last, self._n_cols(shape))
                and all(not _is_torch(Pi) and Pi.dtype == last.dtype for Pi in bands)):
            return self._assemble_narrow(bands, shape)
        U, MUt, _ = self._ops(last)
        coefs = []
        for (a, b), Pi in zip(self.ranges[:-1], bands[:-1]):
            diff = self._cols(Pi, last)
            with _threads_for(diff):
                coefs.append(MUt[a:b] @ diff)
        if len(coefs) == 1:
            coef = coefs[0]
        elif _is_torch(last):
            import torch

            coef = torch.cat(coefs, dim=0)
        else:
            coef = np.concatenate(coefs, axis=0)
        with _threads_for(coef):
            corr = U @ coef
        return self._uncols(corr, shape, last)

    def _assemble_narrow(self, bands: list[np.ndarray], shape: tuple) -> np.ndarray:
        """Eq. 9 / eq. 3 for one mesh (or a few): P'_n + U [U_i^T M (P'_i - P'_n)]_i.

        The band coefficients form one (c, k_n) row block, so U^T is read once by each of the
        two products (module docstring, "narrow path").
        """
        last = bands[-1]
        with _torch_threads(NARROW_THREADS) as torch:
            coefs = [self._narrow_coef(torch, self._cols(Pi, last), a, b)
                     for (a, b), Pi in zip(self.ranges[:-1], bands[:-1])]
            coefT = coefs[0] if len(coefs) == 1 else torch.cat(coefs, dim=1)
            corr = self._narrow_expand(coefT, 0, self.cuts[-1], last.dtype)
        if len(shape) <= 2:
            out = corr.reshape(shape)
            out += last  # corr is a fresh array: add in place, no temporary
            return out
        return self._uncols(corr, shape, last)

    def _band_index(self, band: int) -> int:
        i = int(band)
        if i < 0:
            i += self.n_bands
        if not 0 <= i < self.n_bands:
            raise SpectralMeshError(f"band {band} out of range (0..{self.n_bands - 1})")
        return i


def split(P_hat: Any, basis: Any, cuts: int | Sequence[int] | None = None, mean: Any = None,
          with_mean: bool = True) -> list[Any]:
    """Bands of the deformation P_hat = P - P_bar (eq. 5): [X P_hat + P_bar, (I - X) P_hat + P_bar].

    Unlike :meth:`BandSplitter.split` this takes the deformation itself; ``mean`` (P_bar) is
    only added back (zero if None). For repeated calls build a :class:`BandSplitter` once.
    """
    bs = BandSplitter(basis, cuts)
    bands = bs.split(P_hat, with_mean=False)
    if with_mean and mean is not None:
        if _is_torch(bands[0]) and not _is_torch(mean):
            import torch

            mean = torch.as_tensor(np.asarray(mean), dtype=bands[0].dtype, device=bands[0].device)
        bands = [x + mean for x in bands]
    return bands


def assemble(bands: Sequence[Any], basis: Any, cuts: int | Sequence[int] | None = None) -> Any:
    """P' = (I - X) P'_high + X P'_low (eq. 9), or sum_i Pi_i P'_i for n bands (eq. 3)."""
    return BandSplitter(basis, cuts).assemble(bands)
