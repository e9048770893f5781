"""Every measured table of README.md and docs/evaluation.md is a generated block that equals what
``python -m tools.docs.doc_tables write`` writes from the committed results (issue 21)."""
import json
import re
import shutil
from pathlib import Path

import pytest

from spectralmesh.errors import SpectralMeshError

ROOT = Path(__file__).resolve().parents[3]
DOCS = ("README.md", "docs/evaluation.md", "docs/data_anny.md")
#: the header rows of the tables allowed outside a generated block: they hold no measured numbers
NOT_MEASURED = {"README.md": {"| package | why |", "| you want to | status | evidence |"}, "docs/evaluation.md": set(), "docs/data_anny.md": set()}


@pytest.mark.parametrize("doc", DOCS)
def test_docs_tables_are_what_the_command_writes(doc):
    from tools.docs.doc_tables import BLOCK, _rewrite

    old, new, stale = _rewrite(ROOT, ROOT / doc)
    assert len(BLOCK.findall(old)) >= {"README.md": 1, "docs/evaluation.md": 15}.get(doc, 1)
    assert not stale, (f"{stale} differ from what `python -m tools.docs.doc_tables write` writes "
                       "from the committed results; run it (and commit the results it reads)")
    assert new == old


def _tables_outside_blocks(text: str) -> list[str]:
    """The header rows of the markdown tables of ``text`` that are neither in a generated block nor
    in a fenced code block."""
    from tools.docs.doc_tables import BLOCK

    text = BLOCK.sub("", text)
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    lines = text.splitlines()
    sep = re.compile(r"^\|(\s*:?-+:?\s*\|)+\s*$")
    return [lines[i - 1].strip() for i in range(1, len(lines)) if sep.match(lines[i])]


@pytest.mark.parametrize("doc", DOCS)
def test_no_measured_table_outside_a_generated_block(doc):
    outside = _tables_outside_blocks((ROOT / doc).read_text())
    assert set(outside) <= NOT_MEASURED[doc], f"{doc}: tables typed by hand: {set(outside) - NOT_MEASURED[doc]}"


def test_the_scan_finds_a_hand_typed_table():
    text = ("<!-- table x metrics -->\n| a | b |\n|---|---|\n| 1 | 2 |\n<!-- /table -->\n\n"
            "```sh\n| not | a table |\n|---|---|\n```\n\n| method | L1 |\n|---|---|\n| ours | 4.1 |\n")
    assert _tables_outside_blocks(text) == ["| method | L1 |"]


def _docs_copy(tmp_path: Path) -> Path:
    """The committed results and the two docs, under a scratch root."""
    for doc in DOCS:
        (tmp_path / doc).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / doc, tmp_path / doc)
    shutil.copytree(ROOT / "docs" / "evaluation", tmp_path / "docs" / "evaluation",
                    ignore=shutil.ignore_patterns("*.png"))
    shutil.copyfile(ROOT / "docs" / "demo_timings.json", tmp_path / "docs" / "demo_timings.json")
    (tmp_path / "docs" / "benchmarks").mkdir()
    shutil.copyfile(ROOT / "docs" / "benchmarks" / "anny.json", tmp_path / "docs" / "benchmarks" / "anny.json")
    return tmp_path


def test_a_hand_edited_table_is_caught_and_rewritten(tmp_path):
    """A number typed over in one generated block is found (that block named) and written back; the
    number edited is read from the block itself, so a legitimate rerun of the results keeps this true."""
    from tools.docs.doc_tables import BLOCK, check_docs, main, write_docs

    root = _docs_copy(tmp_path)
    doc = root / "docs" / "evaluation.md"
    good = doc.read_text()
    block = next(m for m in BLOCK.finditer(good) if m["source"] == "docs/evaluation/ict150" and m["kind"] == "metrics")
    cell = re.search(r"\| \*{0,2}(\d+\.\d{3})\*{0,2} \|", block["body"])
    at = block.start("body") + cell.start(1)
    edited = f"{float(cell[1]) + 0.001:.3f}"
    doc.write_text(good[:at] + edited + good[at + len(cell[1]):])
    stale = check_docs(root=root)
    assert len(stale) == 1 and "docs/evaluation/ict150 metrics" in stale[0]
    assert main(["check", "--root", str(root)]) == 1
    assert write_docs(root=root) == [doc]
    assert doc.read_text() == good
    assert main(["check", "--root", str(root)]) == 0


