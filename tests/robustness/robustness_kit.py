"""The bad-input runner shared by the robustness modules (importable as ``robustness_kit``).

A case is a function ``case(w) -> Case`` registered with :func:`case`; :func:`run` executes its
command line in-process and checks the contract of the brief:

- exit 0 with a correct result (``check``), or exit 2 with exactly one line
  ``spectralmesh: error: ...`` that holds every ``says`` substring (the file or option, the problem);
- no traceback;
- nothing outside ``--out`` changes: the case's scratch folder, **every shared input tree** (the good
  set, its prepared folder, model and cache) and the world's cache are hashed before and after.
  A cache may gain new entries on success (that is what it is for), never on failure, and no
  existing entry may change.

``docs/robustness.md`` is the table of every named case and what it said. ``test_case`` checks
each row against what the case says now; ``SPECTRALMESH_WRITE_DOCS=1 python -m pytest
tests/robustness -k test_case`` rewrites the table from the runs.
"""
from __future__ import annotations

import hashlib
import io
import os
import re
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from spectralmesh.cli import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "robustness.md"


@dataclass
class Case:
    argv: list[str]
    rc: int = 2
    says: tuple[str, ...] = ()  # substrings of the one error line (file or option and problem)
    out: Path | None = None  # the command's --out (may change); everything else must not
    check: Callable[[], None] | None = None  # extra assertions on success
    warns: tuple[str, ...] = ()  # substrings expected on stderr for rc 0
    module: str = ""  # the test module that registered the case (for the doc)


CASES: dict[str, Callable] = {}
MODULE_OF: dict[str, str] = {}


def case(fn):
    """Register a named case (its function name is the case's name in docs/robustness.md)."""
    if fn.__name__ in CASES:
        raise ValueError(f"two robustness cases named {fn.__name__}")
    CASES[fn.__name__] = fn
    MODULE_OF[fn.__name__] = fn.__module__
    return fn


def _digest_tree(root: Path, exclude: Path | None = None) -> dict[str, str]:
    out = {}
    if not root.exists():
        return out
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            if exclude is not None and (p == exclude or exclude in p.parents):
                continue
            out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def snapshot(w, exclude: Path | None = None, exclude_extra: Path | None = None) -> tuple[dict, dict]:
    """(inputs, caches): path -> sha256 of every file under the world and the shared good trees
    (except the case's --out and ``exclude_extra``), and separately of every cache folder."""
    roots = [w.root, *{Path(v).parent for v in w.good.values()}]  # the good set's root holds data, prep, model, cache
    caches = [w.root / "cache", Path(w.good["cache"])]
    inputs, cache = {}, {}
    for r in roots:
        for k, v in _digest_tree(r, exclude).items():
            p = Path(k)
            if exclude_extra is not None and p.is_relative_to(exclude_extra):
                continue
            if any(p.is_relative_to(c) for c in caches):
                cache[k] = v
            else:
                inputs[k] = v
    return inputs, cache


def _said(err: str, out: str, rc: int) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    if rc == 2:
        return lines[0] if lines else ""
    warn = [ln for ln in lines if "warning" in ln]
    if warn:
        return warn[0]
    outl = [ln for ln in out.strip().splitlines() if ln.strip()]
    return outl[-1] if outl else ""


def normalise(text: str, w) -> str:
    """What a case said, with its scratch folder as W, the good set as G, PIDs as N, wall times as
    T, cut at 150 chars."""
    text = text.replace(str(w.root), "W").replace(str(Path(w.good["data"]).parent), "G")
    text = re.sub(r"PID \d+", "PID N", text)
    text = re.sub(r"\bin \d+(\.\d+)? s\b", "in T s", text)  # wall times
    text = text.replace("|", "\\|")
    return text[:150]


@dataclass
class Outcome:
    rc: int
    said: str
    command: str


