"""``features=(f, n, k)``: the learner's own features. A hook that returns
tiles3's own indices must learn exactly what the built-in tile coding
learns; anything else a hook returns is checked and named."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import action_transfer as at

from conftest import expected_warnings
from test_solution import Line


def tiles3(low, high, tiles_per_dim, tilings):
    """Sutton's tiles3 as the guide describes the built-in coding: tiles
    ``(high - low) / tiles_per_dim`` wide, ``tilings`` tilings offset by
    1, 3, 5, ... quanta of a tile's ``1 / tilings``, dense indices (tiling
    major, the first dimension fastest). Returns ``(f, n, k)``."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    dims = len(low)
    scale = [tilings / ((high[i] - low[i]) / tiles_per_dim) for i in range(dims)]
    q_max = [math.ceil((high[i] - low[i]) * scale[i]) for i in range(dims)]
    counts = [(q_max[i] + (2 * i + 1) * (tilings - 1)) // tilings + 1 for i in range(dims)]
    per_tiling = math.prod(counts)

    def f(x):
        out = []
        for t in range(tilings):
            index, stride = t * per_tiling, 1
            for i in range(dims):
                q = min(max(math.floor((float(x[i]) - low[i]) * scale[i]), 0), q_max[i])
                index += ((q + t * (2 * i + 1)) // tilings) * stride
                stride *= counts[i]
            out.append(index)
        return out

    return f, per_tiling * tilings, tilings


def test_tiles3_indices_as_features_learn_exactly_the_builtin_tile_coding():
    hook = tiles3([0.0, 0.0], [1.0, 1.0], 4, 1)
    kwargs = dict(episodes=300, seed=3, initial_q=0.5, rtp=False)
    tiled = at.solve_auxiliary(gym.wrappers.TimeLimit(Line(dim=2), 100), tiles_per_dim=4, **kwargs)
    featured = at.solve_auxiliary(gym.wrappers.TimeLimit(Line(dim=2), 100), features=hook, **kwargs)
    assert featured.layout == {"kind": "features", "n_features": 25, "active": 1}
    assert featured.regular == tiled.regular
    assert featured.diagnostics["steps"] == tiled.diagnostics["steps"]
    # Feature c0 + 5 c1 is tile (c0, c1) of the one tiling.
    q = featured.q
    assert q.shape == (25, 4)
    for c0 in range(5):
        for c1 in range(5):
            assert q[c0 + 5 * c1].tolist() == tiled.q[0, c0, c1].tolist()
    for x in np.random.default_rng(0).uniform(0.0, 1.0, (30, 2)):
        assert featured.q_values(x).tolist() == tiled.q_values(x).tolist()
        assert featured.greedy(x) == tiled.greedy(x)
        (i,) = hook[0](x)
        assert featured.q_values(x).tolist() == q[i].tolist()


def test_features_of_several_tilings_learn_curves_exactly_as_the_builtin_coding():
    env = lambda: gym.wrappers.TimeLimit(Line(dim=2), 60)  # noqa: E731
    kwargs = dict(episodes=60, runs=2, seed=4, checkpoint_every=20, eval_episodes=2)
    tiled = at.learn(env(), tiles_per_dim=4, **kwargs)
    featured = at.learn(env(), features=tiles3([0.0, 0.0], [1.0, 1.0], 4, 8), **kwargs)
    assert np.array_equal(featured.values, tiled.values)
    assert featured.steps == tiled.steps


def test_rtp_over_features_is_reproducible_and_keeps_the_regular_set():
    hook = tiles3([0.0], [1.0], 10, 1)
    runs = [at.solve_auxiliary(gym.wrappers.TimeLimit(Line(), 100), episodes=300, seed=8, features=hook)
            for _ in range(2)]
    assert runs[0].rtp == runs[1].rtp and runs[0].rtp is not None
    assert set(runs[0].regular.actions) <= set(runs[0].rtp.actions)
    assert json.loads(runs[0].rtp.to_json())["phi"] == 0.1
    assert at.transfer(gym.wrappers.TimeLimit(Line(), 100), episodes=300, seed=8, features=hook) == runs[0].rtp


class Rooms(gym.Env):
    """A Dict observation (a position and a flag) that tile coding cannot
    take: a walk on 0..4 to the right end, whose reward is the flag's."""

    def __init__(self):
        self.observation_space = gym.spaces.Dict(
            {"cell": gym.spaces.Discrete(5), "lit": gym.spaces.Discrete(2)}
        )
        self.action_space = gym.spaces.Discrete(3)

    def _obs(self):
        return {"cell": self.cell, "lit": int(self.cell % 2)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = 0
        return self._obs(), {}

    def step(self, action):
        self.cell = min(max(self.cell + (int(action) - 1), 0), 4)
        done = self.cell == 4
        return self._obs(), (1.0 if done else -0.1), done, False, {}


def test_a_dict_observation_is_learned_through_a_hook():
    hook = (lambda o: [o["cell"], 5 + o["lit"]], 7, 2)
    with expected_warnings("the set keeps 3 of 3 actions"):
        sol = at.solve_auxiliary(gym.wrappers.TimeLimit(Rooms(), 30), episodes=400, seed=1, features=hook)
    assert sol.q.shape == (7, 3)
    assert sol.greedy({"cell": 2, "lit": 0}) == 2  # right, towards the goal
    assert sol.diagnostics["terminated"] > 0
    assert 2 in sol.regular.actions
    with pytest.raises(ValueError, match="^env: .*features=\\(f, n, k\\)"):
        at.transfer(gym.wrappers.TimeLimit(Rooms(), 30), episodes=10)


def test_a_saved_solution_over_features_needs_its_hook_again(tmp_path):
    hook = tiles3([0.0], [1.0], 10, 2)
    with expected_warnings("the set keeps 4 of 4 actions"):
        sol = at.solve_auxiliary(gym.wrappers.TimeLimit(Line(), 100), episodes=200, seed=2, features=hook)
    sol.save(tmp_path / "s.npz")
    bare = at.AuxiliarySolution.load(tmp_path / "s.npz")
    assert np.array_equal(bare.q, sol.q) and bare.regular == sol.regular
    with pytest.raises(ValueError, match="^features: .*load\\(path, features=f\\)"):
        bare.greedy(np.array([0.5]))
    back = at.AuxiliarySolution.load(tmp_path / "s.npz", features=hook[0])
    points = np.random.default_rng(3).uniform(0.0, 1.0, (20, 1))
    assert [back.greedy(x) for x in points] == [sol.greedy(x) for x in points]
    action, _ = back.predict(points)
    assert action.tolist() == [sol.greedy(x) for x in points]
    # A hook that returns an index out of range is refused as the learner refuses it.
    wrong = at.AuxiliarySolution.load(tmp_path / "s.npz", features=lambda x: [0, 999])
    with pytest.raises(ValueError, match="^features: the observation gives feature index 999, outside 0..22"):
        wrong.greedy(np.array([0.5]))


def test_a_vector_environment_feeds_each_copy_through_the_hook():
    hook = tiles3([0.0, 0.0], [1.0, 1.0], 4, 1)
    make = lambda: SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Line(dim=2), 100)] * 3)  # noqa: E731
    with expected_warnings("the set keeps 4 of 4 actions"):
        tiled = at.solve_auxiliary(make(), episodes=150, seed=6, tiles_per_dim=4)
        featured = at.solve_auxiliary(make(), episodes=150, seed=6, features=hook)
    assert featured.regular == tiled.regular
    assert featured.diagnostics["steps"] == tiled.diagnostics["steps"]


