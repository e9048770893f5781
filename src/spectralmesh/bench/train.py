"""Training speed: meshes/s of the two-band paper model (forward + backward, batch 16), projected paper time.

Measures, in one run on one machine: a training step of the ``paper`` architecture on the ICT
head template (11,248 vertices; random features: the cost does not depend on values) in fp32
and in bf16 autocast; the analytic FLOPs per mesh (from the layer shapes); the achieved FLOP/s
against a plain fp32 (and bf16) matmul measured in the same run; the accuracy of bf16 (relative
error of the gradient); and the projected wall time of the ``paper`` and ``quick`` presets on
127 training meshes (steps + Adam + validation + checkpoint per epoch).

``--beside busy`` (issue 28) times the same steps twice in the same run: alone, then beside a
pure-Python busy loop in a child process (one core taken), with the training's own core sharing
(:class:`~spectralmesh.train.cores.CoreShare`, re-checked before every timed step as the trainer
does every few steps); the records of the second phase give the share of the solo speed kept.
"""
from __future__ import annotations

import math
import statistics
import tempfile
import time
from pathlib import Path

from ..errors import SpectralMeshError
from .common import record


#: ``--quick``: batch 1, fp32 only, one timed step, no warm-up, a 512^3 matmul gauge
QUICK = {"batch": 1, "repeats": 1, "warmup": 0, "precisions": "fp32", "n_train": 8, "n_val": 1, "matmul_n": 512}


def add_arguments(p) -> None:
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--device", default="cpu", help="cpu or cuda (CUDA: not run on a GPU by this project so far)")
    p.add_argument("--arch", default="vcconv", help="architecture plug-in (default vcconv, the paper's)")
    p.add_argument("--repeats", type=int, default=5, help="timed steps per precision (median reported)")
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--matmul-n", type=int, default=2048, help="size of the matmul that gauges the machine's FLOP/s")
    p.add_argument("--n-train", type=int, default=127, help="training meshes for the projection")
    p.add_argument("--n-val", type=int, default=8)
    p.add_argument("--precisions", default="fp32,bf16", help="comma list of fp32, bf16, fp16 (fp16: CUDA only)")
    p.add_argument("--no-allocator-tuning", action="store_true", help="skip the mallopt tuning of the trainer")
    p.add_argument("--mesh", default="ict", choices=("ict", "hand", "body", "head"),
                   help="the template trained on: ICT's head (default) or an anny part's (needs spectralmesh[anny])")
    p.add_argument("--beside", choices=("nothing", "busy"), default="nothing",
                   help="busy: time the steps alone and again beside a pure-Python busy loop (a child process)")


#: the busy process of ``--beside busy`` (``python -c BUSY_LOOP PARENT_PID``): one core kept busy
#: until it is killed or its parent is gone (re-parented: SIGKILL, SIGTERM or a crash of the
#: benchmark ends the loop too; the parent's PID is passed, not read at start, so a parent that dies
#: before the child runs its first line is seen too)
BUSY_LOOP = "import os, sys\nparent = int(sys.argv[1])\nwhile os.getppid() == parent: pass"


def _busy_process():
    import os
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", BUSY_LOOP, str(os.getpid())], stdin=subprocess.DEVNULL)


def _template(mesh: str = "ict"):
    if mesh != "ict":
        from ..data.creases import part_detail

        det = part_detail(mesh)
        return det.template, det.faces, f"anny {mesh} template"
    try:
        from ..data.ict import load_template

        V, F = load_template()
        return V, F, "ICT head template"
    except (SpectralMeshError, OSError):  # no ICT data: an icosphere of similar size (the record says so)
        import trimesh

        s = trimesh.creation.icosphere(5)
        return s.vertices, s.faces, "icosphere(5) (ICT data not found)"


def matmul_gflops(dtype, n: int = 2048, repeats: int = 5) -> float:
    import torch

    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(2):
        a @ b
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        ts.append(time.perf_counter() - t)
    return 2 * n**3 / min(ts) / 1e9


