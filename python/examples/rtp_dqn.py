"""RTP for deep Q-learning: Stable-Baselines3's DQN with perturbed heads.

``RTPDQN`` is SB3's ``DQN`` whose Q-network carries ``k`` extra heads, the
perturbed tasks of randomized task perturbation (RTP). Head ``j`` has its
own fixed-value regions ``F_j`` (``action_transfer.Perturbation``: a share
``phi`` of the regions of observations, each held at a value drawn in
``[v_min, v_max]``) and learns, from the same replay batches as the main
head, the targets ``r + gamma * max_a' Q_j(s', a')``, with the held value in
place of the max where ``s'`` lies in ``F_j``; transitions from ``F_j``
teach it nothing. The targets are computed by ``Perturbation.targets``, the
package's numpy function, which the test suite checks by hand.

The heads are linear layers on the main network's last hidden layer, and
their gradient stops there (the torso is the main head's alone; the heads
are clipped and stepped as their own parameter group). So nothing about
acting or the main head's learning changes: with the same seed, an
``RTPDQN``'s main network is parameter for parameter the ``DQN``'s (the
test ``python/tests/test_rtp_dqn.py`` checks it where PyTorch is installed).

The transferred sets, through ``action_transfer.transfer_from``:

    model = RTPDQN("MlpPolicy", env, perturbation=at.Perturbation(heads=10, phi=0.1), seed=0)
    model.learn(100_000)
    states = at.rollouts(env, model, episodes=20, seed=0)
    regular = at.transfer_from(model.main_q, states, space=env)
    rtp = at.transfer_from(model.head_q, states, method="rtp", perturbation=model.perturbation, space=env)

Needs PyTorch and Stable-Baselines3 (``pip install "stable-baselines3>=2"``);
an example, not part of the test command.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3 import DQN
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn

import action_transfer as at


class HeadsQNetwork(QNetwork):
    """SB3's ``QNetwork`` with ``heads`` extra linear heads on its last
    hidden layer, fed through a stopped gradient. ``forward`` is the main
    head's (what acting and SB3 see); ``all_heads`` gives ``(n, heads + 1,
    actions)``, the main head first."""

    def __init__(self, *args: Any, heads: int = 10, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        width = self.net_arch[-1] if self.net_arch else self.features_dim
        self.n_heads = heads
        self.heads = nn.Linear(width, heads * int(self.action_space.n))

    def all_heads(self, obs: th.Tensor) -> th.Tensor:
        hidden = self.q_net[:-1](self.extract_features(obs, self.features_extractor))
        main = self.q_net[-1](hidden)
        extra = self.heads(hidden.detach()).view(-1, self.n_heads, int(self.action_space.n))
        return th.cat([main[:, None, :], extra], dim=1)


class HeadsPolicy(DQNPolicy):
    """``DQNPolicy`` whose networks are ``HeadsQNetwork``s."""

    def __init__(self, *args: Any, heads: int = 10, **kwargs: Any) -> None:
        self._heads = heads
        super().__init__(*args, **kwargs)

    def make_q_net(self) -> HeadsQNetwork:
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return HeadsQNetwork(**net_args, heads=self._heads).to(self.device)


class RTPDQN(DQN):
    """SB3's ``DQN`` that learns RTP's perturbed heads beside its own.

    Args:
        policy: ``"MlpPolicy"``: SB3's DQN policy over the flattened
            observation, its network given the extra heads.
        env: The auxiliary task.
        perturbation: The ``action_transfer.Perturbation`` (heads, phi, value
            range, region function, seed). Default ``Perturbation()``.
        **kwargs: DQN's own arguments (``n_steps`` must stay 1).
    """

    policy_aliases = {"MlpPolicy": HeadsPolicy}

    def __init__(self, policy: str, env: Any, perturbation: Optional[at.Perturbation] = None, **kwargs: Any) -> None:
        self.perturbation = perturbation if perturbation is not None else at.Perturbation()
        if kwargs.get("n_steps", 1) != 1:
            raise ValueError("n_steps: the perturbed heads learn one-step targets; keep n_steps=1")
        if policy != "MlpPolicy":
            raise ValueError(f'policy: expected "MlpPolicy" (a flattened observation), found {policy!r}')
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "heads": self.perturbation.heads}
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        # The heads are their own parameter group, clipped on their own, so
        # the main network's updates are exactly DQN's.
        heads = list(self.q_net.heads.parameters())
        ids = {id(p) for p in heads}
        self._main_params = [p for p in self.policy.parameters() if id(p) not in ids]
        self._head_params = heads

    def main_q(self, observations: Any) -> np.ndarray:
        """The main head's ``Q`` of a batch of observations, ``(n, actions)``."""
        return self.head_q(observations)[:, 0]

    def head_q(self, observations: Any) -> np.ndarray:
        """Every head's ``Q`` of a batch, ``(n, heads + 1, actions)``."""
        obs, _ = self.policy.obs_to_tensor(np.asarray(observations))
        with th.no_grad():
            return self.q_net.all_heads(obs).cpu().numpy()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses, head_losses = [], []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            with th.no_grad():
                next_all = self.q_net_target.all_heads(data.next_observations)
                # The main head's target, in torch, as DQN computes it.
                best = next_all[:, 0].max(dim=1).values.reshape(-1, 1)
                main_target = data.rewards + (1 - data.dones) * self.gamma * best
                targets, learn = self.perturbation.targets(
                    data.observations.cpu().numpy(),
                    data.rewards.cpu().numpy().reshape(-1),
                    data.next_observations.cpu().numpy(),
                    next_all.cpu().numpy(),
                    data.dones.cpu().numpy().reshape(-1) > 0.5,
                    self.gamma,
                )
            current = self.q_net.all_heads(data.observations)
            chosen = th.gather(current, 2, data.actions.long()[:, None, :].expand(-1, current.shape[1], 1))[:, :, 0]
            loss = F.smooth_l1_loss(chosen[:, :1], main_target)
            weights = th.as_tensor(learn[:, 1:], dtype=chosen.dtype, device=chosen.device)
            head_targets = th.as_tensor(targets[:, 1:], dtype=chosen.dtype, device=chosen.device)
            per = F.smooth_l1_loss(chosen[:, 1:], head_targets, reduction="none") * weights
            head_loss = per.sum() / weights.sum().clamp(min=1.0)
            losses.append(loss.item())
            head_losses.append(head_loss.item())
            self.policy.optimizer.zero_grad()
            (loss + head_loss).backward()
            th.nn.utils.clip_grad_norm_(self._main_params, self.max_grad_norm)
            th.nn.utils.clip_grad_norm_(self._head_params, self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        self.logger.record("train/head_loss", np.mean(head_losses))
