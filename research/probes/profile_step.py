"""Profile one training step of a preset on a prepared directory (issue 28, item 6).

Builds the run exactly as ``spectralmesh train`` does (``resolve_settings`` + ``build_run``), then
times ``train_step`` on batches of the training split: the median step, and under
``torch.profiler`` the share of each operator (self CPU time) and of each top-level part (every
band's encoder, decoder and linear path; forward and backward; the optimiser).

    python -m research.probes.profile_step PREPARED [preset quick] [steps 6] [threads 2]

The figures in BENCHMARKS.md ("One training step of the default, profiled") came from this script.
"""
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from spectralmesh.train.loop import build_run, resolve_settings, train_step

prep = Path(sys.argv[1])
preset = sys.argv[2] if len(sys.argv) > 2 else "quick"
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 6
torch.set_num_threads(int(sys.argv[4]) if len(sys.argv) > 4 else 2)

with tempfile.TemporaryDirectory() as tmp:
    st = resolve_settings(prep, Path(tmp) / "run", preset=preset, device="cpu", precision="fp32")
    run = build_run(st)
    model = run.model
    model.train()
    B = run.settings.preset.batch_size if hasattr(run.settings.preset, "batch_size") else 16
    feats = run.data.features["train"]
    g = torch.Generator().manual_seed(0)

    def batch():
        idx = torch.randint(0, run.data.n("train"), (B,), generator=g)
        return {b: t[idx].float() for b, t in feats.items()}

    for _ in range(2):  # warm-up
        train_step(run, batch())
    times = []
    for _ in range(steps):
        x = batch()
        t0 = time.perf_counter()
        train_step(run, x)
        times.append(time.perf_counter() - t0)
    print(f"preset {preset}, batch {B}, {torch.get_num_threads()} threads: median step {statistics.median(times) * 1e3:.0f} ms "
          f"({B / statistics.median(times):.1f} meshes/s), steps {[round(t * 1e3) for t in times]}")

    # per part: forward of each module, measured with hooks (synchronous CPU)
    parts: dict[str, float] = {}

    def hook_pair(name):
        def pre(_m, _i):
            parts.setdefault(name, 0.0)
            parts[name] -= time.perf_counter()

        def post(_m, _i, _o):
            parts[name] += time.perf_counter()
        return pre, post

    handles = []
    for kind in ("encoders", "decoders"):
        for b, m in getattr(model, kind).items():
            pre, post = hook_pair(f"{kind[:-1]} {b}")
            handles += [m.register_forward_pre_hook(pre), m.register_forward_hook(post)]
    if model.linear is not None:
        for b, m in model.linear.items():
            for fn in ("enc", "dec"):
                pre, post = hook_pair(f"linear {fn} {b}")
                handles += [getattr(m, fn).register_forward_pre_hook(pre), getattr(m, fn).register_forward_hook(post)]
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            train_step(run, batch())
    for h in handles:
        h.remove()
    total = sum(e.self_cpu_time_total for e in prof.key_averages())
    print(f"forward time per step by module (hooks, 3 steps, under the profiler): "
          + ", ".join(f"{k} {v / 3 * 1e3:.0f} ms" for k, v in sorted(parts.items(), key=lambda kv: -kv[1])))
    print(f"self CPU time by operator (3 steps, {total / 3e3:.0f} ms per step):")
    for e in sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:18]:
        print(f"  {e.key:45s} {e.self_cpu_time_total / 3e3:8.1f} ms  {100 * e.self_cpu_time_total / total:5.1f} %  calls/step {e.count / 3:.0f}")
