"""Action transfer and randomized task perturbation (RTP) for Gymnasium.

After A. A. Sherstov and P. Stone, *Improving Action Selection in MDP's via
Knowledge Transfer* (AAAI-05): learn one task, keep only the actions its
(near-)optimal policy uses, and learn later tasks with that reduced set,
made robust to a misleading first task by randomized task perturbation.

* ``transfer(env, method="rtp", ...)`` learns ``env`` and returns the
  transferred ``ActionSet``; ``solve_auxiliary(env, ...)`` runs the same
  learner and returns an ``AuxiliarySolution`` (values, greedy policy and
  ``predict``, regular and RTP sets, learning curve, diagnostics,
  ``save``/``load``);
* ``ActionSubset(env, action_set)`` exposes only the kept actions;
  ``ActionMask(env, action_set)`` keeps every action and offers the kept
  ones as a mask (``action_masks()``, ``info["action_mask"]``, optionally a
  ``Dict`` observation);
* ``learn(env, action_set, ...)`` runs the paper's Q-learner with
  relevance-weighted exploration and returns its learning curves (with
  ``keep_agents=True``, each run's ``LearnedAgent`` too: ``q_values``,
  ``greedy``, ``predict``, ``save``/``load``);
* ``gymnasium.make("action_transfer/GridWorld-v0", map="primary")`` and
  ``"action_transfer/ContinuousGridWorld-v0"`` are the paper's grid worlds
  (registered on import);
* ``figure8(output, quick=True)`` and ``sweep(output, grid=...)`` run the
  paper's experiment into the same results directories as ``atx figure8``
  and ``atx sweep``;
* ``transfer_from(q, observations)`` takes the set of any value function
  (your own agent's Q, over states such as ``rollouts(env, policy)``
  gives); ``Perturbation`` and ``HashRegions`` are RTP's perturbed heads
  for a deep Q-network (``transfer_from(..., method="rtp")``);
* ``DiscretizedActions(env, levels=41)`` turns a one-dimensional ``Box``
  action (Pendulum's torque) into ``Discrete(levels)``.

The learner is the Rust library's; on the built-in grid worlds everything
runs in Rust, on any other environment the Rust learner steps it through
``env.reset`` / ``env.step``.
"""

from __future__ import annotations

import gymnasium as gym

from ._core import ActionSet, ActionSpace, __version__
from .agent import LearnedAgent
from .api import Curves, TransferWarning, action_space_of, learn, solve_auxiliary, transfer
from .envs import Action, ContinuousGridWorldEnv, GridWorldEnv
from .experiment import figure8, sweep
from .external import rollouts, transfer_from
from .perturbed import HashRegions, Perturbation
from .solution import AuxiliarySolution
from .wrappers import ActionMask, ActionSubset, DiscretizedActions

__all__ = [
    "Action",
    "ActionMask",
    "ActionSet",
    "ActionSpace",
    "ActionSubset",
    "AuxiliarySolution",
    "ContinuousGridWorldEnv",
    "Curves",
    "DiscretizedActions",
    "GridWorldEnv",
    "HashRegions",
    "LearnedAgent",
    "Perturbation",
    "TransferWarning",
    "__version__",
    "action_space_of",
    "figure8",
    "learn",
    "rollouts",
    "solve_auxiliary",
    "sweep",
    "transfer",
    "transfer_from",
]

for _id, _entry in (
    ("action_transfer/GridWorld-v0", "action_transfer.envs:GridWorldEnv"),
    ("action_transfer/ContinuousGridWorld-v0", "action_transfer.envs:ContinuousGridWorldEnv"),
):
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry, max_episode_steps=100)
