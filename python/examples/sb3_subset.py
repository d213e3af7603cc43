"""A transferred action set feeding Stable-Baselines3 agents.

On the paper's primary grid world (164 actions), the RTP set transferred
from auxiliary map c (auxiliary task solved exactly) is handed to

* DQN on ``ActionSubset(env, rtp)``: a ``Discrete(k)`` space over the kept
  actions, against DQN on the full ``Discrete(164)``;
* sb3-contrib's ``MaskablePPO`` on the full primary with the set as a mask
  (``ActionMask(env, rtp).action_masks()``, through ``ActionMasker``),
  against ``MaskablePPO`` with every action allowed.

Each agent's deterministic policy is scored by a Monte Carlo estimate of its
average state value on the primary task (mean discounted return over 200
episodes from uniform random starts), the paper's measure, so the numbers
compare with Figure 8's.
This shows the interface working with agents nobody here wrote; with a few
tens of thousands of steps and one seed it is a demonstration, not a
benchmark.

    pip install ./python "stable-baselines3>=2" "sb3-contrib>=2"
    python python/examples/sb3_subset.py --steps 50000 --out docs/sb3
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from sb3_contrib import MaskablePPO
from sb3_contrib.common.wrappers import ActionMasker
from stable_baselines3 import DQN

import action_transfer as at
from scoring import policy_value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=50_000, help="training steps per agent")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="write results.json and results.md here")
    args = parser.parse_args()

    aux = gym.make("action_transfer/GridWorld-v0", map="aux_c")
    rtp = at.transfer(aux, method="rtp", solver="exact", seed=args.seed)
    make = lambda: gym.make("action_transfer/GridWorld-v0", map="primary")  # noqa: E731
    rows = []

    def record(agent: str, actions: int, value: tuple[float, float], seconds: float) -> None:
        rows.append({"agent": agent, "actions": actions, "value": value[0], "std_error": value[1], "seconds": seconds})
        print(f"{agent:36s} {actions:4d} actions: average state value {value[0]:8.4f} +- {value[1]:.4f} ({seconds:.0f} s)",
              flush=True)

    for name, subset in [("DQN, full set", None), ("DQN, ActionSubset(RTP from aux_c)", at.ActionSubset(make(), rtp))]:
        env = subset if subset is not None else make()
        started = time.perf_counter()
        model = DQN("MlpPolicy", env, seed=args.seed, learning_starts=1_000, exploration_fraction=0.3, verbose=0)
        model.learn(total_timesteps=args.steps)
        score_env = at.ActionSubset(make(), rtp) if subset is not None else make()
        record(name, int(env.action_space.n), policy_value(model, score_env), time.perf_counter() - started)

    full_mask = np.ones(164, dtype=bool)
    rtp_mask = at.ActionMask(make(), rtp).action_masks()
    for name, mask in [("MaskablePPO, all actions", full_mask), ("MaskablePPO, action_masks() of RTP", rtp_mask)]:
        env = ActionMasker(make(), lambda _env, m=mask: m)
        started = time.perf_counter()
        model = MaskablePPO("MlpPolicy", env, seed=args.seed, verbose=0)
        model.learn(total_timesteps=args.steps)
        record(name, int(mask.sum()), policy_value(model, make(), masks=mask), time.perf_counter() - started)

    optimum = float(make().unwrapped.core.optimum())
    print(f"optimal average state value: {optimum:.4f}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        doc = {"steps": args.steps, "seed": args.seed, "optimum": optimum, "rows": rows}
        (args.out / "results.json").write_text(json.dumps(doc, indent=2) + "\n")
        lines = [
            f"# Stable-Baselines3 with a transferred action set ({args.steps} steps per agent, seed {args.seed})",
            "",
            "Made by `python python/examples/sb3_subset.py`. The value is a Monte Carlo estimate (200 episodes",
            "from uniform random starts, mean ± s.e.) of the average state value of the agent's deterministic",
            f"policy on the primary map (the exact optimum is {optimum:.4f}). One seed: a demonstration that",
            "the interface works, not a benchmark.",
            "",
            "| agent | actions | average state value | wall time |",
            "|---|---|---|---|",
        ]
        lines += [
            f"| {r['agent']} | {r['actions']} | {r['value']:.3f} ± {r['std_error']:.3f} | {r['seconds']:.0f} s |"
            for r in rows
        ]
        (args.out / "results.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
