"""transfer() and learn() on the built-in grid worlds, against the `atx` CLI."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from conftest import run_atx

# The fewest auxiliary episodes (seed 1) after which regular transfer from
# the corner map keeps only S and E (`atx transfer maps/aux_a.txt --method
# regular --solver q-learning --episodes N`: 200,000 still keeps N, S and E).
EPISODES = 300_000


@pytest.fixture(scope="module")
def aux_a():
    return gym.make("action_transfer/GridWorld-v0", map="aux_a")


@pytest.mark.parametrize("method, directions", [("regular", {"S", "E"}), ("rtp", {"N", "S", "E", "W"})])
def test_transfer_from_the_corner_map(aux_a, atx, tmp_path, method, directions):
    got = at.transfer(aux_a, method=method, episodes=EPISODES, seed=1)
    assert set(got.groups) == directions
    assert got.method == method
    # The CLI computes the same set.
    out = tmp_path / "set.json"
    run_atx(atx, "transfer", "maps/aux_a.txt", "--method", method, "--solver", "q-learning",
            "--episodes", str(EPISODES), "--seed", "1", "-o", str(out))
    cli = json.loads(out.read_text())
    ours = json.loads(got.to_json())
    assert ours["actions"] == cli["actions"]
    assert {k: v for k, v in ours.items() if k != "sources"} == {k: v for k, v in cli.items() if k != "sources"}
    # Reading the CLI's file and writing it again gives the file byte for
    # byte: relevance is read exactly and not renormalised.
    again = at.ActionSet.from_json(out.read_text(), aux_a.unwrapped.action_transfer_space)
    assert again.to_json() == out.read_text()


def test_rtp_keeps_what_regular_keeps(aux_a):
    regular = at.transfer(aux_a, method="regular", episodes=50_000, seed=3)
    rtp = at.transfer(aux_a, method="rtp", episodes=50_000, seed=3)
    assert set(regular.actions) <= set(rtp.actions)


def test_exact_solver_matches_the_paper(aux_a):
    regular = at.transfer(aux_a, method="regular", solver="exact")
    rtp = at.transfer(aux_a, method="rtp", solver="exact")
    assert set(regular.groups) == {"S", "E"}
    assert set(rtp.groups) == {"N", "S", "E", "W"}


def read_curve(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_learn_gives_exactly_the_curve_of_atx_learn(atx, tmp_path):
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    out = tmp_path / "full.csv"
    run_atx(atx, "learn", "maps/primary.txt", "--actions", "full", "--episodes", "3000", "--runs", "6",
            "--seed", "5", "--checkpoint-every", "250", "-o", str(out))
    cli = read_curve(out)
    curves = at.learn(env, None, episodes=3000, runs=6, seed=5, checkpoint_every=250)
    assert curves.best.shape == (6, 13)
    np.testing.assert_array_equal(curves.episodes, cli["episode"])
    # Bit for bit: the CLI writes shortest round-trip decimals.
    np.testing.assert_array_equal(curves.mean, cli["mean"])
    np.testing.assert_array_equal(curves.std_error, cli["std_error"])
    np.testing.assert_array_equal(curves.raw_mean, cli["raw_mean"])
    assert curves.steps == 6 * 3000 * 100
    # Learning happened: the best learned policy improved on the first one
    # (the untrained policy at episode 0 is shown but not counted, as in
    # atx learn, and after 3,000 episodes F is still below it).
    assert curves.mean[-1] > curves.mean[1]


def test_learn_with_a_set_file_matches_atx_learn(atx, tmp_path):
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    aux = tmp_path / "corner.json"
    run_atx(atx, "transfer", "maps/aux_b.txt", "--method", "rtp", "--solver", "exact", "-o", str(aux))
    out = tmp_path / "curve.csv"
    run_atx(atx, "learn", "maps/primary.txt", "--actions", str(aux), "--episodes", "1000", "--runs", "3",
            "--seed", "2", "--checkpoint-every", "100", "-o", str(out))
    cli = read_curve(out)
    s = at.ActionSet.from_json(aux.read_text(), env.unwrapped.action_transfer_space)
    curves = at.learn(env, s, episodes=1000, runs=3, seed=2, checkpoint_every=100, label="learn/corner")
    np.testing.assert_array_equal(curves.mean, cli["mean"])
    assert curves.set_size == len(s) < 164
    # Thread count does not change the result.
    one = at.learn(env, s, episodes=1000, runs=3, seed=2, checkpoint_every=100, label="learn/corner", threads=1)
    np.testing.assert_array_equal(one.best, curves.best)


def test_continuous_world_runs_in_rust():
    env = gym.make("action_transfer/ContinuousGridWorld-v0", map="aux_a")
    regular = at.transfer(env, method="regular", episodes=2000, seed=1)
    assert 0 < len(regular) <= 164
    curves = at.learn(gym.make("action_transfer/ContinuousGridWorld-v0"), regular, episodes=200, runs=2,
                      checkpoint_every=100)
    assert curves.best.shape == (2, 3)
    # Best-so-far over learned policies: monotone from the first checkpoint
    # after learning began.
    assert np.all(np.diff(curves.best[:, 1:], axis=1) >= 0)
