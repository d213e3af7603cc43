"""Learning curves as files and tables: ``Curves.to_csv`` writes the bytes
``atx learn -o`` writes for the same runs, and ``to_frame`` gives the same
numbers as a pandas DataFrame."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at
from conftest import run_atx


def test_to_csv_writes_what_atx_learn_writes(atx, repo, tmp_path):
    primary = gym.make("action_transfer/GridWorld-v0", map="primary")
    curves = at.learn(primary, None, episodes=300, runs=3, seed=5, checkpoint_every=100)
    mine = tmp_path / "py.csv"
    curves.to_csv(mine)
    theirs = tmp_path / "atx.csv"
    run_atx(atx, "learn", "maps/primary.txt", "--actions", "full", "--episodes", "300", "--runs", "3",
            "--seed", "5", "--checkpoint-every", "100", "-o", str(theirs))
    assert mine.read_bytes() == theirs.read_bytes()
    header = mine.read_text().splitlines()[0]
    assert header == "episode,mean,std_error,ci95_lower,ci95_upper,raw_mean"


def test_to_csv_refuses_what_is_not_a_regular_file(tmp_path):
    primary = gym.make("action_transfer/GridWorld-v0", map="primary")
    curves = at.learn(primary, None, episodes=100, runs=1, seed=1)
    with pytest.raises(ValueError, match=r"is not a regular file"):
        curves.to_csv(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"a FIFO"):
        curves.to_csv(fifo)
    with pytest.raises(ValueError, match=r"^path: expected a file path"):
        curves.to_csv(3.5)


def test_to_frame_holds_the_mean_curve():
    pd = pytest.importorskip("pandas")
    primary = gym.make("action_transfer/GridWorld-v0", map="primary")
    curves = at.learn(primary, None, episodes=200, runs=2, seed=2, checkpoint_every=100)
    frame = curves.to_frame()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == ["episode", "best_mean", "std_error", "ci95_lower", "ci95_upper", "value_mean",
                                   "mean_steps"]
    np.testing.assert_array_equal(frame["mean_steps"].to_numpy(), curves.mean_steps)
    np.testing.assert_array_equal(frame["episode"].to_numpy(), curves.episodes)
    np.testing.assert_array_equal(frame["best_mean"].to_numpy(), curves.best_mean)
    np.testing.assert_array_equal(frame["value_mean"].to_numpy(), curves.value_mean)


def test_to_frame_holds_the_success_curve():
    pd = pytest.importorskip("pandas")
    from test_success import Goal, learned

    curves = learned(Goal(slip=0.5))
    frame = curves.to_frame()
    assert list(frame.columns)[-3:] == ["mean_steps", "success_mean", "success_std_error"]
    np.testing.assert_array_equal(frame["success_mean"].to_numpy(), curves.success_mean)
    np.testing.assert_array_equal(frame["success_std_error"].to_numpy(), curves.success_std_error)
