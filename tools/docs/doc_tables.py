"""The measured tables of README.md and docs/evaluation.md, written from committed results files.

Every such table sits in a generated block::

    <!-- table SOURCE KIND [OPTION ...] -->
    Written by `python -m tools.docs.doc_tables write` from `docs/evaluation/ict150/results.json`.

    | method | test L1 x1e-3 | ... |
    <!-- /table -->

SOURCE is a folder relative to the repository root (``docs/evaluation/ict150``), or several as
``ALIAS=FOLDER,ALIAS=FOLDER`` (a table comparing two evaluations). KIND says what is tabled:

``metrics``
    one row per variant of ``evaluate``'s ``results.json`` (and, for the Table 2 columns, its
    ``report.md``). Options: ``rows=[ALIAS:]VARIANT,...`` (default: every variant of the single
    source), ``cols=[ALIAS:]KEY,...`` (the keys of :data:`COLUMNS`), ``label=method|model`` (the
    first column: the variant's label in ``results.json``, or its name in the applications' tables),
    ``first=WORD`` (the first column's heading) and ``best`` (bold the lowest value of each error
    column among the networks, i.e. every row but ``pca64``).
``ablation``
    the detail ablation's table (:func:`research.ablation_results.table`) of the
    configurations ``names=a,b,...`` (default: all) found as ``SOURCE/<name>.json``.
``ablation-bands``
    its per-band L1 table (:func:`research.ablation_results.band_table`), ``names=...``.
``bands``
    the band study of ``evaluate --ks/--bands`` (:func:`bands_table`)
    from ``SOURCE/results.json`` (``SOURCE`` may be ``a,b``: the rows of both): ``part=quality`` (L1 / DAME* / tau per band set) or ``part=swaps``
    (the band-swap shares against the generator's factors); ``presets=a,b`` keeps those rows.
``learning-curve``
    the learning curve of issue 27 (:func:`research.learning_curve.table`): every
    ``SOURCE/n<N>_<config>.json``, one row per configuration and training-set size.
``learning-curve-epochs``
    the networks' validation L1 per epoch against their start, from the same files
    (:func:`~research.learning_curve.epochs_table`); ``configs=a,b`` keeps those.
``detail-oracle``, ``band-hybrid``
    the probes of issue 27 (:func:`research.learning_curve.oracle_table`,
    :func:`~research.learning_curve.hybrid_table`): ``SOURCE/oracle_*.json``;
    ``SOURCE/hybrid_n<N>_*.json`` beside the closed form ``SOURCE/../n<N>_pca.json``.
``choose-k``
    the k criteria measured by :func:`research.choose_k.measure`, from every
    ``SOURCE/results*.json`` (:func:`~research.choose_k.doc_table`), ``part=criteria``
    (the k each chose) or ``part=sweep`` (the validated sweeps' scores per k).
``demo-timings``
    the README's measured ``make demo`` (:func:`demo_timings_table`; SOURCE: a JSON file of its
    set-up, wall time and the demo's ``timings.json``).

``anny-dofs``
    the degrees of freedom of an articulated part (SOURCE: ``hand``, ``body`` or ``head``) as
    :data:`spectralmesh.data.poses.PARTS` defines them, and ``anny-creases`` its creases.
``anny-energy``
    the band figures of ``spectralmesh bench anny`` (SOURCE: its JSON file): the share of the
    creases' and pores' energy above each k and their share of the high band, per part.
``crease-view``
    the studio's pose heat maps as a finger bends (SOURCE: ``tools/docs/anny_crease_view.py``'s JSON).
``bend-curve``
    networks against closed forms on posed hands by code size (:func:`research.bend_curve.table`):
    every ``SOURCE/n<N>_<config>.json``.
``crease-views``
    one row per ``SOURCE/*.json`` of ``tools/docs/anny_crease_view.py --no-figure``: the studio's
    fine-band crease view of each pose map's synthesis as the index finger curls.

``pose-maps``
    the scores of ``spectralmesh pose fit`` for every ``SOURCE/*.json`` (a copy of a pose map's
    ``pose_map.json``): synthesis, ceiling and floor on the test split, the code the pose explains.

Each kind is one writer registered with :func:`table_kind` (:data:`KINDS`).

``write`` rewrites every block from its source; ``check`` (and tools/docs/tests/test_doc_tables.py)
fails when a block differs from what ``write`` would write. Nothing here trains or scores: a table
is only ever as new as the committed results it is written from.

    python -m tools.docs.doc_tables write            # README.md and docs/evaluation.md
    python -m tools.docs.doc_tables check
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Callable

from spectralmesh.errors import SpectralMeshError

#: the command named in every generated block
COMMAND = "python -m tools.docs.doc_tables write"
#: the files whose tables are generated (relative to the repository root)
DOCS = ("README.md", "docs/evaluation.md", "docs/data_anny.md")
BLOCK = re.compile(r"<!-- table (?P<source>\S+) (?P<kind>\S+)(?P<options>(?: \S+)*) -->\n(?P<body>.*?)<!-- /table -->",
                   flags=re.S)

#: column key -> (heading, where the value is). ``SPLIT.METRIC``: results.json's variants; ``swap.*``,
#: ``truth.*``, ``recA.*``, ``tau``, ``leak_*``: applications.band_swap; ``share_*``, ``rms_*``:
#: applications.disentanglement; ``samples.*``: applications.diversity; ``params``, ``s_epoch``:
#: the variant's entry in results.json when it has them, else the Table 2 of report.md.
_METRIC = {"l1": "l1_x1e3", "dame": "dame_x1e2", "dihedral": "dihedral_x1e2"}
COLUMNS = {
    **{f"{s}.{k}": f"{s} {{{m}}}" for s in ("train", "val", "test") for k, m in _METRIC.items()},
    **{f"swap.{k}": f"swap {{{m}}}" for k, m in _METRIC.items()},
    **{f"truth.{k}": f"rec. of the true swap {{{m}}}" for k, m in _METRIC.items()},
    "recA.l1": "rec. of A {l1_x1e3}",
    "tau": "detail transferred τ",
    "leak_hl": "leak high→low",
    "leak_lh": "leak low→high",
    "share_high": "high-code edit: share in the low band",
    "share_low": "low-code edit: share in the high band",
    "rms_high": "high-code edit: RMS change (cube)",
    "rms_low": "low-code edit: RMS change (cube)",
    "samples.data": "data: L1 from the mean head",
    "samples.fitted": "samples (fitted Gaussian)",
    "samples.prior": "samples (N(0, I))",
    "params": "parameters",
    "s_epoch": "s / epoch",
    "source": "evaluation",
}


def _heading(key: str) -> str:
    from spectralmesh.metrics.scoring import METRICS, heading

    return COLUMNS[key].format(**{m: heading(m, markdown=True) for m in METRICS})


class _Source:
    """One evaluation folder: its results.json (and, read on demand, its report.md)."""

    def __init__(self, root: Path, rel: str):
        self.rel = rel.rstrip("/")
        self.dir = root / self.rel
        self.results = self.dir / "results.json"
        if not self.results.is_file():
            raise SpectralMeshError(f"{self.rel}: no results.json")
        try:
            self.doc = json.loads(self.results.read_text())
        except (OSError, ValueError) as e:
            raise SpectralMeshError(f"{self.rel}/results.json: not readable JSON ({e})") from e
        self.used_report = False
        self._arch = None

    def variant(self, v: str) -> dict:
        try:
            return self.doc["variants"][v]
        except KeyError:
            raise SpectralMeshError(f"{self.rel}/results.json: no variant {v!r} "
                                    f"(it has {', '.join(self.doc.get('variants', {}))})") from None

    def app(self, part: str, v: str) -> dict:
        from spectralmesh.workflows.evaluate import APP_LABELS

        try:
            return self.doc["applications"][part][APP_LABELS[v]]
        except KeyError:
            raise SpectralMeshError(f"{self.rel}/results.json: no applications.{part} of {v!r}") from None

    def architecture_cell(self, v: str, key: str) -> str:
        """``params`` / ``s_epoch`` of variant ``v``: from results.json when it holds them (fields
        ``parameters`` / ``seconds_per_epoch``), else from report.md's Table 2, whose rows are the
        variants in :func:`~spectralmesh.workflows.evaluate_report._table2_md`'s order (each row's
        train L1 is checked against results.json)."""
        d = self.variant(v)
        field = {"params": "parameters", "s_epoch": "seconds_per_epoch"}[key]
        if d.get(field) is not None:
            return f"{d[field]:,}" if key == "params" else f"{d[field]:.1f}"
        if self._arch is None:
            self._arch = self._report_table2()
        if v not in self._arch:
            raise SpectralMeshError(f"{self.rel}/report.md: Table 2 has no row of {v!r}")
        self.used_report = True
        return self._arch[v][key]

    def _report_table2(self) -> dict:
        from spectralmesh.workflows.evaluate_report import ARCHS

        path = self.dir / "report.md"
        rows = markdown_tables(path.read_text() if path.is_file() else "", "## Table 2")
        if not rows:
            raise SpectralMeshError(f"{self.rel}/report.md: no Table 2 (parameters, s / epoch)")
        head, *body = rows[0]
        order = [v for v in ("ours", "euclidean") + ARCHS if v in self.doc["variants"]]
        if len(body) != len(order):
            raise SpectralMeshError(f"{self.rel}/report.md: Table 2 has {len(body)} rows, results.json "
                                    f"{len(order)} of its variants")
        col = {h: i for i, h in enumerate(head)}
        out = {}
        for v, r in zip(order, body):
            want = f"{self.variant(v)['train']['l1_x1e3']:.3f}"
            if r[col["train L1 x1e-3"]] != want:
                raise SpectralMeshError(f"{self.rel}/report.md: Table 2's row {r[0]!r} does not match results.json "
                                        f"({v}: train L1 {want})")
            out[v] = {"params": r[col["parameters"]], "s_epoch": r[col["s / epoch"]]}
        return out


def markdown_tables(text: str, after: str | None = None) -> list[list[list[str]]]:
    """The markdown tables of ``text`` (each a list of rows of cells, the separator row dropped);
    with ``after``, only those of the section whose heading line starts with it."""
    if after is not None:
        i = text.find("\n" + after)
        if i < 0:
            return []
        j = text.find("\n## ", i + 1)
        text = text[i:j if j >= 0 else None]
    tables, cur = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cur.append(line)
            continue
        if len(cur) >= 2 and _SEPARATOR.match(cur[1]):
            tables.append([_cells(r) for r in cur[:1] + cur[2:]])
        cur = []
    return tables


_SEPARATOR = re.compile(r"^\|(\s*:?-+:?\s*\|)+\s*$")


def _cells(row: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[1:-1]]


def _value(src: _Source, v: str, key: str, alias: str) -> str:
    from spectralmesh.workflows.evaluate_report import _fmt

    if key == "source":
        return alias or src.rel
    if key in ("params", "s_epoch"):
        return src.architecture_cell(v, key)
    head, _, tail = key.partition(".")
    if head in ("train", "val", "test"):
        return f"{src.variant(v)[head][_METRIC[tail]]:.3f}"
    if head in ("swap", "truth", "recA"):
        part = {"swap": "swap", "truth": "reconstruct_truth", "recA": "reconstruct_A"}[head]
        return f"{src.app('band_swap', v)[part][_METRIC[tail]]:.3f}"
    if key in ("tau", "leak_hl", "leak_lh"):
        field = {"tau": "detail_transferred", "leak_hl": "leak_high_to_low", "leak_lh": "leak_low_to_high"}[key]
        x = src.app("band_swap", v).get(field)
        return "—" if x is None else _fmt(float(x))
    if key.startswith(("share_", "rms_")):
        what, band = key.split("_")
        d = src.app("disentanglement", v)[band]
        return _fmt(float(d["leak_mean"] if what == "share" else d["rms_change"]))
    if head == "samples":
        return f"{src.app('diversity', v)[tail]:.3f}"
    raise SpectralMeshError(f"cols: unknown column {key!r} (choose from {', '.join(COLUMNS)})")


def metrics_table(sources: dict[str, _Source], rows: list[str] | None, cols: list[str], label: str = "method",
                  first: str | None = None, best: bool = False) -> str:
    """The markdown table of ``rows`` (``[ALIAS:]VARIANT``) by ``cols`` (``[ALIAS:]KEY``), values as
    evaluate's report prints them (:func:`~spectralmesh.workflows.evaluate_report._table`)."""
    from spectralmesh.workflows.evaluate import APP_LABELS
    from spectralmesh.workflows.evaluate_report import _table

    if not cols:
        raise SpectralMeshError("cols: no columns")
    default = next(iter(sources)) if len(sources) == 1 else None

    def split(spec: str) -> tuple[str, str]:
        alias, _, name = spec.rpartition(":")
        alias = alias or default
        if alias not in sources:
            raise SpectralMeshError(f"{spec!r}: name the results with ALIAS: (one of {', '.join(sources)})")
        return alias, name

    if rows is None:
        if default is None:
            raise SpectralMeshError("rows: needed when a table has several sources")
        rows = list(sources[default].doc.get("variants", {}))
    # a column names its results with ALIAS: (a comparison of two evaluations) or reads the row's
    keys = [split(spec) if ":" in spec else (None, spec) for spec in cols]
    for _, key in keys:
        if key not in COLUMNS:
            raise SpectralMeshError(f"cols: unknown column {key!r} (choose from {', '.join(COLUMNS)})")
    header = [first or ("model" if label == "model" else "method")]
    header += [(f"{a}: " if a is not None else "") + _heading(key) for a, key in keys]
    body, nets = [], []
    for spec in rows:
        alias, v = split(spec)
        src = sources[alias]
        name = APP_LABELS.get(v, v) if label == "model" else src.variant(v)["label"]
        body.append([name] + [_value(sources[a or alias], v, key, a or alias) for a, key in keys])
        nets.append(v != "pca64")
    if best:
        for j, (_, key) in enumerate(keys, start=1):
            if key.partition(".")[0] not in ("train", "val", "test"):
                continue
            vals = [float(r[j]) for r, net in zip(body, nets) if net]
            for r, net in zip(body, nets):
                if net and vals and float(r[j]) == min(vals):
                    r[j] = f"**{r[j]}**"
    return _table(body, header) + "\n"


