"""The version has one place, pyproject.toml: the package's metadata, CITATION.cff and the
changelog's latest release all say the same."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def test_the_installed_package_reports_pyproject_s_version():
    import fivebar_smc.toolbox as toolbox

    assert toolbox.__version__ == VERSION


def test_citation_cff_gives_pyproject_s_version():
    # CFF is YAML; its top-level `version:` line is read without a YAML parser (none is a
    # dependency), quoted or not.
    text = (ROOT / "CITATION.cff").read_text()
    assert text.startswith("#") or text.startswith("cff-version")
    assert re.search(r"^cff-version: 1\.2\.0$", text, flags=re.M)
    versions = re.findall(r"""^version:\s*["']?([^"'\s]+)["']?\s*$""", text, flags=re.M)
    assert versions == [VERSION]


def test_the_changelog_s_latest_release_is_pyproject_s_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    headings = re.findall(r"^## \[?([^\]\s]+)\]?(?: - (\d{4}-\d{2}-\d{2}))?\s*$", text, flags=re.M)
    assert headings and headings[0][0] == "Unreleased"  # Keep a Changelog: newest first
    releases = [(v, date) for v, date in headings if v != "Unreleased"]
    assert releases, "no release in CHANGELOG.md"
    latest, date = releases[0]
    assert latest == VERSION
    assert date, f"release {latest} has no date"


def test_versions_read_from_folder_names_are_importlib_metadata_s():
    # package_version reads a dist-info folder's name (no email parsing); a second method,
    # importlib.metadata, must agree for every installed distribution, and an unknown name
    # is None rather than some other package's version.
    from importlib import metadata

    from fivebar_smc.toolbox.storage.provenance import package_version

    names = {d.metadata["Name"] for d in metadata.distributions()}
    assert {"fivebar-smc", "numpy", "casadi"} <= names
    for name in names:
        assert package_version(name) == metadata.version(name), name
    assert package_version("numpy-no-such-extension") is None
