"""How the choice of states changes a set taken with ``transfer_from``.

On the paper's four auxiliary grid worlds, with the exact ``Q*`` as the
value function (so only the states differ), the set over every decision
state (the exact solver's own set) against the sets over:

* the states the greedy policy visits (``rollouts(env, greedy)``);
* the states an exploratory policy visits (epsilon-greedy, epsilon 0.3);
* the states a uniformly random policy visits;
* a uniform sample of the state space (the "box" of a discrete world),
  as many states as the greedy rollouts visited.

For each: the set's size, how many of the exact set's actions it keeps,
how many others it adds, and the L1 distance between the relevances.
Prints a Markdown table (and writes it with ``--out``).

    python python/examples/state_choice.py --episodes 20 --seed 0 --out docs/deep-agents/state-choice.md
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import action_transfer as at


def l1(a: at.ActionSet, b: at.ActionSet, n: int) -> float:
    x, y = np.zeros(n), np.zeros(n)
    x[a.actions], y[b.actions] = a.relevance, b.relevance
    return float(np.abs(x - y).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    lines = [
        "| map | states | visited | set | of the exact set's | added | L1 to the exact relevances |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ["aux_a", "aux_b", "aux_c", "aux_d"]:
        env = gym.make("action_transfer/GridWorld-v0", map=name)
        world = env.unwrapped.core
        n_actions = len(world.action_space)
        q = np.frombuffer(world.optimal_q(), dtype="<f8").reshape(world.n_states, n_actions)
        decision = np.array(world.decision_states())
        space = world.action_space

        def take(states: np.ndarray) -> at.ActionSet:
            return at.transfer_from(q[states], space=space, ties="space")

        exact = take(decision)

        def greedy(s: int) -> int:
            return int(np.argmax(q[s]))

        walks = {
            "greedy policy": at.rollouts(env, greedy, episodes=args.episodes, seed=args.seed),
            "epsilon-greedy, 0.3": at.rollouts(env, greedy, episodes=args.episodes, seed=args.seed, epsilon=0.3),
            "uniform random policy": at.rollouts(env, None, episodes=args.episodes, seed=args.seed),
        }
        rng = np.random.default_rng(args.seed)
        visited = np.concatenate(walks["greedy policy"])
        choices = {k: np.concatenate(v) for k, v in walks.items()}
        choices["uniform sample of the states"] = rng.integers(0, world.n_states, size=len(visited))
        lines.append(f"| {name} | every decision state | {len(decision)} | {len(exact)} | {len(exact)} | 0 | 0 |")
        for label, states in choices.items():
            s = take(states)
            kept = len(set(s.actions) & set(exact.actions))
            lines.append(
                f"| {name} | {label} | {len(states)} ({len(np.unique(states))} distinct) | {len(s)} | {kept} | "
                f"{len(s) - kept} | {l1(s, exact, n_actions):.3f} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
