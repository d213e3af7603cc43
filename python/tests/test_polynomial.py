"""``polynomial_degree=``: the polynomial coding over the action parameter
from Python, the same learner as ``atx ... --set
learner.polynomial_degree=D``."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import run_atx
from test_callback import Corridor
from test_transfer import read_curve


def test_transfer_with_a_polynomial_auxiliary_learner_is_atx_transfers(atx, tmp_path):
    aux = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    got = at.transfer(aux, episodes=3000, seed=4, polynomial_degree=2)
    out = tmp_path / "set.json"
    run_atx(atx, "transfer", "maps/aux_a.txt", "--episodes", "3000", "--seed", "4",
            "--set", "learner.polynomial_degree=2", "-o", str(out))
    cli = json.loads(out.read_text())
    ours = json.loads(got.to_json())
    assert ours["actions"] == cli["actions"]
    assert ours["actions"] != json.loads(at.transfer(aux, episodes=3000, seed=4).to_json())["actions"]


def test_learn_with_a_polynomial_coding_is_atx_learns(atx, tmp_path):
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    out = tmp_path / "curve.csv"
    run_atx(atx, "learn", "maps/primary.txt", "--actions", "full", "--episodes", "500", "--runs", "2",
            "--seed", "3", "--checkpoint-every", "100", "--set", "learner.polynomial_degree=2", "-o", str(out))
    curves = at.learn(env, None, episodes=500, runs=2, seed=3, checkpoint_every=100, polynomial_degree=2)
    np.testing.assert_array_equal(curves.mean, read_curve(out)["mean"])


@pytest.mark.parametrize("degree, message", [(0, "at least 1"), (9, "must be 1 to 8"), (2.0, "integer")])
def test_a_bad_degree_is_one_error_naming_it(degree, message):
    aux = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    with pytest.raises(ValueError, match=f"^polynomial_degree: .*{message}"):
        at.transfer(aux, episodes=10, polynomial_degree=degree)
    with pytest.raises(ValueError, match=f"^polynomial_degree: .*{message}"):
        at.learn(aux, episodes=10, polynomial_degree=degree)


def test_actions_without_a_parameter_refuse_a_polynomial_coding():
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    with pytest.raises(ValueError, match="^polynomial_degree: .*no action of this space has one"):
        at.transfer(env, episodes=10, polynomial_degree=2)
