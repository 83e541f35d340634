"""The repository's papers agree: one version in every package.xml and setup.py, the newest
release of CHANGELOG.md; the Apache-2.0 LICENSE at the root that every package declares."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (REPO / "src").glob("*/package.xml"))


def _setup_keywords(path: Path) -> dict[str, object]:
    """The literal keyword arguments of the ``setup(...)`` call of a setup.py."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    constants = {t.id: node.value.value for node in tree.body if isinstance(node, ast.Assign)
                 for t in node.targets if isinstance(t, ast.Name) and isinstance(node.value, ast.Constant)}
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    out: dict[str, object] = {}
    for keyword in call.keywords:
        if isinstance(keyword.value, ast.Constant):
            out[str(keyword.arg)] = keyword.value.value
        elif isinstance(keyword.value, ast.Name) and keyword.value.id in constants:
            out[str(keyword.arg)] = constants[keyword.value.id]
    return out


def newest_release() -> str:
    text = (REPO / "CHANGELOG.md").read_text(encoding="utf-8")
    releases = re.findall(r"^## (\d+\.\d+\.\d+) — ", text, flags=re.MULTILINE)
    assert releases, "CHANGELOG.md has no '## X.Y.Z — date' release heading"
    versions = [tuple(int(x) for x in r.split(".")) for r in releases]
    assert versions == sorted(versions, reverse=True), "releases must be listed newest first"
    assert len(set(versions)) == len(versions), "a release listed twice"
    return releases[0]


def test_every_package_has_the_newest_release_version():
    assert len(PACKAGES) >= 10
    version = newest_release()
    for package in PACKAGES:
        manifest = ET.parse(package / "package.xml").getroot()
        assert manifest.findtext("version") == version, package.name
        setup = package / "setup.py"
        if setup.exists():  # ament_python (mmam_msgs is ament_cmake: package.xml only)
            keywords = _setup_keywords(setup)
            assert keywords["version"] == version, package.name
            assert keywords["name"] == package.name


def test_the_license_is_apache_2_and_every_package_says_so():
    text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    for package in PACKAGES:
        assert ET.parse(package / "package.xml").getroot().findtext("license") == "Apache-2.0", package.name
        setup = package / "setup.py"
        if setup.exists():
            assert _setup_keywords(setup)["license"] == "Apache-2.0", package.name
