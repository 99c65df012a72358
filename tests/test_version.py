"""One version in every place that states it: pyproject.toml, CITATION.cff, msbook.__version__
and the newest release of CHANGELOG.md (Keep a Changelog form)."""

import re
import tomllib
from pathlib import Path

import yaml

import msbook

ROOT = Path(__file__).resolve().parents[1]
RELEASE = re.compile(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", re.M)


def _pyproject_version() -> str:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def _citation() -> dict:
    return yaml.safe_load((ROOT / "CITATION.cff").read_text())


def _releases() -> list[tuple[str, str]]:
    """The changelog's released sections, (version, date), newest first."""
    return RELEASE.findall((ROOT / "CHANGELOG.md").read_text())


def test_pyproject_citation_and_the_package_state_one_version():
    version = _pyproject_version()
    assert str(_citation()["version"]) == version
    assert msbook.__version__ == version


def test_the_newest_release_of_the_changelog_is_that_version_and_that_date():
    version, date = _releases()[0]
    assert version == _pyproject_version()
    assert str(_citation()["date-released"]) == date


def test_the_changelog_has_unreleased_on_top_and_each_version_once_newest_first():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert text.index("## [Unreleased]") < RELEASE.search(text).start()
    versions = [tuple(int(part) for part in v.split(".")) for v, _ in _releases()]
    assert versions == sorted(set(versions), reverse=True)


def test_the_changelog_is_for_users_not_the_harness():
    """How `make test` works is in CONTRIBUTING.md, not in the changelog."""
    assert "make test" not in (ROOT / "CHANGELOG.md").read_text()


def _name(requirement: str) -> str:
    """A requirement's distribution name, normalised (PEP 503)."""
    name = re.match(r"[A-Za-z0-9._-]+", requirement).group()  # type: ignore[union-attr]
    return re.sub(r"[-_.]+", "-", name).lower()


def test_requirements_txt_pins_the_core_and_every_extra():
    """`make` installs requirements.txt, not pyproject's ranges: it holds all of them."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        wanted += [r for r in extra if _name(r) != "msbook"]
    lines = (ROOT / "requirements.txt").read_text().splitlines()
    pinned = {_name(line) for line in lines if "==" in line and not line.startswith("#")}
    assert {_name(r) for r in wanted} <= pinned


def test_a_release_keeps_the_stored_runs_hashes(monkeypatch):
    """The committed summaries' configuration hashes do not depend on the package's version:
    this configuration's hash is the one of every release so far."""
    import importlib.metadata

    from msbook.run import chunk_store

    monkeypatch.setattr(importlib.metadata, "version", lambda name: "9.9.9")
    monkeypatch.setattr(chunk_store, "version", lambda name: "9.9.9", raising=False)
    assert chunk_store.config_hash({"seed": 0}) == "c3377c4600a5f7d9"
