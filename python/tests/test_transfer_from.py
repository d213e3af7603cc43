"""transfer_from, rollouts and the perturbed heads' numpy side: the sets
equal the library's own on tables, and the heads' targets are worked out by
hand."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import run_atx

import action_transfer as at


def _world(name: str):
    env = gym.make("action_transfer/GridWorld-v0", map=name)
    world = env.unwrapped.core
    q = np.frombuffer(world.optimal_q(), dtype="<f8").reshape(world.n_states, len(world.action_space))
    return env, world, q


@pytest.mark.parametrize("name", ["aux_a", "aux_c"])
def test_exact_q_star_gives_the_exact_solvers_set(atx, tmp_path, name):
    env, world, q = _world(name)
    states = world.decision_states()
    ours = at.transfer_from(q[states], space=world.action_space, ties="space")
    out = tmp_path / "set.json"
    run_atx(atx, "transfer", f"maps/{name}.txt", "--method", "regular", "--solver", "exact", "-o", str(out))
    cli = json.loads(out.read_text())
    assert [a["label"] for a in cli["actions"]] == ours.labels
    assert [a["relevance"] for a in cli["actions"]] == ours.relevance


def test_a_learned_table_gives_its_own_set():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_b")
    solution = at.solve_auxiliary(env, episodes=5000, seed=3, rtp=False)
    world = env.unwrapped.core
    rows = solution.q[world.decision_states()]
    ours = at.transfer_from(rows, space=world.action_space)
    assert ours.actions == solution.regular.actions
    assert ours.relevance == solution.regular.relevance


def test_a_callable_over_batches_equals_the_rows_at_once():
    rng = np.random.default_rng(0)
    table = rng.normal(size=(50, 7))
    whole = at.transfer_from(table)
    batches = [np.arange(0, 20), np.arange(20, 50)]
    called = at.transfer_from(lambda b: table[b], batches)
    assert called == whole
    assert at.transfer_from(lambda b: table[b], np.arange(50)) == whole


def test_tolerance_keeps_every_near_action_and_counts_states():
    q = np.array([[1.0, 3.0, 2.9], [0.0, 0.0, 5.0], [4.0, 4.0, 1.0]])
    assert at.transfer_from(q).actions == [0, 1, 2]
    near = at.transfer_from(q, tolerance=0.2)
    assert near.relevance == pytest.approx([1 / 5, 2 / 5, 2 / 5])
    assert at.transfer_from(q, tolerance=10.0).relevance == pytest.approx([1 / 3] * 3)


def test_ties_go_to_the_lowest_index_or_to_the_spaces_order():
    space = at.ActionSpace(["N", "S"], [("N0.9", 0, 0.9), ("S0.1", 1, 0.1)])
    q = np.array([[1.0, 1.0]])
    assert at.transfer_from(q, space=space).labels == ["N0.9"]
    assert at.transfer_from(q, space=space, ties="space").labels == ["S0.1"]
    # Within the solver's tie tolerance, 1e-9, is a tie; beyond it is not.
    assert at.transfer_from(q + [[1e-10, 0.0]], space=space, ties="space").labels == ["S0.1"]
    assert at.transfer_from(q + [[1e-8, 0.0]], space=space, ties="space").labels == ["N0.9"]
    # A number: values within it are tied.
    assert at.transfer_from(q + [[0.05, 0.0]], space=space, ties=0.1).labels == ["S0.1"]
    assert at.transfer_from(q + [[0.2, 0.0]], space=space, ties=0.1).labels == ["N0.9"]
    noisy = np.array([[1.0, 1.02, 0.99], [1.01, 0.98, 1.0], [0.0, 3.0, 0.0]])
    assert at.transfer_from(noisy).actions == [0, 1]
    assert at.transfer_from(noisy, ties=0.05).actions == [0, 1]
    assert at.transfer_from(noisy, ties=0.05).relevance == pytest.approx([2 / 3, 1 / 3])


def test_labels_and_spaces_name_the_actions():
    q = np.array([[0.0, 1.0, 0.0]])
    assert at.transfer_from(q, labels=["a", "b", "c"]).labels == ["b"]
    assert at.transfer_from(q, space=gym.spaces.Discrete(3)).labels == ["1"]
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    _, _, qstar = _world("aux_a")
    assert at.transfer_from(qstar[:5], space=env).space == at.action_space_of(env)
    # A declared space keeps its groups and parameters under new labels.
    space = at.ActionSpace(["N", "S"], [("N0.9", 0, 0.9), ("S0.1", 1, 0.1)])
    got = at.transfer_from(np.array([[0.0, 1.0]]), space=space, labels=["up", "down"])
    assert got.labels == ["down"] and got.groups == ["S"] and got.params == [0.1]


@pytest.mark.parametrize(
    "q, observations, kwargs, message",
    [
        (lambda b: np.zeros((len(b), 3, 1)), np.arange(4), {}, r"q: batch 0 of 4 observations gave shape \(4, 3, 1\)"),
        (lambda b: np.zeros((len(b) + 1, 3)), np.arange(4), {}, r"q: batch 0 of 4 observations gave shape \(5, 3\)"),
        (lambda b: np.full((len(b), 3), np.nan), np.arange(4), {}, r"q: batch 0 has NaN or infinite values \(row 0\)"),
        (lambda b: np.where(b[:, None] == 2, np.inf, 0.0) + np.zeros(3), [np.arange(2), np.arange(4)], {},
         r"q: batch 1 has NaN or infinite values \(row 2\)"),
        (lambda b: np.zeros((len(b), 3)), np.arange(4), {"space": gym.spaces.Discrete(4)},
         r"q: batch 0 gave 3 actions per row, the space has 4"),
        (lambda b: np.zeros((len(b), 3)), np.arange(0), {}, r"observations: batch 0 is empty"),
        (lambda b: np.zeros((len(b), 3)), [], {}, r"observations: no batches"),
        (lambda b: np.zeros((len(b), 3)), [1, 2], {}, r"observations: batch 0 is a single value"),
        (lambda b: np.zeros((len(b), 3)), None, {}, r"observations: give the states"),
        (np.zeros((0, 3)), None, {}, r"q: no rows"),
        (np.zeros((2, 3)), None, {"tolerance": -0.1}, r"tolerance: expected a finite number >= 0"),
        (np.zeros((2, 3)), None, {"tolerance": float("inf")}, r"tolerance: must be a finite number"),
        (np.zeros((2, 3)), None, {"method": "exact"}, r'method: expected "regular" or "rtp"'),
        (np.zeros((2, 3)), None, {"ties": "last"}, r'ties: expected "index", "space" or a number'),
        (np.zeros((2, 3)), None, {"ties": -1.0}, r'ties: expected "index", "space" or a number'),
        (np.zeros((2, 3)), None, {"method": "rtp"}, r"perturbation: method=\"rtp\" needs"),
        (lambda b: "values", np.arange(2), {}, r"q: batch 0: expected an array of action values"),
    ],
)
def test_bad_input_names_the_argument(q, observations, kwargs, message):
    with pytest.raises(ValueError, match=message):
        at.transfer_from(q, observations, **kwargs)


def test_rollouts_are_seeded_and_visit_what_the_policy_visits():
    env = gym.make("action_transfer/GridWorld-v0", map="aux_a")
    first = at.rollouts(env, None, episodes=3, seed=4)
    again = at.rollouts(env, None, episodes=3, seed=4)
    assert len(first) == 3 and all(a.ndim == 1 and len(a) > 0 for a in first)
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    # An episode of a greedy policy records only the states it acts in.
    solution = at.solve_auxiliary(env, episodes=5000, seed=3, rtp=False)
    walked = at.rollouts(env, solution, episodes=2, seed=1, max_steps=7)
    assert all(len(a) <= 7 for a in walked)
    # Every visit counts: the batches are the states as often as visited.
    got = at.transfer_from(solution.q_values, walked, space=env)
    assert got == at.transfer_from(solution.q[np.concatenate(walked)], space=env)
    assert solution.q_values(np.arange(3)).shape == (3, len(solution.actions))
    assert walked[0][0] == env.reset(seed=1)[0]
    with pytest.raises(ValueError, match=r"epsilon: expected a probability"):
        at.rollouts(env, None, epsilon=1.5)
    with pytest.raises(ValueError, match=r"policy: expected a callable"):
        at.rollouts(env, 3)


def _targets_by_hand(p, obs, r, nxt, q, done, gamma):
    n, heads1, _ = q.shape
    fixed_from, fixed_next, held = p.fixed(obs), p.fixed(nxt), p.held(nxt)
    targets = np.zeros((n, heads1))
    learn = np.ones((n, heads1), dtype=bool)
    for i in range(n):
        for j in range(heads1):
            if done[i]:
                targets[i, j] = r[i]
            elif j > 0 and fixed_next[i, j - 1]:
                targets[i, j] = r[i] + gamma * held[i, j - 1]
            else:
                targets[i, j] = r[i] + gamma * q[i, j].max()
            if j > 0 and fixed_from[i, j - 1]:
                learn[i, j] = False
    return targets, learn


def test_perturbed_targets_hold_fixed_regions_at_their_values():
    rng = np.random.default_rng(1)
    p = at.Perturbation(heads=4, phi=0.5, value_range=(-2.0, 3.0), regions=lambda b: np.asarray(b, dtype=np.int64), seed=7)
    obs, nxt = rng.integers(0, 40, size=200), rng.integers(0, 40, size=200)
    r, done = rng.normal(size=200), rng.random(200) < 0.2
    q = rng.normal(size=(200, 5, 3))
    targets, learn = p.targets(obs, r, nxt, q, done, 0.9)
    want, want_learn = _targets_by_hand(p, obs, r, nxt, q, done, 0.9)
    np.testing.assert_allclose(targets, want, rtol=0, atol=1e-12)
    assert np.array_equal(learn, want_learn)
    held = p.held(np.arange(40))
    assert np.all((held[~np.isnan(held)] >= -2.0) & (held[~np.isnan(held)] <= 3.0))
    assert np.array_equal(np.isnan(held), ~p.fixed(np.arange(40)))


def test_a_mask_takes_the_max_over_allowed_actions():
    p = at.Perturbation(heads=1, phi=0.5, value_range=(0.0, 1.0), regions=lambda b: np.zeros(len(b), dtype=np.int64) + 3)
    q = np.array([[[5.0, 1.0], [5.0, 1.0]]])
    mask = np.array([[False, True]])
    targets, _ = p.targets([0], [0.0], [0], q, [False], 1.0, next_mask=mask)
    assert targets[0, 0] == 1.0


def test_fixed_regions_are_a_share_phi_and_the_same_everywhere():
    regions = np.arange(100_000)
    p = at.Perturbation(heads=3, phi=0.2, regions=lambda b: np.asarray(b, dtype=np.int64), seed=5)
    share = p.fixed(regions).mean(axis=0)
    assert np.all(np.abs(share - 0.2) < 0.01)
    again = at.Perturbation(heads=3, phi=0.2, regions=lambda b: np.asarray(b, dtype=np.int64), seed=5)
    assert np.array_equal(again.fixed(regions[:1000]), p.fixed(regions[:1000]))
    other = at.Perturbation(heads=3, phi=0.2, regions=lambda b: np.asarray(b, dtype=np.int64), seed=6)
    assert not np.array_equal(other.fixed(regions[:1000]), p.fixed(regions[:1000]))
    # Heads fix their regions independently of each other.
    f = p.fixed(regions)
    assert abs((f[:, 0] & f[:, 1]).mean() - 0.04) < 0.005


def test_observed_range_follows_the_unperturbed_targets():
    p = at.Perturbation(heads=2, phi=0.5, regions=lambda b: np.asarray(b, dtype=np.int64))
    assert p.value_range is None
    q = np.zeros((3, 3, 2))
    p.targets([0, 1, 2], [1.0, -1.0, 0.5], [3, 4, 5], q, [False] * 3, 0.9)
    assert p.value_range == (-1.0, 1.0)
    held = p.held(np.arange(100))
    assert np.all((held[~np.isnan(held)] >= -1.0) & (held[~np.isnan(held)] <= 1.0))


def test_hash_regions_grid_observations_coarsely():
    regions = at.HashRegions(cells=2, low=0.0, high=1.0)
    got = regions(np.array([[0.1, 0.2], [0.3, 0.4], [0.6, 0.2], [0.1, 0.9]]))
    assert got.dtype == np.int64
    assert got[0] == got[1] and len(set(got.tolist())) == 3
    # Out of range falls in the edge cells.
    assert regions(np.array([[-5.0, 0.0]]))[0] == got[0]
    with pytest.raises(ValueError, match=r"low, high: 3 and 1 bounds for observations of 2 values"):
        at.HashRegions(low=[0, 0, 0])(np.zeros((1, 2)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"phi": 0.0}, r"phi: expected a share of regions in \(0, 1\)"),
        ({"phi": 1.0}, r"phi: expected a share of regions in \(0, 1\)"),
        ({"heads": 0}, r"heads"),
        ({"value_range": "paper"}, r"value_range: expected"),
        ({"value_range": (2.0, 1.0)}, r"value_range: expected \(low, high\)"),
        ({"regions": 3}, r"regions: expected a callable"),
    ],
)
def test_bad_perturbations_name_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        at.Perturbation(**kwargs)


def test_regions_must_be_integers():
    p = at.Perturbation(regions=lambda b: np.asarray(b, dtype=float))
    with pytest.raises(ValueError, match=r"regions: expected integers"):
        p.fixed(np.arange(3))


def test_the_rtp_set_unites_heads_outside_their_fixed_regions():
    # Two heads over four states, actions 0-3. Head 1 prefers action 2 at
    # states it has fixed only; head 2 prefers action 3 at a state it has
    # not fixed. The set takes action 3 and not action 2.
    p = at.Perturbation(heads=2, phi=0.5, regions=lambda b: np.asarray(b, dtype=np.int64), seed=0)
    states = np.arange(64)
    fixed = p.fixed(states)
    free2 = int(np.flatnonzero(~fixed[:, 1])[0])
    q = np.zeros((64, 3, 4))
    q[:, :, 0] = 1.0
    q[fixed[:, 0], 1, 2] = 2.0
    q[free2, 2, 3] = 2.0
    got = at.transfer_from(lambda b: q[b], states, method="rtp", perturbation=p)
    assert got.actions == [0, 3]
    provenance = json.loads(got.to_json())
    assert provenance["method"] == "rtp" and provenance["trials"] == 2 and provenance["phi"] == 0.5
    regular = at.transfer_from(q[:, 0])
    n_free = (~fixed[:, 1]).sum()
    assert got.relevance[1] == pytest.approx((1 / n_free) / 3)
    assert regular.actions == [0]