def _options(text: str) -> dict[str, str | bool]:
    out: dict[str, str | bool] = {}
    for tok in text.split():
        k, eq, v = tok.partition("=")
        out[k] = v if eq else True
    return out


#: table kind -> (the options it accepts, its writer ``fn(root, source, opts) -> (table, [source files])``)
KINDS: dict[str, tuple[frozenset[str], Callable[[Path, str, dict], tuple[str, list[str]]]]] = {}


def table_kind(name: str, options: tuple[str, ...] = ()):
    """Register the writer of one table kind (a second writer under a taken name is an error)."""
    def deco(fn):
        if name in KINDS:
            raise ValueError(f"table kind {name!r} is registered twice")
        KINDS[name] = (frozenset(options), fn)
        return fn

    return deco


def render(root: str | Path, source: str, kind: str, options: str = "") -> str:
    """The body of one generated block: the line naming its command and sources, then the table."""
    opts = _options(options)
    if kind not in KINDS:
        raise SpectralMeshError(f"unknown table kind {kind!r} (choose from {', '.join(KINDS)})")
    allowed, fn = KINDS[kind]
    bad = set(opts) - allowed
    if bad:
        raise SpectralMeshError(f"{kind}: unknown option(s) {', '.join(sorted(bad))} "
                                f"(choose from {', '.join(sorted(allowed))})")
    text, files = fn(Path(root), source, opts)
    return f"Written by `{COMMAND}` from {' and '.join(files)}.\n\n{text}"


