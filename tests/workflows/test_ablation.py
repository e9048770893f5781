"""The detail ablation (issue 20): its configurations are valid, and the docs hold exactly the
tables that its ``table`` command writes from the committed results."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "evaluation" / "ablation"


def test_every_configuration_is_a_valid_preset():
    from spectralmesh.train.presets import get_preset
    from spectralmesh.workflows.ablation import CONFIGS

    for name, (what, high, preset, over) in CONFIGS.items():
        kw = {k: v for k, v in over.items() if k not in ("seed", "gamma", "precision")}
        p = get_preset(preset, **kw)
        assert what and high in ("dr_norm", "dr_norm_vertex", "euclidean_std")
        assert p.linear_path == (not name.startswith("base") and name not in ("fp32", "hv", "steps960"))


def _blocks(text: str) -> dict[str, str]:
    from spectralmesh.workflows.ablation import BLOCK

    return {m.group(2): m.group(3) for m in BLOCK.finditer(text)}


@pytest.mark.parametrize("doc", ["docs/evaluation.md", "README.md"])
def test_docs_tables_are_what_the_command_writes(doc):
    from spectralmesh.workflows.ablation import _block

    blocks = _blocks((ROOT / doc).read_text())
    if doc == "docs/evaluation.md":
        assert blocks, "docs/evaluation.md has no generated ablation table"
    for names, body in blocks.items():
        want = _block(RESULTS, names)
        assert body == want, (f"{doc}: table {names} differs from what `python -m spectralmesh.workflows.ablation "
                              "write-docs docs/evaluation/ablation docs/evaluation.md README.md` writes")


def test_table_reads_results(tmp_path):
    import json

    from spectralmesh.workflows.ablation import table

    doc = {"what": "x", "train_seconds": 12.3, "test": {"l1_x1e3": 1.23456, "dame_x1e2": 2.0},
           "swap": {"detail_transferred": 0.5, "leak_high_to_low": 0.001, "leak_low_to_high": 0.2}}
    (tmp_path / "zz.json").write_text(json.dumps(doc))
    t = table(tmp_path, ["zz"])
    assert "| `zz` | x | 1.235 | 2.000 | 0.500 | 0.0010 | 0.200 | 12 |" in t


def test_a_hand_edited_table_is_caught_and_rewritten(tmp_path):
    from spectralmesh.workflows.ablation import table, write_docs

    good = table(RESULTS)
    md = tmp_path / "x.md"
    md.write_text("intro\n<!-- ablation-table all -->\n" + good.replace("|", "| ", 3) + "<!-- /ablation-table -->\n")
    assert _blocks(md.read_text())["all"] != good
    assert write_docs(RESULTS, [md]) == [md]
    assert _blocks(md.read_text())["all"] == good and md.read_text().startswith("intro\n")
