"""``learn(..., keep_agents=True)``: the agent each run trained, whose greedy
policy is the learner's own (its score on ``eval_env`` is the run's last
curve value), and ``LearnedAgent.save`` / ``load``."""

import dataclasses
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from test_callback import Corridor


class Plane(gym.Env):
    """A point in [0, 1]^2 (observed as an array of ``shape``, 2 numbers)
    moved by action 0 (-x), 1 (+x), 2 (-y), 3 (+y) or 4.. (nothing);
    reaching x, y >= 0.8 ends the episode with +1. ``wide`` declares
    unbounded observations (for ``bounds=``)."""

    def __init__(self, shape=(2,), actions=6, wide=False):
        self.shape = shape
        bound = np.inf if wide else 1.0
        self.observation_space = gym.spaces.Box(-bound, bound, shape, dtype=np.float64)
        self.action_space = gym.spaces.Discrete(actions)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(0.0, 0.4, 2)
        return self.x.reshape(self.shape).copy(), {}

    def step(self, action):
        move = {0: (-0.1, 0), 1: (0.1, 0), 2: (0, -0.1), 3: (0, 0.1)}.get(int(action), (0, 0))
        self.x = np.clip(self.x + np.asarray(move), 0.0, 1.0)
        done = bool(np.all(self.x >= 0.8))
        return self.x.reshape(self.shape).copy(), (1.0 if done else -0.05), done, False, {}


def corridor():
    return gym.wrappers.TimeLimit(Corridor(), 50)


def plane(**kw):
    return gym.wrappers.TimeLimit(Plane(**kw), 60)


def score(agent, env, episodes=10, seed=1_000_000, horizon=1000):
    """The agent's greedy policy scored as ``learn`` scores a Python
    environment's: the mean undiscounted return of ``episodes`` episodes,
    episode ``k`` reset with ``seed + k``, each at most ``horizon`` steps."""
    total = 0.0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        for _ in range(horizon):
            action, state = agent.predict(obs)
            assert action.shape == () and state is None
            obs, reward, terminated, truncated, _ = env.step(int(action))
            total += reward
            if terminated or truncated:
                break
    return total / episodes


def learned(env, *args, eval_env=None, **kw):
    """``learn`` with and without ``keep_agents``: the kept run's curves,
    after checking that keeping the agents changed no curve value."""
    kept = at.learn(env, *args, keep_agents=True, eval_env=eval_env, **kw)
    plain = at.learn(env, *args, eval_env=eval_env, **kw)
    assert plain.agents is None
    for field in dataclasses.fields(at.Curves):
        if field.name != "agents":
            np.testing.assert_array_equal(getattr(kept, field.name), getattr(plain, field.name), err_msg=field.name)
    assert len(kept.agents) == kept.values.shape[0]
    assert all(isinstance(a, at.LearnedAgent) for a in kept.agents)
    return kept


def assert_scores_are_the_curves(curves, eval_env, **kw):
    """Each agent's greedy policy, rolled out on ``eval_env`` with the
    evaluation's seeds, scores exactly the run's last curve value."""
    for i, agent in enumerate(curves.agents):
        assert score(agent, eval_env, **kw) == curves.values[i, -1], i


def test_a_discrete_env_gives_the_learners_greedy_policy():
    kw = dict(episodes=200, runs=3, checkpoint_every=50, initial_q=1.0, eval_episodes=3)
    curves = learned(corridor(), None, eval_env=corridor(), **kw)
    assert_scores_are_the_curves(curves, corridor(), episodes=3)
    # The runs differ (their own streams), and so do their agents' values.
    assert not np.array_equal(curves.agents[0].q, curves.agents[1].q)
    agent = curves.agents[0]
    assert agent.action_set is None and agent.actions.tolist() == list(range(8))
    assert agent.observation == {"kind": "discrete", "start": 0, "n": 6}
    assert agent.q.shape == (6, 8)
    for s in range(6):
        q = agent.q_values(s)
        assert q.dtype == np.float64 and q.shape == (8,)
        assert q.tolist() == agent.q[s].astype(np.float64).tolist()
        assert agent.greedy(s) == int(np.argmax(agent.q[s]))  # numpy's argmax takes the first maximum too
    batch, _ = agent.predict(np.arange(6))
    assert batch.tolist() == [agent.greedy(s) for s in range(6)]
    # The greedy policy walks right from every state it learned.
    assert [agent.greedy(s) for s in range(5)] == [2] * 5


