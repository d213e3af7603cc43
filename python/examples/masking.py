"""Action masks for an off-policy agent, without PyTorch: where a mask comes
from, its check, and exploration that draws only allowed actions.

``masked_dqn.py`` builds its masked DQN on these; they need only numpy and
Gymnasium, so the tests check them without installing PyTorch.

A *mask function* maps a batch of observations (numpy array, PyTorch tensor
or dict of them, as the agent holds it) to a boolean array of allowed
actions: shape ``(batch, n)``, or ``(n,)`` for a mask that is the same in
every state (it broadcasts over the batch). A transferred action set is
state-independent, so ``ConstantMask`` is the one used here; a per-state mask
(``info["action_mask"]``, an ``action_masks()`` method, a ``Dict``
observation's ``"action_mask"``) plugs in as another mask function.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["ConstantMask", "check_masks", "sample_allowed"]


class ConstantMask:
    """The same allowed actions in every state, as a mask function.

    Args:
        mask: Boolean, shape ``(n,)``: True for the allowed actions (for a
            transferred set, ``ActionMask(env, action_set).action_masks()``).

    Raises:
        ValueError: ``mask`` is not a one-dimensional boolean array or allows
            no action.
    """

    def __init__(self, mask: Any) -> None:
        mask = np.asarray(mask)
        if mask.dtype != np.bool_ or mask.ndim != 1:
            raise ValueError(f"mask: expected a one-dimensional bool array, found dtype {mask.dtype}, shape {mask.shape}")
        if not mask.any():
            raise ValueError("mask: allows no action")
        self.mask = mask.copy()
        self.mask.flags.writeable = False
        self.allowed = np.flatnonzero(self.mask)

    def __call__(self, observations: Any) -> np.ndarray:
        """The mask, whatever the observations.

        Args:
            observations: A batch of observations (not read).

        Returns:
            numpy.ndarray: ``bool``, shape ``(n,)``.
        """
        return self.mask

    def __repr__(self) -> str:
        return f"ConstantMask({len(self.allowed)} of {len(self.mask)} actions)"


def check_masks(masks: Any, n_batch: int, n_actions: int) -> np.ndarray:
    """A mask function's answer for a batch, checked and broadcast.

    Args:
        masks: Boolean, shape ``(n_actions,)`` or ``(n_batch, n_actions)``.
        n_batch: How many observations the batch has.
        n_actions: The size of the full action space.

    Returns:
        numpy.ndarray: ``bool``, shape ``(n_batch, n_actions)`` (a read-only
        view when ``masks`` was one row).

    Raises:
        ValueError: ``masks`` is not boolean, has another shape, or some
            observation has no allowed action.
    """
    masks = np.asarray(masks)
    if masks.dtype != np.bool_:
        raise ValueError(f"mask function: expected bool masks, found dtype {masks.dtype}")
    if masks.shape not in ((n_actions,), (n_batch, n_actions)):
        raise ValueError(
            f"mask function: expected shape ({n_actions},) or ({n_batch}, {n_actions}), found {masks.shape}"
        )
    masks = np.broadcast_to(masks, (n_batch, n_actions))
    empty = np.flatnonzero(~masks.any(axis=1))
    if len(empty):
        raise ValueError(f"mask function: observation {int(empty[0])} of the batch has no allowed action")
    return masks


def sample_allowed(space: spaces.Discrete, masks: np.ndarray) -> np.ndarray:
    """One action per row of ``masks``, uniform over that row's allowed
    actions, drawn with ``space``'s own random generator (so seeding the
    space, as SB3 does, makes the draws reproducible).

    This is epsilon-greedy's exploration step under a mask: never
    ``space.sample()``, which would pick masked actions too.

    Args:
        space: The full ``Discrete(n)`` action space (its ``start`` is added).
        masks: Boolean, shape ``(batch, n)``, every row allowing some action
            (as ``check_masks`` returns).

    Returns:
        numpy.ndarray: ``int64``, shape ``(batch,)``.

    Raises:
        ValueError: ``masks`` is not of shape ``(batch, n)`` or a row allows
            no action (Gymnasium's ``Discrete.sample`` would return
            ``start`` for it, silently).
    """
    masks = np.asarray(masks)
    if masks.ndim != 2:
        raise ValueError(f"masks: expected shape (batch, {int(space.n)}), found {masks.shape}")
    masks = check_masks(masks, masks.shape[0], int(space.n))
    return np.array([space.sample(mask=row.astype(np.int8)) for row in masks], dtype=np.int64)
