"""What an environment returns, checked strictly: rewards, flags and
observations of the declared types and shapes (single and vector
environments), argument types of ``shard`` and ``features``, no Rust panic
reaching Python, and evaluation environments for environments that cannot
be copied."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import action_transfer as at

from conftest import expected_warnings
from test_callback import Corridor
from test_figure8_envs import SMALL

# The warning of a run whose values are all tied (a constant reward).
TIED = "within the learner's resolution of the greedy one"


def _is_panic(e: BaseException) -> bool:
    return type(e).__name__ == "PanicException"


def never_panics(call):
    """Runs ``call``; returns the exception it raised (None if none), and
    fails if that is a Rust panic (``pyo3_runtime.PanicException``, a
    ``BaseException`` that ``except Exception`` misses)."""
    try:
        call()
    except BaseException as e:  # noqa: BLE001 - PanicException is a BaseException
        assert not _is_panic(e), f"a Rust panic reached Python: {e}"
        return e
    return None


class Tampered(gym.Wrapper):
    """``env`` whose ``step`` output goes through ``tamper`` (the five-tuple
    in, what ``step`` returns out) from its ``at``-th step on (counted over
    every episode)."""

    def __init__(self, env, tamper, at=1):
        super().__init__(env)
        self.tamper, self.at, self.steps = tamper, at, 0

    def step(self, action):
        out = self.env.step(action)
        self.steps += 1
        return self.tamper(out) if self.steps >= self.at else out


def flag(value, index=2):
    def tamper(out):
        out = list(out)
        out[index] = value
        return tuple(out)
    return tamper


def single(tamper, at=1):
    return Tampered(gym.wrappers.TimeLimit(Corridor(), 50), tamper, at)


# --- single environments: terminated, truncated and the reward ---------------------------------------------------

@pytest.mark.parametrize("value, shown", [
    ("False", "'False'"),
    (np.array([False, False]), r"array\(\[False, False\]\)"),
    (0, "0"),
    (None, "None"),
    (np.array(False), r"array\(False\)"),
])
@pytest.mark.parametrize("index, name", [(2, "terminated"), (3, "truncated")])
def test_terminated_and_truncated_must_be_bools(value, shown, index, name):
    # "False" used to count as terminated (every episode ended at step 1);
    # an array gave numpy's ambiguous-truth error.
    with pytest.raises(ValueError, match=rf"^env: the {name} flag from env\.step\(\) at step 1 of episode 1 is "
                                         rf"{shown}, not a bool"):
        at.transfer(single(flag(value, index)), episodes=20, seed=1)


def test_numpy_bools_are_bools():
    env = single(lambda out: (out[0], out[1], np.bool_(out[2]), np.False_, out[4]))
    assert at.transfer(env, method="regular", episodes=3000, seed=1, gamma=0.9, initial_q=1.0).actions == [2]


@pytest.mark.parametrize("value, shown", [
    (True, "True, a bool"),
    (np.True_, "True, a bool"),
    ("1.0", "'1.0'"),
    (None, "None"),
    (np.array([1.0]), r"array\(\[1\.\]\)"),
    (1 + 2j, r"\(1\+2j\)"),
])
def test_the_reward_must_be_a_number(value, shown):
    with pytest.raises(ValueError, match=rf"^env: the reward from env\.step\(\) at step 1 of episode 1 is {shown}"):
        at.transfer(single(flag(value, 1)), episodes=20, seed=1)


def test_numpy_and_python_numbers_are_rewards():
    kw = dict(method="regular", episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    plain = at.transfer(single(lambda out: out), **kw)
    for convert in (np.float32, np.float64, lambda r: np.array(r)):
        assert at.transfer(single(lambda out: (out[0], convert(out[1])) + out[2:]), **kw) == plain
    # Integer rewards.
    ints = single(lambda out: (out[0], int(round(out[1] * 10)), *out[2:]))
    assert at.transfer(ints, **kw).actions == [2]


@pytest.mark.parametrize("result, shown", [
    (lambda out: out[:4], "a tuple of 4 items"),
    (lambda out: list(out), "a list of 5 items"),
    (lambda out: None, "None"),
])
def test_step_must_return_the_five_tuple(result, shown):
    with pytest.raises(ValueError, match=rf"^env: env\.step\(\) at step 1 of episode 1 returned {shown}, not "
                                         r"\(observation, reward, terminated, truncated, info\)"):
        at.transfer(single(result), episodes=20, seed=1)


class BadReset(Corridor):
    def __init__(self, value):
        super().__init__()
        self.value = value

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.value


@pytest.mark.parametrize("value, shown", [(0, "0"), ((), "a tuple of 0 items"), ((0, {}, 1), "a tuple of 3 items")])
def test_reset_must_return_observation_and_info(value, shown):
    with pytest.raises(ValueError, match=rf"^env: env\.reset\(\) of episode 1 returned {shown}, not "
                                         r"\(observation, info\)"):
        at.transfer(gym.wrappers.TimeLimit(BadReset(value), 50), episodes=5, seed=1)


# --- observations of the wrong shape --------------------------------------------------------------------------------

class Sheet(gym.Env):
    """A ``Box(0, 1, (2, 3))`` observation, returned in ``returned`` shape
    from step ``at`` on (at reset too when ``at == 0``)."""

    def __init__(self, returned=(2, 3), at=1, high=1.0):
        self.observation_space = gym.spaces.Box(0.0, high, (2, 3), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(3)
        self.returned, self.at = returned, at

    def _obs(self):
        shape = self.returned if self.steps >= self.at else (2, 3)
        return np.full(shape, 0.5)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.steps = 0
        return self._obs(), {}

    def step(self, action):
        self.steps += 1
        return self._obs(), 0.0, self.steps >= 10, False, {}


@pytest.mark.parametrize("returned", [(3, 2), (6,), (1, 2, 3), (2, 4)])
def test_an_observation_of_another_shape_is_refused(returned):
    # (3, 2) for a Box of (2, 3) has the same six numbers: it was flattened silently.
    assert not Sheet().observation_space.contains(np.full(returned, 0.5))
    shape = str(returned).replace("(", r"\(").replace(")", r"\)")
    with pytest.raises(ValueError, match=rf"^env: the observation from env\.step\(\) at step 3 of episode 1 has "
                                         rf"shape {shape}, not the Box's \(2, 3\)"):
        at.transfer(Sheet(returned, at=3), episodes=5, seed=1)


def test_the_shape_is_checked_before_clipping_and_at_reset():
    with pytest.raises(ValueError, match=r"^env: the observation from env\.reset\(\) of episode 1 has shape \(3, 2\)"):
        at.transfer(Sheet((3, 2), at=0, high=np.inf), episodes=5, seed=1, bounds=(0.0, 1.0))
    with pytest.raises(ValueError, match=r"^eval_env: the observation from eval_env\.step\(\) at step 3 of scoring "
                                         r"episode 1 has shape \(3, 2\)"):
        at.learn(Sheet(), episodes=5, eval_env=Sheet((3, 2), at=3), eval_episodes=1)


def test_a_feature_hook_gets_observations_of_the_declared_shape():
    with pytest.raises(ValueError, match=r"^env: the observation from env\.step\(\) at step 2 of episode 1 has shape"):
        at.transfer(Sheet((3, 2), at=2), episodes=5, seed=1, features=(lambda o: [int(o[0, 0] > 0.5)], 2, 1))


class Words(Sheet):
    def _obs(self):
        return np.full((2, 3), "x") if self.steps >= self.at else super()._obs()


def test_an_observation_that_is_not_numbers_is_refused():
    with pytest.raises(ValueError, match=r"^env: the observation from env\.step\(\) at step 1 of episode 1 is an "
                                         r"array of <U1, not of numbers"):
        at.transfer(Words(), episodes=5)


def test_right_shapes_learn_as_before():
    # A list of lists of the right shape is still taken (Box.contains takes it).
    lists = gym.wrappers.TransformObservation(Sheet(), lambda o: o.tolist(), Sheet().observation_space)
    # Sheet's reward is constant: the diagnostics say the values are tied.
    with expected_warnings(TIED):
        assert at.transfer(lists, episodes=30, seed=2) == at.transfer(Sheet(), episodes=30, seed=2)


# --- vector environments ---------------------------------------------------------------------------------------------

class TamperedVector(SyncVectorEnv):
    """Three corridors whose batches go through ``step`` / ``reset``
    tampering from batch ``at`` on."""

    def __init__(self, step=None, reset=None, at=1, n=3, make=lambda: gym.wrappers.TimeLimit(Corridor(), 50)):
        super().__init__([make] * n)
        self.tamper_step, self.tamper_reset, self.at, self.batches = step, reset, at, 0

    def reset(self, *, seed=None, options=None):
        out = super().reset(seed=seed, options=options)
        return self.tamper_reset(*out) if self.tamper_reset else out

    def step(self, actions):
        out = super().step(actions)
        self.batches += 1
        return self.tamper_step(*out) if self.tamper_step and self.batches >= self.at else out


def vector_transfer(**kw):
    return at.transfer(TamperedVector(**kw), episodes=20, seed=1)


@pytest.mark.parametrize("which, index", [("rewards", 1), ("terminated", 2), ("truncated", 3)])
def test_a_vector_output_one_too_short_is_refused(which, index):
    # One reward or flag too few panicked in Rust (index out of bounds).
    def short(*out):
        out = list(out)
        out[index] = out[index][:-1]
        return tuple(out)
    with pytest.raises(ValueError, match=rf"^env: the {which} from env\.step\(\) of batch 2 have shape \(2,\), not "
                                         r"\(3,\) \(one per copy\)"):
        vector_transfer(step=short, at=2)


def test_a_vector_batch_of_observations_one_short_is_refused():
    with pytest.raises(ValueError, match=r"^env: the observations from env\.step\(\) of batch 1 have shape \(2,\), "
                                         r"not \(3,\) \(one per copy\)"):
        vector_transfer(step=lambda o, *rest: (o[:-1], *rest))
    with pytest.raises(ValueError, match=r"^env: the observations from env\.reset\(\) have shape \(4,\), not \(3,\)"):
        vector_transfer(reset=lambda o, info: (np.append(o, 0), info))


@pytest.mark.parametrize("value, found", [
    (lambda t: t.tolist(), "a list"),
    (lambda t: t.astype(np.int64), "an array of int64"),
    (lambda t: np.array(["False"] * 3), "an array of <U5"),
])
def test_vector_flags_must_be_bool_arrays(value, found):
    with pytest.raises(ValueError, match=rf"^env: the terminated from env\.step\(\) of batch 1 are {found}, not a "
                                         r"numpy array of 3 bools"):
        vector_transfer(step=lambda o, r, term, trunc, info: (o, r, value(term), trunc, info))


@pytest.mark.parametrize("value, found", [
    (lambda r: r.tolist(), "a list"),
    (lambda r: r > 0, "an array of bool"),
    (lambda r: r.astype(str), "an array of <U"),
])
def test_vector_rewards_must_be_an_array_of_numbers(value, found):
    with pytest.raises(ValueError, match=rf"^env: the rewards from env\.step\(\) of batch 1 are {found}"):
        vector_transfer(step=lambda o, r, *rest: (o, value(r), *rest))


def test_a_vector_copy_of_another_shape_is_refused():
    vec = lambda returned: SyncVectorEnv([lambda: Sheet(returned, at=1)] * 2)  # noqa: E731
    # A SyncVectorEnv stacks its copies' observations into its own array: a
    # copy of another shape cannot get through it, so tamper with the batch.
    bad = TamperedVector(step=lambda o, *rest: (o.reshape(2, 3, 2), *rest), n=2, make=lambda: Sheet())
    with pytest.raises(ValueError, match=r"^env: the observations from env\.step\(\) of batch 1 have shape "
                                         r"\(2, 3, 2\), not \(2, 2, 3\)"):
        at.transfer(bad, episodes=5, seed=1)
    with expected_warnings(TIED):
        assert at.transfer(vec((2, 3)), episodes=20, seed=1) is not None


def test_a_vector_of_correct_outputs_learns_as_before():
    kw = dict(episodes=3000, seed=1, gamma=0.9, initial_q=1.0)
    assert at.transfer(TamperedVector(), method="regular", **kw).actions == [2]


# --- arguments: shard and features -----------------------------------------------------------------------------------

@pytest.mark.parametrize("shard", [(-1, 2), (0, -2), (2, 2), (0.5, 2), (True, 2), (0, 0), (0, 2**64), "0/2", (1,)])
def test_a_bad_shard_is_one_value_error_naming_shard(shard, tmp_path):
    for call in (lambda: at.figure8(tmp_path / "f", shard=shard), lambda: at.sweep(tmp_path / "s", shard=shard)):
        error = never_panics(call)
        assert isinstance(error, ValueError) and str(error).startswith("shard: "), error


@pytest.mark.parametrize("features, message", [
    ((lambda o: [0], 2**63, 1), r"^features: n_features: must be 1 to 4294967295, found 9223372036854775808"),
    ((lambda o: [0], 2**32, 1), r"^features: n_features: must be 1 to 4294967295"),
    ((lambda o: [0], 10, 65), r"^features: active_features: must be 1 to 64, found 65"),
    ((lambda o: [0], 10, 2**40), r"^features: active_features: must be 1 to 64"),
])
def test_features_beyond_the_limits_name_features(features, message):
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    for call in (lambda: at.transfer(env, episodes=5, features=features),
                 lambda: at.learn(env, episodes=5, features=features)):
        with pytest.raises(ValueError, match=message):
            call()


@pytest.mark.parametrize("output, shown", [
    ([True, False], r"\[True, False\]"),
    (np.array([True, False]), r"array\(\[ True, False\]\)"),
    (b"\x01\x02", r"b'\\x01\\x02'"),
    (bytearray(b"\x01\x02"), r"bytearray"),
    ("ab", "'ab'"),
])
def test_a_hook_giving_bools_or_bytes_is_refused(output, shown):
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    with pytest.raises(ValueError, match=rf"^features: the observation from env\.reset\(\) of episode 1 gives "
                                         rf"features {shown}.*, not a list of 2 indices in 0\.\.6"):
        at.transfer(env, episodes=5, features=(lambda o: output, 6, 2))
    vec = SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Corridor(), 50)] * 2)
    with pytest.raises(ValueError, match=r"^features: the observation of copy 0 from env\.reset\(\) gives features"):
        at.transfer(vec, episodes=5, features=(lambda o: output, 6, 2))


# --- no Rust panic reaches Python --------------------------------------------------------------------------------

def panic_exception():
    """``pyo3_runtime.PanicException``: not importable, but a subclass of
    ``BaseException`` once the core has created it (it does when it first
    takes an exception from Python)."""
    never_panics(lambda: at.transfer(single(lambda out: 1 / 0), episodes=5))
    found = [c for c in BaseException.__subclasses__() if c.__name__ == "PanicException"]
    assert found
    return found[0]


WRONG_SINGLE = [
    lambda out: out[:3], lambda out: None, lambda out: (out[0], [1.0], *out[2:]), flag(np.array([True, True])),
    flag(object()), flag(float("nan"), 1), flag(1e308, 1), flag(-(10**400), 1),
    flag(np.full((7, 7), 0.1), 0), flag(-1, 0), flag(2**64, 0), flag("3", 0), flag(None, 0), flag(3.0, 0),
]


@pytest.mark.parametrize("tamper", WRONG_SINGLE)
def test_no_wrong_single_env_makes_a_panic(tamper):
    for call in (lambda: at.transfer(single(tamper, at=2), episodes=20),
                 lambda: at.learn(single(tamper, at=2), episodes=20, eval_env=single(tamper, at=3))):
        error = never_panics(call)
        assert isinstance(error, ValueError) and str(error).startswith(("env:", "eval_env:")), error
    # A feature hook is given the observation as it is: it may make indices
    # of it, refuse it with its own exception, or give what the core refuses.
    never_panics(lambda: at.transfer(single(tamper, at=2), episodes=20, features=(lambda o: [int(o)], 6, 1)))


WRONG_VECTOR = [
    dict(step=lambda o, r, *rest: (o, r[:1], *rest)), dict(step=lambda o, r, *rest: (o, np.append(r, 1.0), *rest)),
    dict(step=lambda o, r, t, *rest: (o, r, t[:0], *rest)), dict(step=lambda o, r, t, u, i: (o, r, t, u[1:], i)),
    dict(step=lambda o, *rest: (o[:1], *rest)), dict(step=lambda o, *rest: (np.append(o, 1), *rest)),
    dict(step=lambda o, *rest: (o.astype(float) + 0.5, *rest)), dict(step=lambda o, *rest: (o * 100, *rest)),
    dict(step=lambda o, r, *rest: (o, float(r[0]), *rest)), dict(step=lambda o, r, t, *rest: (o, r, bool(t[0]), *rest)),
    dict(step=lambda *out: out[:4]), dict(step=lambda *out: None), dict(reset=lambda o, info: (o[:1], info)),
    dict(reset=lambda o, info: None), dict(step=lambda o, r, *rest: (o, r * np.nan, *rest)),
]


@pytest.mark.parametrize("kw", WRONG_VECTOR)
def test_no_wrong_vector_env_makes_a_panic(kw):
    for call in (lambda: vector_transfer(**kw, at=2),
                 lambda: at.learn(TamperedVector(**kw, at=2), episodes=20, eval_episodes=1)):
        error = never_panics(call)
        assert isinstance(error, ValueError) and str(error).startswith("env:"), error


def test_a_panic_raised_through_python_becomes_a_runtime_error():
    panic = panic_exception()

    def boom(out):
        raise panic("a library the environment calls panicked")

    for call in (lambda: at.transfer(single(boom, at=3), episodes=20),
                 lambda: at.learn(single(lambda out: out), episodes=20, eval_env=single(boom, at=3)),
                 lambda: vector_transfer(step=lambda *out: boom(out), at=2)):
        error = never_panics(call)
        assert isinstance(error, RuntimeError), error
        assert "internal error" in str(error) and "a library the environment calls panicked" in str(error)
        assert str(error).startswith(("env:", "eval_env:")), error

    def hook(stats):
        raise panic("the callback's library panicked")

    for call in (lambda: at.transfer(single(lambda out: out), episodes=200, callback=hook),
                 lambda: at.learn(gym.make("action_transfer/GridWorld-v0", map="primary"), episodes=10**6, callback=hook)):
        error = never_panics(call)
        assert isinstance(error, RuntimeError) and str(error).startswith("callback: internal error"), error


def test_a_panic_anywhere_in_an_entry_point_becomes_a_runtime_error_naming_it():
    panic = panic_exception()

    class Panicky(Corridor):
        """An environment whose ``reset`` cannot even be looked up: the core
        takes it before the run, outside any call of the environment."""

        @property
        def reset(self):
            raise panic("no reset here")

    for call, name in ((lambda: at.transfer(Panicky(), episodes=5), "transfer"),
                       (lambda: at.learn(Panicky(), episodes=5, eval_env=Corridor()), "learn")):
        error = never_panics(call)
        assert isinstance(error, RuntimeError) and str(error) == f"{name}: internal error: no reset here", error


# --- evaluation environments for environments that cannot be copied --------------------------------------------------

class Logged(Corridor):
    """A corridor that keeps an open log file: ``copy.deepcopy`` fails on it
    (as on NetHack's environments, which cannot be pickled)."""

    made = 0

    def __init__(self, path, n=6):
        super().__init__(n)
        Logged.made += 1
        self.log = open(path, "a")  # noqa: SIM115 - the point is an open file

    def close(self):
        self.log.close()


gym.register("test_env_outputs/Logged-v0", entry_point=Logged, max_episode_steps=50)


def test_an_env_that_cannot_be_copied_is_scored_on_one_made_from_its_spec(tmp_path):
    import copy
    env = gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log"))
    with pytest.raises(TypeError):
        copy.deepcopy(env)
    s = at.ActionSet(at.ActionSpace.plain(8), [0, 1, 2])
    kw = dict(episodes=200, runs=1, checkpoint_every=50, initial_q=1.0, eval_episodes=2, seed=1)
    before = Logged.made
    curves = at.learn(env, s, **kw)
    assert Logged.made == before + 1  # one fresh evaluation environment
    # The same as scoring on one made by hand from the same registration.
    given = at.learn(gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log")), s,
                     eval_env=gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log2")), **kw)
    np.testing.assert_array_equal(curves.values, given.values)
    assert curves.best[0, -1] == pytest.approx(0.6)
    # A vector environment of them: its first copy's registration.
    vec = SyncVectorEnv([lambda: gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log"))] * 2)
    assert at.learn(vec, s, **kw).best[0, -1] == pytest.approx(0.6)


def test_an_env_that_cannot_be_copied_nor_made_needs_an_eval_env(tmp_path):
    unregistered = gym.wrappers.TimeLimit(Logged(str(tmp_path / "log")), 50)
    message = r"^eval_env: env cannot be copied \(copy\.deepcopy raised TypeError: .*\) and has no registration"
    with pytest.raises(ValueError, match=message + r".*give eval_env="):
        at.learn(unregistered, episodes=10)
    vec = SyncVectorEnv([lambda: gym.wrappers.TimeLimit(Logged(str(tmp_path / "log")), 50)] * 2)
    with pytest.raises(ValueError, match=r"^eval_env: env's first copy cannot be copied"):
        at.learn(vec, episodes=10)
    # A wrapper that cannot be re-created from the registration: refused, not dropped.
    class Plain(gym.Wrapper):
        pass
    wrapped = Plain(gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log")))
    with pytest.raises(ValueError, match=r"^eval_env: env cannot be copied .*gymnasium\.make\(env\.spec\) failed"):
        at.learn(wrapped, episodes=10)
    with pytest.raises(ValueError, match=r"^eval_env: primary cannot be copied"):
        at.figure8(tmp_path / "out", primary=unregistered, auxiliary={"a": gym.wrappers.TimeLimit(Corridor(), 50)},
                   quick=True)


def test_figure8_scores_an_env_that_cannot_be_copied_on_one_made_from_its_spec(tmp_path):
    primary = gym.make("test_env_outputs/Logged-v0", path=str(tmp_path / "log"))
    before = Logged.made
    summary = at.figure8(tmp_path / "out", primary=primary, auxiliary={"same": gym.wrappers.TimeLimit(Corridor(), 50)},
                         overrides={**SMALL, "runs": 1})
    assert summary is not None and Logged.made == before + 1


def test_a_copy_stays_the_first_choice():
    # An environment that copies is scored on its copy: the same curves as
    # on a copy made by hand.
    import copy
    env = gym.wrappers.TimeLimit(Corridor(), 50)
    kw = dict(episodes=100, runs=1, checkpoint_every=50, initial_q=1.0, eval_episodes=2, seed=4)
    np.testing.assert_array_equal(at.learn(env, **kw).values, at.learn(env, eval_env=copy.deepcopy(env), **kw).values)


class ShortFeed:
    """A stand-in for the package's vector feed (what the core steps) whose
    step gives one ``short`` output too few: the core checks the lengths
    itself rather than index past them."""

    def __init__(self, short):
        self.short = short

    def reset(self, seed):
        return [0, 0, 0]

    def step(self, actions):
        out = [[1, 1, 1], [0.0, 0.0, 0.0], [False] * 3, [False] * 3, [None] * 3]
        out[self.short] = out[self.short][:2]
        return tuple(out)

    def restart(self, mask):
        return [0 if m else None for m in mask]


@pytest.mark.parametrize("short, which", [(0, "observations"), (1, "rewards"), (2, "terminated"), (3, "truncated"),
                                          (4, "observations")])
def test_the_core_checks_the_feeds_lengths(short, which):
    from action_transfer import _core
    call = lambda: _core.solve_callback(ShortFeed(short), at.ActionSpace.plain(3), "regular", 0.1, 1, 5, 1, 0.9,  # noqa: E731
                                        n_states=6, copies=3)
    error = never_panics(call)
    assert isinstance(error, ValueError) and str(error).startswith(f"env: the {which} from env.step() of batch 1 are "), error
