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
    # The corner set keeps no N and no W action: by default both come back
    # whole; whole_groups=False re-admits them on evidence only.
    run_atx(atx, "learn", "maps/primary.txt", "--actions", str(path), "--set", "readmit.whole_groups=false",
            "--episodes", "1500", "--runs", "3", "--seed", "2", "--checkpoint-every", "500", "-o", str(out))
    evidence = at.learn(env, s, episodes=1500, runs=3, seed=2, checkpoint_every=500, label="learn/corner",
                        readmit={"whole_groups": False})
    np.testing.assert_array_equal(evidence.mean, read_curve(out)["mean"])
    assert not np.array_equal(evidence.best, curves.best)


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


class Strides(gym.Env):
    """A corridor of 8 cells with two kinds of move, left and right, each
    of stride 1 or 2; reaching the right end gives +1, a step -0.1."""

    # The groups, declared to the library as its action space.
    action_transfer_space = at.ActionSpace(
        ["left", "right"], [("L1", 0, 1.0), ("L2", 0, 2.0), ("R1", 1, 1.0), ("R2", 1, 2.0)])

    def __init__(self):
        self.observation_space = gym.spaces.Discrete(8)
        self.action_space = gym.spaces.Discrete(4)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        move = [-1, -2, 1, 2][int(action)]
        self.s = max(0, min(7, self.s + move))
        done = self.s == 7
        return self.s, (1.0 if done else -0.1), done, False, {}


def test_a_kind_of_move_the_set_lacks_entirely_comes_back_whole():
    env = gym.wrappers.TimeLimit(Strides(), 50)
    left = at.ActionSet(Strides.action_transfer_space, [0, 1])
    kwargs = dict(episodes=200, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2)
    assert at.learn(env, left, **kwargs).best[:, -1] == pytest.approx([-5.0, -5.0])
    # Every excluded action is a right move: the group comes back whole, and
    # no pessimistic start is needed since nothing is left to re-admit on
    # evidence. The greedy policy strides right: 3 steps of -0.1 and +1.
    whole = at.learn(env, left, readmit=True, **kwargs)
    assert whole.best[:, -1] == pytest.approx([0.7, 0.7])
    with pytest.raises(ValueError, match="^readmit.initial_q: the task has no reward model"):
        at.learn(env, left, readmit={"whole_groups": False}, **kwargs)


@pytest.mark.parametrize("readmit, message", [
    ({"share": 0}, r"^readmit.share: must be in \(0, 1\], found 0"),
    ({"margin": 2}, r"^readmit.margin: must be in \[0, 1\], found 2"),
    ({"shar": 0.1},
     r'^readmit: unknown field `shar`, expected one of `share`, `margin`, `initial_q`, `whole_groups`$'),
    ({"whole_groups": 1}, r"^readmit.whole_groups: expected True or False, found 1$"),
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
