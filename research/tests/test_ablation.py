"""The detail ablation (issue 20): its configurations are valid, its tables read the results, and
``write-docs`` rewrites the docs' blocks of those results (tests/workflows/test_doc_tables.py checks
that the docs hold exactly what is written)."""
from pathlib import Path


ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "evaluation" / "ablation"


def test_every_configuration_is_a_valid_preset():
    from spectralmesh.train.presets import get_preset
    from research.ablation import CONFIGS

    for name, (what, high, preset, over) in CONFIGS.items():
        kw = {k: v for k, v in over.items() if k not in ("seed", "gamma", "precision")}
        p = get_preset(preset, **kw)
        assert what and high in ("dr_norm", "dr_norm_vertex", "euclidean_std")
        assert p.linear_path == (not name.startswith("base") and name not in ("fp32", "hv", "steps960"))


def test_table_reads_results(tmp_path):
    import json

    from research.ablation import table

    doc = {"what": "x", "train_seconds": 12.3, "test": {"l1_x1e3": 1.23456, "dame_x1e2": 2.0},
           "swap": {"detail_transferred": 0.5, "leak_high_to_low": 0.001, "leak_low_to_high": 0.2}}
    (tmp_path / "zz.json").write_text(json.dumps(doc))
    t = table(tmp_path, ["zz"])
    assert "| `zz` | x | 1.235 | 2.000 | 0.500 | 0.0010 | 0.200 | 12 |" in t


def test_write_docs_rewrites_only_the_blocks_of_its_results(tmp_path, monkeypatch):
    """`ablation write-docs RESULTS FILES` rewrites the generated blocks whose source is RESULTS (the
    general writer, tools.docs.doc_tables, rewrites every kind) and leaves the others."""
    from research.ablation import main, table

    good = table(RESULTS, ["base", "pca_eh"])
    stale_other = "<!-- table docs/evaluation/ict150 metrics cols=test.l1 -->\nstale\n<!-- /table -->\n"
    md = tmp_path / "x.md"
    md.write_text("intro\n<!-- table docs/evaluation/ablation ablation names=base,pca_eh -->\n"
                  + good.replace("|", "| ", 3) + "<!-- /table -->\n" + stale_other)
    monkeypatch.chdir(ROOT)  # the blocks' sources are relative to the repository root
    assert main(["write-docs", "docs/evaluation/ablation", str(md)]) == 0
    text = md.read_text()
    assert text.startswith("intro\n<!-- table docs/evaluation/ablation ablation names=base,pca_eh -->\nWritten by ")
    assert good in text and text.endswith(stale_other)
    from research.ablation import write_docs

    assert write_docs(RESULTS, [md], root=ROOT) == []


def test_write_docs_reports_a_bad_block_in_one_line(tmp_path, monkeypatch, capsys):
    from research.ablation import main

    md = tmp_path / "x.md"
    md.write_text("<!-- table docs/evaluation/ablation ablation names=base,nope -->\n<!-- /table -->\n")
    monkeypatch.chdir(ROOT)
    assert main(["write-docs", "docs/evaluation/ablation", str(md)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spectralmesh: error: ") and "no nope.json" in err[0]
    assert md.read_text().endswith("-->\n<!-- /table -->\n")