@table_kind("metrics", ("rows", "cols", "label", "first", "best"))
def _metrics_kind(root, source, opts):
    pairs = [p.partition("=") for p in source.split(",")]
    sources = {(a if eq else ""): _Source(root, p if eq else a) for a, eq, p in pairs}
    lst = lambda k: None if k not in opts else str(opts[k]).split(",")  # noqa: E731
    label = opts.get("label", "method")
    if label not in ("method", "model"):
        raise SpectralMeshError(f"label: {label!r} is not method or model")
    text = metrics_table(sources, lst("rows"), lst("cols") or [], label=str(label),
                         first=opts.get("first") or None, best=bool(opts.get("best")))
    return text, [f"`{s.rel}/results.json`" + (f" (parameters, s / epoch: `{s.rel}/report.md`)" if s.used_report else "")
                  for s in sources.values()]


def _ablation_kind(kind, root, source, opts):
    from research import ablation_results as ablation

    folder = root / source
    names = opts.get("names", "all")
    names = None if names in ("all", True) else str(names).split(",")
    present = names or [n for n in ablation.CONFIGS if (folder / f"{n}.json").is_file()]
    if not present:
        raise SpectralMeshError(f"{source}: no results of the ablation's configurations")
    missing = [n for n in present if not (folder / f"{n}.json").is_file()]
    if missing:
        raise SpectralMeshError(f"{source}: no {', '.join(f'{n}.json' for n in missing)}")
    if kind == "ablation-bands" and names is None:
        raise SpectralMeshError("ablation-bands: needs names=...")
    text = ablation.table(folder, present) if kind == "ablation" else ablation.band_table(folder, present)
    return text, [f"`{source.rstrip('/')}/{{{','.join(present)}}}.json`"]