def test_a_changed_result_changes_the_table(tmp_path):
    from tools.docs.doc_tables import check_docs, write_docs

    root = _docs_copy(tmp_path)
    res = root / "docs" / "evaluation" / "multi300" / "results.json"
    d = json.loads(res.read_text())
    nets = [v["test"]["l1_x1e3"] for k, v in d["variants"].items() if k != "pca64"]
    best = round(min(nets) / 2, 3)  # now the best network's test L1
    d["variants"]["feastnet"]["test"]["l1_x1e3"] = best
    res.write_text(json.dumps(d))
    assert check_docs(root=root)
    write_docs(root=root)
    text = (root / "docs" / "evaluation.md").read_text()
    assert f"| FeaStNet (Eucl. Std.) | **{best:.3f}** |" in text  # Table 3: bold moves to the new best
    assert f"| Euclidean Std. | {d['variants']['euclidean_std']['test']['l1_x1e3']:.3f} |" in text  # no longer bold
    assert not check_docs(root=root)


def _results(tmp_path: Path, name: str, report: str | None = None) -> Path:
    sc = lambda l1, dame: {"l1_x1e3": l1, "dame_x1e2": dame, "dihedral_x1e2": 2 * dame, "n": 3}  # noqa: E731
    doc = {"variants": {"ours": {"label": "Ours", "train": sc(1.0, 2.0), "val": sc(1.5, 2.5), "test": sc(2.0, 3.0)},
                        "euclidean": {"label": "Eucl", "train": sc(0.5, 4.0), "val": sc(0.6, 4.5), "test": sc(1.0, 5.0)},
                        "pca64": {"label": "PCA", "train": sc(0.1, 0.1), "val": sc(0.1, 0.1), "test": sc(0.1, 0.1)}},
           "applications": {"band_swap": {"ours γ=1": {"swap": sc(2.1, 3.1), "reconstruct_truth": sc(2.2, 3.2),
                                                        "reconstruct_A": sc(2.0, 3.0), "detail_transferred": -6.9e-5,
                                                        "leak_high_to_low": 0.5, "leak_low_to_high": 68.26}}}}
    (tmp_path / name).mkdir()
    (tmp_path / name / "results.json").write_text(json.dumps(doc))
    if report is not None:
        (tmp_path / name / "report.md").write_text(report)
    return tmp_path / name


def test_metrics_table_cells(tmp_path):
    from tools.docs.doc_tables import render

    _results(tmp_path, "a")
    _results(tmp_path, "b")
    t = render(tmp_path, "a", "metrics", " cols=test.l1,train.dame best")
    assert t.startswith("Written by `python -m tools.docs.doc_tables write` from `a/results.json`.\n\n")
    assert "| method | test L1 x1e-3 | train DAME* x1e-2 |" in t
    assert "| Ours | 2.000 | **2.000** |" in t and "| Eucl | **1.000** | 4.000 |" in t
    assert "| PCA | 0.100 | 0.100 |" in t  # PCA is not a network: never bold
    t = render(tmp_path, "a", "metrics", " rows=ours label=model cols=swap.l1,truth.l1,recA.l1,tau,leak_hl,leak_lh")
    assert "| ours γ=1 | 2.100 | 2.200 | 2.000 | -6.9e-05 | 0.5 | 68.26 |" in t
    t = render(tmp_path, "x=a,y=b", "metrics", " rows=x:ours,y:euclidean cols=source,test.l1,x:val.l1")
    assert "| method | evaluation | test L1 x1e-3 | x: val L1 x1e-3 |" in t
    assert "| Ours | x | 2.000 | 1.500 |" in t and "| Eucl | y | 1.000 | 0.600 |" in t
    assert "from `a/results.json` and `b/results.json`" in t


