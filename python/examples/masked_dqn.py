"""Stable-Baselines3's DQN with a transferred action set as a mask over the
environment's full action space, in both places off-policy masking needs it:

* acting: the greedy action is the argmax of Q over the allowed actions, and
  epsilon exploration (and the warm-up before ``learning_starts``) draws
  uniformly from the allowed actions, never ``action_space.sample()``;
* learning: the TD target's ``max_a' Q_target(s', a')`` is over the allowed
  actions of ``s'`` only.

``MaskedDQN`` does this by subclassing SB3 (``DQN`` with its own ``train``,
``predict`` and ``_sample_action``; a ``QNetwork`` whose ``_predict``
masks), so every other part of SB3's DQN is unchanged. The mask comes from a
mask function (``masking.py``): observations in, allowed actions out. A
transferred set is the same in every state, so ``ConstantMask`` over
``ActionMask(env, action_set).action_masks()`` is used here; a mask read
from the observation (a ``Dict`` observation's ``"action_mask"``) works in
both places as it is. A mask that lives only in ``info["action_mask"]`` or an
``action_masks()`` method would also have to be stored with each transition
in the replay buffer for the target; that is not done here.

Run as a script, it compares on the paper's primary grid world (164 actions),
with the RTP set transferred from auxiliary map c (auxiliary task solved
exactly, 52 actions), for each seed:

* DQN on the full ``Discrete(164)``;
* DQN on ``ActionSubset(env, rtp)``, a ``Discrete(52)``;
* ``MaskedDQN`` on the full space with the set as a mask (acting and target);
* ``MaskedDQN`` with the mask in acting only, not in the target's max: what
  happens when the target may bootstrap from actions the agent never takes.

Each deterministic policy is scored by ``scoring.policy_value`` (the Monte
Carlo average-state-value estimate ``sb3_subset.py`` uses). Needs PyTorch, so
it is not part of the test command; ``masking.py`` is tested without it.

    pip install ./python "stable-baselines3>=2"
    python python/examples/masked_dqn.py --steps 30000 --seeds 1 2 3 --out docs/sb3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
import torch.nn.functional as F
from stable_baselines3 import DQN
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork

import action_transfer as at
from masking import ConstantMask, check_masks, sample_allowed
from scoring import policy_value

MaskFn = Callable[[Any], Any]


def _batch_size(observations: Any) -> int:
    """How many observations a batch (array, tensor or dict of them) holds."""
    if isinstance(observations, dict):
        observations = next(iter(observations.values()))
    return int(observations.shape[0])


class MaskedQNetwork(QNetwork):
    """SB3's Q-network whose greedy action is the argmax over the allowed
    actions only.

    Args:
        *args: As for ``QNetwork``.
        mask_fn: The mask function: a batch of observations to a boolean
            array of shape ``(batch, n)`` or ``(n,)``.
        **kwargs: As for ``QNetwork``.
    """

    def __init__(self, *args: Any, mask_fn: MaskFn, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.mask_fn = mask_fn

    def allowed(self, observations: Any) -> th.Tensor:
        """The allowed actions of a batch of observations.

        Args:
            observations: A batch, as the network takes it.

        Returns:
            torch.Tensor: ``bool``, shape ``(batch, n)``, on the network's device.
        """
        masks = check_masks(self.mask_fn(observations), _batch_size(observations), int(self.action_space.n))
        return th.as_tensor(np.array(masks), device=self.device)

    def masked_q_values(self, observations: Any) -> th.Tensor:
        """Q-values with the masked actions at minus infinity.

        Args:
            observations: A batch, as the network takes it.

        Returns:
            torch.Tensor: shape ``(batch, n)``.
        """
        return self(observations).masked_fill(~self.allowed(observations), -math.inf)

    def _predict(self, observation: Any, deterministic: bool = True) -> th.Tensor:
        return self.masked_q_values(observation).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["mask_fn"] = self.mask_fn
        return data


class MaskedDQNPolicy(DQNPolicy):
    """SB3's DQN policy (``MlpPolicy``) with ``MaskedQNetwork`` as its online
    and target networks.

    Args:
        *args: As for ``DQNPolicy``.
        mask_fn: The mask function, passed to both networks.
        **kwargs: As for ``DQNPolicy``.
    """

    def __init__(self, *args: Any, mask_fn: MaskFn, **kwargs: Any) -> None:
        # Set before DQNPolicy.__init__, whose _build calls make_q_net.
        self.mask_fn = mask_fn
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> MaskedQNetwork:
        """A fresh masked Q-network with its own features extractor."""
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return MaskedQNetwork(mask_fn=self.mask_fn, **net_args).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["mask_fn"] = self.mask_fn
        return data


class MaskedDQN(DQN):
    """SB3's DQN that acts and bootstraps over the allowed actions only.

    Args:
        policy: ``"MlpPolicy"`` (``MaskedDQNPolicy``) or a subclass of
            ``MaskedDQNPolicy``.
        env: The environment, with its full ``Discrete(n)`` action space.
        mask_fn: The mask function (e.g. ``ConstantMask(mask)``); required
            (``MaskedDQN.load`` restores the saved one).
        mask_target: Whether the TD target's max is over the allowed actions
            (True, the default) or over every action (False: the mask in
            acting only, for comparison).
        **kwargs: As for ``DQN``; ``policy_kwargs`` gets ``mask_fn`` added.
    """

    policy_aliases = {"MlpPolicy": MaskedDQNPolicy}

    def __init__(
        self, policy: Any, env: Any, mask_fn: Optional[MaskFn] = None, mask_target: bool = True, **kwargs: Any
    ) -> None:
        # DQN.load builds the agent without mask_fn and then restores the
        # saved one (with the policy's, from the saved policy_kwargs).
        if mask_fn is None and kwargs.get("_init_setup_model", True):
            raise ValueError("mask_fn: required (e.g. ConstantMask(ActionMask(env, action_set).action_masks()))")
        self.mask_fn = mask_fn
        self.mask_target = bool(mask_target)
        policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
        policy_kwargs["mask_fn"] = mask_fn
        super().__init__(policy, env, policy_kwargs=policy_kwargs, **kwargs)

    def _allowed_random(self, observations: Any, n_batch: int) -> np.ndarray:
        """One uniformly drawn allowed action per observation of a batch."""
        masks = check_masks(self.mask_fn(observations), n_batch, int(self.action_space.n))
        return sample_allowed(self.action_space, masks)

    def predict(
        self,
        observation: Any,
        state: Optional[tuple[np.ndarray, ...]] = None,
        episode_start: Optional[np.ndarray] = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Optional[tuple[np.ndarray, ...]]]:
        """Epsilon-greedy over the allowed actions: with probability
        ``exploration_rate`` (unless ``deterministic``) a uniformly drawn
        allowed action, else the greedy allowed action.

        Args:
            observation: One observation or a batch.
            state: Passed through (no recurrent state).
            episode_start: Passed through.
            deterministic: Whether to act greedily only.

        Returns:
            tuple: ``(actions, state)`` as SB3's ``predict``.
        """
        if not deterministic and np.random.rand() < self.exploration_rate:
            if self.policy.is_vectorized_observation(observation):
                return self._allowed_random(observation, _batch_size(observation)), state
            if isinstance(observation, dict):
                batch = {k: np.asarray(v)[None] for k, v in observation.items()}
            else:
                batch = np.asarray(observation)[None]
            return np.asarray(self._allowed_random(batch, 1)[0]), state
        return self.policy.predict(observation, state, episode_start, deterministic)

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        # The warm-up draws allowed actions too; after it, SB3's own
        # _sample_action calls predict above.
        if self.num_timesteps < learning_starts:
            actions = self._allowed_random(self._last_obs, n_envs)
            return actions, actions
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def td_target(self, batch: Any) -> th.Tensor:
        """The one-step (or SB3's n-step) TD target of a replay batch:
        ``r + (1 - done) * discount * max_a' Q_target(s', a')``, the max over
        the allowed actions of ``s'`` when ``mask_target``.

        Args:
            batch: Replay samples (SB3's ``ReplayBufferSamples``).

        Returns:
            torch.Tensor: shape ``(batch, 1)``.
        """
        target_net = self.q_net_target
        if self.mask_target:
            next_q = target_net.masked_q_values(batch.next_observations)
        else:
            next_q = target_net(batch.next_observations)
        best_next = next_q.max(dim=1, keepdim=True).values
        discounts = getattr(batch, "discounts", None)
        if discounts is None:
            discounts = self.gamma
        return batch.rewards + (1 - batch.dones) * discounts * best_next

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's DQN update (Huber loss on the taken action's Q, gradient
        norm clipping, the same logging) with ``td_target`` as the target."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            with th.no_grad():
                target = self.td_target(batch)
            taken = self.q_net(batch.observations).gather(1, batch.actions.long())
            loss = F.smooth_l1_loss(taken, target)
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            losses.append(loss.item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))


# The comparison.

AGENTS = [
    "DQN, full set",
    "DQN, ActionSubset(RTP)",
    "MaskedDQN, mask in acting and target",
    "MaskedDQN, mask in acting only",
]


def greedy_value_estimate(model: DQN, n_states: int, mask: Optional[np.ndarray]) -> float:
    """The agent's own estimate of its greedy value: the mean over the map's
    observations ``0 .. n_states - 1`` of ``max_a Q(s, a)``, the max over the
    ``mask``'s actions when given (over the agent's whole space otherwise)."""
    obs, _ = model.policy.obs_to_tensor(np.arange(n_states))
    with th.no_grad():
        q = model.q_net(obs)
    if mask is not None:
        q = q.masked_fill(~th.as_tensor(mask, device=q.device), -math.inf)
    return float(q.max(dim=1).values.mean())


def run_agent(agent: str, seed: int, steps: int, rtp: at.ActionSet, rtp_mask: np.ndarray) -> dict[str, Any]:
    """Trains one agent for ``steps`` steps and scores its greedy policy."""
    make = lambda: gym.make("action_transfer/GridWorld-v0", map="primary")  # noqa: E731
    params = dict(seed=seed, learning_starts=1_000, exploration_fraction=0.3, verbose=0, device="cpu")
    mask: Optional[np.ndarray] = None
    if agent == AGENTS[0]:
        env, score_env = make(), make()
        model = DQN("MlpPolicy", env, **params)
    elif agent == AGENTS[1]:
        env, score_env = at.ActionSubset(make(), rtp), at.ActionSubset(make(), rtp)
        model = DQN("MlpPolicy", env, **params)
    else:
        env, score_env, mask = make(), make(), rtp_mask
        model = MaskedDQN("MlpPolicy", env, mask_fn=ConstantMask(rtp_mask), mask_target=agent == AGENTS[2], **params)
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    score_started = time.perf_counter()
    value, std_error = policy_value(model, score_env)
    score_seconds = time.perf_counter() - score_started
    n_states = int(make().observation_space.n)
    row = {
        "agent": agent,
        "seed": seed,
        "actions": int(rtp_mask.sum()) if mask is not None else int(env.action_space.n),
        "value": value,
        "std_error": std_error,
        "greedy_q": greedy_value_estimate(model, n_states, mask),
        "masked_q_excess": None,
        "train_wall_seconds": wall,
        "train_cpu_seconds": cpu,
        "score_wall_seconds": score_seconds,
    }
    if mask is not None:
        row["masked_q_excess"] = greedy_value_estimate(model, n_states, None) - row["greedy_q"]
    return row


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per agent: the mean of the seeds' values and its standard error over
    seeds, and the mean wall and CPU seconds of training."""
    out = []
    for agent in AGENTS:
        mine = [r for r in rows if r["agent"] == agent]
        if not mine:
            continue
        values = np.array([r["value"] for r in mine])
        se = float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else float("nan")
        excess = [r["masked_q_excess"] for r in mine if r["masked_q_excess"] is not None]
        out.append(
            {
                "agent": agent,
                "actions": mine[0]["actions"],
                "seeds": [r["seed"] for r in mine],
                "value_mean": float(values.mean()),
                "value_se_over_seeds": se,
                "greedy_q_mean": float(np.mean([r["greedy_q"] for r in mine])),
                "masked_q_excess_mean": float(np.mean(excess)) if excess else None,
                "train_wall_seconds_mean": float(np.mean([r["train_wall_seconds"] for r in mine])),
                "train_cpu_seconds_mean": float(np.mean([r["train_cpu_seconds"] for r in mine])),
            }
        )
    return out


def markdown(doc: dict[str, Any]) -> str:
    """The results as a Markdown page."""
    seeds = " ".join(str(s) for s in doc["seeds"])
    lines = [
        f"# Masked DQN with a transferred action set ({doc['steps']} steps per agent, seeds {seeds})",
        "",
        f"Made by `python python/examples/masked_dqn.py --steps {doc['steps']} --seeds {seeds} --out docs/sb3`",
        f"(Stable-Baselines3 {doc['versions']['stable_baselines3']}, PyTorch {doc['versions']['torch']}, one thread).",
        f"Primary map, {doc['full_actions']} actions; the RTP set from map c (exact auxiliary solution,",
        f"transfer seed {doc['transfer_seed']}) keeps {doc['rtp_actions']}. Value: the Monte Carlo average state value",
        "(200 episodes from uniform random starts) of each agent's deterministic policy, mean ± s.e.",
        f"over seeds (the exact optimum is {doc['optimum']:.4f}). Greedy Q: the agent's own estimate,",
        "the mean over the map's observations of the max of Q over the actions it may take. Masked-out",
        "excess: how far the max of Q over all 164 actions is above that (masked agents only).",
        "Wall and CPU seconds: training only, mean over seeds.",
        "",
        "| agent | actions | average state value | greedy Q | masked-out excess | wall | CPU |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in doc["summary"]:
        excess = "—" if s["masked_q_excess_mean"] is None else f"{s['masked_q_excess_mean']:.3f}"
        lines.append(
            f"| {s['agent']} | {s['actions']} | {s['value_mean']:.3f} ± {s['value_se_over_seeds']:.3f} "
            f"| {s['greedy_q_mean']:.3f} | {excess} | {s['train_wall_seconds_mean']:.0f} s "
            f"| {s['train_cpu_seconds_mean']:.0f} s |"
        )
    lines += [
        "",
        "Each seed (value ± the Monte Carlo s.e. of its 200 episodes):",
        "",
        "| agent | seed | average state value | greedy Q | wall | CPU |",
        "|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        lines.append(
            f"| {r['agent']} | {r['seed']} | {r['value']:.3f} ± {r['std_error']:.3f} | {r['greedy_q']:.3f} "
            f"| {r['train_wall_seconds']:.0f} s | {r['train_cpu_seconds']:.0f} s |"
        )
    return "\n".join(lines) + "\n"


def write_atomically(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file in the same
    directory, so that a failed run leaves no half-written file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30_000, help="training steps per agent (default 30000)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="agent seeds (default 1 2 3)")
    parser.add_argument("--out", type=Path, default=None, help="write masked-dqn.json and masked-dqn.md here")
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps: must be at least 1, found {args.steps}")
    if len(set(args.seeds)) != len(args.seeds) or min(args.seeds) < 0:
        parser.error(f"--seeds: must be distinct non-negative integers, found {args.seeds}")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        parser.error(f"--out: {args.out} exists and is not a directory")
    th.set_num_threads(1)

    transfer_seed = 1
    aux = gym.make("action_transfer/GridWorld-v0", map="aux_c")
    rtp = at.transfer(aux, method="rtp", solver="exact", seed=transfer_seed)
    primary = gym.make("action_transfer/GridWorld-v0", map="primary")
    rtp_mask = at.ActionMask(primary, rtp).action_masks()
    rows = []
    for seed in args.seeds:
        for agent in AGENTS:
            row = run_agent(agent, seed, args.steps, rtp, rtp_mask)
            rows.append(row)
            print(
                f"seed {seed} {agent:38s} {row['actions']:4d} actions: value {row['value']:8.4f} "
                f"+- {row['std_error']:.4f}, greedy Q {row['greedy_q']:8.4f} "
                f"({row['train_wall_seconds']:.0f} s wall, {row['train_cpu_seconds']:.0f} s CPU)",
                flush=True,
            )
    doc = {
        "steps": args.steps,
        "seeds": args.seeds,
        "transfer_seed": transfer_seed,
        "full_actions": int(primary.action_space.n),
        "rtp_actions": int(rtp_mask.sum()),
        "optimum": float(primary.unwrapped.core.optimum()),
        "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": th.__version__},
        "summary": summarise(rows),
        "rows": rows,
    }
    print(markdown(doc))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_atomically(args.out / "masked-dqn.json", json.dumps(doc, indent=2) + "\n")
        write_atomically(args.out / "masked-dqn.md", markdown(doc))


if __name__ == "__main__":
    main()
