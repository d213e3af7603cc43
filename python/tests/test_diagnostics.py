"""What a learned auxiliary run reports: its diagnostics on the set, and a
TransferWarning for a solution not to trust."""

import warnings

import gymnasium as gym
import pytest

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor


def test_a_short_builtin_run_reports_its_curve_and_warns_of_a_bloated_set():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_c")
    with pytest.warns(at.TransferWarning, match="keeps .* of 164 actions"):
        rtp = at.transfer(env, episodes=20_000, seed=3)  # far short of the paper's 10^6
    d = rtp.diagnostics
    assert d["episodes"] == 20_000 and len(d["curve"]) == 100
    assert d["steps"] == 20_000 * 100  # 100-step episodes
    assert [b["episode"] for b in d["curve"]] == list(range(200, 20_001, 200))
    # The grid world's goal is absorbing: termination is not judged.
    assert d["terminates"] is False and d["terminated"] == 0
    assert any("keeps" in w for w in d["warnings"])
    # The diagnostics describe the run, not the set.
    assert at.ActionSet.from_json(rtp.to_json(), rtp.space) == rtp
    assert at.ActionSet.from_json(rtp.to_json(), rtp.space).diagnostics is None


def test_a_run_that_never_reaches_the_goal_is_named():
    # A corridor of 30 cells walked for 5 steps: no episode can terminate.
    env = gym.wrappers.TimeLimit(Corridor(30), 5)
    with expected_warnings("no auxiliary episode reached a terminal state", "greedy only in states where they were never tried", "visited fewer times than there are actions"):
        rtp = at.transfer(env, episodes=50, seed=1)
    assert rtp.diagnostics["terminates"] is True
    assert rtp.diagnostics["terminated"] == 0


def test_a_sound_run_gives_no_warning():
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    with warnings.catch_warnings():
        warnings.simplefilter("error", at.TransferWarning)
        rtp = at.transfer(env, episodes=400, seed=1)
    assert rtp.diagnostics["terminated"] > 0
    assert rtp.diagnostics["warnings"] == []


def test_exact_solutions_carry_no_diagnostics():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    assert at.transfer(env, solver="exact").diagnostics is None
