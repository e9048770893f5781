"""``spectralmesh bench NAME --json FILE``: benchmarks that write a list of records and a table.

Each benchmark is a module ``spectralmesh.bench.<name>`` with ``add_arguments(parser)``,
``run(args) -> list[dict]`` (records as in :mod:`spectralmesh.bench.common`) and ``QUICK``: the
option values of its smallest run (``--quick``: small meshes, one or two repeats, tiny training;
a check that it runs, not a measurement). A module may also set ``ALL``: option values that
``bench all`` passes (e.g. the studio benchmark makes its own model when there is none).

Every benchmark is given the resolved thread count in ``args.threads`` (``--threads`` or the
cores this process may use) and the user's own request, or None, in ``args.threads_fixed``.

``--json FILE`` is checked before the benchmark runs (:func:`json_output`): a folder, an existing
file without ``--overwrite``, or one of the files the benchmark reads (a module's ``INPUTS``: the
names of its options that give input files or folders, e.g. ``bench io --dataset``) is refused;
so are a module's other output files (``OUTPUTS``: ``bench datagen --figure``).
"""
from __future__ import annotations

import argparse
import importlib

from .options import add_overwrite, add_threads

BENCH_MODULES = ["io", "spectral", "dr", "dr_options", "train", "metrics", "render", "datagen", "anny", "studio", "prepare"]


def _available() -> dict[str, object]:
    mods = {}
    for name in BENCH_MODULES:
        try:
            mods[name] = importlib.import_module(f"spectralmesh.bench.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"spectralmesh.bench.{name}":
                raise
    return mods


def given_options(parser: argparse.ArgumentParser, argv) -> set[str]:
    """The destinations of the options named on the command line ``argv`` (``--x v`` or ``--x=v``),
    whatever their values: an option given at its default value is still given."""
    tokens = [str(t) for t in (argv or [])]
    out = set()
    for action in parser._actions:
        for opt in action.option_strings:
            if any(t == opt or t.startswith(opt + "=") for t in tokens):
                out.add(action.dest)
    return out


def apply_quick(mod, parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Set the module's ``QUICK`` values on ``args`` for every option the command line did not give
    (``args.argv``; an option given at its default value keeps it; without ``argv``, as for the
    namespaces ``bench all`` makes, every option still at its default takes the quick value)."""
    argv = getattr(args, "argv", None)
    given = given_options(parser, argv)
    for key, value in getattr(mod, "QUICK", {}).items():
        kept = key in given if argv is not None else getattr(args, key) != parser.get_default(key)
        if not kept:
            setattr(args, key, value)


def _input_files(mods, args) -> list:
    """The files the benchmarks ``mods`` read (their ``INPUTS`` options; a folder counts with the
    files in it): never the ``--json`` output."""
    from pathlib import Path

    out: list = []
    for mod in mods:
        for key in getattr(mod, "INPUTS", ()):
            given = getattr(args, key, None)
            if given is None:
                continue
            p = Path(given)
            out.append(p)
            if p.is_dir():
                out += [q for q in p.iterdir() if q.is_file()]
    return out


def json_output(args, mods) -> None:
    """Refuse ``--json`` (and a module's other output files, its ``OUTPUTS`` options, e.g. ``bench
    datagen --figure``) before any work: a folder, an existing file without ``--overwrite``, an input."""
    from ..io.files import output_file

    inputs = _input_files(mods, args)
    outputs = [("json", args.json)] + [(k, getattr(args, k, None)) for m in mods for k in getattr(m, "OUTPUTS", ())]
    import os

    seen: dict[str, str] = {}
    for key, path in outputs:
        if path:
            flag = "--" + key.replace("_", "-")
            output_file(path, overwrite=args.overwrite, option=flag, inputs=inputs)
            real = os.path.realpath(path)
            if real in seen:
                from ..errors import SpectralMeshError

                raise SpectralMeshError(f"{flag} {path}: the same file as {seen[real]}; give each output its own file")
            seen[real] = f"{flag} {path}"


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
    json_output(args, [mod])
    records = _records(mod, args)
    print(format_table(records))
    if args.json:
        write_json(args.json, records)
        print(f"wrote {args.json}")
    return 0


def _common(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--json", help=f"write {what} records to this JSON file")
    add_threads(p, "BLAS/torch threads (default: the cores this process may use)")
    p.add_argument("--quick", action="store_true",
                   help="smallest settings (small meshes, 1-2 repeats, tiny training): checks that it runs, "
                        "the figures mean little")
    add_overwrite(p)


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

        json_output(a, [])  # bench all runs every benchmark with its defaults (no input options)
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