def test_a_set_without_readmission_never_takes_an_action_outside_it():
    space = at.ActionSpace.plain(8)
    chosen = at.ActionSet(space, [1, 2, 5])
    curves = learned(corridor(), chosen, episodes=200, runs=2, checkpoint_every=100, initial_q=1.0, eval_episodes=2)
    assert_scores_are_the_curves(curves, corridor(), episodes=2)
    agent = curves.agents[0]
    assert agent.action_set == chosen and agent.actions.tolist() == [1, 2, 5]
    q = agent.q_values(0)
    assert np.isneginf(q[[0, 3, 4, 6, 7]]).all() and np.isfinite(q[[1, 2, 5]]).all()
    assert {agent.greedy(s) for s in range(6)} <= {1, 2, 5}


def test_readmission_gives_values_over_every_action_acted_on_as_the_learner_did():
    stay_or_left = at.ActionSet(at.ActionSpace.plain(8), [0, 1])
    kw = dict(episodes=300, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2, readmit={"initial_q": -10.0})
    curves = learned(corridor(), stay_or_left, **kw)
    assert_scores_are_the_curves(curves, corridor(), episodes=2)
    agent = curves.agents[0]
    assert agent.action_set == stay_or_left and agent.actions.tolist() == list(range(8))
    assert np.isfinite(agent.q_values(0)).all()
    # The right move, which the set lacks, was re-admitted where it pays.
    assert [agent.greedy(s) for s in range(5)] == [2] * 5


def test_a_box_env_of_any_shape_with_bounds_is_read_as_the_learner_read_it():
    kw = dict(episodes=150, runs=2, checkpoint_every=50, initial_q=0.5, eval_episodes=4, tiles_per_dim=4)
    flat = learned(plane(shape=(1, 2), wide=True), None, bounds=(0.0, 1.0), eval_env=plane(shape=(1, 2), wide=True),
                   **kw)
    assert_scores_are_the_curves(flat, plane(shape=(1, 2), wide=True), episodes=4)
    agent = flat.agents[0]
    assert agent.observation["kind"] == "box" and agent.observation["shape"] == [1, 2]
    assert agent.layout["kind"] == "tiles"
    # Clipped as learning clipped: beyond the bounds is at the bounds.
    assert agent.q_values(np.array([[5.0, -3.0]])).tolist() == agent.q_values(np.array([[1.0, 0.0]])).tolist()
    batch = np.random.default_rng(0).uniform(0, 1, (7, 1, 2))
    assert agent.predict(batch)[0].tolist() == [agent.greedy(o) for o in batch]
    with pytest.raises(ValueError, match=r"obs: expected an observation of shape \(1, 2\), found shape \(2,\)"):
        agent.greedy(np.zeros(2))


def test_a_feature_hook_is_called_as_learning_called_it():
    calls = []

    def cells(obs):
        calls.append(obs.shape)
        x, y = np.minimum((np.asarray(obs) * 5).astype(int), 4)
        return [int(x * 5 + y)]

    kw = dict(episodes=150, runs=2, checkpoint_every=50, initial_q=0.5, eval_episodes=3, features=(cells, 25, 1))
    curves = learned(plane(), None, eval_env=plane(), **kw)
    assert_scores_are_the_curves(curves, plane(), episodes=3)
    agent = curves.agents[0]
    assert agent.layout == {"kind": "features", "n_features": 25, "active": 1}
    calls.clear()
    assert agent.greedy(np.array([0.1, 0.9])) == int(np.argmax(agent.q[cells(np.array([0.1, 0.9]))[0]]))
    assert calls == [(2,), (2,)]


