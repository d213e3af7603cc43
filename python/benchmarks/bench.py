"""Throughput benchmarks of the Python front (not tests: they time).

1. ``gridworld``: the built-in grid world learned from Python (no callback)
   against ``atx learn`` with the same work (full set, one thread), back to
   back, each ``--repeat`` times; steps/s from wall time, CPU seconds beside.
2. ``pendulum``: Pendulum-v1 with 41 torque levels learned by the Rust
   learner through the callback, against a plain Python + numpy tile-coded
   Q-learner on the same wrapped environment, and the environment alone
   (random actions) for the share of time spent inside it.

    python python/benchmarks/bench.py [gridworld] [pendulum]
"""

from __future__ import annotations

import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import action_transfer as at

REPO = pathlib.Path(__file__).resolve().parents[2]


def cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def gridworld(repeat: int = 3, episodes: int = 30_000, runs: int = 2) -> None:
    atx = os.environ.get("ATX_BIN", str(REPO / "target" / "release" / "atx"))
    steps = episodes * runs * 100
    env = gym.make("action_transfer/GridWorld-v0", map="primary")
    print(f"grid world, full set, {runs} runs x {episodes} episodes = {steps:,} steps, 1 thread, checkpoint every 100")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            c0, t0 = cpu_children(), time.perf_counter()
            subprocess.run(
                [atx, "-q", "learn", "maps/primary.txt", "--actions", "full", "--episodes", str(episodes),
                 "--runs", str(runs), "--threads", "1", "-o", os.path.join(tmp, "c.csv")],
                cwd=REPO, check=True,
            )
            wall, cpu = time.perf_counter() - t0, cpu_children() - c0
            print(f"  atx learn        : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall / 1e6:6.2f} M steps/s")
            c0, t0 = cpu_self(), time.perf_counter()
            curves = at.learn(env, None, episodes=episodes, runs=runs, seed=1, threads=1)
            wall, cpu = time.perf_counter() - t0, cpu_self() - c0
            assert curves.steps == steps
            print(f"  action_transfer  : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall / 1e6:6.2f} M steps/s")


class NumpyTileQ:
    """A plain Python + numpy Q-learner: 8 tilings of 8 x 8 x 8 tiles over a
    3-D box (tiles3 displacements 1, 3, 5), 41 tabular actions, epsilon-greedy."""

    def __init__(self, low, high, n_actions, tilings=8, tiles=8, alpha=0.1, epsilon=0.1, gamma=0.99, seed=0):
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.n, self.tiles, self.k = tilings, tiles, n_actions
        self.scale = tiles * tilings / (self.high - self.low)
        self.offsets = np.outer(np.arange(tilings), 2 * np.arange(len(low)) + 1)
        self.per_tiling = (tiles + 1) ** len(low)
        self.strides = (tiles + 1) ** np.arange(len(low))
        self.w = np.zeros((tilings * self.per_tiling, n_actions))
        self.alpha, self.epsilon, self.gamma = alpha / tilings, epsilon, gamma
        self.rng = np.random.default_rng(seed)

    def features(self, x):
        q = np.clip(((np.asarray(x) - self.low) * self.scale).astype(np.int64), 0, self.tiles * self.n - 1)
        coords = (q[None, :] + self.offsets) // self.n
        return np.arange(self.n) * self.per_tiling + coords @ self.strides

    def act(self, f):
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.k))
        return int(np.argmax(self.w[f].sum(axis=0)))

    def episode(self, env, seed=None):
        obs, _ = env.reset(seed=seed)
        f = self.features(obs)
        steps = 0
        while True:
            a = self.act(f)
            obs, r, term, trunc, _ = env.step(a)
            steps += 1
            f2 = self.features(obs)
            target = r if term else r + self.gamma * self.w[f2].sum(axis=0).max()
            self.w[f, a] += self.alpha * (target - self.w[f, a].sum())
            f = f2
            if term or trunc:
                return steps


def pendulum(episodes: int = 200, repeat: int = 3) -> None:
    make = lambda: at.DiscretizedActions(gym.make("Pendulum-v1"), levels=41)
    steps = episodes * 200
    print(f"Pendulum-v1, 41 torque levels, {episodes} episodes = {steps:,} steps (one core)")
    for _ in range(repeat):
        env = make()
        env.reset(seed=0)
        c0, t0 = cpu_self(), time.perf_counter()
        for _ in range(episodes):
            env.reset()
            for _ in range(200):
                env.step(int(env.action_space.sample()))
        env_wall, env_cpu = time.perf_counter() - t0, cpu_self() - c0
        print(f"  environment alone (random actions): {env_wall:6.2f} s wall, {env_cpu:6.2f} s CPU, "
              f"{steps / env_wall:8.0f} steps/s")
        env = make()
        c0, t0 = cpu_self(), time.perf_counter()
        # One evaluation episode at each end (checkpoint_every = episodes): 400 more steps.
        curves = at.learn(env, None, episodes=episodes, runs=1, checkpoint_every=episodes, eval_episodes=1,
                          eval_env=make(), gamma=0.99, initial_q=0.0)
        wall, cpu = time.perf_counter() - t0, cpu_self() - c0
        assert curves.steps == steps
        total = steps + 2 * 200
        print(f"  action_transfer.learn (callback)  : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {total / wall:8.0f} steps/s, "
              f"environment {100 * env_wall * total / steps / wall:4.1f}% of the time")
        env = make()
        b = env.observation_space
        learner = NumpyTileQ(b.low, b.high, 41)
        c0, t0 = cpu_self(), time.perf_counter()
        n = 0
        for i in range(episodes):
            n += learner.episode(env, seed=i if i == 0 else None)
        wall, cpu = time.perf_counter() - t0, cpu_self() - c0
        assert n == steps
        print(f"  numpy tile-coded Q-learner        : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall:8.0f} steps/s, "
              f"environment {100 * env_wall / wall:4.1f}% of the time")


if __name__ == "__main__":
    which = sys.argv[1:] or ["gridworld", "pendulum"]
    if "gridworld" in which:
        gridworld()
    if "pendulum" in which:
        pendulum()
