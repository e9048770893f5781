"""Does ``torch.compile`` make one training step faster on this CPU? (issue 28, item 6)

Builds two identical runs of a preset on a prepared directory (``resolve_settings`` +
``build_run``, as ``spectralmesh train`` does), compiles the second's model with
``torch.compile`` (inductor: it writes and builds C++ with the system compiler), steps both on the
same batches with the same noise generator state, and prints the compile time, the median step of
each, and the largest difference of the losses and of the weights after the steps.

    python -m research.probes.compile_probe PREPARED [preset quick] [steps 6] [threads 2] [mode default]

Not a dependency of the package: this is an experiment; its figures are in BENCHMARKS.md.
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
mode = sys.argv[5] if len(sys.argv) > 5 else "default"

with tempfile.TemporaryDirectory() as tmp:
    runs = []
    for name in ("eager", "compiled"):
        st = resolve_settings(prep, Path(tmp) / name, preset=preset, device="cpu", precision="fp32")
        runs.append(build_run(st))
    eager, comp = runs
    comp.model.load_state_dict(eager.model.state_dict())
    for r in runs:
        r.model.train()
    comp.ddp = torch.compile(comp.model, mode=None if mode == "default" else mode)
    B = 16
    feats = eager.data.features["train"]
    g = torch.Generator().manual_seed(0)
    batches = [{b: t[torch.randint(0, eager.data.n("train"), (B,), generator=g)].float() for b, t in feats.items()}
               for _ in range(2 + steps)]

    def run_steps(r, label):
        r.generators["noise"].manual_seed(1)
        times, losses = [], []
        for i, x in enumerate(batches):
            t0 = time.perf_counter()
            out = train_step(r, x)
            times.append(time.perf_counter() - t0)
            losses.append(float(sum(d["loss"] for d in out.values())))
        print(f"{label}: first step {times[0]:.1f} s, second {times[1]:.1f} s, median of the last {steps} "
              f"{statistics.median(times[2:]) * 1e3:.0f} ms ({B / statistics.median(times[2:]):.1f} meshes/s)", flush=True)
        return times, losses

    te, le = run_steps(eager, "eager")
    tc, lc = run_steps(comp, f"torch.compile (mode {mode})")
    dl = max(abs(a - b) / max(abs(a), 1e-30) for a, b in zip(le, lc))
    pe, pc = dict(eager.model.named_parameters()), dict(comp.model.named_parameters())
    dw = max(float((pe[k] - pc[k]).abs().max() / pe[k].abs().max().clamp_min(1e-30)) for k in pe)
    print(f"speed-up {statistics.median(te[2:]) / statistics.median(tc[2:]):.2f}x; largest relative loss difference "
          f"{dl:.2e}, largest relative weight difference after {len(batches)} steps {dw:.2e}")