def test_architecture_columns_come_from_the_report_and_are_checked(tmp_path):
    from tools.docs.doc_tables import render

    head = "| method | architecture | parameters | s / epoch | train L1 x1e-3 |\n|---|---|---|---|---|\n"
    _results(tmp_path, "a", "# r\n\n## Table 2: architectures\n\n" + head
             + "| Ours (vcConv) | vcconv | 16,909,948 | 11.1 | 1.000 |\n| MAE | vcconv | 8,451,187 | 8.7 | 0.500 |\n")
    t = render(tmp_path, "a", "metrics", " rows=ours,euclidean cols=params,s_epoch,train.l1")
    assert "| Ours | 16,909,948 | 11.1 | 1.000 |" in t and "| Eucl | 8,451,187 | 8.7 | 0.500 |" in t
    assert "(parameters, s / epoch: `a/report.md`)" in t
    _results(tmp_path, "b", "# r\n\n## Table 2: architectures\n\n" + head
             + "| Ours (vcConv) | vcconv | 16,909,948 | 11.1 | 1.000 |\n| MAE | vcconv | 8,451,187 | 8.7 | 0.700 |\n")
    with pytest.raises(SpectralMeshError, match=r"b/report.md: Table 2's row 'MAE' does not match results.json"):
        render(tmp_path, "b", "metrics", " rows=ours,euclidean cols=params")


