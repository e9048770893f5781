"""Spatially varying mesh convolution (vcConv, Zhou et al. [32]) and residual pooling layers.

Paper 4.3: a global weight basis ``W`` (M = 35 matrices Cin x Cout) is shared by all vertices;
every (output vertex, neighbour) pair p has sampling coefficients ``A_p`` (M,), so the local
kernel is ``K_p = sum_m A_pm W_m`` and ``y_v = sum_{p = (v, u)} K_p x_u + b``. Kernels are never
formed; the two contraction orders cost (per mesh, P pairs, V_out outputs, V_in inputs)

* gather, coefficients first: ``P M Cin + V_out M Cin Cout`` multiply-adds — used by the
  encoder (:class:`VCConv`): gather the neighbours of each centre, contract them with ``A``
  (one small matmul per vertex), then one matmul with the basis;
* scatter, basis first: ``V_in M Cin Cout + P M Cout`` — used by the decoder
  (:class:`VCConvTranspose`), where ``V_in`` is the coarse side: apply the basis on the few coarse
  vertices, contract with ``A`` per coarse vertex, scatter-add to the fine vertices.

On the ICT head these orders are 3-4x cheaper than the other one for every layer that matters
(e.g. the last decoder layer, 3,089 -> 11,248 vertices, 32 -> 9 channels: 0.10 vs 0.36 GFLOP
per mesh). Activations are vertex-major ``(V, B, C)`` so the gathers and scatters act on whole
rows and no layer needs a transpose of its input.

Both layers use the *pooling* pairs of a :class:`~spectralmesh.nn.hierarchy.Level`: the
transposed convolution's pairs (fine vertex ``i`` <- each centre ``c`` whose neighbourhood holds
``i``, i.e. the unpooling lists) are the same set, stored grouped by the coarse vertex, which
turns the layer into one batched matmul and one ``index_add_``.

Residual layers (Zhou et al.'s up/down-sampling residuals): a learned per-pair weighted average
``r_v = sum_p w_p x_u`` with ``w = |rho| / sum |rho|`` over the pairs of each output vertex
(a convex combination), then a channel mix ``Cin -> Cout`` when the widths differ. A block adds
it to the (activated) convolution output: ``y = ELU(conv(x)) + res(x)`` (4.3).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .inference import cache_is_on, cached

N_BASIS = 35
#: K-bucketing of the pair lists (see plan_buckets): at most this many buckets per layer,
#: an extra bucket must save this many padded slots plus BUCKET_OVERHEAD of the pairs
MAX_BUCKETS = 4
BUCKET_MIN_SAVING = 1000
BUCKET_OVERHEAD = 0.03
#: inference on at most this many meshes folds a last (linear) UpBlock into one kernel per pair
#: (UpBlock.folded_kernels): fewer, larger products for a studio decode; larger batches keep the
#: two-product order, which is cheaper per mesh
FOLD_MAX_BATCH = 4


class _GatherRows(torch.autograd.Function):
    """``x.index_select(0, idx)`` whose backward is one ``index_add_``.

    The stock backward of ``index_select`` runs ``scatter_add_`` with an index expanded to the
    full (n, C) shape, and that of advanced indexing (``x[idx]``, ``index_put_`` with
    accumulation) is not bit-reproducible with 2 threads; every gather here goes through this.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(idx)
        ctx.n_rows = x.shape[0]
        return x.index_select(0, idx)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        (idx,) = ctx.saved_tensors
        return g.new_zeros((ctx.n_rows,) + g.shape[1:]).index_add_(0, idx, g), None


def compute_dtype(x: torch.Tensor) -> torch.dtype:
    """The dtype activations should travel in: the autocast dtype when autocast is on.

    Under CPU bf16 autocast the matmuls emit bf16 but an fp32 bias would promote every
    activation back to fp32, and the next layer would convert its (much larger) gathered
    neighbours again; keeping activations in bf16 halves the gather/scatter traffic.
    """
    if torch.is_autocast_enabled(x.device.type):
        return torch.get_autocast_dtype(x.device.type)
    return x.dtype


