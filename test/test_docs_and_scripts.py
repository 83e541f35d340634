"""Every check of the text of docs/, README.md and scripts/, in one module.

The docs' generated tables against the code that writes them, the tree of docs/architecture.md
against the folders, the commands the README names against scripts/, and the scripts' one
pattern (scripts/lib.sh). A failure names the file and what to change in it.
"""

from __future__ import annotations

import re
from pathlib import Path

from mmam_common.ros.qos_table import markdown as qos_markdown
from mmam_experiments.reports import reproduce

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"

NOT_WRAPPERS = {
    "lib.sh": "the pattern itself",
    "env.sh": "sourced by lib.sh (the ROS + workspace environment)",
    "setup.sh": "what lib.sh's mmam_prepare runs (it cannot need the workspace it builds)",
    "demo.sh": "its own step-by-step set-up with an ERR trap naming the failed step and its log",
    "identify_base.sh": "one exec of identify_actuator.sh --experiment base (that wrapper follows the pattern)",
}
"""scripts/*.sh that do not source lib.sh, and why."""


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


# ------------------------------------------------------------------ generated tables
def test_every_table_has_its_block_in_its_doc():
    for table in reproduce.TABLES.values():
        block = reproduce.read_block(_text(REPO / table.doc), table.name)
        assert block is not None and block.strip(), f"{table.doc}: reproduce:{table.name} is missing or empty"
        assert table.why and 0 < table.rel_tol <= 0.05


def test_the_fast_tables_in_the_docs_reproduce(capsys):
    # The slow tables (the ensemble, the tuning) are checked by the CI smoke (.ci/run).
    assert reproduce.main(["--fast", "--check"]) == 0
    assert "agrees within" in capsys.readouterr().err


def test_the_qos_table_in_docs_is_the_generated_one():
    # docs/interfaces.md is mmam_common.ros.qos_table.markdown (test/faults/test_qos_graph.py
    # checks the declarations against the running graph).
    block = reproduce.read_block(_text(REPO / "docs" / "interfaces.md"), "topic_qos")
    assert block is not None, "docs/interfaces.md has no reproduce:topic_qos block"
    assert block.strip() == qos_markdown().strip()


def test_docs_link_the_claims_table():
    assert "<!-- reproduce:paper_claims begin" in _text(REPO / "docs" / "paper_claims.md")
    assert "docs/paper_claims.md" in _text(REPO / "README.md")


# ------------------------------------------------------------------ docs/architecture.md
def _tree() -> list[str]:
    text = _text(REPO / "docs" / "architecture.md")
    section = text.split("## The tree", 1)[1]
    block = section.split("```", 2)[1]
    return [line.split()[0] for line in block.splitlines() if line.strip()]


def _folders() -> set[str]:
    found = {"config/", "docs/", "scripts/", "test/", "test/faults/", "src/mmam_msgs/msg/"}
    for init in (REPO / "src").glob("mmam_*/mmam_*/**/__init__.py"):
        found.add(init.parent.relative_to(REPO).as_posix() + "/")
    for tools in (REPO / "src").glob("mmam_*/tools/"):
        found.add(tools.relative_to(REPO).as_posix() + "/")
    return found


def test_the_tree_in_architecture_md_has_one_line_per_folder():
    listed = _tree()
    assert len(listed) == len(set(listed)), "docs/architecture.md: a folder listed twice in the tree"
    missing = sorted(_folders() - set(listed))
    assert missing == [], f"docs/architecture.md, 'The tree': add a line for {missing}"
    stale = sorted(p for p in listed if "*" not in p and not (REPO / p).is_dir())
    assert stale == [], f"docs/architecture.md, 'The tree': no such folder {stale}"


def test_architecture_md_states_the_words():
    words = _text(REPO / "docs" / "architecture.md").split("## Words", 1)[1].split("\n## ", 1)[0]
    for word in ("modes", "clock", "design", "seed", "unit suffix", "Weights carry their units"):
        assert word in words, f"docs/architecture.md, 'Words': {word!r} is not defined"


# ------------------------------------------------------------------ README and scripts/
def test_every_script_the_readme_names_exists():
    named = set(re.findall(r"scripts/([\w.-]+\.(?:sh|py))", _text(REPO / "README.md")))
    assert named, "README.md names no scripts/ command"
    missing = sorted(n for n in named if not (SCRIPTS / n).is_file())
    assert missing == [], f"README.md names scripts that do not exist: {missing}"


def test_every_wrapper_follows_the_one_pattern():
    wrappers = sorted(p for p in SCRIPTS.glob("*.sh") if p.name not in NOT_WRAPPERS)
    assert len(wrappers) >= 10
    for path in wrappers:
        text = _text(path)
        assert 'source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"' in text, f"{path.name}: does not source lib.sh"
        assert text.startswith("#!/usr/bin/env bash\n# "), f"{path.name}: no first comment block (its --help)"
    assert all((SCRIPTS / name).is_file() for name in NOT_WRAPPERS), "NOT_WRAPPERS names a script that is gone"


def test_the_pytest_command_line_is_written_once():
    lines = [f"{p.name}: {line.strip()}" for p in sorted(SCRIPTS.glob("*.sh"))
             for line in _text(p).splitlines()
             if re.search(r"python3? -m pytest|\bpytest ", line) and not line.lstrip().startswith("#")]
    assert [line for line in lines if not line.startswith("lib.sh:")] == [], "use mmam_pytest (scripts/lib.sh)"
    assert len(lines) == 1, lines


def test_test_sh_runs_the_lint():
    assert "bash scripts/lint.sh" in _text(SCRIPTS / "test.sh")
    lint = _text(SCRIPTS / "lint.sh")
    assert "ruff check src test scripts" in lint and "mypy" in lint
