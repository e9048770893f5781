"""Per-layer cost of the default's vcConv blocks, and how fast this CPU runs their two products (issue 28, items 3 and 6).

Builds the ``quick`` model of a prepared directory as ``spectralmesh train`` does, gives every
block random non-zero weights (a trained model's cost; the start's last decoder block is 0), then

* ``train``: per block, forward and forward + backward at batch 16, 2 threads (a training step);
* ``studio``: per decoder block, the forward at batch 1, 1 thread, under ``inference_mode`` (a
  slider move of the studio decodes one code);
* ``gauge``: the GFLOP/s of the layer's two products at the shapes of the busiest block
  (3,089 -> 798 vertices, 32 -> 64 channels, batch 16): the per-vertex ``bmm`` with the pair
  coefficients and the ``mm`` with the basis, against a square GEMM.

    python -m research.probes.profile_layers PREPARED [train|studio|gauge|all]

The figures in BENCHMARKS.md ("Where a step and a slider move go, per layer") came from this script.
"""
import sys
import tempfile
from pathlib import Path

import torch

from spectralmesh.bench.common import time_it


def median_ms(fn, n=7):
    return time_it(fn, repeats=n)[0] * 1e3


def build(prep):
    from spectralmesh.train.loop import build_run, resolve_settings

    st = resolve_settings(prep, Path(tempfile.mkdtemp()) / "run", preset="quick", device="cpu", precision="fp32")
    return randomise(build_run(st).model)


def randomise(model):
    """Every encoder and decoder block of ``model`` with random non-zero weights (seed 0): a trained
    model's cost and numerics, where a fresh or closed-form start leaves the last blocks at zero."""
    torch.manual_seed(0)
    for kind in ("encoders", "decoders"):
        for m in getattr(model, kind).values():
            for blk in m.blocks:
                blk.reset_parameters(zero=False)
    return model


def describe(kind, band, i, blk):
    c = blk.conv
    return (f"{kind} {band} {i}: {c.n_in:>5} -> {c.n_out:>5} vertices, {c.c_in:>3} -> {c.c_out:>3} channels, "
            f"{c.n_slots} pair slots")


def train_costs(model):
    torch.set_num_threads(2)
    total = 0.0
    for kind in ("encoders", "decoders"):
        for band, m in getattr(model, kind).items():
            for i, blk in enumerate(m.blocks):
                x = torch.randn(blk.conv.n_in, 16, blk.conv.c_in, requires_grad=True)

                def fb():
                    y = blk(x)
                    y.backward(torch.ones_like(y))

                def f():
                    with torch.no_grad():
                        blk(x)
                tf, tfb = median_ms(f), median_ms(fb)
                total += tfb
                print(f"[train, batch 16, 2 threads] {describe(kind[:3], band, i, blk)}: forward {tf:6.1f} ms, "
                      f"forward + backward {tfb:6.1f} ms", flush=True)
    print(f"[train] sum of forward + backward over the blocks: {total:.0f} ms")


def studio_costs(model):
    torch.set_num_threads(1)
    model.eval()
    total = 0.0
    for band, m in model.decoders.items():
        for i, blk in enumerate(m.blocks):
            x = torch.randn(blk.conv.n_in, 1, blk.conv.c_in)
            with torch.inference_mode():
                tc, tr, tb = median_ms(lambda: blk.conv(x), 31), median_ms(lambda: blk.res(x), 31), median_ms(lambda: blk(x), 31)
            total += tb
            print(f"[studio, batch 1, 1 thread] {describe('dec', band, i, blk)}: convolution {tc:5.2f} ms, "
                  f"residual {tr:5.2f} ms, block {tb:5.2f} ms; {blk.flops() / 1e6:.0f} MFLOP", flush=True)
    print(f"[studio] both decoders, sum over the blocks: {total:.1f} ms")


def gauge():
    R, K, B, Ci, Co, M = 798, 25, 16, 32, 64, 35
    for threads in (1, 2):
        torch.set_num_threads(threads)
        xg, A = torch.randn(R, K, B * Ci), torch.randn(R, K, M)
        t, W = torch.randn(R * B, Ci * M), torch.randn(Ci * M, Co)
        sq = torch.randn(1000, 1000)
        f_bmm = 2 * R * K * B * Ci * M
        f_mm = 2 * R * B * Ci * M * Co
        tb = median_ms(lambda: torch.bmm(xg.transpose(1, 2), A), 11)
        tm = median_ms(lambda: t @ W, 11)
        ts = median_ms(lambda: sq @ sq, 11)
        if threads == 2:  # the other contraction orientation, forward + backward, against the layer's own
            Wb = torch.randn(M, Ci, Co) * 0.1

            def ours(xg, A, W):
                t = torch.bmm(xg.transpose(1, 2), A)  # (R, B Ci, M): what VCConv does
                return t.reshape(R * B, Ci * M) @ W.permute(1, 0, 2).reshape(Ci * M, Co)

            def other(xg, A, W):
                t = torch.bmm(A.transpose(1, 2), xg)  # (R, M, B Ci), then a transpose copy
                return t.view(R, M, B, Ci).transpose(1, 2).reshape(R * B, M * Ci) @ W.reshape(M * Ci, Co)
            for name, fn in (("VCConv's (x^T A, then the basis)", ours), ("the other (A^T x, copy, basis)", other)):
                xs = [xg.clone().requires_grad_(), A.clone().requires_grad_(), Wb.clone().requires_grad_()]
                g = torch.randn(R * B, Co)

                def fb():
                    fn(*xs).backward(g)
                print(f"[gauge, 2 threads] orientation {name}: forward {median_ms(lambda: fn(xg, A, Wb), 7):.0f} ms, "
                      f"forward + backward {median_ms(fb, 7):.0f} ms", flush=True)
        print(f"[gauge, {threads} thread(s)] per-vertex bmm ({R} x ({B * Ci} x {K}) @ ({K} x {M})): {tb:.1f} ms, "
              f"{f_bmm / tb / 1e6:.0f} GFLOP/s; basis mm (({R * B} x {Ci * M}) @ ({Ci * M} x {Co})): {tm:.1f} ms, "
              f"{f_mm / tm / 1e6:.0f} GFLOP/s; square 1000^3 GEMM {2e9 / ts / 1e6:.0f} GFLOP/s", flush=True)


if __name__ == "__main__":
    prep = Path(sys.argv[1])
    what = sys.argv[2] if len(sys.argv) > 2 else "all"
    if what in ("gauge", "all"):
        gauge()
    if what in ("train", "studio", "all"):
        model = build(prep)
        if what in ("train", "all"):
            train_costs(model)
        if what in ("studio", "all"):
            studio_costs(model)