def gather_rows(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows ``x[idx]`` of a 2-D tensor (differentiable in ``x``)."""
    return _GatherRows.apply(x, idx)


def plan_buckets(counts: np.ndarray, max_buckets: int | None = None, overhead: float | None = None,
                 min_saving: int | None = None) -> list[np.ndarray]:
    """Split rows into groups of similar neighbour count to cut padding.

    Rows sorted by count (stable) are cut into at most ``max_buckets`` runs; a run is padded to its
    largest count. The cuts minimise padded slots + ``overhead * pairs + min_saving`` per extra
    bucket (dynamic programme over the distinct counts), so small levels keep one bucket.
    Returns the row ids of each bucket (ascending counts).
    """
    max_buckets = MAX_BUCKETS if max_buckets is None else max_buckets
    overhead = BUCKET_OVERHEAD if overhead is None else overhead
    min_saving = BUCKET_MIN_SAVING if min_saving is None else min_saving
    counts = np.asarray(counts, dtype=np.int64)
    order = np.argsort(counts, kind="stable")
    vals, first = np.unique(counts[order], return_index=True)  # distinct counts, first position
    D = len(vals)
    ends = np.r_[first[1:], len(order)]  # rows with count <= vals[j] end at ends[j]
    penalty = overhead * counts.sum() + min_saving
    INF = float("inf")
    # best[b][j]: cost of covering rows up to ends[j] with b+1 buckets, last one ending at j
    best = np.full((max_buckets, D), INF)
    back = np.zeros((max_buckets, D), np.int64)
    best[0] = ends * vals
    for b in range(1, max_buckets):
        for j in range(D):
            for i in range(j):  # previous bucket ends at i
                c = best[b - 1, i] + (ends[j] - ends[i]) * vals[j] + penalty
                if c < best[b, j]:
                    best[b, j], back[b, j] = c, i
    b = int(np.argmin(best[:, D - 1]))
    cuts, j = [], D - 1
    while b > 0:
        i = back[b, j]
        cuts.append(ends[i])
        j, b = i, b - 1
    bounds = [0, *sorted(cuts), len(order)]
    return [order[bounds[k]:bounds[k + 1]] for k in range(len(bounds) - 1)]


class _PairLayer(nn.Module):
    """Pair lists grouped by rows (padded ``idx`` (R, K) + ``mask``), stored in K-buckets.

    Rows with similar neighbour counts share a bucket padded to its own width, so the gathers,
    contractions and parameters carry ~5 % padding instead of ~40 % (ICT head). Per-pair
    parameters are one flat tensor over the bucket slots; :meth:`padded` maps such a tensor
    back to the (R, K, ...) layout of the pair lists (tests, inspection).
    """

    def __init__(self, idx, mask, n_in: int, n_out: int):
        super().__init__()
        idx, mask = np.asarray(idx, dtype=np.int64), np.asarray(mask, dtype=bool)
        counts = mask.sum(1)
        if not (mask == (np.arange(mask.shape[1])[None] < counts[:, None])).all():
            raise ValueError("pair lists must be left-aligned (valid slots first)")
        self.n_in, self.n_out = int(n_in), int(n_out)
        self.n_rows, self.k_max = idx.shape
        self.n_pairs = int(counts.sum())
        self.buckets: list[tuple[int, int, int]] = []  # (slot offset, rows, width)
        off = 0
        order = []
        plan = plan_buckets(counts)
        if len(plan) == 1:
            plan = [np.arange(self.n_rows)]  # one bucket: rows in their own order, no permutation
        for b, rows in enumerate(plan):
            k = int(counts[rows].max())
            self.register_buffer(f"rows{b}", torch.as_tensor(rows), persistent=False)
            self.register_buffer(f"idx{b}", torch.as_tensor(idx[rows, :k].reshape(-1)), persistent=False)
            self.register_buffer(f"mask{b}", torch.as_tensor(mask[rows, :k]), persistent=False)
            self.buckets.append((off, len(rows), k))
            off += len(rows) * k
            order.append(rows)
        self.n_slots = off
        order = np.concatenate(order)
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        self.register_buffer("inv_order", torch.as_tensor(inv), persistent=False)  # row -> position
        #: buckets are contiguous row ranges in order (rows numbered by count, as the hierarchy
        #: does): bucket inputs are slices and outputs concatenate in place, no permutation
        self.in_order = bool((order == np.arange(len(order))).all())
        self._row_starts = np.r_[0, np.cumsum([r for _, r, _ in self.buckets])[:-1]].tolist()
        self._frozen = None  # values kept at inference (spectralmesh.nn.inference), off until switched on

    def bucket_rows(self, x: torch.Tensor, b: int) -> torch.Tensor:
        """Rows of ``x`` (R, ...) that bucket ``b`` holds (a slice when the buckets are in order)."""
        r = self.buckets[b][1]
        if self.in_order:
            start = self._row_starts[b]
            return x[start:start + r]
        return gather_rows(x.reshape(x.shape[0], -1), getattr(self, f"rows{b}")).view(r, *x.shape[1:])

    def rows_in_order(self, parts: list[torch.Tensor]) -> torch.Tensor:
        """Concatenate per-bucket row blocks and put the rows back in row order."""
        if len(parts) == 1 and self.in_order:
            return parts[0]
        y = torch.cat(parts)
        if self.in_order:
            return y
        return gather_rows(y.reshape(y.shape[0], -1), self.inv_order).view(y.shape)

    def bucket(self, b: int):
        """(rows, flat idx, mask (R_b, K_b), slot offset, R_b, K_b) of bucket ``b``."""
        off, r, k = self.buckets[b]
        return getattr(self, f"rows{b}"), getattr(self, f"idx{b}"), getattr(self, f"mask{b}"), off, r, k

    def slots(self, flat: torch.Tensor, b: int) -> torch.Tensor:
        """View of bucket ``b`` of a per-slot tensor (n_slots, ...) as (R_b, K_b, ...)."""
        off, r, k = self.buckets[b]
        return flat[off:off + r * k].view(r, k, *flat.shape[1:])

    def slot_mask(self) -> torch.Tensor:
        """(n_slots,) True at real pairs."""
        return torch.cat([getattr(self, f"mask{b}").reshape(-1) for b in range(len(self.buckets))])

    def slot_targets(self) -> torch.Tensor:
        """(n_slots,) the ``idx`` entry (neighbour / fine vertex) of every slot."""
        return torch.cat([getattr(self, f"idx{b}") for b in range(len(self.buckets))])

    def padded(self, flat: torch.Tensor) -> torch.Tensor:
        """Per-slot tensor -> (R, K_max, ...) in row order, zero at padded slots (differentiable)."""
        parts = []
        for b in range(len(self.buckets)):
            m = getattr(self, f"mask{b}")
            v = self.slots(flat, b) * m.view(*m.shape, *([1] * (flat.dim() - 1)))
            pad = [0, 0] * (flat.dim() - 1) + [0, self.k_max - v.shape[1]]
            parts.append(F.pad(v, pad))
        return torch.cat(parts)[self.inv_order]

    def frozen(self, name: str, tensors, make):
        """``make()``, a function of ``tensors`` (this layer's weights or buffers) alone, kept at
        inference while they are unchanged (:func:`spectralmesh.nn.inference.cached`: the one rule)."""
        return cached(self, name, tensors, make)

    def structure(self) -> list[torch.Tensor]:
        """The buffers the pair lists are made of (what a value of the structure alone is made from)."""
        return [getattr(self, f"{kind}{b}") for b in range(len(self.buckets)) for kind in ("rows", "idx", "mask")]

    def inference_on_few(self, x: torch.Tensor) -> bool:
        """Inference on at most :data:`FOLD_MAX_BATCH` meshes with the cache on (a studio decode),
        nothing recording gradients, no autocast: when the folded last block
        (:meth:`UpBlock._can_fold`) and the sparse sums (:meth:`small_inference`) apply."""
        return (cache_is_on(self) and x.shape[1] <= FOLD_MAX_BATCH and not self.training
                and not torch.is_grad_enabled() and not torch.is_autocast_enabled(x.device.type))

    def small_inference(self, x: torch.Tensor) -> bool:
        """The paths that take sparse products of cached matrices instead of per-bucket scatters:
        :meth:`inference_on_few` (a switch of its own, which research/probes/decode_sparse_ab.py turns off)."""
        return self.inference_on_few(x)

    def slot_sources(self) -> torch.Tensor:
        """(n_slots,) the row (centre / coarse vertex) every slot belongs to."""
        return torch.cat([getattr(self, f"rows{b}").repeat_interleave(k) for b, (_, _, k) in enumerate(self.buckets)])

    def _csr(self, rows: torch.Tensor, cols: torch.Tensor, values: torch.Tensor, shape) -> torch.Tensor:
        """A sparse CSR matrix of the real pairs' entries (padded slots dropped; duplicates summed)."""
        keep = self.slot_mask()
        with warnings.catch_warnings():  # CSR is a beta feature of PyTorch: it says so once per call
            warnings.simplefilter("ignore", UserWarning)
            coo = torch.sparse_coo_tensor(torch.stack([rows[keep], cols[keep]]), values[keep], shape)
            return coo.coalesce().to_sparse_csr()

    def scatter_matrix(self, dtype: torch.dtype) -> torch.Tensor:
        """(n_out, n_slots) CSR with a 1 where slot ``s`` writes to output row ``idx[s]``: the sum of
        the per-slot rows of a transposed layer as one sparse product (made from the pair lists alone:
        kept with the state of :meth:`structure`)."""
        def make():
            t = self.slot_targets()
            return self._csr(t, torch.arange(self.n_slots, device=t.device),
                             torch.ones(self.n_slots, dtype=dtype, device=t.device), (self.n_out, self.n_slots))
        return self.frozen(f"scatter {dtype}", self.structure(), make)

    def _init_coeff(self, n_basis: int) -> torch.Tensor:
        std = math.sqrt(self.n_out / self.n_pairs)  # 1 / sqrt(pairs per output vertex)
        return torch.randn(self.n_slots, n_basis) * std * self.slot_mask()[:, None]

    def _pairs_repr(self) -> str:
        return (f"{self.n_in} -> {self.n_out} vertices, pairs={self.n_pairs}, slots={self.n_slots}, "
                f"buckets={len(self.buckets)}")

    def bucket_flops(self, per_slot: int, per_row: int) -> int:
        return sum(r * k * per_slot + r * per_row for _, r, k in self.buckets)


class _Conv(_PairLayer):
    """Parameters shared by :class:`VCConv` and :class:`VCConvTranspose`: ``basis`` (M, Cin, Cout),
    ``coeff`` (n_slots, M) per pair (see :meth:`_PairLayer.padded`), ``bias`` (Cout,)."""

    def _init_conv(self, c_in: int, c_out: int, n_basis: int, zero_init: bool) -> None:
        self.c_in, self.c_out, self.n_basis = c_in, c_out, n_basis
        self.zero_init = bool(zero_init)
        self.basis = nn.Parameter(torch.empty(n_basis, c_in, c_out))
        self.coeff = nn.Parameter(torch.empty(self.n_slots, n_basis))
        self.bias = nn.Parameter(torch.empty(c_out))
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(self, zero: bool | None = None) -> None:
        """Basis ``N(0, 1 / (M Cin))``, coefficients ``N(0, V_out / P)`` at real pairs (0 at padded
        slots), bias 0. ``zero`` (default: the ``zero_init`` option) zeroes the basis, so the
        layer outputs its bias; the random draws happen either way (same random stream).
        """
        zero = self.zero_init if zero is None else bool(zero)
        self.basis.copy_(torch.randn(self.n_basis, self.c_in, self.c_out) / math.sqrt(self.n_basis * self.c_in))
        self.coeff.copy_(self._init_coeff(self.n_basis))
        self.bias.zero_()
        if zero:
            self.basis.zero_()

    def pair_coeff(self, b: int) -> torch.Tensor:
        """Bucket ``b``'s pair coefficients ``A`` (R_b, K_b, M), 0 at padded slots (cached at inference)."""
        mask = getattr(self, f"mask{b}")
        return self.frozen(f"coeff{b}", (self.coeff, mask), lambda: self.slots(self.coeff, b) * mask[..., None])

    def extra_repr(self) -> str:
        return (f"{self.c_in}, {self.c_out}, n_basis={self.n_basis}, {self._pairs_repr()}, "
                f"zero_init={self.zero_init}")


class VCConv(_Conv):
    """Encoder convolution: output vertex ``v`` reads inputs ``idx[v, :]`` (gather form).

    ``x`` (n_in, B, Cin) -> (n_out, B, Cout), ``n_out = idx.shape[0]``. Parameters: ``basis``
    (M, Cin, Cout), ``coeff`` (n_slots, M) per pair (see :meth:`padded`), ``bias`` (Cout,).
    """

    def __init__(self, idx, mask, n_in: int, c_in: int, c_out: int, n_basis: int = N_BASIS,
                 zero_init: bool = False):
        super().__init__(idx, mask, n_in, np.asarray(idx).shape[0])
        self._init_conv(c_in, c_out, n_basis, zero_init)

    def gather(self, x: torch.Tensor, b: int) -> torch.Tensor:
        """(n_in, B, C) -> neighbours of bucket ``b``'s rows (R_b, K_b, B*C)."""
        _, idx, _, _, r, k = self.bucket(b)
        return gather_rows(x.reshape(x.shape[0], -1), idx).view(r, k, -1)

    def bucket_forward(self, xg: torch.Tensor, b: int) -> torch.Tensor:
        """Gathered neighbours (R_b, K_b, B*Cin) -> (R_b, B, Cout) (no bias)."""
        r = xg.shape[0]
        B = xg.shape[2] // self.c_in
        A = self.pair_coeff(b)  # (R_b, K_b, M)
        t = torch.bmm(xg.transpose(1, 2), A)  # (R_b, B*Cin, M)
        W = self.basis.permute(1, 0, 2).reshape(self.c_in * self.n_basis, self.c_out)
        return (t.reshape(r * B, self.c_in * self.n_basis) @ W).view(r, B, self.c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        ys = [self.bucket_forward(self.gather(x, b), b) for b in range(len(self.buckets))]
        y = self.rows_in_order(ys)
        return y + self.bias.to(y.dtype)

    def flops(self) -> int:
        """Multiply-adds x 2 per mesh of one forward (bucket padding included)."""
        M, Ci, Co = self.n_basis, self.c_in, self.c_out
        return 2 * self.bucket_flops(M * Ci, M * Ci * Co)


class VCConvTranspose(_Conv):
    """Decoder (transposed) convolution: coarse vertex ``c`` writes to fine ``idx[c, :]``.

    ``x`` (n_in, B, Cin) -> (n_out, B, Cout) with ``n_in = idx.shape[0]`` (scatter form).
    """

    def __init__(self, idx, mask, n_out: int, c_in: int, c_out: int, n_basis: int = N_BASIS,
                 zero_init: bool = False):
        super().__init__(idx, mask, np.asarray(idx).shape[0], n_out)
        self._init_conv(c_in, c_out, n_basis, zero_init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B = x.shape[1]
        M, Ci, Co = self.n_basis, self.c_in, self.c_out
        W = self.basis.permute(1, 0, 2).reshape(Ci, M * Co)
        small = self.small_inference(x)
        y = u_all = None
        for b in range(len(self.buckets)):
            _, idx, _, off, r, k = self.bucket(b)
            xb = self.bucket_rows(x, b)
            T = (xb.reshape(r * B, Ci) @ W).view(r, B, M, Co).transpose(1, 2).reshape(r, M, B * Co)
            A = self.pair_coeff(b)  # (R_b, K_b, M)
            if small:  # every slot's row in one buffer, summed below in one sparse product
                if u_all is None:
                    u_all = T.new_empty(self.n_slots, B * Co)
                torch.bmm(A.to(T.dtype), T, out=u_all[off:off + r * k].view(r, k, B * Co))
                continue
            u = torch.bmm(A, T)  # (R_b, K_b, B*Co): contribution of coarse c to its k-th fine vertex
            if y is None:
                y = u.new_zeros(self.n_out, B * Co)
            y = y.index_add_(0, idx, u.view(r * k, B * Co))
        if small:
            y = self.scatter_sum([u_all])
        return y.view(self.n_out, B, Co) + self.bias.to(y.dtype)

    def scatter_sum(self, per_slot: list[torch.Tensor]) -> torch.Tensor:
        """Output rows (n_out, J) from per-slot rows in slot order (one (n_slots, J) tensor, or the
        buckets' (R_b K_b, J) blocks): the scatter of :meth:`forward` as one product with
        :meth:`scatter_matrix` (inference only; the same sums, each row's in slot order)."""
        u = per_slot[0] if len(per_slot) == 1 else torch.cat(per_slot)
        return torch.sparse.mm(self.scatter_matrix(u.dtype), u)

    def flops(self) -> int:
        M, Ci, Co = self.n_basis, self.c_in, self.c_out
        return 2 * self.bucket_flops(M * Co, Ci * M * Co)


class _Residual(_PairLayer):
    def __init__(self, idx, mask, n_in: int, n_out: int, c_in: int, c_out: int, zero_init: bool = False):
        super().__init__(idx, mask, n_in, n_out)
        self.c_in, self.c_out = c_in, c_out
        self.zero_init = bool(zero_init)
        self.rho = nn.Parameter(torch.empty(self.n_slots))
        self.mix = nn.Parameter(torch.empty(c_in, c_out)) if c_in != c_out else None
        self.reset_parameters()

    @torch.no_grad()
    def reset_parameters(self, zero: bool | None = None) -> None:
        """``rho`` = 1 at real pairs (a plain mean), 0 at padded slots; channel mix ``N(0, 1 / Cin)``.

        ``zero`` (default: the ``zero_init`` option) zeroes the mix, so the residual starts at 0;
        without a mix (``Cin == Cout``) the residual is the weighted mean itself and cannot start
        at zero. The random draw happens either way (same random stream).
        """
        zero = self.zero_init if zero is None else bool(zero)
        self.rho.copy_(self.slot_mask().float())
        if self.mix is not None:
            self.mix.copy_(torch.randn(self.c_in, self.c_out) / math.sqrt(self.c_in))
            if zero:
                self.mix.zero_()

    def extra_repr(self) -> str:
        return (f"{self.c_in}, {self.c_out}, {self._pairs_repr()}, mix={self.mix is not None}, "
                f"zero_init={self.zero_init}")

    def _mixed(self, x: torch.Tensor) -> torch.Tensor:
        if self.mix is None:
            return x
        return (x.reshape(-1, self.c_in) @ self.mix).view(*x.shape[:-1], self.c_out)

    def _abs_rho(self, b: int) -> torch.Tensor:
        return self.slots(self.rho, b).abs() * getattr(self, f"mask{b}")


class ResidualDown(_Residual):
    """Down-sampling residual: centre ``v`` = weighted average of ``x[idx[v, :]]``, then mix."""

    def __init__(self, idx, mask, n_in: int, c_in: int, c_out: int, zero_init: bool = False):
        super().__init__(idx, mask, n_in, np.asarray(idx).shape[0], c_in, c_out, zero_init)

    def bucket_weights(self, b: int) -> torch.Tensor:
        def make():
            w = self._abs_rho(b)
            return w / w.sum(1, keepdim=True).clamp_min(1e-12)
        return self.frozen(f"weights{b}", (self.rho, getattr(self, f"mask{b}")), make)

    def weights(self) -> torch.Tensor:
        """Per-slot weights (n_slots,) (each row sums to 1)."""
        return torch.cat([self.bucket_weights(b).reshape(-1) for b in range(len(self.buckets))])

    def bucket_forward(self, xg: torch.Tensor, b: int) -> torch.Tensor:
        """Gathered neighbours (R_b, K_b, B*Cin) -> average (R_b, B, Cin) (mix not applied)."""
        r = xg.shape[0]
        w = self.bucket_weights(b).unsqueeze(1).to(xg.dtype)
        return torch.bmm(w, xg).view(r, -1, self.c_in)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rs = []
        for b in range(len(self.buckets)):
            _, idx, _, _, r, k = self.bucket(b)
            rs.append(self.bucket_forward(gather_rows(x.reshape(x.shape[0], -1), idx).view(r, k, -1), b))
        return self._mixed(self.rows_in_order(rs))

    def flops(self) -> int:
        mix = 0 if self.mix is None else self.n_rows * self.c_in * self.c_out
        return 2 * (self.bucket_flops(self.c_in, 0) + mix)


class ResidualUp(_Residual):
    """Up-sampling residual: fine ``i`` = weighted average of the coarse vertices holding it.

    Weights are normalised over the pairs that reach each fine vertex (its unpooling list).
    The channel mix runs on the coarse side (fewer vertices; it commutes with the average).
    """

    def __init__(self, idx, mask, n_out: int, c_in: int, c_out: int, zero_init: bool = False):
        super().__init__(idx, mask, np.asarray(idx).shape[0], n_out, c_in, c_out, zero_init)

    def weights(self) -> torch.Tensor:
        """Per-slot weights (n_slots,) (those reaching each fine vertex sum to 1; cached at inference)."""
        return self.frozen("weights", (self.rho, *self.structure()), self._weights)

    def _weights(self) -> torch.Tensor:
        ws = [self._abs_rho(b) for b in range(len(self.buckets))]
        s = ws[0].new_zeros(self.n_out, 1)
        for b, w in enumerate(ws):
            s = s.index_add_(0, self.bucket(b)[1], w.reshape(-1, 1))
        s = s.clamp_min(1e-12)
        return torch.cat([(w / gather_rows(s, self.bucket(b)[1]).view(w.shape)).reshape(-1) for b, w in enumerate(ws)])

    def weight_matrix(self, dtype: torch.dtype) -> torch.Tensor:
        """(n_out, n_in) CSR of the normalised pair weights: the residual as one sparse product
        (inference on a few meshes, cached per state of ``rho``)."""
        return self.frozen(f"csr {dtype}", (self.rho, *self.structure()), lambda: self._csr(
            self.slot_targets(), self.slot_sources(), self.weights().to(dtype), (self.n_out, self.n_in)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B = x.shape[1]
        xm = self._mixed(x)
        J = B * self.c_out
        if self.small_inference(x):
            return torch.sparse.mm(self.weight_matrix(xm.dtype), xm.reshape(self.n_in, J)).view(self.n_out, B, self.c_out)
        w_all = self.weights()
        y = xm.new_zeros(self.n_out, J)
        for b in range(len(self.buckets)):
            _, idx, _, _, r, k = self.bucket(b)
            xb = self.bucket_rows(xm, b)
            w = self.slots(w_all, b).unsqueeze(-1).to(xm.dtype)  # (R_b, K_b, 1)
            u = torch.bmm(w, xb.reshape(r, 1, J))  # outer product (R_b, K_b, J)
            y = y.index_add_(0, idx, u.view(r * k, J))
        return y.view(self.n_out, B, self.c_out)

    def flops(self) -> int:
        mix = 0 if self.mix is None else self.n_rows * self.c_in * self.c_out
        return 2 * (self.bucket_flops(self.c_out, 0) + mix)


class DownBlock(nn.Module):
    """Encoder block: ``ELU(VCConv(x)) + ResidualDown(x)`` (no ELU on the last block, 4.3).

    Per bucket: one gather shared by both paths; rows are put back in order once.
    """

    def __init__(self, level, c_in: int, c_out: int, activation: bool = True, n_basis: int = N_BASIS,
                 zero_init: bool = False):
        super().__init__()
        self.conv = VCConv(level.pool_idx, level.pool_mask, level.n_in, c_in, c_out, n_basis, zero_init)
        self.res = ResidualDown(level.pool_idx, level.pool_mask, level.n_in, c_in, c_out, zero_init)
        self.activation = activation
        self.zero_init = bool(zero_init)

    def reset_parameters(self, zero: bool | None = None) -> None:
        """Both paths' own :meth:`reset_parameters` (``zero``: the block's output starts at 0)."""
        zero = self.zero_init if zero is None else bool(zero)
        self.conv.reset_parameters(zero)
        self.res.reset_parameters(zero)

    def extra_repr(self) -> str:
        return f"activation={'elu' if self.activation else 'none'}"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        conv, res = self.conv, self.res
        ys, rs = [], []
        for b in range(len(conv.buckets)):
            xg = conv.gather(x, b)
            ys.append(conv.bucket_forward(xg, b))
            rs.append(res.bucket_forward(xg, b))
        y = conv.rows_in_order(ys)
        y = y + conv.bias.to(y.dtype)
        if self.activation:
            y = F.elu(y)
        return y + res._mixed(conv.rows_in_order(rs))

    def flops(self) -> int:
        return self.conv.flops() + self.res.flops()


class UpBlock(nn.Module):
    """Decoder block: ``ELU(VCConvTranspose(x)) + ResidualUp(x)`` (no ELU on the last block)."""

    def __init__(self, level, c_in: int, c_out: int, activation: bool = True, n_basis: int = N_BASIS,
                 zero_init: bool = False):
        super().__init__()
        self.conv = VCConvTranspose(level.pool_idx, level.pool_mask, level.n_in, c_in, c_out, n_basis, zero_init)
        self.res = ResidualUp(level.pool_idx, level.pool_mask, level.n_in, c_in, c_out, zero_init)
        self.activation = activation
        self.zero_init = bool(zero_init)

    def reset_parameters(self, zero: bool | None = None) -> None:
        """Both paths' own :meth:`reset_parameters`. ``zero`` (default: ``zero_init``): the basis
        and the residual's mix start at 0, so the block outputs the convolution bias (0) — the
        start of a decoder with a per-vertex output bias (:class:`~spectralmesh.nn.vae.BandDecoder`).
        """
        zero = self.zero_init if zero is None else bool(zero)
        self.conv.reset_parameters(zero)
        self.res.reset_parameters(zero)

    def extra_repr(self) -> str:
        return f"activation={'elu' if self.activation else 'none'}"

    @torch.no_grad()
    def input_independent(self) -> bool:
        """True when the output cannot depend on the input at the current weights: the last block
        (no ELU) with its basis and its residual's channel mix exactly 0 outputs the convolution
        bias whatever it reads (the ``zero_init`` start, or a trained model that kept it)."""
        return (not self.activation and self.res.mix is not None
                and not bool(self.conv.basis.any()) and not bool(self.res.mix.any()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self._can_fold(x):
            return self._folded(x)
        y = self.conv(x)
        if self.activation:
            y = F.elu(y)
        return y + self.res(x)

    def _can_fold(self, x: torch.Tensor) -> bool:
        """A last block (no ELU, with a channel mix) at inference on a few meshes (:meth:`_PairLayer.inference_on_few`)."""
        return not self.activation and self.res.mix is not None and self.conv.inference_on_few(x)

    def folded_kernels(self) -> list[torch.Tensor]:
        """Per bucket the pair kernels of the whole block, ``K_p = sum_m A_pm W_m + w_p mix``
        (R_b, Cin, K_b Cout): without an ELU the block is linear, so the convolution and the
        residual fold into one kernel per (coarse, fine) pair (cached at inference, see
        :meth:`_PairLayer.frozen`)."""
        conv, res = self.conv, self.res
        M, Ci, Co = conv.n_basis, conv.c_in, conv.c_out

        def make():
            w_all, out = res.weights(), []
            for b in range(len(conv.buckets)):
                r, k = conv.buckets[b][1], conv.buckets[b][2]
                K = (conv.pair_coeff(b).reshape(r * k, M) @ conv.basis.reshape(M, Ci * Co)).view(r, k, Ci, Co)
                K = K + res.slots(w_all, b).view(r, k, 1, 1) * res.mix.view(1, 1, Ci, Co)
                out.append(K.permute(0, 2, 1, 3).reshape(r, Ci, k * Co).contiguous())
            return out
        return conv.frozen("folded", (conv.coeff, conv.basis, res.rho, res.mix, *conv.structure(), *res.structure()), make)

    def _folded(self, x: torch.Tensor) -> torch.Tensor:
        """The last block at inference on a few meshes (a studio slider move decodes one): one
        product per coarse vertex with its folded kernels and one scatter, instead of the
        convolution's basis product, pair contraction and scatter plus the residual's (the same
        sums in another order: equal to ~1e-7 relative)."""
        conv, B, Co = self.conv, x.shape[1], self.conv.c_out
        us = []
        u_all = x.new_empty(conv.n_slots, Co) if B == 1 else None  # one mesh: bmm writes slot rows in place
        for b, K in enumerate(self.folded_kernels()):
            _, idx, _, off, r, k = conv.bucket(b)
            if u_all is not None:
                torch.bmm(conv.bucket_rows(x, b), K, out=u_all[off:off + r * k].view(r, 1, k * Co))
                continue
            u = torch.bmm(conv.bucket_rows(x, b), K)  # (R_b, B, K_b Cout)
            us.append(u.view(r, B, k, Co).transpose(1, 2).reshape(r * k, B * Co))
        y = conv.scatter_sum([u_all] if u_all is not None else us)
        return y.view(conv.n_out, B, Co) + conv.bias.to(y.dtype)

    def flops(self) -> int:
        return self.conv.flops() + self.res.flops()