def test_bounds_clip_what_the_hook_is_given():
    seen = []

    def hook(x):
        seen.append(np.asarray(x).copy())
        return [min(int(float(x[0]) * 4), 3)]

    env = gym.make("CartPole-v1")
    sol = at.solve_auxiliary(env, episodes=5, seed=1, bounds=(-0.5, 0.5), features=(hook, 4, 1), rtp=False)
    assert seen and all(np.all(np.abs(x) <= 0.5) for x in seen)
    assert seen[0].dtype == np.float32
    assert sol.q_values(np.array([0.4, 9.0, 0.0, 0.0], dtype=np.float32)).tolist() == sol.q[3].tolist()


@pytest.mark.parametrize(
    "features, message",
    [
        ((lambda x: [7], 5, 1), "^features: the observation from env.reset\\(\\) of episode 1 gives feature index 7, outside 0..5"),
        ((lambda x: [-1], 5, 1), "^features: .*gives feature index -1, outside 0..5"),
        ((lambda x: [0, 1], 5, 1), "^features: .*gives 2 feature indices, not the 1"),
        ((lambda x: [0.5], 5, 1), "^features: .*gives features \\[0.5\\], not a list of 1 indices in 0..5"),
        ((lambda x: [0], 5, 65), "^features: active_features: must be 1 to 64"),
        ((lambda x: [0], 0, 1), "^features: n: must be at least 1"),
        (("not a function", 5, 1), "^features: the first item must be a function"),
        ((lambda x: [0],), "^features: expected \\(f, n, k\\)"),
    ],
)
def test_a_bad_hook_or_feature_is_one_error_naming_features(features, message):
    with pytest.raises(ValueError, match=message):
        at.transfer(gym.wrappers.TimeLimit(Line(), 20), episodes=3, features=features)


def test_a_hook_out_of_range_later_in_a_run_names_the_step_and_episode():
    hook = (lambda x: [0 if x[0] < 0.45 else 99], 10, 1)
    with pytest.raises(ValueError, match="^features: the observation from env.step\\(\\) at step \\d+ of episode \\d+ gives feature index 99"):
        at.solve_auxiliary(gym.wrappers.TimeLimit(Line(), 100), episodes=500, seed=1, features=hook)


def test_tile_settings_beside_a_hook_and_a_builtin_world_are_refused():
    hook = (lambda x: [0], 1, 1)
    with pytest.raises(ValueError, match="^tiles_per_dim: has no effect with features="):
        at.transfer(Line(), episodes=3, features=hook, tiles_per_dim=4)
    with pytest.raises(ValueError, match="^state_tilings: has no effect with features="):
        at.learn(Line(), episodes=3, features=hook, state_tilings=4)
    world = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    with pytest.raises(ValueError, match="^builtin: a feature hook"):
        at.transfer(world, episodes=3, features=hook, builtin=True)
