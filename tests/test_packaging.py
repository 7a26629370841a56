"""The package's metadata: one version, a citation file, a changelog, and a listing of what the
install has (``python -m haptic_gym``). The build and twine's check run in CI (``.ci/run``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import haptic_gym
from haptic_gym.sim.laws import pc_names

REPO = Path(__file__).resolve().parents[1]


def test_the_version_is_written_once_and_the_packaging_reads_it():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert project["project"]["dynamic"] == ["version"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "haptic_gym.__version__"}


def test_the_citation_file_cites_the_software_and_the_paper_it_reproduces():
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    for key in ("cff-version", "message", "title", "authors", "version"):
        assert citation[key], key
    assert citation["version"] == haptic_gym.__version__
    paper = citation["references"][0]
    assert paper["title"] == "Stable Haptic Interaction with Reference Energy Following Scheme"
    assert [a["family-names"] for a in paper["authors"]] == ["Ryu", "Preusche", "Hannaford",
                                                             "Hirzinger"]


def test_the_changelog_has_the_unreleased_changes_and_the_current_version():
    changelog = (REPO / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog
    assert f"## [{haptic_gym.__version__}]" in changelog


def test_python_m_haptic_gym_lists_the_ids_the_laws_and_the_tools():
    done = subprocess.run([sys.executable, "-m", "haptic_gym", "--help"], cwd=REPO,
                          capture_output=True, text=True, check=True)
    for name in (*haptic_gym.ENV_IDS, *pc_names(), "haptic_gym.score", "baselines.benchmark",
                 "agents.train"):
        assert name in done.stdout, name
