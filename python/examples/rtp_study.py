"""Does RTP help beyond the grid world? Figure 8's protocol on Gymnasium
environments, with ``action_transfer.figure8(primary=..., auxiliary=...)``.

Each study is one Figure 8 results directory (curves, sets, runs, REPORT.md,
figure8.png): F, O, and for each auxiliary task T, R, a random subset of
R's size (X) and the re-admitting T+ and R+, ``--runs`` runs each, scored
by the mean return of greedy episodes on a copy of the primary.

* ``mountain-car-continuous``: MountainCarContinuous-v0 with the force in
  41 levels (``DiscretizedActions``); tasks differ in the engine's
  ``power`` (primary 0.0015, Gymnasium's; auxiliary 0.001 and 0.0025).
  Both learners start at ``initial_q = 100``, the goal's reward: from 0
  no episode reaches the goal.
* ``pendulum``: Pendulum-v1 with the torque in 41 levels; tasks differ in
  gravity ``g`` (primary 10; auxiliary 4 and 16).
* ``cartpole``: CartPole-v1 with 20 actions, direction times 10 force
  magnitudes (1 to 10 N, ``ForceLevels``); tasks differ in the pole's
  half-length and mass (primary 0.5 m and 0.1 kg; auxiliary 1.0 m and
  0.1 kg, and 0.5 m and 0.5 kg).

    python python/examples/rtp_study.py mountain-car-continuous --out results/rtp-mcc

Every setting is in the results directory's config.toml; the same command
continues an interrupted directory. ``--set KEY=VALUE`` adds an override
(``--set auxiliary_solver.learner.polynomial_degree=2``).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import action_transfer as at


class ForceLevels(gym.ActionWrapper):
    """CartPole with ``2 * len(forces)`` actions: push left or right with
    one of ``forces`` (newtons). Action ``2 * k + d`` pushes in direction
    ``d`` (0 left, 1 right) with ``forces[k]``; the actions' parameter is
    the signed force."""

    def __init__(self, env: gym.Env, forces) -> None:
        super().__init__(env)
        self.forces = [float(f) for f in forces]
        self.action_space = gym.spaces.Discrete(2 * len(self.forces))
        groups = ["left", "right"]
        actions = []
        for k, f in enumerate(self.forces):
            for d in (0, 1):
                actions.append((f"{groups[d]} {f:g}", d, f if d else -f))
        self.action_transfer_space = at.ActionSpace(groups, actions)

    def action(self, action):
        k, d = divmod(int(action), 2)
        self.env.unwrapped.force_mag = self.forces[k]
        return d


def mountain_car(power: float) -> gym.Env:
    env = gym.make("MountainCarContinuous-v0")
    env.unwrapped.power = power
    return at.DiscretizedActions(env, levels=41, name="force")


def pendulum(g: float) -> gym.Env:
    return at.DiscretizedActions(gym.make("Pendulum-v1", g=g), levels=41)


def cartpole(length: float, mass: float) -> gym.Env:
    env = gym.make("CartPole-v1")
    base = env.unwrapped
    base.length, base.masspole = length, mass
    # CartPole caches these from length and masspole.
    base.total_mass = base.masspole + base.masscart
    base.polemass_length = base.masspole * base.length
    return ForceLevels(env, np.arange(1, 11))


STUDIES = {
    "mountain-car-continuous": dict(
        primary=lambda: mountain_car(0.0015),
        auxiliary={"weak": lambda: mountain_car(0.001), "strong": lambda: mountain_car(0.0025)},
        # Rewards are -0.1 a^2 per step and +100 at the goal. Both learners
        # start optimistic, at the goal's reward: from 0, no episode reaches
        # the goal and the zero force is greedy everywhere.
        overrides={
            "learner.initial_q": 100.0,
            "auxiliary_solver.learner.initial_q": 100.0,
            "readmit.initial_q": -10.0,
            "gymnasium.eval_horizon": 999,
        },
    ),
    "pendulum": dict(
        primary=lambda: pendulum(10.0),
        auxiliary={"g4": lambda: pendulum(4.0), "g16": lambda: pendulum(16.0)},
        # Rewards are at least -16.3 per step.
        overrides={"readmit.initial_q": -1630.0, "gymnasium.eval_horizon": 200},
    ),
    "cartpole": dict(
        primary=lambda: cartpole(0.5, 0.1),
        auxiliary={"long": lambda: cartpole(1.0, 0.1), "heavy": lambda: cartpole(0.5, 0.5)},
        overrides={
            "readmit.initial_q": -1.0,
            "gymnasium.eval_horizon": 500,
            "gymnasium.bounds": [[-4.8, 4.8], [-3.0, 3.0], [-0.42, 0.42], [-3.5, 3.5]],
        },
    ),
}


def parse_set(item: str) -> tuple[str, object]:
    """``KEY=VALUE`` as an override: the value read as JSON, else as a string."""
    key, sep, value = item.partition("=")
    if not sep:
        raise SystemExit(f"--set takes KEY=VALUE, found {item!r}")
    try:
        return key.strip(), json.loads(value)
    except json.JSONDecodeError:
        return key.strip(), value.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", choices=sorted(STUDIES))
    parser.add_argument("--out", required=True, help="the results directory")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=200, help="primary episodes per run")
    parser.add_argument("--checkpoint-every", type=int, default=10)
    parser.add_argument("--aux-episodes", type=int, default=2000, help="auxiliary (and O's) episodes")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="a smoke test")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="one more config override, as atx figure8's --set (a JSON value, else a string); "
                             "e.g. auxiliary_solver.learner.polynomial_degree=2")
    args = parser.parse_args()
    study = STUDIES[args.study]
    sizes = {
        "seed": args.seed,
        "runs": args.runs,
        "learner.episodes": args.episodes,
        "checkpoint_every": args.checkpoint_every,
        "auxiliary_solver.learner.episodes": args.aux_episodes,
        "gymnasium.own_episodes": args.aux_episodes,
        "gymnasium.eval_episodes": args.eval_episodes,
    }
    overrides = {**({} if args.quick else sizes), **study["overrides"], **dict(map(parse_set, args.set))}
    start = time.time()
    summary = at.figure8(
        args.out,
        primary=study["primary"](),
        auxiliary={name: make() for name, make in study["auxiliary"].items()},
        overrides=overrides,
        quick=args.quick,
    )
    print(f"{args.study}: {time.time() - start:.0f} s wall; {args.out}/REPORT.md")
    for panel in summary["panels"]:
        for pair in panel["pairs"]:
            print(f"  {panel['map']}: {pair['a']} {pair['end']} {pair['b']} (p = {pair['p']:.2e})")


if __name__ == "__main__":
    main()
