"""figure8 and sweep from Python: the same results directories as atx, and
the same error messages for the same bad input."""

from __future__ import annotations

import pathlib
import subprocess

import pytest

import action_transfer as at

from conftest import REPO

# A small experiment: 2 runs of 300 episodes, 3,000 auxiliary episodes.
SMALL = {"runs": 2, "learner.episodes": 300, "checkpoint_every": 100, "auxiliary_solver.learner.episodes": 3000}


def _sets(overrides):
    return [f"--set={k}={at.experiment._toml_value(k, v)}" for k, v in overrides.items()]


def _files(root: pathlib.Path, folder: str) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted((root / folder).rglob("*")) if p.is_file()}


def test_figure8_writes_what_atx_figure8_writes(tmp_path, atx):
    mine = tmp_path / "python"
    summary = at.figure8(mine, quick=True, overrides=SMALL)
    theirs = tmp_path / "atx"
    subprocess.run(
        [str(atx), "-q", "figure8", "--quick", *_sets(SMALL), "-o", str(theirs)],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    for folder in ["curves", "sets", "runs", "maps"]:
        assert _files(mine, folder) == _files(theirs, folder), folder
    for name in ["config.toml", "manifest.sha256", "summary.json", "REPORT.md"]:
        assert (mine / name).read_bytes() == (theirs / name).read_bytes(), name
    # The summary returned is the directory's, with the paper's claims.
    assert summary == __import__("json").loads((mine / "summary.json").read_text())
    assert [p["map"] for p in summary["panels"]] == ["aux_a", "aux_b", "aux_c", "aux_d"]
    # A second call continues the directory: nothing to do, same summary.
    assert at.figure8(mine, quick=True, overrides=SMALL) == summary


def test_mountain_car_from_python_is_atx_figure8_mountain_car(tmp_path, atx):
    small = {"runs": 2, "learner.episodes": 40, "checkpoint_every": 20, "auxiliary_solver.learner.episodes": 200,
             "mountain_car.own_episodes": 200, "mountain_car.starts": 3, "mountain_car.horizon": 300}
    mine = tmp_path / "python"
    summary = at.figure8(mine, mountain_car=True, overrides=small)
    theirs = tmp_path / "atx"
    subprocess.run([str(atx), "-q", "figure8", "--mountain-car", *_sets(small), "-o", str(theirs)], cwd=REPO,
                   check=True, capture_output=True)
    for folder in ["curves", "sets", "runs", "maps"]:
        assert _files(mine, folder) == _files(theirs, folder), folder
    assert (mine / "REPORT.md").read_bytes() == (theirs / "REPORT.md").read_bytes()
    assert [p["map"] for p in summary["panels"]] == ["strong", "weak"]
    assert all(p["claims"] == [] for p in summary["panels"])


def test_a_sweep_from_python_is_the_sweep_from_atx(tmp_path, atx):
    grid = {"rtp.phi": [0.1, 0.2]}
    mine = tmp_path / "python"
    summary = at.sweep(mine, grid=grid, overrides=SMALL, quick=True)
    theirs = tmp_path / "atx"
    subprocess.run(
        [str(atx), "-q", "sweep", "--quick", "--grid", "rtp.phi=0.1,0.2", *_sets(SMALL), "-o", str(theirs)],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    assert summary is not None and len(summary["cells"]) == 2
    for folder in ["cells"]:
        ours = {k: v for k, v in _files(mine, folder).items()}
        atxs = {k: v for k, v in _files(theirs, folder).items()}
        assert ours.keys() == atxs.keys()
        for name in ours:
            if name.endswith((".png", ".svg")) or "/curves/" in name or "/sets/" in name or "/runs/" in name:
                assert ours[name] == atxs[name], name


# Bad input, the same message from both front doors.
BAD = [
    ({"rtp.phi": 1.5}, "rtp.phi"),
    ({"learner.episodes": 0}, "learner.episodes"),
    ({"runs": 10**12}, "runs"),
    ({"learner.alpha": "fast"}, "learner.alpha"),
    ({"rtp.psi": 0.1}, "rtp.psi"),
    ({"auxiliary_solver.learner.epsilon": [0.5, 0.0]}, "auxiliary_solver.learner.epsilon"),
    ({"significance": 2.0}, "significance"),
    ({"learner.tilings": 10**6}, "learner.tilings"),
]


@pytest.mark.parametrize("overrides,key", BAD)
def test_bad_config_values_give_the_clis_message(tmp_path, atx, overrides, key):
    with pytest.raises(ValueError) as err:
        at.figure8(tmp_path / "py", overrides=overrides)
    out = subprocess.run(
        [str(atx), "figure8", *_sets(overrides), "-o", str(tmp_path / "cli")],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0
    cli = out.stderr.strip().removeprefix("error: ")
    assert str(err.value) == cli
    assert key in cli
    # Nothing was written by either.
    assert not (tmp_path / "py").exists() and not (tmp_path / "cli").exists()


def test_bad_python_arguments_name_the_argument(tmp_path):
    with pytest.raises(ValueError, match="^overrides"):
        at.figure8(tmp_path / "x", overrides=[("runs", 2)])
    with pytest.raises(ValueError, match="^overrides: runs"):
        at.figure8(tmp_path / "x", overrides={"runs": object()})
    with pytest.raises(ValueError, match="^shard"):
        at.figure8(tmp_path / "x", shard=(3, 2))
    with pytest.raises(ValueError, match="^continuous_actions"):
        at.figure8(tmp_path / "x", continuous=True, continuous_actions=True)
    with pytest.raises(ValueError, match="^continuous_actions: give at most one"):
        at.figure8(tmp_path / "x", continuous_actions=True, mountain_car=True)
    with pytest.raises(ValueError, match="^grid"):
        at.sweep(tmp_path / "x", grid={"rtp.phi": 0.1})


def test_sizes_beyond_the_clis_limits_are_refused_naming_the_argument():
    import gymnasium as gym

    grid = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    for kwargs, name in [
        (dict(runs=10**9), "runs"),
        (dict(episodes=10**10, checkpoint_every=10**6), "episodes"),
        (dict(episodes=10**6, checkpoint_every=1), "checkpoint_every"),
        (dict(tilings=10**6), "tilings"),
    ]:
        with pytest.raises(ValueError, match=f"^{name}"):
            at.learn(grid, **kwargs)
    for kwargs, name in [(dict(trials=10**6, episodes=10), "trials"), (dict(episodes=10**12), "episodes")]:
        with pytest.raises(ValueError, match=rf"^{name}\b"):
            at.transfer(grid, **kwargs)