def test_a_vector_env_gives_one_agent_per_run_and_predicts_a_batch():
    def copies():
        return gym.vector.SyncVectorEnv([corridor for _ in range(3)])

    kw = dict(episodes=200, runs=2, checkpoint_every=50, initial_q=1.0, eval_episodes=2)
    curves = learned(copies(), None, eval_env=corridor(), **kw)
    assert_scores_are_the_curves(curves, corridor(), episodes=2)
    env = copies()
    obs, _ = env.reset(seed=0)
    actions, _ = curves.agents[0].predict(obs)
    assert actions.shape == (3,) and env.action_space.contains(actions)


def test_a_builtin_grid_world_gives_its_agents():
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    curves = learned(env, None, episodes=300, runs=2, checkpoint_every=100, threads=2)
    agent = curves.agents[0]
    assert agent.observation == {"kind": "discrete", "start": 0, "n": env.observation_space.n}
    assert agent.q.shape == (env.observation_space.n, env.action_space.n)
    states = np.arange(env.observation_space.n)
    assert agent.predict(states)[0].tolist() == np.argmax(agent.q, axis=1).tolist()
    # Runs in parallel give the agents of runs one after another.
    one = at.learn(env, None, episodes=300, runs=2, checkpoint_every=100, threads=1, keep_agents=True)
    for a, b in zip(curves.agents, one.agents):
        assert a.q.tobytes() == b.q.tobytes()
    # With a set: its actions only.
    chosen = at.ActionSet(agent.space, [0, 5, 9])
    setted = at.learn(env, chosen, episodes=100, runs=1, checkpoint_every=100, keep_agents=True).agents[0]
    assert setted.actions.tolist() == [0, 5, 9] and setted.predict(states)[0].tolist() != []
    assert set(setted.predict(states)[0].tolist()) <= {0, 5, 9}


def test_keep_agents_is_a_bool():
    with pytest.raises(ValueError, match=r"^keep_agents: expected True or False, found 'yes'$"):
        at.learn(corridor(), episodes=10, keep_agents="yes")


@pytest.fixture(scope="module")
def agents():
    """Agents of a table, of tiles and of a hook, with their hook."""
    hook = (lambda obs: [int(min(obs[0] * 5, 4)) * 5 + int(min(obs[1] * 5, 4))], 25, 1)
    kw = dict(episodes=60, checkpoint_every=30, initial_q=0.5, eval_episodes=1, keep_agents=True)
    s = at.ActionSet(at.ActionSpace.plain(6), [1, 3, 4])
    return {
        "table": (at.learn(corridor(), at.ActionSet(at.ActionSpace.plain(8), [0, 2]), readmit={"initial_q": -1.0},
                           **kw).agents[0], None),
        "tiles": (at.learn(plane(shape=(1, 2), wide=True), s, bounds=(0.0, 1.0), tiles_per_dim=3, **kw).agents[0],
                  None),
        "features": (at.learn(plane(), None, features=hook, **kw).agents[0], hook[0]),
    }


def points(agent):
    rng = np.random.default_rng(1)
    if agent.observation["kind"] == "discrete":
        return list(range(6))
    form = agent.observation.get("input", agent.observation)
    # Beyond the bounds where they clip (the hook takes points of [0, 1]).
    low, high = (-0.5, 1.5) if "clip" in form else (0.0, 1.0)
    return list(rng.uniform(low, high, (20, *form["shape"])))


@pytest.mark.parametrize("kind", ["table", "tiles", "features"])
def test_save_and_load_give_the_same_agent(agents, kind, tmp_path):
    agent, hook = agents[kind]
    path = tmp_path / "agent.npz"
    agent.save(path)
    back = at.LearnedAgent.load(path, features=hook)
    assert back.q.tobytes() == agent.q.tobytes() and back.q.dtype == np.float32
    assert back.actions.tolist() == agent.actions.tolist()
    assert back.action_set == agent.action_set and back.space == agent.space
    assert back.observation == agent.observation and back.layout == agent.layout
    for obs in points(agent):
        assert back.greedy(obs) == agent.greedy(obs)
        assert back.q_values(obs).tobytes() == agent.q_values(obs).tobytes()
    back.save(tmp_path / "again.npz")
    assert (tmp_path / "again.npz").read_bytes() == path.read_bytes()