def run(w, c: Case, exclude_extra: Path | None = None) -> Outcome:
    """Run one case and assert the contract (see the module docstring)."""
    before, cache_before = snapshot(w, c.out, exclude_extra)
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        rc = main(list(c.argv))
    e = err.getvalue()
    assert "Traceback" not in e
    assert rc == c.rc, f"exit {rc}, expected {c.rc}: {e.strip() or out.getvalue().strip()}"
    after, cache_after = snapshot(w, c.out, exclude_extra)
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert not changed, f"files outside --out changed: {changed[:5]}"
    cache_changed = sorted(k for k in cache_before if cache_after.get(k) != cache_before[k])
    assert not cache_changed, f"cache entries changed or removed: {cache_changed[:5]}"
    if rc != 0:
        new = sorted(set(cache_after) - set(cache_before))
        assert not new, f"a failed command wrote to the cache: {new[:5]}"
    if rc == 2:
        lines = [ln for ln in e.strip().splitlines() if ln.startswith("spectralmesh: error:")]
        assert len(lines) == 1 and len(e.strip().splitlines()) == 1, e
        for s in c.says:
            assert s in lines[0], f"{s!r} not in: {lines[0]}"
    else:
        for s in c.warns:
            assert s in e + out.getvalue(), f"{s!r} not reported: {e}"
        if c.check is not None:
            c.check()
    return Outcome(rc, normalise(_said(e, out.getvalue(), rc), w), normalise(" ".join(c.argv[:2]), w))


# ----------------------------------------------------------------------------- the doc table

def doc_rows() -> dict[str, tuple[str, str, str]]:
    """name -> (command, exit, said) from docs/robustness.md."""
    rows = {}
    for line in DOC.read_text().splitlines():
        m = re.match(r"\| (\w+) \| `(.*?)` \| (\d+) \| (.*) \|$", line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3), m.group(4))
    return rows


OBSERVED: dict[str, Outcome] = {}


def run_case(w, name: str) -> None:
    """Run the named case, then check (or, with SPECTRALMESH_WRITE_DOCS=1, record) its doc row."""
    o = run(w, CASES[name](w))
    OBSERVED[name] = o
    if os.environ.get("SPECTRALMESH_WRITE_DOCS") != "1":
        row = doc_rows().get(name)
        assert row is not None, f"{name} has no row in docs/robustness.md (rewrite it: see robustness_kit)"
        assert row == (o.command, str(o.rc), o.said), f"docs/robustness.md row {row} != observed {o}"


HEADER = """# Bad input: the cases and what they do

Every named case of the robustness modules ({modules}), run in CI by `python -m pytest tests/robustness`.
`W` is the case's scratch folder, `G` the good set it starts from; each run hashes every input tree (the
scratch folder outside `--out`, the good set, its prepared folder and model, and the caches) before and
after, so a case that changes anything it should not fails. `test_case` checks every row below against
what the case says now; the table is written by
`SPECTRALMESH_WRITE_DOCS=1 python -m pytest tests/robustness -k test_case`.

The parametrised families of those modules (bad numbers for every option, corrupt or truncated files of
every kind, unsafe names in codes files, other units, NaN codes, ...) and `tests/robustness/test_faults.py`
(two trainings into one folder, kill -9 then resume, stale temporaries (this package's, and the
`.tmpXXXXXX` the safetensors library leaves when killed mid-write, cleared when a run takes its folder's
lock), `--debug` anywhere) run in CI beside them.

| case | command | exit | what it said |
|---|---|---|---|
"""


def write_doc() -> None:
    here = Path(__file__).parent
    with_cases = {f.stem for f in here.glob("test_*.py") if "\n@case\n" in f.read_text()}
    if not with_cases <= set(MODULE_OF.values()):
        raise RuntimeError(f"run every robustness module to write the doc (not run: {sorted(with_cases - set(MODULE_OF.values()))})")
    if set(OBSERVED) != set(CASES):
        missing = sorted(set(CASES) - set(OBSERVED))
        raise RuntimeError(f"run every case to write the doc (not run: {missing[:5]})")
    modules = ", ".join(f"`tests/robustness/{m}.py`" for m in sorted(set(MODULE_OF.values())))
    body = "".join(f"| {n} | `{o.command}` | {o.rc} | {o.said} |\n" for n, o in sorted(OBSERVED.items()))
    DOC.write_text(HEADER.format(modules=modules) + body)
