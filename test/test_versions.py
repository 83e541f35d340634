"""The repository's papers agree: one version in every package.xml and setup.cfg, the newest
release of CHANGELOG.md; the Apache-2.0 LICENSE at the root that every package declares."""

from __future__ import annotations

import configparser
import re
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (REPO / "src").glob("*/package.xml"))


def _setup_keywords(path: Path) -> dict[str, object]:
    """The ``[metadata]`` of a package's setup.cfg (where its setup.py's ``setup()`` reads them)."""
    config = configparser.ConfigParser()
    config.read(path.with_name("setup.cfg"), encoding="utf-8")
    return dict(config["metadata"]) if config.has_section("metadata") else {}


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
