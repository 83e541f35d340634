"""The generated documentation tables: block handling, tolerances, and the fast tables agree."""

from __future__ import annotations

import pytest

from mmam_common.rig.validation import ParameterError
from mmam_experiments.reports import reproduce
from mmam_experiments.runners.processes import repo_root

DOC = """intro
<!-- reproduce:t begin: scripts/reproduce.sh t -->
| a | 1.234 | −0.0500 |
<!-- reproduce:t end -->
outro
"""


def test_read_and_replace_a_block():
    assert reproduce.read_block(DOC, "t") == "| a | 1.234 | −0.0500 |\n"
    assert reproduce.read_block(DOC, "other") is None
    new = reproduce.replace_block(DOC, "t", "| b |\n")
    assert new.startswith("intro\n<!-- reproduce:t begin") and "| b |\n<!-- reproduce:t end -->\noutro" in new
    with pytest.raises(ParameterError, match="reproduce:other: no block"):
        reproduce.replace_block(DOC, "other", "x")
    with pytest.raises(ParameterError, match="begin marker without its end marker"):
        reproduce.read_block("<!-- reproduce:t begin -->\nx\n", "t")


def test_compare_blocks_uses_the_tolerance_and_the_last_printed_digit():
    committed = "| a | 1.234 | −0.0500 |\n"
    assert reproduce.compare_blocks(committed, "| a | 1.234 | -0.0500 |\n", 0.0) == []
    # one unit of the last digit is always allowed (printing rounds)
    assert reproduce.compare_blocks(committed, "| a | 1.235 | −0.0501 |\n", 0.0) == []
    assert reproduce.compare_blocks(committed, "| a | 1.236 | −0.0500 |\n", 0.0) == ["1.234 -> 1.236"]
    # 1 % relative: 1.234 +/- 0.01234 (+ 0.001)
    assert reproduce.compare_blocks(committed, "| a | 1.247 | −0.0500 |\n", 0.01) == []
    assert reproduce.compare_blocks(committed, "| a | 1.248 | −0.0500 |\n", 0.01) == ["1.234 -> 1.248"]
    assert reproduce.compare_blocks(committed, "| b | 1.234 | −0.0500 |\n", 0.01) == [
        "the text (numbers aside) differs: regenerate the block"]


def test_a_stale_table_fails_the_check(tmp_path, capsys):
    table = reproduce.TABLES["model_modes"]
    doc = tmp_path / table.doc
    doc.parent.mkdir(parents=True)
    text = (repo_root() / table.doc).read_text(encoding="utf-8")
    block = reproduce.read_block(text, table.name)
    stale = block.replace("2.246", "2.250")
    doc.write_text(reproduce.replace_block(text, table.name, stale), encoding="utf-8")
    assert reproduce.main(["model_modes", "--check", "--docs", str(tmp_path)]) == 1
    assert "2.250 -> 2.246" in capsys.readouterr().err
    assert reproduce.main(["nonesuch"]) == 2
    assert "unknown table 'nonesuch'" in capsys.readouterr().err


def test_an_uncertainty_after_plus_minus_has_its_own_tolerance():
    committed = "| B2 | 9.97e-06 ± 3.1e-08 |\n"
    assert reproduce.compare_blocks(committed, "| B2 | 9.97e-06 ± 2.9e-08 |\n", 0.02) == []
    assert reproduce.compare_blocks(committed, "| B2 | 9.97e-06 ± 2.0e-08 |\n", 0.02) == [
        "3.1e-08 -> 2.0e-08 (an uncertainty)"]
    # the value itself keeps the table's tolerance
    assert reproduce.compare_blocks(committed, "| B2 | 9.50e-06 ± 3.1e-08 |\n", 0.02) == ["9.97e-06 -> 9.50e-06"]
