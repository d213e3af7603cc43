"""The RTPDQN example (python/examples/rtp_dqn.py), where PyTorch and
Stable-Baselines3 are installed (skipped elsewhere, as in CI): its main
network learns exactly what SB3's DQN learns from the same seed, and its
heads learn from the package's perturbed targets."""

from __future__ import annotations

import gymnasium as gym
import pytest

import action_transfer as at

from conftest import load_example

th = pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")


def _kwargs():
    return dict(learning_starts=100, train_freq=4, batch_size=16, buffer_size=2000, target_update_interval=200,
                policy_kwargs={"net_arch": [32, 32]}, seed=3, device="cpu")


def test_the_main_network_is_dqns_and_the_heads_learn():
    rtp_dqn = load_example("rtp_dqn.py", "rtp_dqn_example")
    th.set_num_threads(1)
    env = gym.make("CartPole-v1")
    plain = sb3.DQN("MlpPolicy", env, **_kwargs())
    plain.learn(1500)
    model = rtp_dqn.RTPDQN("MlpPolicy", gym.make("CartPole-v1"),
                           perturbation=at.Perturbation(heads=3, phi=0.2, regions=at.HashRegions(cells=3, low=-2, high=2)),
                           **_kwargs())
    before = [p.detach().clone() for p in model.q_net.heads.parameters()]
    model.learn(1500)
    ours = dict(model.q_net.named_parameters())
    for name, p in plain.q_net.named_parameters():
        assert th.equal(p, ours[name]), name
    assert any(not th.equal(b, a) for b, a in zip(before, model.q_net.heads.parameters()))
    states = at.rollouts(gym.make("CartPole-v1"), model, episodes=2, seed=0)
    regular = at.transfer_from(model.main_q, states)
    plain_set = at.transfer_from(lambda b: plain.q_net(th.as_tensor(b)).detach().numpy(), states)
    assert regular == plain_set
    rtp = at.transfer_from(model.head_q, states, method="rtp", perturbation=model.perturbation)
    assert set(regular.actions) <= set(rtp.actions)
