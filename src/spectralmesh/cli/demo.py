"""``spectralmesh demo``: the main job (dataset -> prepare -> train γ=1, γ=0.4 -> report)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..spectral.bands import DEFAULT_K
from .options import nonneg_int, positive_int


def _demo(args) -> int:
    from ..workflows.demo import DemoConfig, run_demo

    cfg = DemoConfig(out=Path(args.out), n=args.n, data=args.data, seed=args.seed, k=args.k, preset=args.preset,
                     epochs=args.epochs, src=args.src, device=args.device, progress=not args.quiet)
    report = run_demo(cfg)
    print(f"report: {report}")
    print(f"explore a model in the browser:  spectralmesh studio --model {cfg.out / 'model_gamma1'}   "
          "(then open http://127.0.0.1:8080)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: 300 multi-frequency ICT heads -> prepare -> train -> report.html")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--data", default="ict-multi", choices=["ict-multi", "ict"],
                   help="ict-multi: identity + expressions + wrinkles (default); ict: identities only")
    from ..train.presets import PRESETS

    p.add_argument("--n", type=positive_int, default=300)
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--k", type=positive_int, default=DEFAULT_K)
    p.add_argument("--preset", default="quick", choices=sorted(PRESETS))
    p.add_argument("--epochs", type=nonneg_int, default=None, help="override the preset's epochs")
    p.add_argument("--src", default=None, help="ICT-FaceKit folder (default: $SPECTRALMESH_ICT or ../shared/ict-facekit)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_demo)
