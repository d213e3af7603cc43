"""transfer() and learn() on Python environments through the callback:
errors, bad arguments, interruption."""

from __future__ import annotations

import signal
import threading
import time
import _thread
import traceback

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at


class Corridor(gym.Env):
    """A corridor of `n` cells; action 2 moves right, 1 stays, 0 moves
    left, anything else is wasted; reaching the right end gives +1."""

    def __init__(self, n=6, actions=8):
        self.n = n
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        self.s = max(0, min(self.n - 1, self.s + {0: -1, 1: 0, 2: 1}.get(int(action), 0)))
        done = self.s == self.n - 1
        return self.s, (1.0 if done else -0.1), done, False, {}


def test_transfer_on_a_python_env_keeps_the_useful_action():
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    regular = at.transfer(env, method="regular", episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    assert regular.actions == [2]
    rtp = at.transfer(env, method="rtp", episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    assert 2 in rtp.actions and len(rtp) >= len(regular)
    again = at.transfer(env, method="rtp", episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    assert again == rtp


def test_learn_on_a_python_env():
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    s = at.ActionSet(at.ActionSpace.plain(8), [0, 1, 2])
    curves = at.learn(env, s, episodes=200, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2)
    assert curves.best.shape == (2, 5)
    # The greedy policy reaches the end: 4 steps of -0.1 and +1.
    assert curves.best[:, -1] == pytest.approx([0.6, 0.6])


def test_learn_on_a_box_env():
    env = at.DiscretizedActions(gym.make("Pendulum-v1"), levels=5)
    curves = at.learn(env, None, episodes=4, runs=1, checkpoint_every=2, eval_episodes=1)
    assert curves.best.shape == (1, 3) and curves.steps == 4 * 200


class Raises(gym.Wrapper):
    def __init__(self, env, after):
        super().__init__(env)
        self.after = after
        self.calls = 0

    def step(self, action):
        self.calls += 1
        if self.calls > self.after:
            raise_from_the_environment()
        return self.env.step(action)


class EnvFailure(Exception):
    pass


def raise_from_the_environment():
    raise EnvFailure("the environment broke")


@pytest.mark.parametrize("call", ["transfer", "learn"])
def test_an_exception_in_step_surfaces_with_its_traceback(call):
    env = Raises(gym.wrappers.TimeLimit(Corridor(), 50), after=300)
    with pytest.raises(EnvFailure, match="the environment broke") as info:
        if call == "transfer":
            at.transfer(env, episodes=10_000)
        else:
            at.learn(env, episodes=10_000, eval_env=Corridor())
    frames = [f.name for f in traceback.extract_tb(info.value.__traceback__)]
    assert frames[-2:] == ["step", "raise_from_the_environment"]
    # The run stopped at the failure: no further calls into the environment.
    assert env.calls == 301


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"phi": 1.5}, "phi"),
        ({"phi": -0.1}, "phi"),
        ({"episodes": 0}, "episodes"),
        ({"trials": 0}, "trials"),
        ({"method": "best"}, "method"),
    ],
)
def test_bad_transfer_arguments_name_themselves(kwargs, name):
    for env in (gym.make("action_transfer/GridWorld-v0"), Corridor()):
        with pytest.raises(ValueError, match=f"^{name}"):
            at.transfer(env, **{"episodes": 10, **kwargs})


def test_a_box_action_space_is_refused():
    with pytest.raises(ValueError, match="^env: the action space must be Discrete"):
        at.transfer(gym.make("Pendulum-v1"), episodes=10)
    with pytest.raises(ValueError, match="^env"):
        at.learn(gym.make("Pendulum-v1"), episodes=10)


def test_bad_learn_arguments_name_themselves():
    env = gym.make("action_transfer/GridWorld-v0")
    for kwargs, name in [({"episodes": 0}, "episodes"), ({"runs": 0}, "runs"), ({"epsilon": 2.0}, "epsilon"),
                         ({"checkpoint_every": 0}, "checkpoint_every"), ({"alpha": float("nan")}, "alpha")]:
        for e in (env, Corridor()):
            with pytest.raises(ValueError, match=name):
                at.learn(e, **{"episodes": 10, **kwargs})


def test_a_huge_table_is_refused():
    env = Corridor()
    env.observation_space = gym.spaces.Discrete(10**12)
    with pytest.raises(ValueError, match="^env"):
        at.transfer(env, episodes=10)


def test_an_unbounded_box_observation_is_refused():
    env = at.DiscretizedActions(gym.make("MountainCarContinuous-v0"))
    env.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,))
    with pytest.raises(ValueError, match="observation_space"):
        at.transfer(env, episodes=10)


@pytest.fixture
def sigint():
    """Python's own SIGINT handler, even where the test runner was started
    with SIGINT ignored (a background job), and a way to deliver it after a
    delay, as Ctrl-C would."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timers = []

    def after(seconds):
        timer = threading.Timer(seconds, _thread.interrupt_main)
        timers.append(timer)
        timer.start()

    yield after
    for t in timers:
        t.cancel()
    signal.signal(signal.SIGINT, previous)


# Uninterrupted, each run below takes hundreds of millions of steps (tens of
# seconds at least); Ctrl-C comes after 0.5 s and must stop it within 4 s.


def test_ctrl_c_stops_a_builtin_run(sigint):
    env = gym.make("action_transfer/GridWorld-v0")
    start = time.monotonic()
    sigint(0.5)
    with pytest.raises(KeyboardInterrupt):
        at.learn(env, episodes=2_000_000, runs=2, checkpoint_every=1000)
    assert time.monotonic() - start < 4
    # And the auxiliary solver.
    start = time.monotonic()
    sigint(0.5)
    with pytest.raises(KeyboardInterrupt):
        at.transfer(env, episodes=5_000_000)
    assert time.monotonic() - start < 4


def test_ctrl_c_stops_a_callback_run(sigint):
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    start = time.monotonic()
    sigint(0.5)
    with pytest.raises(KeyboardInterrupt):
        at.transfer(env, episodes=1_000_000)
    assert time.monotonic() - start < 4


def test_ctrl_c_stops_an_exact_solve(sigint):
    # 360,000 cells: value iteration runs for tens of seconds uninterrupted;
    # it checks the stop flag after every sweep.
    text = "\n".join(["G" + "." * 599] + ["." * 600] * 599) + "\n"
    env = gym.make("action_transfer/GridWorld-v0", map=text)
    start = time.monotonic()
    sigint(0.5)
    with pytest.raises(KeyboardInterrupt):
        at.transfer(env, solver="exact")
    assert time.monotonic() - start < 4
