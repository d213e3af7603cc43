"""Action names from the environment (an ``actions`` Enum or sequence of
members, ``get_action_meanings``, ``labels=``) in spaces, sets, their JSON,
warnings and errors; and ``transfer`` on several auxiliary environments:
the union of their sets, relevances averaged, its sources and its
refusals."""

from __future__ import annotations

import enum
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import expected_warnings, run_atx


class Move(enum.IntEnum):
    """MiniGrid's convention: an IntEnum class, member ``i`` of value ``i``."""

    left = 0
    stay = 1
    right = 2


class Compass(enum.IntEnum):
    N = 107
    S = 106


class CompassLonger(enum.IntEnum):
    N = 75
    S = 74


class Walk(gym.Env):
    """Cells ``0..n-1`` from 0; action ``a`` moves by ``moves[a]``; the last
    cell ends the episode with reward 1, every other step costs 0.1. Its
    action names are ``actions`` (an attribute on the unwrapped env) and,
    if given, ``meanings`` (``get_action_meanings``)."""

    def __init__(self, actions=None, meanings=None, moves=(-1, 0, 1), n=5):
        self.n, self.moves = n, moves
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(len(moves))
        if actions is not None:
            self.actions = actions
        if meanings is not None:
            self.get_action_meanings = lambda: list(meanings)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        self.s = max(0, min(self.n - 1, self.s + self.moves[int(action)]))
        done = self.s == self.n - 1
        return self.s, (1.0 if done else -0.1), done, False, {}


def walk(**kw):
    return gym.wrappers.TimeLimit(Walk(**kw), 30)


def labels_of(space):
    return [label for label, _, _ in space.actions]


