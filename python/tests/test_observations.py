"""Observation spaces beyond a bounded one-dimensional Box: any shape
(flattened), bounds for unbounded spaces (clipped), tiles per dimension,
and one clear refusal for what cannot be tiled."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings


class Plane(gym.Env):
    """A point in [0, 1]^2 (observed in ``shape``) moved by one of five
    actions (stay, +-x, +-y) of 0.2; the episode ends at the corner (1, 1).
    With ``overshoot``, observations are scaled by it (so they leave the
    declared box)."""

    def __init__(self, shape=(2,), overshoot=1.0):
        self.shape, self.overshoot = shape, overshoot
        high = np.inf if overshoot != 1.0 else 1.0
        self.observation_space = gym.spaces.Box(0.0, high, shape, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(5)

    def _obs(self):
        return (self.x * self.overshoot).reshape(self.shape)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.zeros(2)
        return self._obs(), {}

    def step(self, action):
        moves = [(0, 0), (0.2, 0), (-0.2, 0), (0, 0.2), (0, -0.2)]
        self.x = np.clip(self.x + moves[int(action)], 0.0, 1.0)
        done = bool(np.all(self.x >= 1.0 - 1e-9))
        return self._obs(), (0.0 if done else -1.0), done, False, {}


#: What a run of 60 episodes on the plane warns of: too short to leave any
#: action out, or to reach the corner greedily.
SHORT = ("the set keeps 5 of 5 actions", "the learned greedy policy reached no terminal state")


def _set(env, **kwargs):
    kwargs.setdefault("episodes", 60)
    kwargs.setdefault("max_episode_steps", 40)
    return at.transfer(env, seed=3, **kwargs)


def test_a_box_of_any_shape_is_learned_as_its_flattened_points():
    with expected_warnings(*SHORT):
        flat = _set(Plane((2,)))
        for shape in [(2, 1), (1, 2), (1, 1, 2)]:
            assert _set(Plane(shape)) == flat, shape


def test_tiles_per_dim_is_one_count_or_one_per_dimension():
    with expected_warnings(*SHORT):
        assert _set(Plane(), tiles_per_dim=[5, 5]) == _set(Plane(), tiles_per_dim=5)
        assert _set(Plane(), tiles_per_dim=(5, 5)) == _set(Plane(), tiles_per_dim=5)
        # The counts are used: one tile over x makes every x alike.
        assert _set(Plane(), tiles_per_dim=[1, 5]).diagnostics != _set(Plane(), tiles_per_dim=5).diagnostics
    with pytest.raises(ValueError, match=r"^tiles_per_dim: 3 numbers for a Box of 2 dimensions"):
        _set(Plane(), tiles_per_dim=[4, 4, 4])
    with pytest.raises(ValueError, match=r"^tiles_per_dim\[1\]"):
        _set(Plane(), tiles_per_dim=[4, 0])
    with pytest.raises(ValueError, match=r"^tiles_per_dim"):
        at.learn(Plane(), episodes=5, runs=1, tiles_per_dim=[4])


def test_bounds_clip_an_unbounded_box_into_the_tiles():
    unbounded = Plane(overshoot=2.0)  # declares [0, inf) and reaches 2
    with pytest.raises(ValueError, match=r"give bounds=\(low, high\)"):
        _set(unbounded)
    # Clipped into [0, 1]^2 after scaling by 2: the same points as the
    # unscaled plane where x <= 0.5, so a valid run; every observation
    # it learned from is inside the bounds.
    with expected_warnings(*SHORT):
        s = _set(unbounded, bounds=(0.0, 1.0))
        assert s.diagnostics["episodes"] == 60
        # Arrays of the observation's shape, or numbers, mean the same bounds.
        assert _set(unbounded, bounds=([0.0, 0.0], [1.0, 1.0])) == s
    # learn clips env and eval_env alike.
    curves = at.learn(unbounded, episodes=10, runs=1, bounds=(0.0, 1.0), eval_episodes=2, checkpoint_every=5)
    assert curves.values.shape == (1, 3)


@pytest.mark.parametrize(
    "bounds",
    [(1.0,), ([0.0] * 3, [1.0] * 3), (1.0, 0.0), (0.0, np.inf), (np.nan, 1.0), "01", 5],
)
def test_bad_bounds_are_one_error_naming_bounds(bounds):
    with pytest.raises(ValueError, match=r"^bounds: "):
        _set(Plane(overshoot=2.0), bounds=bounds)


def test_bounds_need_a_box():
    env = gym.make("FrozenLake-v1")
    with pytest.raises(ValueError, match=r"^bounds: only a Box"):
        at.transfer(env, episodes=5, bounds=(0, 1), builtin=False)


def test_a_dict_observation_is_refused_with_what_to_do():
    class Pair(Plane):
        def __init__(self):
            super().__init__()
            self.observation_space = gym.spaces.Dict({"x": gym.spaces.Box(0.0, 1.0, (2,))})

    with pytest.raises(ValueError, match=r"^env: .*FlattenObservation"):
        _set(Pair())
    # Flattened, it is learned as the plane.
    with expected_warnings(*SHORT):
        assert _set(gym.wrappers.FlattenObservation(gym.wrappers.TransformObservation(
            Plane(), lambda o: {"x": o}, gym.spaces.Dict({"x": gym.spaces.Box(0.0, 1.0, (2,), dtype=np.float64)})
        ))) == _set(Plane())