def test_an_agent_of_a_hook_loads_without_it_and_then_says_to_give_it(agents, tmp_path):
    agent, hook = agents["features"]
    path = tmp_path / "agent.npz"
    agent.save(path)
    bare = at.LearnedAgent.load(path)
    assert bare.q.tobytes() == agent.q.tobytes()
    for call in (bare.greedy, bare.q_values, bare.predict):
        with pytest.raises(ValueError, match=r"^features: .*give it again: LearnedAgent\.load\(path, features=f\)$"):
            call(np.zeros(2))
    with pytest.raises(ValueError, match=r"^features: expected the feature hook \(a function\), found 3$"):
        at.LearnedAgent.load(path, features=3)


def read(path):
    with zipfile.ZipFile(path) as z:
        meta = json.loads(str(np.load(z.open("meta.npy"))))
        q = np.load(z.open("q.npy"))
    return meta, q


def load_error(path, features=None):
    with pytest.raises(ValueError) as e:
        at.LearnedAgent.load(path, features=features)
    return str(e.value)


def test_every_field_of_a_saved_agent_is_checked(agents, tmp_path):
    agent, _ = agents["table"]
    path = tmp_path / "agent.npz"
    agent.save(path)
    meta, q = read(path)
    assert meta["actions"] == list(range(8)) and json.loads(meta["action_set"])["actions"]
    cases = [
        (dict(actions=[0, 2]), None),  # the set's own actions: an agent of the set without readmission
        (dict(actions=[0, 1]), "meta.actions: expected the action set's 2 actions or all 8, in order, found [0, 1]"),
        (dict(actions=[7, 6, 5, 4, 3, 2, 1, 0]), "meta.actions: expected the action set's 2 actions or all 8"),
        (dict(actions=[0, 1, 2, 3, 4, 5, 6, 99]), "meta.actions: action 99 is not in the space of 8 actions"),
        (dict(action_set=None), None),  # an agent of every action
        (dict(action_set=None, actions=[0, 2]), "meta.actions: an agent that learned with every action has all 8 in"),
        (dict(action_set=5), "meta.action_set: expected a string, found 5"),
        (dict(action_set='{"actions": [{"index": 99, "relevance": 1}]}'), "meta.action_set: action index 99"),
        (dict(layout='{"kind": "table", "n_states": 7}'), "meta.observation.n: 6 states, but the values are laid out as "
         "a table of 7 states"),
        (dict(layout='{"kind": "table", "n_states": 7}', observation={"kind": "discrete", "start": 0, "n": 7}),
         "damaged learned agent (q: expected 7 x 8 float32 values"),
        (dict(layout='{"kind": "features", "n_features": 6, "active": 1}'),
         "meta.observation.n: 6 states, but the values are laid out as 6 features, 1 active"),
        (dict(observation={"kind": "box", "shape": [6]}), "meta.observation.shape: 6 numbers, but the values are"),
        (dict(observation={"kind": "discrete", "start": 0}), "meta.observation: no 'n' key"),
        (dict(space_actions=[["0", "0", None]]), "meta.actions: action 1 is not in the space of 1 actions"),
        (dict(package=1), "meta.package: expected a string, found 1"),
        (dict(extra=1), "meta: unknown key 'extra'"),
        (dict(version=2), "format version 2; this package reads 1"),
        (dict(format="action-transfer auxiliary solution"),
         "not a saved learned agent (no 'action-transfer learned agent' format)"),
    ]
    for i, (changes, message) in enumerate(cases):
        bad = tmp_path / f"bad{i}.npz"
        m = {**meta, **changes}
        values = q[: 6 * len(m["actions"])] if isinstance(m["actions"], list) and len(m["actions"]) == 2 else q
        np.savez(bad, q=values, meta=np.asarray(json.dumps(m)))
        if message is None:
            assert at.LearnedAgent.load(bad).actions.tolist() == m["actions"]
            continue
        text = load_error(bad)
        assert text.startswith(f"{bad}: "), text
        assert message in text, (changes, text)
    missing = tmp_path / "missing.npz"
    np.savez(missing, q=q, meta=np.asarray(json.dumps({k: v for k, v in meta.items() if k != "action_set"})))
    assert load_error(missing) == f"{missing}: meta: no 'action_set' key"
    for values, message in ((q.astype("<f8"), "q: expected a flat float32 array"),
                            (np.full(q.size, np.nan, dtype="<f4"), "q: values must be finite")):
        wrong = tmp_path / "wrong.npz"
        np.savez(wrong, q=values, meta=np.asarray(json.dumps(meta)))
        assert message in load_error(wrong)


