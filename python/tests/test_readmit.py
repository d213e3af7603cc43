"""``readmit=``: learning with a transferred set that lets the excluded
actions back in, the same learner as ``atx learn --readmit``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import run_atx
from test_callback import Corridor
from test_transfer import read_curve


def corner_set(env):
    """The exact regular set of the corner map: only S and E."""
    aux = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    return at.transfer(aux, method="regular", solver="exact")


def test_learn_with_readmission_is_atx_learns(atx, tmp_path):
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    s = corner_set(env)
    path = tmp_path / "corner.json"
    path.write_text(s.to_json())
    out = tmp_path / "curve.csv"
    run_atx(atx, "learn", "maps/primary.txt", "--actions", str(path), "--readmit", "--episodes", "1500",
            "--runs", "3", "--seed", "2", "--checkpoint-every", "500", "-o", str(out))
    curves = at.learn(env, s, episodes=1500, runs=3, seed=2, checkpoint_every=500, label="learn/corner",
                      readmit=True)
    np.testing.assert_array_equal(curves.mean, read_curve(out)["mean"])
    plain = at.learn(env, s, episodes=1500, runs=3, seed=2, checkpoint_every=500, label="learn/corner")
    assert not np.array_equal(plain.best, curves.best)
    # A dict of keys is the CLI's --set readmit.KEY=VALUE.
    run_atx(atx, "learn", "maps/primary.txt", "--actions", str(path), "--set", "readmit.share=0.3",
            "--episodes", "1500", "--runs", "3", "--seed", "2", "--checkpoint-every", "500", "-o", str(out))
    shared = at.learn(env, s, episodes=1500, runs=3, seed=2, checkpoint_every=500, label="learn/corner",
                      readmit={"share": 0.3})
    np.testing.assert_array_equal(shared.mean, read_curve(out)["mean"])


def test_a_python_env_learns_the_action_its_set_lacks():
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    stay_or_left = at.ActionSet(at.ActionSpace.plain(8), [0, 1])
    kwargs = dict(episodes=300, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2)
    plain = at.learn(env, stay_or_left, **kwargs)
    # Without the right move the end is never reached: 50 steps of -0.1.
    assert plain.best[:, -1] == pytest.approx([-5.0, -5.0])
    readmitting = at.learn(env, stay_or_left, readmit={"initial_q": -10.0}, **kwargs)
    # With it, the greedy policy walks right: 4 steps of -0.1 and +1.
    assert readmitting.best[:, -1] == pytest.approx([0.6, 0.6])


@pytest.mark.parametrize("readmit, message", [
    ({"share": 0}, r"^readmit.share: must be in \(0, 1\], found 0"),
    ({"margin": 2}, r"^readmit.margin: must be in \[0, 1\], found 2"),
    ({"shar": 0.1}, r'^readmit: unknown field `shar`, expected one of `share`, `margin`, `initial_q`$'),
    ({"share": "x"}, r"^readmit.share: expected a number"),
    ("yes", r"^readmit: expected True, False or a dict"),
    ({"initial_q": 20.0}, r"^readmit.initial_q: must be below the learner's initial_q 10"),
])
def test_bad_readmission_is_one_error_naming_the_key(readmit, message):
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    s = at.ActionSet(env.unwrapped.action_transfer_space, list(range(41)))
    with pytest.raises(ValueError, match=message):
        at.learn(env, s, episodes=10, readmit=readmit)


def test_readmission_needs_a_set_that_excludes_actions_and_a_pessimistic_start():
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    with pytest.raises(ValueError, match="^readmit: the full action set excludes no action"):
        at.learn(env, None, episodes=10, readmit=True)
    corridor = gym.wrappers.TimeLimit(Corridor(), 50)
    with pytest.raises(ValueError, match="^readmit.initial_q: the task has no reward model"):
        at.learn(corridor, at.ActionSet(at.ActionSpace.plain(8), [0, 1]), episodes=10, readmit=True)