def quiet_transfer(env, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        return at.transfer(env, **kw)


# --- 1. names from the environment ---------------------------------------


def test_an_enum_class_names_the_actions_in_the_set_and_its_json():
    env = walk(actions=Move)
    space = at.action_space_of(env)
    assert labels_of(space) == ["left", "stay", "right"]
    assert space.groups == ["left", "stay", "right"]  # each action its own group, as plain actions
    s = quiet_transfer(env, episodes=200, seed=1)
    assert s.labels == [["left", "stay", "right"][a] for a in s.actions]
    doc = json.loads(s.to_json())
    assert [e["label"] for e in doc["actions"]] == s.labels
    assert "right" in s.labels
    # Read back against the same space, by label.
    assert at.ActionSet.from_json(s.to_json(), space) == s


def test_members_of_two_enums_with_clashing_names_are_qualified_by_class():
    env = walk(actions=(Compass.N, Compass.S, CompassLonger.N), moves=(-1, 0, 1))
    assert labels_of(at.action_space_of(env)) == ["Compass.N", "Compass.S", "CompassLonger.N"]
    # Distinct names stay plain, and members are told apart by name, not by
    # value (IntEnum's ==): Compass.N == 107 == a member of another enum.
    Other = enum.IntEnum("Other", {"X": 107})
    assert labels_of(at.action_space_of(walk(actions=(Compass.N, Other.X, Compass.S)))) == ["N", "X", "S"]


def test_get_action_meanings_names_the_actions():
    env = walk(meanings=["NOOP", "FIRE", "UP"])
    assert labels_of(at.action_space_of(env)) == ["NOOP", "FIRE", "UP"]
    # actions= comes first.
    assert labels_of(at.action_space_of(walk(actions=Move, meanings=["a", "b", "c"]))) == ["left", "stay", "right"]


def test_bad_names_from_the_environment_are_one_error_naming_the_source():
    cases = [
        (walk(actions=(Compass.N, Compass.S, Compass.N)),
         "env: its action names repeat: 'Compass.N' is action 0 and action 2 (from env.unwrapped.actions)"),
        (walk(actions=("a", "b", "a")), "env: its action names repeat: 'a' is action 0 and action 2 (from env.unwrapped.actions)"),
        (walk(actions=(Compass.N, Compass.S)), "env: 2 action names for Discrete(3) (from env.unwrapped.actions)"),
        (walk(actions=("a", "", "c")), "env: action 1 has an empty name (from env.unwrapped.actions)"),
        (walk(meanings=["NOOP", "FIRE"]), "env: 2 action names for Discrete(3) (from env.unwrapped.get_action_meanings())"),
        (walk(actions=enum.IntEnum("Shifted", {"a": 1, "b": 2, "c": 3})),
         "env: its action names do not follow the actions: Shifted.a is member 0 but has the value 1, not 0 "
         "(from env.unwrapped.actions)"),
    ]
    for env, message in cases:
        for call in (lambda: at.action_space_of(env), lambda: at.transfer(env, episodes=5),
                     lambda: at.ActionMask(env, at.ActionSet.full(at.ActionSpace.plain(3)))):
            with pytest.raises(ValueError) as info:
                call()
            assert str(info.value) == message


def test_other_actions_attributes_and_wrapped_action_spaces_give_plain_labels():
    # An `actions` that is not names (a count, vectors) is passed over.
    assert labels_of(at.action_space_of(walk(actions=3))) == ["0", "1", "2"]
    assert labels_of(at.action_space_of(walk(actions=[np.zeros(2)] * 3))) == ["0", "1", "2"]

    # A wrapper that changes the action space: the unwrapped names are not its actions'.
    class Two(gym.ActionWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.action_space = gym.spaces.Discrete(2)

        def action(self, a):
            return int(a) * 2

    assert labels_of(at.action_space_of(Two(walk(actions=Move)))) == ["0", "1"]


def test_labels_replace_the_names_and_a_declared_space_keeps_its_groups_and_parameters():
    env = walk(actions=Move)
    assert labels_of(at.action_space_of(env, labels=["a", "b", "c"])) == ["a", "b", "c"]
    levels = at.DiscretizedActions(gym.make("Pendulum-v1"), levels=3)
    relabelled = at.action_space_of(levels, labels=("low", "mid", "high"))
    own = at.action_space_of(levels)
    assert relabelled.groups == own.groups == ["torque"]
    assert [(g, p) for _, g, p in relabelled.actions] == [(g, p) for _, g, p in own.actions]
    assert labels_of(relabelled) == ["low", "mid", "high"]
    s = quiet_transfer(env, episodes=100, seed=2, labels=["a", "b", "c"])
    assert set(s.labels) <= {"a", "b", "c"}
    # learn takes them too; a set with other labels is refused, saying
    # where the spaces differ.
    curves = at.learn(env, s, episodes=10, checkpoint_every=5, eval_episodes=1, labels=["a", "b", "c"])
    assert curves.set_size == len(s)
    with pytest.raises(ValueError, match=r"^action_set: the set is over another action space than the environment's "
                                         r"\(.*\): its actions differ from the environment's at action 0: 'a' against 'left'$"):
        at.learn(env, s, episodes=10)


def test_solve_auxiliary_takes_labels():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", at.TransferWarning)
        sol = at.solve_auxiliary(walk(actions=Move), episodes=100, seed=2, labels=["a", "b", "c"])
    assert labels_of(sol.regular.space) == ["a", "b", "c"]


def test_bad_labels_are_one_error_naming_them():
    env = walk()
    cases = [
        (["a", "b"], "labels: 2 names for Discrete(3)"),
        (["a", "b", "a"], "labels: the names repeat: 'a' is action 0 and action 2"),
        (["a", 1, "c"], "labels[1]: expected a non-empty string, found 1"),
        (["a", "", "c"], "labels[1]: expected a non-empty string, found ''"),
        ("abc", "labels: expected a list of 3 distinct non-empty strings, found 'abc'"),
        (7, "labels: expected a list of 3 distinct non-empty strings, found 7"),
    ]
    for labels, message in cases:
        for call in (lambda: at.action_space_of(env, labels=labels), lambda: at.transfer(env, episodes=5, labels=labels),
                     lambda: at.learn(env, episodes=5, labels=labels)):
            with pytest.raises(ValueError) as info:
                call()
            assert str(info.value) == message


def test_labels_on_a_built_in_world_take_the_callback_path_and_builtin_true_refuses_them():
    grid = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    n = grid.action_space.n
    with pytest.raises(ValueError, match="^builtin: labels= relabels the actions on the callback path"):
        at.transfer(grid, episodes=5, builtin=True, labels=[f"a{i}" for i in range(n)])


def test_warnings_name_the_actions_by_their_names():
    # A few optimistic episodes: actions greedy only where never tried are listed by name.
    env = gym.wrappers.TimeLimit(Walk(actions=tuple(f"move{i}" for i in range(7)), moves=(-1, 0, 1, 0, 0, 0, 0), n=6), 50)
    with expected_warnings("greedy only in states where they were never tried", "no auxiliary episode reached",
                           "visited fewer times than there are actions") as caught:
        at.solve_auxiliary(env, episodes=3, seed=1, initial_q=5.0, rtp=False)
    untried = [str(w.message) for w in caught if "never tried" in str(w.message)][0]
    assert "(move" in untried


def test_a_sync_vector_env_takes_its_first_copys_names():
    vec = gym.vector.SyncVectorEnv([lambda: walk(actions=Move) for _ in range(2)])
    s = quiet_transfer(vec, episodes=50, seed=1)
    assert labels_of(s.space) == ["left", "stay", "right"]


def test_minigrid_actions_are_named():
    pytest.importorskip("minigrid")
    env = gym.make("MiniGrid-Empty-5x5-v0")
    assert labels_of(at.action_space_of(env)) == ["left", "right", "forward", "pickup", "drop", "toggle", "done"]
    s = quiet_transfer(env, episodes=5, seed=1, features=(lambda o: [int(o["direction"])], 4, 1), max_episode_steps=20)
    assert set(s.labels) <= {"left", "right", "forward", "pickup", "drop", "toggle", "done"}
    assert all(e["label"] == e["direction"] for e in json.loads(s.to_json())["actions"])


def test_minihack_actions_are_named_with_the_full_keyboard_qualified():
    pytest.importorskip("minihack")
    from nle import nethack

    small = gym.make("MiniHack-Room-5x5-v0", observation_keys=("blstats",))
    assert labels_of(at.action_space_of(small)) == ["N", "E", "S", "W", "NE", "SE", "SW", "NW"]
    full = gym.make("MiniHack-Room-5x5-v0", actions=nethack.ACTIONS, observation_keys=("blstats",))
    names = labels_of(at.action_space_of(full))
    assert len(names) == 121 == len(set(names))
    assert names[0] == "CompassDirection.N" and names[8] == "CompassDirectionLonger.N"
    with pytest.raises(ValueError, match=r"^labels: 120 names for Discrete\(121\)$"):
        at.action_space_of(full, labels=[str(i) for i in range(120)])


# --- 2. several auxiliary environments -----------------------------------


def test_several_envs_give_the_union_of_their_sets_with_relevances_averaged():
    a, b = walk(actions=Move), walk(actions=Move, n=7)
    one, two = (quiet_transfer(e, episodes=300, seed=4) for e in (walk(actions=Move), walk(actions=Move, n=7)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        union = at.transfer([a, b], episodes=300, seed=4)
    assert union == at.ActionSet.union([one, two], ["Walk[0]", "Walk[1]"])
    assert union.actions == sorted(set(one.actions) | set(two.actions))
    r1, r2 = dict(zip(one.actions, one.relevance)), dict(zip(two.actions, two.relevance))
    assert union.relevance == pytest.approx([(r1.get(x, 0) + r2.get(x, 0)) / 2 for x in union.actions], abs=1e-15)
    p = json.loads(union.provenance_json)
    assert p["sources"] == ["Walk[0]", "Walk[1]"]
    assert p["method"] == "rtp" and p["seed"] == 4 and p["episodes"] == 300
    # The runs' diagnostics by source, their warnings named by it.
    d = union.diagnostics
    assert d["sources"]["Walk[0]"] == one.diagnostics and d["sources"]["Walk[1]"] == two.diagnostics
    expected = [f"Walk[0]: {w}" for w in one.diagnostics["warnings"]] + [f"Walk[1]: {w}" for w in two.diagnostics["warnings"]]
    assert d["warnings"] == expected == [str(w.message) for w in caught if w.category is at.TransferWarning]


def test_several_envs_are_named_by_their_spec_ids():
    gym.register("h7/Walk-v0", entry_point=Walk, max_episode_steps=30, kwargs={"actions": Move})
    try:
        union = quiet_transfer([gym.make("h7/Walk-v0"), walk(actions=Move)], method="regular", episodes=100, seed=1)
    finally:
        gym.registry.pop("h7/Walk-v0")
    assert json.loads(union.provenance_json)["sources"] == ["h7/Walk-v0", "Walk"]


def test_several_built_in_worlds_give_atx_transfer_a_bs_set(atx, tmp_path):
    worlds = [gym.make("action_transfer/GridWorld-v0", map=m) for m in ("aux_a", "aux_b")]
    union = quiet_transfer(worlds, episodes=2000, seed=5)
    out = tmp_path / "set.json"
    run_atx(atx, "transfer", "maps/aux_a.txt", "maps/aux_b.txt", "--episodes", "2000", "--seed", "5", "-o", str(out))
    theirs, ours = json.loads(out.read_text()), json.loads(union.to_json())
    assert theirs.pop("sources") == ["maps/aux_a.txt", "maps/aux_b.txt"]
    assert ours.pop("sources") == ["action_transfer/GridWorld-v0[0]", "action_transfer/GridWorld-v0[1]"]
    assert ours == theirs


def test_several_envs_whose_actions_differ_are_refused_where_they_first_differ():
    base = walk(actions=Move)
    cases = [
        ([base, walk(actions=("left", "stay", "jump"))], "env[1]: its actions differ from env[0]'s at action 2: 'jump' against 'right'"),
        ([base, base, walk(moves=(0, 1))], "env[2]: its actions differ from env[0]'s: 2 actions against 3"),
        ([at.DiscretizedActions(gym.make("Pendulum-v1"), levels=3),
          at.DiscretizedActions(gym.make("Pendulum-v1"), levels=3, name="force")],
         "env[1]: its actions differ from env[0]'s at action 0: group 'force' against 'torque'"),
        ([], "env: an empty list; give one environment or a list of several"),
        ([base, "CartPole-v1"], "env[1]: expected a gymnasium.Env (reset, step, action_space, observation_space), found str"),
        ([base, walk(actions=("a", "a", "b"))], "env[1]: its action names repeat: 'a' is action 0 and action 1 (from env.unwrapped.actions)"),
    ]
    for envs, message in cases:
        with pytest.raises(ValueError) as info:
            at.transfer(envs, episodes=5)
        assert str(info.value) == message
    # A run's own refusal names the environment among the several.
    with pytest.raises(ValueError, match=r"^env\[1\]: the observation space must be Discrete\(n\) or a Box"):
        quiet_transfer([base, _dict_obs(walk(actions=Move))], episodes=5)


def _dict_obs(env):
    return gym.wrappers.TransformObservation(env, lambda o: {"x": o},
                                             gym.spaces.Dict({"x": env.observation_space}))


def test_a_list_of_vector_envs_is_taken():
    vecs = [gym.vector.SyncVectorEnv([lambda: walk(actions=Move)] * 2) for _ in range(2)]
    union = quiet_transfer(vecs, episodes=40, seed=1)
    assert json.loads(union.provenance_json)["sources"] == ["SyncVectorEnv[0]", "SyncVectorEnv[1]"]
    assert labels_of(union.space) == ["left", "stay", "right"]


def test_action_set_union_refuses_bad_input():
    space = at.ActionSpace.plain(3)
    s = at.ActionSet(space, [0, 1])
    with pytest.raises(ValueError, match="^sets: no sets to combine$"):
        at.ActionSet.union([], [])
    with pytest.raises(ValueError, match=r"^sources: 1 names for 2 sets$"):
        at.ActionSet.union([s, s], ["a"])
    with pytest.raises(ValueError, match=r"^sources: \"a\" names two sets$"):
        at.ActionSet.union([s, s], ["a", "a"])
    with pytest.raises(ValueError, match=r"^sets\[1\]: over another action space than sets\[0\]'s$"):
        at.ActionSet.union([s, at.ActionSet(at.ActionSpace.plain(4), [0])], ["a", "b"])


def test_a_set_file_with_plain_labels_reads_against_labels_zero_to_n():
    env = walk(actions=Move)
    plain = [str(i) for i in range(3)]
    assert at.action_space_of(env, labels=plain) == at.ActionSpace.plain(3)
    old = at.ActionSet(at.ActionSpace.plain(3), [0, 2], [0.25, 0.75])
    back = at.ActionSet.from_json(old.to_json(), at.action_space_of(env, labels=plain))
    assert back == old
    at.learn(env, back, episodes=5, checkpoint_every=5, eval_episodes=1, labels=plain)


def test_figure8_on_environments_writes_the_names_into_its_sets(tmp_path):
    from test_figure8_envs import SMALL

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        at.figure8(tmp_path / "x", primary=walk(actions=Move), auxiliary={"a": walk(actions=Move)}, overrides=SMALL,
                   progress=False)
    for name in ("F", "T-a", "R-a"):
        doc = json.loads((tmp_path / "x" / "sets" / f"{name}.json").read_text())
        assert {e["label"] for e in doc["actions"]} <= {"left", "stay", "right"}
    full = json.loads((tmp_path / "x" / "sets" / "F.json").read_text())
    assert [e["label"] for e in full["actions"]] == ["left", "stay", "right"]
