"""The memory budget: every function estimates its run's largest job from
the sizes before anything is allocated, and refuses one over
``memory_limit`` (4 GiB by default) with a ``ValueError`` naming it; the
state tile count and the state tilings are checked with their keys."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at


class Huge(gym.Env):
    """``n`` states and ``k`` actions; counts the calls it gets."""

    def __init__(self, n=33_000_000, k=3):
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(k)
        self.calls = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.calls += 1
        return 0, {}

    def step(self, action):
        self.calls += 1
        return 0, 0.0, True, False, {}


class Line(gym.Env):
    """A point on [0, 1], stepped left or right by the first two actions."""

    def __init__(self, actions=100):
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(actions)
        self.calls = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.calls += 1
        self.x = 0.5
        return np.array([self.x]), {}

    def step(self, action):
        self.calls += 1
        self.x = min(1.0, max(0.0, self.x + {0: -0.1, 1: 0.1}.get(int(action), 0.0)))
        return np.array([self.x]), -1.0, self.x >= 1.0, False, {}


def test_a_discrete_space_too_large_for_rtp_is_refused_before_a_step():
    # 33 million states x 3 actions passed the 10^8-value check of one table,
    # then RTP's perturbed tables aborted the interpreter at 3.3 GB.
    env = Huge()
    with pytest.raises(ValueError) as e:
        at.transfer(env, episodes=10)
    message = str(e.value)
    assert message == (
        "memory_limit: the auxiliary run needs about 32.2 GiB for 29 tables of 99,000,000 values and 10 fixed "
        "sets of 33,000,000 states; the limit is 4 GiB"
    )
    assert env.calls == 0
    with pytest.raises(ValueError, match="^memory_limit: the auxiliary run needs about 32.2 GiB"):
        at.solve_auxiliary(env, episodes=10, memory_limit="8GiB")
    assert env.calls == 0


def test_a_thousand_perturbed_copies_of_a_tiled_table_are_refused():
    # 9 million weights (90,001 tiles x 100 actions), 1,000 trials: 36 GB.
    env = Line()
    with pytest.raises(ValueError, match=r"^memory_limit: the auxiliary run needs about .* for 1001 tables of "):
        at.transfer(env, episodes=10, trials=1000, tiles_per_dim=90_000)
    assert env.calls == 0


@pytest.fixture(autouse=True)
def quiet():
    """Runs this short warn of their experience; that is not under test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        yield


def test_memory_limit_bounds_every_function_and_changes_no_result():
    env = Huge(n=50, k=4)
    grid = gym.make("action_transfer/GridWorld-v0", map="primary")
    for call in (
        lambda limit: at.transfer(env, episodes=20, memory_limit=limit),
        lambda limit: at.solve_auxiliary(env, episodes=20, memory_limit=limit),
        lambda limit: at.learn(env, episodes=20, eval_episodes=1, memory_limit=limit),
        lambda limit: at.transfer(grid, episodes=20, memory_limit=limit),
        lambda limit: at.learn(grid, episodes=20, memory_limit=limit),
    ):
        with pytest.raises(ValueError, match=r"^memory_limit: .* needs about .*; the limit is 1 KiB$"):
            call("1KiB")
        with pytest.raises(ValueError, match=r"^memory_limit: .* needs about .*; the limit is 1 KiB$"):
            call(1024)
        assert call("8 GiB") is not None
    plain = at.transfer(grid, episodes=50, seed=3)
    assert at.transfer(grid, episodes=50, seed=3, memory_limit=2**40) == plain
    for bad in (True, -1, 0, 1.5, "8GB", "lots", [1], "2PiB"):
        with pytest.raises(ValueError, match="^memory_limit: "):
            at.transfer(env, episodes=5, memory_limit=bad)


def test_the_state_tilings_limit_names_its_keyword():
    with pytest.raises(ValueError, match="^state_tilings: must be 1 to 64, found 65$"):
        at.solve_auxiliary(Line(actions=4), episodes=5, state_tilings=65)


def test_figure8_and_sweep_refuse_before_any_directory_exists(tmp_path):
    out = tmp_path / "results"
    for kwargs in ({"memory_limit": "16KiB"}, {"overrides": {"memory_limit": "16KiB"}}):
        with pytest.raises(ValueError, match=r"needs about .*; the limit is 16 KiB \(memory_limit\)"):
            at.figure8(out, quick=True, progress=False, **kwargs)
        assert not out.exists()
    with pytest.raises(ValueError, match="^memory_limit: give memory_limit= or overrides"):
        at.figure8(out, quick=True, memory_limit="8GiB", overrides={"memory_limit": "8GiB"})
    with pytest.raises(ValueError, match="memory_limit: "):
        at.figure8(out, quick=True, memory_limit="8GB")
    sweep = tmp_path / "sweep"
    with pytest.raises(ValueError, match=r"the limit is 1 MiB \(memory_limit\)"):
        at.sweep(sweep, grid={"rtp.phi": [0.1, 0.2]}, quick=True, memory_limit="1MiB", progress=False)
    assert not sweep.exists()


def test_figure8_on_environments_is_refused_before_its_directory_exists(tmp_path):
    out = tmp_path / "envs"
    primary, auxiliary = Huge(n=2_000_000, k=40), {"same": Huge(n=2_000_000, k=40)}
    with pytest.raises(ValueError, match=r"^the auxiliary run on same needs about .*; the limit is 4 GiB \(memory_limit\)$"):
        at.figure8(out, primary=primary, auxiliary=auxiliary, progress=False)
    with pytest.raises(ValueError, match=r"the limit is 1 KiB \(memory_limit\)$"):
        at.figure8(out, primary=Huge(n=10), auxiliary={"a": Huge(n=10)}, memory_limit=1024, progress=False)
    assert not out.exists()
    assert primary.calls == 0 and auxiliary["same"].calls == 0


def test_a_continuous_tiling_beyond_32_bit_tiles_is_an_error_not_a_crash(tmp_path):
    # The count wrapped in u32 (an index out of range) or asked for 76 TB,
    # killing the interpreter after the results directory was made.
    out = tmp_path / "results"
    for tilings, width in ((1, 0.0001983642578125), (64, 1e-4)):
        overrides = {"learner.state_tilings": tilings, "learner.state_tile_width": width}
        with pytest.raises(ValueError, match=r"invalid parameter `learner.state_tile_width`: .* the limit is 4294967295"):
            at.figure8(out, continuous=True, quick=True, overrides=overrides, progress=False)
        assert not out.exists()