@pytest.mark.parametrize("source, kind, options, match", [
    ("a", "pie", "", "unknown table kind 'pie'"),
    ("a", "metrics", " cols=test.l1 colour=red", "unknown option"),
    ("a", "metrics", " cols=test.loss", "unknown column 'test.loss'"),
    ("a", "metrics", " rows=ours,spiralnet cols=test.l1", "a/results.json: no variant 'spiralnet'"),
    ("a", "metrics", " rows=ours cols=share_high", "no applications.disentanglement of 'ours'"),
    ("nowhere", "metrics", " cols=test.l1", "nowhere: no results.json"),
    ("x=a,y=a", "metrics", " cols=test.l1", "rows: needed"),
    ("a", "metrics", " rows=ours cols=params", "a/report.md: no Table 2"),
])
def test_bad_blocks_are_one_error(tmp_path, capsys, source, kind, options, match):
    from tools.docs.doc_tables import main, render

    _results(tmp_path, "a")
    with pytest.raises(SpectralMeshError, match=re.escape(match)):
        render(tmp_path, source, kind, options)
    md = tmp_path / "x.md"
    md.write_text(f"<!-- table {source} {kind}{options} -->\n<!-- /table -->\n")
    before = md.read_text()
    capsys.readouterr()
    assert main(["write", str(md), "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spectralmesh: error: x.md: table ") and match in err[0]
    assert md.read_text() == before


def test_demo_timings_table(tmp_path):
    """The README's `make demo` times: set-up, the demo's steps, the first result since the start."""
    import json

    from tools.docs.doc_tables import render

    (tmp_path / "t.json").write_text(json.dumps({"wall_s": 1500.0, "setup_s": 60.0, "steps": {
        "dataset": 20.0, "first result": 50.0, "train gamma=1": 600.0, "total": 1440.0}}))
    text = render(tmp_path, "t.json", "demo-timings")
    assert text.startswith("Written by `python -m tools.docs.doc_tables write` from `t.json`.")
    rows = {c[0]: c[1:] for c in ([x.strip() for x in line.strip("|").split("|")] for line in text.splitlines()[4:])}
    assert rows["set-up (.venv, install)"] == ["60.0", "1.0"]
    assert rows["**first result** (closed-form model, its report and the studio command), since the start"][0] == "110.0"
    assert rows["**whole `make demo`**"][0] == "1500.0" and "total" not in rows and "dataset" in rows
    (tmp_path / "bad.json").write_text(json.dumps({"wall_s": 1.0, "steps": {}}))
    with pytest.raises(SpectralMeshError, match=re.escape("bad.json: not a demo timings file")):
        render(tmp_path, "bad.json", "demo-timings")


def test_bands_table(tmp_path):
    """The band study's tables (kind ``bands``): rows of several results files put together, ordered
    by preset, number of bands and band set; swaps only of an ict-multi set; presets= filters."""
    import json

    from tools.docs.doc_tables import render

    groups = ["identity", "expression", "detail"]

    def row(band_set, bands, size, preset):
        share = {b: {g: 0.1 for g in groups + ["unexplained"]} for b in bands}
        return {"band_set": band_set, "bands": bands, "preset": preset, "code_sizes": {b: size for b in bands},
                "test": {"l1_x1e3": 1.0, "dame_x1e2": 2.0, "dihedral_x1e2": 3.0}, "tau_detail": 0.5,
                "train_seconds": 7.0, "swap": {"groups": groups, "bands": bands, "share": share, "oracle_share": share}}

    for name, rows, multi in (("a", [row([10, 30], ["high", "mid", "low"], 32, "pca"), row([30], ["high", "low"], 32, "pca")],
                               True), ("b", [row([30], ["high", "low"], 48, "pca"), row([30], ["high", "low"], 32, "quick")],
                                       True), ("c", [row([30], ["high", "low"], 32, "pca")], False)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps({"multi_frequency": multi, "presets": ["pca", "quick"],
                                                                  "rows": rows}))
    text = render(tmp_path, "a,b", "bands")
    assert text.startswith("Written by `python -m tools.docs.doc_tables write` from `a/results.json` and `b/results.json`.")
    lines = [line for line in text.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert [line.split(" | ")[:4] for line in lines] == [["| 30", "high, low", "32 + 32", "pca"],
                                                         ["| 30", "high, low", "48 + 48", "pca"],
                                                         ["| 10,30", "high, mid, low", "32 + 32 + 32", "pca"],
                                                         ["| 30", "high, low", "32 + 32", "quick"]]
    assert "| 10,30 | 32 + 32 + 32 | pca | mid | 0.100 |" in render(tmp_path, "a", "bands", " part=swaps")
    assert "quick" not in render(tmp_path, "a,b", "bands", " presets=pca")
    with pytest.raises(SpectralMeshError, match="no band swaps"):
        render(tmp_path, "c", "bands", " part=swaps")
    with pytest.raises(SpectralMeshError, match="part='x' is not quality or swaps"):
        render(tmp_path, "a", "bands", " part=x")
    with pytest.raises(SpectralMeshError, match="no band-study results"):
        render(tmp_path, "nowhere", "bands")


def test_detail_oracle_table(tmp_path):
    import json

    from tools.docs.doc_tables import render

    tau = {"tau_mean": 0.5, "tau_median": 0.55, "tau_sd": 0.2}
    (tmp_path / "oracle_a.json").write_text(json.dumps({"data": "a", "prepared": "p", "pairs": 3, "wrinkles": tau,
                                                        "pores": {**tau, "tau_mean": 0.25}, "energy_wrinkles": 0.6}))
    text = render(tmp_path, ".", "detail-oracle")
    assert "| a (`p`, 3 pairs) | 0.500 (median 0.550, sd 0.20) | 0.250 | 0.600 |" in text
    (tmp_path / "oracle_b.json").write_text(json.dumps({"data": "b"}))
    with pytest.raises(SpectralMeshError, match=re.escape("oracle_b.json: not a detail-oracle result")):
        render(tmp_path, ".", "detail-oracle")
    with pytest.raises(SpectralMeshError, match="no oracle_"):
        render(tmp_path / "nowhere", ".", "detail-oracle")


def test_crease_views_table(tmp_path):
    """One row per crease-view JSON: the synthesis' fine view per curl and the ceiling's r, rigid rows first."""
    from tools.docs.doc_tables import render

    def view(c, e, r):
        return {"plain": {}, "beyond": {}, "fine": {"crease_mm": c, "elsewhere_p95_mm": e, "r": r}}

    for name, frame, r in (("b", "fixed", 0.7), ("a", "rigid", 0.1)):
        d = {"pose_map": {"kind": "ridge", "features": "world", "frame": frame, "code": {"low": 8, "high": 16},
                          "train_meshes": 12},
             "synthesis": {t: view(0.1 * i, 0.05, r) for i, t in enumerate(("0.33", "0.66", "1"), 1)},
             "ceiling": {"1": view(0.3, 0.1, 0.9)}}
        (tmp_path / "v").mkdir(exist_ok=True)
        (tmp_path / "v" / f"{name}.json").write_text(json.dumps(d))
    lines = render(tmp_path, "v", "crease-views").splitlines()
    rows = [[x.strip() for x in line.strip("|").split("|")] for line in lines[4:]]
    assert [r[0] for r in rows] == ["rigid", "fixed"]
    assert rows[1][1:5] == ["8 + 16", "ridge, world", "12", "0.10 / 0.05, r 0.70"] and rows[1][-1] == "0.90"
    with pytest.raises(SpectralMeshError, match="no crease-view results"):
        render(tmp_path, "empty", "crease-views") if (tmp_path / "empty").mkdir() is None else None
