"""Command-line interface: thin over the Python API.

Each command lives in ``spectralmesh.cli.<module>`` with ``register(subparsers)``; handlers
return an exit code. Bad input (:class:`spectralmesh.errors.SpectralMeshError`, bad option
values, missing or unreadable files) ends with one line on stderr naming the file or option and
the problem, exit code 2; ``--debug`` (anywhere on the command line) shows the traceback. An
unexpected internal error is one line too, exit code 1, with the hint to rerun with ``--debug``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import SpectralMeshError
from .options import OneLineParser

COMMAND_MODULES = ["data", "spectrum", "prepare", "train", "apps", "export", "evaluate", "pose", "bench", "demo", "studio"]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="spectralmesh",
        description="Multi-frequency parametric models of registered 3D meshes (Deep Spectral Meshes).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors (accepted anywhere)")
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"spectralmesh {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as e:  # a command module not present in this build
            if e.name == f"{__name__}.{name}":
                continue
            raise
        mod.register(sub)
    return parser


def _one_line(e: BaseException) -> str:
    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    if isinstance(e, OSError):
        msg = e.strerror or msg
        if e.filename and str(e.filename) not in msg:
            msg = f"{e.filename}: {msg}"
    return msg


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    debug = "--debug" in argv[:cut]
    argv = [a for i, a in enumerate(argv) if not (i < cut and a == "--debug")]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # a bad option (one line already printed): return, do not exit
        if e.code == 2:
            return 2
        raise
    args.debug = debug
    args.argv = argv
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("spectralmesh: interrupted", file=sys.stderr)
        return 130
    except (SpectralMeshError, OSError) as e:
        if debug:
            raise
        print(f"spectralmesh: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug, not bad input: still one line, and how to see more
        if debug:
            raise
        print(f"spectralmesh: internal error: {type(e).__name__}: {_one_line(e)} (rerun with --debug for the "
              "traceback and please report it)", file=sys.stderr)
        return 1
