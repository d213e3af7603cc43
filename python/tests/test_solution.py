"""``solve_auxiliary``: the learned values, their greedy policy, both sets,
the curve, save/load, and step budgets for the auxiliary run."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor


class Line(gym.Env):
    """A point on [0, 1] (or [0, 1]^2) moved by action 0 (left), 1 (right)
    or 2..k-1 (nothing); reaching x >= 0.9 in every coordinate gives +1."""

    def __init__(self, dim=1, actions=4):
        self.dim = dim
        self.observation_space = gym.spaces.Box(0.0, 1.0, (dim,), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(0.0, 0.5, self.dim)
        return self.x.copy(), {}

    def step(self, action):
        self.x = np.clip(self.x + {0: -0.1, 1: 0.1}.get(int(action), 0.0), 0.0, 1.0)
        done = bool(np.all(self.x >= 0.9))
        return self.x.copy(), (1.0 if done else -0.05), done, False, {}


def corridor():
    return gym.wrappers.TimeLimit(Corridor(), 50)


def test_the_solution_gives_transfers_sets_and_its_greedy_policy_gives_the_regular_set():
    kw = dict(episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    sol = at.solve_auxiliary(corridor(), **kw)
    assert sol.rtp == at.transfer(corridor(), method="rtp", **kw)
    assert sol.regular == at.transfer(corridor(), method="regular", **kw)
    assert sol.set == sol.rtp
    q = sol.q
    assert q.shape == (6, 8) and q.dtype == np.float32 and not q.flags.writeable
    assert sol.actions.tolist() == list(range(8))
    for s in range(6):
        assert sol.q_values(s).tolist() == q[s].tolist()
        assert sol.greedy(s) == int(np.argmax(q[s]))  # numpy's argmax also takes the first maximum
    # The regular set is the greedy actions of the states the run acted in
    # (all but the terminal right end).
    assert {sol.greedy(s) for s in range(5)} == set(sol.regular.actions) == {2}
    # Moving right is worth more than staying, everywhere it was learned.
    assert all(q[s, 2] > q[s, 1] for s in range(5))
    action, state = sol.predict(np.array([0, 3, 4]))
    assert action.tolist() == [2, 2, 2] and state is None
    assert sol.predict(0)[0].shape == ()


def test_without_rtp_only_the_regular_set_is_learned():
    sol = at.solve_auxiliary(corridor(), episodes=500, seed=1, rtp=False)
    assert sol.rtp is None and sol.set == sol.regular
    assert sol.regular == at.transfer(corridor(), method="regular", episodes=500, seed=1)
    with pytest.raises(ValueError, match="^rtp: "):
        at.solve_auxiliary(corridor(), episodes=5, rtp="yes")


def test_a_builtin_solution_is_transfers_run():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_b")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        sol = at.solve_auxiliary(env, episodes=2000, seed=4)
        assert sol.set == at.transfer(env, episodes=2000, seed=4)
    n_states = env.observation_space.n
    assert sol.q.shape == (n_states, 164)
    assert set(sol.regular.actions) <= {sol.greedy(s) for s in range(n_states)}
    curve = sol.curve
    assert curve["episode"].tolist() == list(range(20, 2001, 20))
    assert np.all(curve["mean_steps"] == 100.0)


def test_tile_coded_values_are_laid_out_by_dimension():
    with expected_warnings("the set keeps 4 of 4 actions"):
        sol = at.solve_auxiliary(Line(dim=2), episodes=300, seed=2, tiles_per_dim=[4, 5], initial_q=0.5)
    assert sol.layout["kind"] == "tiles" and sol.layout["counts"] == [5, 6]
    q = sol.q
    assert q.shape == (1, 5, 6, 4)
    rng = np.random.default_rng(0)
    for x in rng.uniform(0.0, 1.0, (50, 2)):
        # One tiling of 4 x 5 tiles over [0, 1]^2: tile (floor(4 x0), floor(5 x1)).
        i, j = math.floor(4 * x[0]), math.floor(5 * x[1])
        assert sol.q_values(x).tolist() == q[0, i, j].tolist()
        assert sol.greedy(x) == int(np.argmax(q[0, i, j]))
    assert set(sol.regular.actions) <= set(range(4))


def test_several_state_tilings_sum_their_tiles():
    sol = at.solve_auxiliary(Line(), episodes=300, seed=2, state_tilings=4, tiles_per_dim=5, rtp=False)
    q = sol.q
    assert q.shape[0] == 4 and q.shape[-1] == 4
    # Tiles 0.2 wide, 4 tilings offset by 0.05: 0.37 is quantum 7, in tile
    # (7 + t) // 4 of tiling t (Sutton's tiles3), and the row sums them in
    # tiling order.
    row = sol.q_values(np.array([0.37]))
    expected = q[0, 1].copy()
    for t, i in ((1, 2), (2, 2), (3, 2)):
        expected += q[t, i]
    assert row.tolist() == expected.tolist()
    for bad in (0, 65):
        with pytest.raises(ValueError, match="tilings"):
            at.solve_auxiliary(Line(), episodes=5, state_tilings=bad)


def test_save_and_load_give_back_the_same_solution(tmp_path):
    for env, obs in ((corridor(), range(6)), (Line(dim=2), np.random.default_rng(1).uniform(0, 1, (20, 2)))):
        with expected_warnings(*(["the set keeps 4 of 4 actions"] if isinstance(env, Line) else [])):
            sol = at.solve_auxiliary(env, episodes=200, seed=5)
        path = tmp_path / "solution.npz"
        sol.save(path)
        back = at.AuxiliarySolution.load(path)
        assert np.array_equal(back.q, sol.q)
        assert back.regular == sol.regular and back.rtp == sol.rtp
        assert back.diagnostics == sol.diagnostics and back.layout == sol.layout
        assert [back.greedy(o) for o in obs] == [sol.greedy(o) for o in obs]
        assert [f.name for f in tmp_path.iterdir()] == ["solution.npz"]  # no temporary left


def test_bounds_clip_observations_as_the_learner_saw_them():
    env = gym.make("CartPole-v1")
    bounds = ([-2.4, -3.0, -0.21, -3.5], [2.4, 3.0, 0.21, 3.5])
    with expected_warnings("the set keeps 2 of 2 actions"):
        sol = at.solve_auxiliary(env, episodes=30, seed=1, bounds=bounds, tiles_per_dim=4, rtp=False)
    inside = np.array([0.1, 2.9, 0.0, 3.4])
    outside = np.array([0.1, 50.0, 0.0, 3.4])
    assert sol.q_values(outside).tolist() == sol.q_values(inside).tolist()
    with pytest.raises(ValueError, match="^obs: .*shape"):
        sol.greedy(np.zeros(3))


def test_a_damaged_or_foreign_file_is_one_value_error(tmp_path):
    sol = at.solve_auxiliary(corridor(), episodes=50, seed=1, rtp=False)
    good = tmp_path / "s.npz"
    sol.save(good)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    other = tmp_path / "other.npz"
    np.savez(other, q=np.zeros(3, dtype=np.float32))
    for path in (cut, other):
        with pytest.raises(ValueError, match=str(path.name)):
            at.AuxiliarySolution.load(path)
    # A q of the wrong length for its layout.
    with np.load(good) as doc:
        meta = str(doc["meta"])
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, q=np.zeros(7, dtype="<f4"), meta=np.asarray(meta))
    with pytest.raises(ValueError, match="wrong.npz: damaged .*q: expected 6 x 8"):
        at.AuxiliarySolution.load(wrong)


def test_a_step_budget_ends_the_auxiliary_run_at_an_episode_boundary():
    env = corridor()
    sol = at.solve_auxiliary(env, total_timesteps=2000, seed=1)
    d = sol.diagnostics
    assert 2000 <= d["steps"] < 2000 + 50
    assert d["curve"][-1]["episode"] == d["episodes"]
    provenance = __import__("json").loads(sol.set.provenance_json)
    assert provenance["total_timesteps"] == 2000 and provenance["episodes"] == d["episodes"]
    again = at.transfer(corridor(), total_timesteps=2000, seed=1)
    assert again == sol.set
    builtin = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        b = at.solve_auxiliary(builtin, total_timesteps=10_050, seed=1)
    assert b.diagnostics["steps"] == 10_100 and b.diagnostics["episodes"] == 101  # 100-step episodes
    with pytest.raises(ValueError, match="^episodes, total_timesteps: give one budget"):
        at.transfer(corridor(), episodes=10, total_timesteps=10)
    with pytest.raises(ValueError, match="^total_timesteps: "):
        at.transfer(corridor(), total_timesteps=0)


def test_actions_kept_only_through_their_initial_values_are_named():
    # Optimistic initial values and a handful of episodes: most actions were
    # never tried where they are greedy.
    wide = gym.wrappers.TimeLimit(Corridor(n=6, actions=40), 50)
    with expected_warnings("greedy only in states where they were never tried", "no auxiliary episode reached a terminal state", "visited fewer times than there are actions"):
        sol = at.solve_auxiliary(wide, episodes=3, seed=1, initial_q=5.0, rtp=False)
    c = sol.diagnostics["coverage"]
    assert 1 <= c["points"] <= 5 and c["untried_greedy"] > 0 and c["untried_only"]
    assert set(c["untried_only"]) <= set(sol.regular.actions)
    assert c["rarely_visited"] > 0
    assert any("visited fewer times than there are actions (40)" in w for w in sol.warnings)
    # Enough experience: every greedy action was tried, no such warning.
    sound = at.solve_auxiliary(wide, episodes=3000, seed=1, initial_q=5.0, rtp=False)
    assert sound.diagnostics["coverage"]["untried_only"] == []
    assert not any("never tried" in w for w in sound.warnings)