table_kind("ablation", ("names",))(lambda root, source, opts: _ablation_kind("ablation", root, source, opts))
table_kind("ablation-bands", ("names",))(lambda root, source, opts: _ablation_kind("ablation-bands", root, source, opts))


@table_kind("bands", ("part", "presets"))
def _bands_kind(root, source, opts):
    presets = None if "presets" not in opts else str(opts["presets"]).split(",")
    parts = source.split(",")
    return (bands_table([root / p for p in parts], str(opts.get("part", "quality")), presets),
            [f"`{p.rstrip('/')}/results.json`" for p in parts])


@table_kind("learning-curve")
def _lc_kind(root, source, opts):
    from research.learning_curve import table as lc_table

    return lc_table(root / source), [f"`{source.rstrip('/')}/n*_*.json`"]


@table_kind("detail-oracle")
def _oracle_kind(root, source, opts):
    from research.learning_curve import oracle_table

    return oracle_table(root / source), [f"`{source.rstrip('/')}/oracle_*.json`"]


@table_kind("learning-curve-epochs", ("configs",))
def _epochs_kind(root, source, opts):
    from research.learning_curve import epochs_table

    return (epochs_table(root / source, None if "configs" not in opts else str(opts["configs"]).split(",")),
            [f"`{source.rstrip('/')}/n*_*.json`"])