def _train_flops(model) -> tuple[int, int]:
    """(forward, forward + backward) FLOPs per mesh: backward = 2 x forward (input and weight
    gradients of every contraction), less the input gradient of each first encoder
    neighbour contraction where the layer says (the features need none)."""
    fwd = sum(model.flops_per_mesh().values())
    saved = 0
    for enc in model.encoders.values():
        conv = getattr(enc.blocks[0], "conv", None) if hasattr(enc, "blocks") else None
        if conv is not None and hasattr(conv, "n_slots"):
            saved += 2 * conv.n_slots * conv.n_basis * conv.c_in
    return fwd, 3 * fwd - saved


def run(args) -> list[dict]:
    import torch

    from ..nn.architectures import get_architecture
    from ..nn.model import NetworkBand, ModelConfig, SpectralMeshVAE
    from ..train.checkpoint import save_checkpoint
    from ..train.loop import bench_run, resolve_device, train_step, tune_allocator
    from ..train.presets import get_preset

    tuned = False if args.no_allocator_tuning else tune_allocator()
    V, F, source = _template(args.mesh)
    N = len(V)
    paper, quick = get_preset("paper"), get_preset("quick")
    dev = resolve_device(args.device)
    arch = get_architecture(args.arch)
    opts = arch.options(paper.arch_options if args.arch == paper.architecture else {})
    torch.manual_seed(0)
    cfg = ModelConfig(bands=[NetworkBand("high", "dr_norm", 9, 4), NetworkBand("low", "euclidean_std", 3, 4)],
                      n_vertices=N, hidden=list(paper.hidden), n_latent=paper.n_latent, architecture=args.arch,
                      arch_options=opts)
    h = arch.build_artifacts(F, N, cfg, vertices=V)
    model = SpectralMeshVAE(cfg, h)
    for dec in model.decoders.values():  # a generic state (not the zero start of a vertex-bias decoder)
        last = dec.blocks[-1] if hasattr(dec, "blocks") else None
        if last is not None and hasattr(last, "reset_parameters"):
            last.reset_parameters()
    model.to(dev)
    B = args.batch
    g = torch.Generator().manual_seed(0)
    feats = {b.name: torch.randn(B, N, b.channels, generator=g).to(dev) for b in cfg.bands}
    scale = {b.name: torch.full((1, b.channels), 0.5, device=dev) for b in cfg.bands}
    runs = {p: bench_run(model, paper, dev, p, scale) for p in args.precisions.split(",") if p}

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize()

    def step(precision: str, with_adam: bool = True):
        run = runs[precision]
        sync()
        t0 = time.perf_counter()
        train_step(run, feats, check=False, optimizer_step=with_adam)
        sync()
        return time.perf_counter() - t0, 0.0

    def grads(precision: str) -> torch.Tensor:
        from ..train.loop import autocast_context, band_losses

        with autocast_context(dev, precision):
            res = model(feats, sample=False)
        total = sum(d["loss"] for d in band_losses(res, feats, scale, paper.kl_weight).values())
        model.zero_grad(set_to_none=True)
        total.backward()
        return torch.cat([p.grad.reshape(-1) for p in model.parameters()]).float().cpu(), float(total.detach())

    opt, sched, noise = runs["fp32" if "fp32" in runs else next(iter(runs))].optimizer, None, torch.Generator()
    fwd_flops, train_flops = _train_flops(model)
    precisions = [p for p in args.precisions.split(",") if p]
    # the bf16 gauge only when bf16 is measured: without native bf16 one 2048^3 product takes a minute
    mm32 = matmul_gflops(torch.float32, args.matmul_n)
    mm16 = (matmul_gflops(torch.bfloat16, args.matmul_n) if dev.type == "cpu" and "bf16" in precisions
            else float("nan"))
    from ..train.cores import CoreShare

    def timed_steps(share) -> tuple[dict, int]:
        for p in precisions:
            for _ in range(args.warmup):
                share.refresh()
                step(p)
        out = {p: [] for p in precisions}
        for _ in range(args.repeats):  # interleaved, so load changes hit both alike
            for p in precisions:
                share.refresh()
                out[p].append(step(p))
        return out, share.threads

    with CoreShare(fixed=args.threads_fixed) as share:  # as training does: its share of the cores
        times, threads_used = timed_steps(share)
        beside = None
        if args.beside == "busy":
            busy = _busy_process()
            try:
                time.sleep(0.5)  # running before the first look at the machine
                share.refresh()
                beside = timed_steps(share)
            finally:
                busy.kill()
                busy.wait()

    # validation forward (eval mode) and one checkpoint write, per epoch
    model.eval()
    with torch.no_grad():
        vb = {k: v[: min(B, args.n_val)] for k, v in feats.items()}
        t = time.perf_counter()
        model(vb, sample=False)
        val_s = (time.perf_counter() - t) * args.n_val / len(next(iter(vb.values())))
    model.train()
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=0.99)
        save_checkpoint(Path(tmp), 1, model, opt, sched, {"noise": noise}, {"history": []})
        ckpt_s = time.perf_counter() - t
        ckpt_mb = sum(f.stat().st_size for f in Path(tmp).iterdir()) / 2**20

    model.train()
    rel_err, loss_err = {p: 0.0 for p in precisions}, {p: 0.0 for p in precisions}  # fp32 vs itself: 0
    others = [p for p in precisions if p != "fp32"]
    ref, ref_loss = grads("fp32") if others else (None, None)
    for p in others:
        gp, lp = grads(p)
        rel_err[p] = float((gp - ref).norm() / ref.norm())
        loss_err[p] = abs(lp - ref_loss) / abs(ref_loss)

    recs = []
    steps_per_epoch = math.ceil(args.n_train / B)
    quick_epochs = quick.schedule(args.n_train).epochs
    for p in precisions:
        fb = statistics.median(t[0] for t in times[p])
        if beside is not None:
            fb_busy = statistics.median(t[0] for t in beside[0][p])
            recs.append(record(
                "train_step", f"paper model, 2 bands, {p}, beside a busy loop", N, fb_busy, args.repeats, batch=B,
                meshes_per_s=round(B / fb_busy, 2), meshes_per_s_alone=round(B / fb, 2),
                share_of_solo=round(fb / fb_busy, 3), threads=beside[1], threads_alone=threads_used,
                busy_process="python -c 'loop while the parent lives'", device=str(dev), architecture=args.arch, mesh=source,
                note="same steps, same run: alone first, then beside the busy loop"))
        ad = statistics.median(t[1] for t in times[p])
        fb_best = min(t[0] for t in times[p])
        mps = B / fb
        epoch_s = args.n_train / B * fb + steps_per_epoch * ad + val_s + ckpt_s
        epoch_best = args.n_train / B * fb_best + steps_per_epoch * ad + val_s + ckpt_s
        recs.append(record(
            "train_step", f"paper model, 2 bands, {p}", N, fb + ad, args.repeats,
            batch=B, fwd_bwd_s=round(fb, 4), adam_s=round(ad, 4), meshes_per_s=round(mps, 2),
            meshes_per_s_best=round(B / fb_best, 2), meshes_per_s_with_adam=round(B / (fb + ad), 2),
            gflop_per_mesh_fwd=round(fwd_flops / 1e9, 3), gflop_per_mesh_train=round(train_flops / 1e9, 3),
            achieved_gflops=round(train_flops * mps / 1e9, 1),
            matmul_gflops_fp32=round(mm32, 1), matmul_gflops_bf16=round(mm16, 1),
            pct_of_fp32_matmul=round(100 * train_flops * mps / 1e9 / mm32, 1),
            grad_rel_err_vs_fp32=f"{rel_err[p]:.2e}", loss_rel_err_vs_fp32=f"{loss_err[p]:.2e}",
            epoch_s_127=round(epoch_s, 2), val_s=round(val_s, 3), checkpoint_s=round(ckpt_s, 3),
            checkpoint_mb=round(ckpt_mb, 1),
            projected_paper_h=round(paper.epochs * epoch_s / 3600, 2),
            projected_paper_h_best=round(paper.epochs * epoch_best / 3600, 2),
            projected_quick_min=round(quick_epochs * epoch_s / 60, 2), device=str(dev), architecture=args.arch,
            params_m=round(sum(q.numel() for q in model.parameters()) / 1e6, 2),
            hierarchy="->".join(map(str, h.sizes)), mesh=source, allocator_tuned=tuned,
            fwd_bwd_includes_adam=True, threads=threads_used,
            note="shared machine: noisy while other jobs run"))
    return recs