def test_a_damaged_or_foreign_file_is_one_error_naming_it(agents, tmp_path):
    agent, _ = agents["tiles"]
    path = tmp_path / "agent.npz"
    agent.save(path)
    data = path.read_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 1):
        broken = tmp_path / f"cut{cut}.npz"
        broken.write_bytes(data[:cut])
        assert load_error(broken).startswith(f"{broken}: not a saved learned agent"), cut
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    damaged = tmp_path / "flipped.npz"
    damaged.write_bytes(bytes(flipped))
    assert load_error(damaged).startswith(f"{damaged}: ")
    # An agent is not a solution.
    with pytest.raises(ValueError, match="not a saved auxiliary solution"):
        at.AuxiliarySolution.load(path)
    with pytest.raises(FileNotFoundError):
        at.LearnedAgent.load(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="not a regular file"):
        at.LearnedAgent.load(tmp_path)


def test_save_is_atomic_and_refuses_what_load_would(agents, tmp_path):
    agent, _ = agents["table"]
    with pytest.raises(ValueError, match="not a regular file"):
        agent.save(tmp_path)
    path = tmp_path / "agent.npz"
    agent.save(path)
    before = path.read_bytes()
    odd = at.LearnedAgent(agent._values, agent.space, agent.action_set, {"kind": "discrete", "start": 0, "n": 5})
    with pytest.raises(ValueError, match=r"^observation.n: 5 states, but the values are laid out as a table of 6"):
        odd.save(path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["agent.npz"]


class Big(gym.Env):
    """200,000 states, 8 actions; every episode ends at its first step."""

    observation_space = gym.spaces.Discrete(200_000)
    action_space = gym.spaces.Discrete(8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        return 0, 0.0, True, False, {}


def test_the_memory_limit_counts_the_agents_kept():
    # One run's table is 6.4 MB; a hundred runs' kept values are 640 MB.
    kw = dict(episodes=1, runs=100, checkpoint_every=1, eval_episodes=1, memory_limit="200MiB")
    assert at.learn(Big(), **kw).values.shape == (100, 2)
    with pytest.raises(ValueError, match=r"^memory_limit: a learning run needs about 6\d\d\.\d MiB .*the limit is 200 MiB"):
        at.learn(Big(), keep_agents=True, **kw)


@pytest.mark.parametrize("coding", ["tiles", "features"])
def test_readmission_over_tiles_and_features_acts_as_the_learner_did(coding):
    hook = (lambda obs: [int(min(obs[0] * 5, 4)) * 5 + int(min(obs[1] * 5, 4))], 25, 1)
    extra = dict(tiles_per_dim=4) if coding == "tiles" else dict(features=hook)
    lacking = at.ActionSet(at.ActionSpace.plain(6), [0, 1, 2])
    kw = dict(episodes=150, runs=2, checkpoint_every=50, initial_q=0.5, eval_episodes=3, readmit={"initial_q": -1.0})
    curves = learned(plane(), lacking, eval_env=plane(), **kw, **extra)
    assert_scores_are_the_curves(curves, plane(), episodes=3)
    assert curves.agents[0].actions.tolist() == list(range(6))
