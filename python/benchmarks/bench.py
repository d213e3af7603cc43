"""Throughput benchmarks of the Python front (not tests: they time).

1. ``gridworld``: the built-in grid world learned from Python (no callback)
   against ``atx learn`` with the same work (full set, one thread), back to
   back, each ``--repeat`` times; steps/s from wall time, CPU seconds beside.
2. ``pendulum``: Pendulum-v1 with 41 torque levels learned by the Rust
   learner through the callback, against a plain Python + numpy tile-coded
   Q-learner on the same wrapped environment, and the environment alone
   (random actions) for the share of time spent inside it.
3. ``vector``: CartPole-v1's auxiliary run (``solve_auxiliary`` with a step
   budget) on one environment and on an 8-copy ``gymnasium.make_vec``
   vector environment, each against the environment alone stepped with
   random actions, and the cost of ``progress_bar=True`` and a callback.

    python python/benchmarks/bench.py [gridworld] [pendulum] [vector]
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


def gridworld(repeat: int = 5, episodes: int = 30_000, runs: int = 4) -> None:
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
            print(f"  atx learn        : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall / 1e6:6.2f} M steps/s wall, "
                  f"{steps / cpu / 1e6:6.2f} M steps/CPU-s")
            c0, t0 = cpu_self(), time.perf_counter()
            curves = at.learn(env, None, episodes=episodes, runs=runs, seed=1, threads=1)
            wall, cpu = time.perf_counter() - t0, cpu_self() - c0
            assert curves.steps == steps
            print(f"  action_transfer  : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall / 1e6:6.2f} M steps/s wall, "
                  f"{steps / cpu / 1e6:6.2f} M steps/CPU-s")


class NumpyTileQ:
    """A plain Python + numpy Q-learner: 8 tilings of 8 x 8 x 8 tiles over a
    3-D box (tiles3 displacements 1, 3, 5), 41 tabular actions, epsilon-greedy."""

    def __init__(self, low, high, n_actions, tilings=8, tiles=8, alpha=0.1, epsilon=0.1, gamma=0.99, seed=0):
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.n, self.tiles, self.k = tilings, tiles, n_actions
        self.scale = tiles * tilings / (self.high - self.low)
        d = len(low)
        self.offsets = np.outer(np.arange(tilings), 2 * np.arange(d) + 1)
        sizes = (tiles * tilings - 1 + (tilings - 1) * (2 * np.arange(d) + 1)) // tilings + 1
        self.per_tiling = int(np.prod(sizes))
        self.strides = np.concatenate(([1], np.cumprod(sizes)[:-1]))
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


class Timed(gym.Wrapper):
    """Accumulates the wall time spent inside the wrapped environment."""

    def __init__(self, env):
        super().__init__(env)
        self.inside = 0.0

    def reset(self, **kwargs):
        t0 = time.perf_counter()
        out = self.env.reset(**kwargs)
        self.inside += time.perf_counter() - t0
        return out

    def step(self, action):
        t0 = time.perf_counter()
        out = self.env.step(action)
        self.inside += time.perf_counter() - t0
        return out


def pendulum(episodes: int = 300, repeat: int = 3) -> None:
    make = lambda: Timed(at.DiscretizedActions(gym.make("Pendulum-v1"), levels=41))
    steps = episodes * 200
    print(f"Pendulum-v1, 41 torque levels, {episodes} episodes = {steps:,} training steps (one core); "
          "time inside the environment measured by a wrapper around it")
    for _ in range(repeat):
        env = make()
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        actions = rng.integers(41, size=200)
        c0, t0 = cpu_self(), time.perf_counter()
        for _ in range(episodes):
            env.reset()
            for a in actions:
                env.step(int(a))
        wall, cpu = time.perf_counter() - t0, cpu_self() - c0
        print(f"  environment alone (fixed actions) : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall:8.0f} steps/s, "
              f"inside the environment {100 * env.inside / wall:4.1f}%")
        env = make()
        c0, t0 = cpu_self(), time.perf_counter()
        # No evaluation in the timed part: one checkpoint at each end on another env, 1 episode each.
        curves = at.learn(env, None, episodes=episodes, runs=1, checkpoint_every=episodes, eval_episodes=1,
                          eval_env=at.DiscretizedActions(gym.make("Pendulum-v1"), levels=41), gamma=0.99,
                          initial_q=0.0)
        wall, cpu = time.perf_counter() - t0, cpu_self() - c0
        assert curves.steps == steps
        print(f"  action_transfer.learn (callback)  : {wall:6.2f} s wall, {cpu:6.2f} s CPU, {steps / wall:8.0f} steps/s, "
              f"inside the environment {100 * env.inside / wall:4.1f}% (2 evaluation episodes of 200 steps included)")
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
              f"inside the environment {100 * env.inside / wall:4.1f}%")


def vector(repeat: int = 3, steps: int = 200_000, copies: int = 8) -> None:
    import warnings

    warnings.simplefilter("ignore", at.TransferWarning)
    bounds = ([-2.4, -3.0, -0.21, -3.5], [2.4, 3.0, 0.21, 3.5])
    print(f"CartPole-v1, {steps:,} auxiliary steps (RTP, 10 perturbed tables, 6 tiles per dimension), one core")

    def alone(env, vectorised: bool) -> tuple[float, float]:
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        c0, t0 = cpu_self(), time.perf_counter()
        if vectorised:
            for _ in range(steps // copies):
                env.step(rng.integers(2, size=copies))
        else:
            for _ in range(steps):
                _, _, term, trunc, _ = env.step(int(rng.integers(2)))
                if term or trunc:
                    env.reset()
        return time.perf_counter() - t0, cpu_self() - c0

    def solve(env, **kw) -> tuple[float, float, int]:
        c0, t0 = cpu_self(), time.perf_counter()
        sol = at.solve_auxiliary(env, total_timesteps=steps, seed=1, bounds=bounds, tiles_per_dim=6, **kw)
        return time.perf_counter() - t0, cpu_self() - c0, sol.diagnostics["steps"]

    for _ in range(repeat):
        for name, make, vectorised in (
            ("single", lambda: gym.make("CartPole-v1"), False),
            (f"{copies} copies", lambda: gym.make_vec("CartPole-v1", num_envs=copies), True),
        ):
            wall, cpu = alone(make(), vectorised)
            print(f"  {name:9s} environment alone (random actions): {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                  f"{steps / wall:8.0f} steps/s")
            for label, kw in (("", {}), (" + progress_bar", {"progress_bar": True}),
                              (" + callback", {"callback": lambda stats: True})):
                wall, cpu, n = solve(make(), **kw)
                print(f"  {name:9s} solve_auxiliary{label:16s}: {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                      f"{n / wall:8.0f} steps/s", flush=True)


if __name__ == "__main__":
    which = sys.argv[1:] or ["gridworld", "pendulum", "vector"]
    if "gridworld" in which:
        gridworld()
    if "pendulum" in which:
        pendulum()
    if "vector" in which:
        vector()
