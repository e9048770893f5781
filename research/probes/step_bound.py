"""How much faster can one training step get if every per-slot product became a fused native
kernel? A bound measured on this CPU (issue 28, item 6; BENCHMARKS.md "What a 1.5x step needs").

In one run, on a prepared directory, with the ``quick`` preset (batch 16, fp32):

1. the median wall time of a training step (``train_step``, as ``spectralmesh train`` runs it);
2. self CPU time per operator over 3 steps under ``torch.profiler``, split into the dense GEMMs
   (``mm``, ``addmm``: the vcConv basis products and the linear paths), the per-slot work that a
   fused kernel would replace (``bmm``, ``copy_``, ``index_select``, ``index_add_``,
   ``scatter_add_``, ``gather``: the pair contractions with their gathers, scatters and layout
   copies, forward and backward) and everything else (ELU, losses, Adam, ...);
3. the per-slot and basis-GEMM FLOPs of a step, from the layers' own counts (``bucket_flops``, x3
   for forward and backward; ``gemm_gflops`` is the basis FLOPs over all GEMM time, a lower bound
   of the GEMMs' rate since the linear paths' products are in that time too);
4. the rate of the hand-written AVX2 gather-contract of ``research/probes/fused_contract_probe.py`` at the
   training shape and the step's thread count (built with gcc here).

The bound is ``GEMM time + per-slot FLOPs / fused rate + everything else``: every per-slot product,
forward and backward, at the forward kernel's best rate, and its gathers, scatters and copies
free. It is optimistic (the backward kernels would scatter and run slower). Written to JSON:

    python -m research.probes.step_bound PREPARED OUT.json [threads 2]
"""
import ctypes
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

from spectralmesh.bench.common import machine_info
from spectralmesh.nn.vcconv import VCConv
from spectralmesh.train.loop import build_run, resolve_settings, train_step

GEMM = {"aten::mm", "aten::addmm"}
SLOT = {"aten::bmm", "aten::copy_", "aten::index_select", "aten::index_add_", "aten::scatter_add_",
        "aten::gather", "aten::index"}


def conv_flops(model) -> tuple[int, int]:
    """Multiply-adds x 2 per mesh of one forward, every vcConv layer: (pair contractions, basis GEMMs)."""
    slot = basis = 0
    for kind in ("encoders", "decoders"):
        for m in getattr(model, kind).values():
            for blk in m.blocks:
                c = blk.conv
                slot += 2 * c.bucket_flops(c.n_basis * (c.c_in if isinstance(c, VCConv) else c.c_out), 0)
                basis += 2 * c.bucket_flops(0, c.n_basis * c.c_in * c.c_out)
    return slot, basis


def fused_rate(threads: int) -> float:
    """GFLOP/s of the probe's fused gather-contract at the training shape (batch 16 x 32 channels)."""
    from research.probes import fused_contract_probe as probe
    ctypes.CDLL("libgomp.so.1").omp_set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        lib = probe.build(Path(tmp))
        R, K, M, n_in, J = 798, 25, 35, 3089, 16 * 32
        g = torch.Generator().manual_seed(0)
        x, idx = torch.randn(n_in, J, generator=g), torch.randint(0, n_in, (R, K), generator=g)
        A, out = torch.randn(R, K, M, generator=g), torch.empty(R, J, M)
        args = [ctypes.c_void_p(t.data_ptr()) for t in (x, idx, A, out)] + [R, K, J, M]
        ms = probe.median_ms(lambda: lib.gather_contract(*args))
    return 2 * R * K * J * M / ms / 1e6


def main() -> None:
    prep, out = Path(sys.argv[1]), Path(sys.argv[2])
    threads = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        st = resolve_settings(prep, Path(tmp) / "run", preset="quick", device="cpu", precision="fp32")
        run = build_run(st)
        run.model.train()
        B = 16
        feats = run.data.features["train"]
        g = torch.Generator().manual_seed(0)

        def batch():
            idx = torch.randint(0, run.data.n("train"), (B,), generator=g)
            return {b: t[idx].float() for b, t in feats.items()}

        for _ in range(2):
            train_step(run, batch())
        times = []
        for _ in range(6):
            x = batch()
            t0 = time.perf_counter()
            train_step(run, x)
            times.append(time.perf_counter() - t0)
        step_s = statistics.median(times)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(3):
                train_step(run, batch())
        per_op = {e.key: e.self_cpu_time_total / 3e6 for e in prof.key_averages()}
        flops, basis_flops = (3 * B * f for f in conv_flops(run.model))
    total = sum(per_op.values())
    gemm = sum(v for k, v in per_op.items() if k in GEMM)
    slot = sum(v for k, v in per_op.items() if k in SLOT)
    rest = total - gemm - slot
    rate = fused_rate(threads)
    bound = gemm + flops / rate / 1e9 + rest
    doc = {"machine": machine_info(), "threads": threads, "batch": B, "preset": "quick",
           "step_ms": round(step_s * 1e3, 1), "steps_ms": [round(t * 1e3, 1) for t in times],
           "profiled_ms": {"total": round(total * 1e3, 1), "gemm": round(gemm * 1e3, 1),
                           "per_slot": round(slot * 1e3, 1), "rest": round(rest * 1e3, 1)},
           "slot_gflop_per_step": round(flops / 1e9, 2), "basis_gflop_per_step": round(basis_flops / 1e9, 2),
           "gemm_gflops": round(basis_flops / gemm / 1e9, 1), "fused_gflops": round(rate, 1),
           "slot_at_fused_ms": round(flops / rate / 1e6, 1), "bound_ms": round(bound * 1e3, 1)}
    doc["bound_speedup"] = round(total / bound, 2)  # profiled step over its bound
    out.write_text(json.dumps(doc, indent=1))
    print(json.dumps({k: v for k, v in doc.items() if k != "machine"}))


if __name__ == "__main__":
    main()
