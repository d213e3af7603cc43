"""Where the experiment front doors may write: never into the current
directory through an empty path."""

from __future__ import annotations

import re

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


def test_figure8_shows_progress_on_stderr(tmp_path, monkeypatch, capsys):
    """Progress lines as atx prints them in a log, to sys.stderr (which a
    notebook shows), and none with progress=False."""
    monkeypatch.setenv("ATX_PROGRESS_INTERVAL", "0")
    small = {"runs": 2, "learner.episodes": 200, "auxiliary_solver.learner.episodes": 2000}
    at.figure8(tmp_path / "a", quick=True, overrides=small)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("action_transfer: figure8: ")]
    assert lines, err
    assert "primary runs " in lines[0]
    # The closing line has every run done.
    assert re.search(r"primary runs (\d+)/\1 \(100%\), \d+ s elapsed, done$", lines[-1]), lines[-1]
    at.figure8(tmp_path / "b", quick=True, overrides=small, progress=False)
    assert "action_transfer:" not in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"^progress: expected True or False, found 'no'$"):
        at.figure8(tmp_path / "c", quick=True, progress="no")


def test_sweep_shows_progress_on_stderr(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ATX_PROGRESS_INTERVAL", "0")
    small = {"learner.episodes": 200, "auxiliary_solver.learner.episodes": 2000}
    at.sweep(tmp_path / "s", grid={"runs": [1, 2]}, overrides=small, quick=True)
    err = capsys.readouterr().err
    assert "action_transfer: sweep: " in err, err