@table_kind("band-hybrid")
def _hybrid_kind(root, source, opts):
    from research.learning_curve import hybrid_table

    return (hybrid_table(root / source),
            [f"`{source.rstrip('/')}/hybrid_n*_*.json`", "the closed form's `n<N>_pca.json` one folder up"])


@table_kind("demo-timings")
def _demo_timings_kind(root, source, opts):
    return demo_timings_table(root / source), [f"`{source}`"]


@table_kind("anny-dofs")
def _anny_dofs_kind(root, source, opts):
    return anny_dof_table(source), [f"`spectralmesh.data.poses.PARTS[{source!r}]`"]


@table_kind("anny-creases")
def _anny_creases_kind(root, source, opts):
    return anny_crease_table(source), [f"`spectralmesh.data.poses.PARTS[{source!r}]`"]


@table_kind("anny-energy")
def _anny_energy_kind(root, source, opts):
    return anny_energy_table(root / source), [f"`{source}`"]


@table_kind("crease-view")
def _crease_view_kind(root, source, opts):
    return crease_view_table(json.loads((root / source).read_text())), [f"`{source}`"]


@table_kind("crease-views")
def _crease_views_kind(root, source, opts):
    return crease_views_table(root / source), [f"`{source.rstrip('/')}/*.json`"]


@table_kind("pose-maps")
def _pose_maps_kind(root, source, opts):
    return pose_map_table(root / source), [f"`{source.rstrip('/')}/*.json`"]


@table_kind("bend-curve")
def _bend_curve_kind(root, source, opts):
    from research.bend_curve import table as bend_table

    return bend_table(root / source), [f"`{source.rstrip('/')}/n*_*.json`"]


@table_kind("choose-k", ("part",))
def _choose_k_kind(root, source, opts):
    from research.choose_k import doc_table

    return doc_table(root / source, str(opts.get("part", "criteria"))), [f"`{source.rstrip('/')}/results*.json`"]


def _md(header: list[str], rows: list[list]) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                     + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]) + "\n"


