"""The torch-free mask helpers of the masked DQN example (python/examples/masking.py):
where the mask comes from, its checks, and exploration that draws only allowed actions.
The example itself needs PyTorch and is not run here."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import action_transfer as at

from conftest import REPO, load_example


masking = load_example("masking.py", "masked_dqn_masking")


def test_the_helpers_import_without_torch():
    # In a process of its own: other tests (or packages) may load torch here.
    code = (
        "import importlib.util, sys; "
        f"spec = importlib.util.spec_from_file_location('m', {str(REPO / 'python' / 'examples' / 'masking.py')!r}); "
        "spec.loader.exec_module(importlib.util.module_from_spec(spec)); "
        "assert 'torch' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def rtp_mask() -> np.ndarray:
    aux = gym.make("action_transfer/GridWorld-v0", map="aux_c")
    rtp = at.transfer(aux, method="rtp", solver="exact", seed=1)
    return at.ActionMask(gym.make("action_transfer/GridWorld-v0", map="primary"), rtp).action_masks()


def test_constant_mask_is_the_action_mask_in_every_state():
    mask = rtp_mask()
    fn = masking.ConstantMask(mask)
    assert np.array_equal(fn(np.arange(7)), mask)
    assert np.array_equal(fn.allowed, np.flatnonzero(mask))
    batch = masking.check_masks(fn(np.arange(7)), 7, len(mask))
    assert batch.shape == (7, len(mask)) and (batch == mask).all()
    # A later change to the caller's array does not change the mask.
    original = mask.copy()
    mask[:] = True
    assert np.array_equal(fn(None), original)


def test_exploration_draws_every_allowed_action_and_nothing_else():
    mask = rtp_mask()
    space = spaces.Discrete(len(mask))
    space.seed(3)
    draws = masking.sample_allowed(space, np.broadcast_to(mask, (20_000, len(mask))))
    assert draws.shape == (20_000,)
    assert mask[draws].all()
    counts = np.bincount(draws, minlength=len(mask))[mask]
    assert (counts > 0).all()
    # Uniform over the 52 kept actions: about 385 draws each; 4 standard
    # deviations is far beyond chance but catches a skewed draw.
    expected = 20_000 / mask.sum()
    assert np.abs(counts - expected).max() < 4 * np.sqrt(expected)


def test_per_state_masks_and_the_space_start():
    space = spaces.Discrete(4, start=10)
    space.seed(0)
    masks = np.array([[True, False, False, False], [False, False, True, True]])
    draws = np.stack([masking.sample_allowed(space, masks) for _ in range(200)])
    assert (draws[:, 0] == 10).all()
    assert set(draws[:, 1].tolist()) == {12, 13}


def test_seeded_draws_repeat():
    mask = rtp_mask()
    a, b = spaces.Discrete(len(mask)), spaces.Discrete(len(mask))
    a.seed(7)
    b.seed(7)
    batch = np.broadcast_to(mask, (50, len(mask)))
    assert np.array_equal(masking.sample_allowed(a, batch), masking.sample_allowed(b, batch))


@pytest.mark.parametrize(
    "mask, message",
    [
        (np.zeros(5, dtype=bool), "allows no action"),
        (np.ones(5, dtype=np.int8), "bool"),
        (np.ones((2, 5), dtype=bool), "one-dimensional"),
    ],
)
def test_constant_mask_refuses(mask, message):
    with pytest.raises(ValueError, match=message):
        masking.ConstantMask(mask)


def test_check_masks_refuses_a_wrong_shape_an_empty_row_and_ints():
    with pytest.raises(ValueError, match=r"shape \(5,\) or \(3, 5\)"):
        masking.check_masks(np.ones(4, dtype=bool), 3, 5)
    rows = np.ones((3, 5), dtype=bool)
    rows[1] = False
    with pytest.raises(ValueError, match="observation 1 of the batch has no allowed action"):
        masking.check_masks(rows, 3, 5)
    with pytest.raises(ValueError, match="bool"):
        masking.check_masks(np.ones(5, dtype=np.int8), 3, 5)


def test_sample_allowed_refuses_an_empty_row_that_gymnasium_would_map_to_start():
    space = spaces.Discrete(3)
    with pytest.raises(ValueError, match="no allowed action"):
        masking.sample_allowed(space, np.zeros((1, 3), dtype=bool))
    with pytest.raises(ValueError, match=r"shape \(batch, 3\)"):
        masking.sample_allowed(space, np.ones(3, dtype=bool))
