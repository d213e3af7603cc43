"""Where the experiment front doors may write: never into the current
directory through an empty path."""

from __future__ import annotations

import pytest

import action_transfer as at


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A user's directory with their own files in it, as the current directory."""
    for name in ("REPORT.md", "summary.json", "config.toml", "manifest.sha256", "sweep.toml"):
        (tmp_path / name).write_text(f"the user's own {name}\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _untouched(project):
    names = sorted(p.name for p in project.iterdir())
    assert names == ["REPORT.md", "config.toml", "manifest.sha256", "summary.json", "sweep.toml"]
    for p in project.iterdir():
        assert p.read_text() == f"the user's own {p.name}\n"


def test_figure8_refuses_an_empty_results_path(project):
    with pytest.raises(ValueError, match=r"^the results directory: an empty path names no directory$"):
        at.figure8("", quick=True)
    _untouched(project)


def test_figure8_on_environments_refuses_an_empty_results_path(project):
    import gymnasium as gym

    primary = gym.make("action_transfer/GridWorld-v0", map="primary")
    aux = gym.make("action_transfer/GridWorld-v0", map="primary")
    with pytest.raises(ValueError, match=r"an empty path names no directory"):
        at.figure8("", primary=primary, auxiliary={"a": aux}, quick=True)
    _untouched(project)


def test_sweep_refuses_an_empty_sweep_path(project):
    with pytest.raises(ValueError, match=r"^the sweep directory: an empty path names no directory$"):
        at.sweep("", grid={"runs": [1, 2]}, quick=True)
    _untouched(project)
