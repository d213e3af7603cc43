"""Budgets and feedback: total_timesteps, progress_bar and callback in
transfer() and learn()."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor

NEARLY_ALL = "so it transfers little"

HORIZON = 50


class Counted(gym.Wrapper):
    """Counts the steps taken through it (this instance only)."""

    def __init__(self, env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def corridor():
    return gym.wrappers.TimeLimit(Corridor(), HORIZON)


def grid():
    return gym.make("action_transfer/GridWorld-v0", map="primary")


def learn_small(env, **kw):
    """learn() on the corridor with a separate evaluation env (whose steps
    are not learning steps)."""
    kw.setdefault("checkpoint_every", 50)
    return at.learn(env, eval_env=corridor(), eval_episodes=1, initial_q=1.0, **kw)


@pytest.mark.parametrize("runs", [1, 3])
def test_total_timesteps_ends_each_run_at_the_first_episode_boundary_after_it(runs):
    env = Counted(corridor())
    total = 1234
    curves = learn_small(env, total_timesteps=total, runs=runs)
    assert env.steps == curves.steps
    # Each run takes at least `total` steps and ends within one episode of it.
    assert runs * total <= env.steps < runs * (total + HORIZON)
    # The last policy is scored: the final checkpoint is no multiple of 50
    # unless the run happened to end on one, and every run reached it.
    assert curves.values.shape == (runs, len(curves.episodes))
    assert curves.episodes[0] == 0 and curves.episodes[-1] > 0


def test_total_timesteps_on_a_builtin_world_bounds_the_steps():
    total = 5000
    curves = at.learn(grid(), total_timesteps=total, runs=2, checkpoint_every=10)
    # Built-in episodes are at most 100 steps.
    assert 2 * total <= curves.steps < 2 * (total + 100)


def test_a_budget_is_one_of_episodes_and_total_timesteps():
    for env in (corridor(), grid()):
        with pytest.raises(ValueError, match=r"^episodes, total_timesteps: give one budget, not both"):
            at.learn(env, episodes=10, total_timesteps=100)
    with pytest.raises(ValueError, match=r"^episodes, total_timesteps: give one for a Python environment"):
        at.learn(corridor())
    for bad in (0, -5, 1.5, True):
        with pytest.raises(ValueError, match=r"^total_timesteps: "):
            at.learn(corridor(), total_timesteps=bad)
    with pytest.raises(ValueError, match=r"^total_timesteps is 10000000000; the limit is 1000000000"):
        at.learn(grid(), total_timesteps=10**10)


def test_the_builtin_default_of_learn_is_unchanged():
    # The default budget on a built-in world is 30,000 episodes, as before.
    default = at.learn(grid(), checkpoint_every=5000, seed=9)
    same_curves(default, at.learn(grid(), episodes=30_000, checkpoint_every=5000, seed=9))
    assert default.episodes[-1] == 30_000


def test_a_callback_that_returns_false_stops_learn_early_with_the_curves_so_far():
    calls = []

    def callback(stats):
        calls.append(stats)
        return False

    env = Counted(corridor())
    budget = 10**6
    curves = learn_small(env, total_timesteps=budget, runs=3, callback=callback)
    assert calls and set(calls[0]) == {"steps", "episodes", "elapsed", "run"}
    assert calls[0]["run"] == 0
    # Stopped at the first episode boundary after the first call: one run,
    # fewer steps than the budget, its last policy scored.
    assert curves.values.shape[0] == 1
    assert env.steps == curves.steps <= HORIZON
    assert curves.episodes.tolist() == [0, 1]


def test_a_callback_stops_a_builtin_run():
    episodes = 10**6
    curves = at.learn(grid(), episodes=episodes, runs=2, checkpoint_every=10_000, callback=lambda s: False)
    assert curves.steps < 2 * episodes * 100
    assert curves.episodes[-1] < episodes


def test_a_callback_that_returns_false_makes_transfer_raise():
    for env, episodes in ((corridor(), 10**6), (grid(), 10**7)):
        with pytest.raises(RuntimeError, match=r"^callback: returned False after \d+ steps"):
            at.transfer(env, episodes=episodes, callback=lambda s: False)


@pytest.mark.parametrize("kind", ["python", "builtin"])
def test_an_exception_in_the_callback_propagates(kind):
    class Boom(Exception):
        pass

    def callback(stats):
        raise Boom(f"at {stats['steps']} steps")

    env = corridor() if kind == "python" else grid()
    episodes = 10**6 if kind == "python" else 10**7
    with pytest.raises(Boom, match="^at "):
        at.transfer(env, episodes=episodes, callback=callback)
    with pytest.raises(Boom, match="^at "):
        if kind == "python":
            learn_small(env, total_timesteps=10**6, callback=callback)
        else:
            at.learn(env, episodes=10**6, checkpoint_every=10_000, callback=callback)


def test_bad_feedback_arguments():
    with pytest.raises(ValueError, match=r"^callback: expected a callable"):
        at.learn(corridor(), episodes=5, callback=3)
    with pytest.raises(ValueError, match=r"^progress_bar: expected True or False"):
        at.transfer(corridor(), episodes=5, progress_bar="yes")


def same_curves(a, b):
    for name in ("episodes", "values", "best", "best_mean", "value_mean"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.steps == b.steps


def test_feedback_changes_no_result_and_the_bar_writes_to_stderr(capfd):
    def go_on(stats):
        return None

    def quiet(**kw):
        out = capfd.readouterr()
        assert out.err == "" and out.out == ""

    # learn on a Python env: by episodes (the callback takes the budgeted loop)
    # and by steps.
    plain = learn_small(corridor(), episodes=300, runs=2)
    quiet()
    for kw in ({"progress_bar": True}, {"callback": go_on}, {"progress_bar": True, "callback": lambda s: True}):
        same_curves(learn_small(corridor(), episodes=300, runs=2, **kw), plain)
    assert "learn" in capfd.readouterr().err
    by_steps = learn_small(corridor(), total_timesteps=2000)
    same_curves(learn_small(corridor(), total_timesteps=2000, progress_bar=True, callback=go_on), by_steps)
    assert "steps" in capfd.readouterr().err

    # learn on a built-in world.
    plain = at.learn(grid(), episodes=2000, runs=2, seed=3, checkpoint_every=500)
    quiet()
    same_curves(at.learn(grid(), episodes=2000, runs=2, seed=3, checkpoint_every=500, progress_bar=True,
                         callback=go_on), plain)
    assert "episodes" in capfd.readouterr().err

    # transfer, on both.
    for env, episodes in ((corridor(), 2000), (grid(), 20_000)):
        # 20,000 episodes leave most of the grid's 164 actions greedy somewhere.
        expected = [NEARLY_ALL] if env.action_space.n == 164 else []
        with expected_warnings(*expected):
            plain = at.transfer(env, episodes=episodes, seed=4)
        quiet()
        with expected_warnings(*expected):
            fed = at.transfer(env, episodes=episodes, seed=4, progress_bar=True, callback=go_on)
        assert fed == plain and fed.to_json() == plain.to_json()
        err = capfd.readouterr().err.replace(",", "")
        # The plain line says "2000/2000 episodes"; tqdm's, when installed,
        # "2000/2000 [00:01<00:00, 1500episodes/s]".
        assert "transfer" in err and f"{episodes}/{episodes}" in err and "episodes" in err