def bands_table(folder: Path | list[Path], part: str = "quality", presets: list[str] | None = None) -> str:
    """The band study's tables (``evaluate --ks/--bands``, :mod:`spectralmesh.workflows.band_study`) from
    committed ``results.json`` files (one folder, or several whose rows are put together):
    ``part=quality`` (one row per band set and preset: code size, test L1 / DAME* / |Δθ|, tau, the
    oracle's detail share, training seconds) or ``part=swaps`` (the band-swap shares per band, model
    and oracle)."""
    from spectralmesh.io.files import read_json
    from spectralmesh.metrics.scoring import METRICS, heading
    from spectralmesh.workflows.band_study import _f, _swap_cells, _swap_header

    folders = [Path(folder)] if isinstance(folder, (str, Path)) else [Path(f) for f in folder]
    rows, presets_seen, multi = [], [], True
    for f in folders:
        path = f / "results.json"
        if not path.is_file():
            raise SpectralMeshError(f"{path}: no band-study results")
        summary = read_json(path, "band-study results")
        multi = multi and summary["multi_frequency"]
        presets_seen += [p for p in summary["presets"] if p not in presets_seen]
        rows += [r for r in summary["rows"] if presets is None or r["preset"] in presets]
    rows.sort(key=lambda r: (presets_seen.index(r["preset"]), len(r["band_set"]), r["band_set"],
                             sum(r["code_sizes"].values())))
    if part == "quality":
        out = ["| band set | bands | code size | preset | "
               + "".join(f"test {heading(m, markdown=True)} | " for m in METRICS) +
               "τ (high → detail) | oracle: detail share of the high band | train s |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            t, sw = r["test"], r.get("swap") or {}
            oracle = (sw.get("oracle_share") or {}).get("high", {}).get("detail")
            code = " + ".join(str(r["code_sizes"][b]) for b in r["bands"])
            out.append(f"| {','.join(map(str, r['band_set']))} | {', '.join(r['bands'])} | {code} | {r['preset']} | "
                       f"{t['l1_x1e3']:.3f} | {t['dame_x1e2']:.3f} | {t['dihedral_x1e2']:.3f} | "
                       f"{_f(r.get('tau_detail'))} | {_f(oracle)} | {r['train_seconds']:.0f} |")
        return "\n".join(out) + "\n"
    if part == "swaps":
        if not multi:
            raise SpectralMeshError(f"{folders[0]}: no band swaps (not an ict-multi data set)")
        out = _swap_header(rows[0]["swap"]["groups"], "band set | code size | preset | band swapped", 4)
        for r in rows:
            m = r["swap"]
            code = " + ".join(str(r["code_sizes"][b]) for b in r["bands"])
            for b in m["bands"]:
                out.append(f"| {','.join(map(str, r['band_set']))} | {code} | {r['preset']} | {b} | " + _swap_cells(m, b))
        return "\n".join(out) + "\n"
    raise SpectralMeshError(f"bands: part={part!r} is not quality or swaps")


def demo_timings_table(path: str | Path) -> str:
    """The markdown table of a measured ``make demo`` (README): ``path`` is a JSON file with
    ``wall_s`` (the whole command, set-up included), ``setup_s`` (creating .venv and installing)
    and ``steps`` (the demo's own ``timings.json``, :func:`spectralmesh.workflows.demo.run_demo`:
    seconds per step, ``first result`` and ``total`` since the demo started)."""
    from spectralmesh.io.files import read_json

    doc = read_json(path)
    try:
        wall, setup, steps = float(doc["wall_s"]), float(doc["setup_s"]), dict(doc["steps"])
        first = setup + float(steps["first result"])
    except (KeyError, TypeError, ValueError) as e:
        raise SpectralMeshError(f"{path}: not a demo timings file ({e})") from None
    rows = [("set-up (.venv, install)", setup)]
    rows += [(k, float(v)) for k, v in steps.items() if k not in ("total", "first result")]
    rows += [("**first result** (closed-form model, its report and the studio command), since the start", first),
             ("**whole `make demo`**", wall)]
    lines = ["| step | seconds | minutes |", "|---|---|---|"]
    lines += [f"| {k} | {v:.1f} | {v / 60:.1f} |" for k, v in rows]
    return "\n".join(lines) + "\n"


def anny_dof_table(part: str) -> str:
    from spectralmesh.data.poses import part_spec

    spec = part_spec(part)
    rows = [[f"`{d.bone}`", d.motion, d.axis, f"{d.sign:+d}", f"{d.lo:g}", f"{d.hi:g}", d.group,
             "yes" if d.coupled else "no"] for d in spec.dofs]
    return _md(["bone", "motion", "axis (bone's rest frame)", "sign", "from (deg)", "to (deg)", "group",
                "coupled (shares the group's curl)"], rows)


def anny_crease_table(part: str) -> str:
    from spectralmesh.data.poses import part_spec

    spec = part_spec(part)
    rows = [[c.name, f"`{c.bone}`", f"`{c.dof}`", c.side, f"{1e3 * c.depth:g}", f"{1e3 * c.sigma:g}",
             "one groove" if c.wavelength == 0 else f"folds, {1e3 * c.wavelength:g} mm", f"{1e3 * c.offset:g}"]
            for c in spec.creases]
    return _md(["crease", "at the head of", "driven by", "side", "depth at full drive (mm)", "window sigma (mm)",
                "profile", "offset along the bone (mm)"], rows)


def crease_view_table(d: dict) -> str:
    """The studio's pose heat maps as a finger bends (``tools/docs/anny_crease_view.py``'s JSON): per
    mesh and curl, the plain change over the finger, then for the views beyond skinning and its
    fine band the mean heat on the crease, its 95th percentile elsewhere and r with the true change."""
    def r(x):
        return "-" if x is None else f"{x:.2f}"

    rows = []
    for mesh in ("synthesis", "ceiling", "truth"):
        for curl, v in d[mesh].items():
            if float(curl) == 0:
                continue
            b, f = v["beyond"], v["fine"]
            rows.append([mesh, curl, f"{d['true_crease_change_mm'][curl]:.2f}", f"{v['plain']['mean_index_mm']:.1f}",
                         f"{b['crease_mm']:.2f}", f"{b['elsewhere_p95_mm']:.2f}", r(b["r"]),
                         f"{f['crease_mm']:.2f}", f"{f['elsewhere_p95_mm']:.2f}", r(f["r"])])
    return _md(["mesh", "index curl", "deepest true crease change (mm)", "against the rest pose: mean over the finger (mm)",
                "beyond skinning: on the creases (mm)", "elsewhere, p95 (mm)", "r",
                "fine band: on the creases (mm)", "elsewhere, p95 (mm)", "r"], rows)


def crease_views_table(folder: Path) -> str:
    """One row per ``tools/docs/anny_crease_view.py --no-figure`` JSON in ``folder`` (each with its
    ``pose_map`` record): the fine-band view of the synthesis at each curl (mean heat on the
    creases / 95th percentile elsewhere, mm; r) and the ceiling's r at the full curl."""
    files = sorted(Path(folder).glob("*.json"))
    if not files:
        raise SpectralMeshError(f"{folder}: no crease-view results (*.json)")
    rows = []
    for p in files:
        d = json.loads(p.read_text())
        pm = d["pose_map"]
        code = f"{pm['code']['low']} + {pm['code']['high']}"
        cells = []
        for t in ("0.33", "0.66", "1"):
            f = d["synthesis"][t]["fine"]
            cells.append(f"{f['crease_mm']:.2f} / {f['elsewhere_p95_mm']:.2f}, r {f['r']:.2f}")
        rows.append([pm["frame"], code, f"{pm['kind']}, {pm['features']}", pm["train_meshes"], *cells,
                     f"{d['ceiling']['1']['fine']['r']:.2f}"])
    rows.sort(key=lambda r: (r[0] == "fixed", r[1], r[2]))
    return _md(["frame", "code (low + high)", "pose map, features", "train meshes",
                "synthesis, fine view at curl 0.33: crease / elsewhere p95 (mm), r", "at curl 0.66", "at curl 1",
                "ceiling's r at curl 1"], rows)


def anny_energy_table(path: Path) -> str:
    doc = json.loads(Path(path).read_text())
    recs = doc["records"] if isinstance(doc, dict) else doc
    rows = [[r["method"].replace("anny ", ""), r["vertices"], r["k"], f"{r['crease_share_above_k']:.3f}",
             f"{r['pore_share_above_k']:.3f}", f"{r['high_share_of_total']:.5f}", f"{r['crease_share_of_high']:.5f}",
             f"{r['pore_share_of_high']:.5f}"] for r in recs if r.get("task") == "band energy"]
    return _md(["part", "vertices", "k", "creases: energy above k", "pores: energy above k",
                "high band: share of all deformation", "creases: share of the high band",
                "pores: share of the high band"], rows)


def pose_map_table(folder: Path) -> str:
    rows = []
    files = sorted(Path(folder).glob("*.json"), key=lambda p: (json.loads(p.read_text())["splits"]["train"],
                                                               json.loads(p.read_text()).get("frame", "rigid") == "fixed", p.name))
    if not files:
        raise SpectralMeshError(f"{folder}: no pose-map results (*.json)")
    for p in files:
        d = json.loads(p.read_text())
        s = d["scores"]
        cell = lambda r: [f"{s[r]['l1_x1e3']:.2f}", f"{s[r]['dame_x1e2']:.3f}", f"{s[r]['crease_share_high']:.3f}"]  # noqa: E731
        code = " + ".join(str(d["code_sizes"][b]) for b in sorted(d["code_sizes"], key=lambda b: b != "low"))
        rows.append([d["part"], d["splits"]["train"], d.get("frame", "rigid"), code,
                     d["kind"] + ("" if d["kind"] == "ridge" else f", seed {d['seed']}") + f", {d.get('feature_set', 'local')}",
                     *cell("synthesis"), *cell("ceiling"), *cell("floor"),
                     f"{s['code_r2']['low']:.3f}", f"{s['code_r2']['high']:.3f}", f"{d['fit_seconds']:.1f}"])
    return _md(["part", "train meshes", "frame", "code (low + high)", "pose map, features", "synthesis L1 x1e-3",
                "synthesis DAME* x1e-2",
                "synthesis crease share (high band)", "ceiling L1", "ceiling DAME*", "ceiling crease share",
                "floor L1", "floor DAME*", "floor crease share", "low code R²", "high code R²", "fit s"], rows)


def _rewrite(root: Path, doc: Path, only: Path | None = None) -> tuple[str, str, list[str]]:
    """(old text, new text, the blocks that differ) of one markdown file."""
    text = doc.read_text()
    stale = []

    try:
        name = doc.resolve().relative_to(root.resolve())
    except ValueError:
        name = doc

    def sub(m: re.Match) -> str:
        where = f"{name}: table `{m['source']} {m['kind']}{m['options']}`"
        if only is not None and (root / m["source"]).resolve() != only.resolve():
            return m.group(0)
        try:
            body = render(root, m["source"], m["kind"], m["options"])
        except SpectralMeshError as e:
            raise SpectralMeshError(f"{where}: {e}") from None
        except (OSError, ValueError, KeyError, TypeError) as e:  # a results file without the fields tabled
            raise SpectralMeshError(f"{where}: {type(e).__name__}: {e}") from None
        if body != m["body"]:
            stale.append(where)
        return m.group(0)[: m.start("body") - m.start()] + body + "<!-- /table -->"

    return text, BLOCK.sub(sub, text), stale


def write_docs(files=None, root: str | Path = ".", only: str | Path | None = None) -> list[Path]:
    """Rewrite every generated block of ``files`` (default :data:`DOCS` under ``root``) from its
    source (with ``only``, just the blocks whose source is that folder); returns the files that changed."""
    root = Path(root)
    changed = []
    for f in [root / d for d in DOCS] if files is None else map(Path, files):
        old, new, _ = _rewrite(root, f, None if only is None else Path(only))
        if new != old:
            f.write_text(new)
            changed.append(f)
    return changed


def check_docs(files=None, root: str | Path = ".") -> list[str]:
    """The generated blocks of ``files`` that differ from what :func:`write_docs` writes."""
    root = Path(root)
    return [w for f in ([root / d for d in DOCS] if files is None else map(Path, files))
            for w in _rewrite(root, f)[2]]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.docs.doc_tables",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("cmd", choices=("write", "check"))
    ap.add_argument("files", nargs="*", help=f"markdown files (default: {' '.join(DOCS)} under --root)")
    ap.add_argument("--root", default=".", help="the repository root, which the blocks' sources are relative to")
    a = ap.parse_args(argv)
    files = a.files or None
    try:
        if a.cmd == "write":
            for f in write_docs(files, a.root):
                print(f"rewrote the tables of {f}")
            return 0
        stale = check_docs(files, a.root)
    except (SpectralMeshError, OSError) as e:
        print(f"spectralmesh: error: {e}", file=sys.stderr)
        return 2
    for w in stale:
        print(f"{w}: differs from what `{COMMAND}` writes", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
