"""``spectralmesh bench NAME --json FILE``: benchmarks that write a list of records and a table.

Each benchmark is a module ``spectralmesh.bench.<name>`` with ``add_arguments(parser)``,
``run(args) -> list[dict]`` (records as in :mod:`spectralmesh.bench.common`) and ``QUICK``: the
option values of its smallest run (``--quick``: small meshes, one or two repeats, tiny training;
a check that it runs, not a measurement). A module may also set ``ALL``: option values that
``bench all`` passes (e.g. the studio benchmark makes its own model when there is none).

Every benchmark is given the resolved thread count in ``args.threads`` (``--threads`` or the
cores this process may use) and the user's own request, or None, in ``args.threads_fixed``.
"""
from __future__ import annotations

import argparse
import importlib

from .options import positive_int

BENCH_MODULES = ["io", "spectral", "dr", "dr_options", "train", "metrics", "render", "datagen", "studio", "prepare"]


def _available() -> dict[str, object]:
    mods = {}
    for name in BENCH_MODULES:
        try:
            mods[name] = importlib.import_module(f"spectralmesh.bench.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"spectralmesh.bench.{name}":
                raise
    return mods


def apply_quick(mod, parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Set the module's ``QUICK`` values on ``args`` wherever the user kept the parser's default."""
    for key, value in getattr(mod, "QUICK", {}).items():
        if getattr(args, key) == parser.get_default(key):
            setattr(args, key, value)


def _records(mod, args) -> list[dict]:
    from threadpoolctl import threadpool_limits

    from ..bench.common import machine_info
    from ..train.distributed import SINGLE, cores_for_process

    args.threads_fixed = args.threads  # what the user asked for (None: share the cores like training does)
    threads = args.threads or cores_for_process(SINGLE)
    args.threads = threads  # every benchmark sees the count it runs with
    with threadpool_limits(limits=threads):
        import torch

        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            records = mod.run(args)
        finally:
            torch.set_num_threads(before)
    info = machine_info()
    for r in records:
        r.setdefault("machine", info.get("cpu", info["machine"]))
        r.setdefault("threads", threads)
        if getattr(args, "quick", False):
            r.setdefault("quick", True)
    return records


def _run(mod, parser, args) -> int:
    from ..bench.common import format_table, write_json

    if args.quick:
        apply_quick(mod, parser, args)
    records = _records(mod, args)
    print(format_table(records))
    if args.json:
        write_json(args.json, records)
        print(f"wrote {args.json}")
    return 0


def _common(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--json", help=f"write {what} records to this JSON file")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="BLAS/torch threads (default: the cores this process may use)")
    p.add_argument("--quick", action="store_true",
                   help="smallest settings (small meshes, 1-2 repeats, tiny training): checks that it runs, "
                        "the figures mean little")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark and write a table (and JSON records)")
    bsub = p.add_subparsers(dest="bench", metavar="NAME")
    mods = _available()
    for name, mod in mods.items():
        bp = bsub.add_parser(name, help=(mod.__doc__ or name).strip().splitlines()[0])
        _common(bp, "the")
        mod.add_arguments(bp)
        bp.set_defaults(func=lambda a, m=mod, bp=bp: _run(m, bp, a))

    def _all(a):
        from ..bench.common import format_table, write_json

        records = []
        for name, mod in mods.items():
            bp = bsub.choices[name]
            ns = bp.parse_args([])
            for key, value in getattr(mod, "ALL", {}).items():
                setattr(ns, key, value)
            ns.threads, ns.quick = a.threads, a.quick
            if a.quick:
                apply_quick(mod, bp, ns)
            print(f"## bench {name}", flush=True)
            recs = _records(mod, ns)
            print(format_table(recs), flush=True)
            records += [{"bench": name, **r} for r in recs]
        if a.json:
            write_json(a.json, records)
            print(f"wrote {a.json}")
        return 0

    ap = bsub.add_parser("all", help="run every benchmark with default settings (--quick: the smallest)")
    _common(ap, "every benchmark's")
    ap.set_defaults(func=_all)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
