"""RTP for function approximation: perturbed heads.

The library's RTP learns ``k`` perturbed tables beside the learner, from
the same transitions: table ``j`` holds a random share ``phi`` of the
states at random values and learns everything else by Q-learning. A deep
Q-network does the same with ``k`` extra heads trained from the same replay
batches. This module is the part of that which needs no deep-learning
library, in numpy:

* :class:`HashRegions` maps observations to regions (a hash of a coarse
  grid over them, or of a feature you give), the units a perturbation
  fixes, as RTP fixes states of a table or cells of a grid over a ``Box``;
* :class:`Perturbation` draws, for each head, which regions are fixed and
  their held values (in ``[v_min, v_max]``, as the paper draws them), and
  computes every head's TD targets from a batch of transitions
  (:meth:`Perturbation.targets`);
* ``transfer_from(q, observations, method="rtp", perturbation=p)`` takes the
  set: the union of the main head's greedy actions and every head's outside
  its fixed regions, relevances averaged.

Membership and values are pure functions of the region, the head and the
seed (no table grows with the regions seen), so they are the same in every
process and at every step.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Union

import numpy as np

from . import _checks

__all__ = ["HashRegions", "Perturbation"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser, elementwise on ``uint64`` (wrapping)."""
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * _M1
        x = (x ^ (x >> np.uint64(27))) * _M2
        return x ^ (x >> np.uint64(31))


def _uniform(x: np.ndarray) -> np.ndarray:
    """The top 53 bits of ``x`` as numbers in [0, 1)."""
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


class HashRegions:
    """Regions of observations: each observation's cell in a coarse grid
    (``cells`` per dimension over ``[low, high]``, values outside clipped
    to the edge cells), hashed to one ``int64``. Called on a batch (first
    axis the observations) it gives one region per observation.

    Args:
        cells: Cells per dimension, at least 1. Default 4.
        low: The grid's lower bound, a number or one per dimension of the
            flattened observation. Default 0.
        high: The upper bound, above ``low``. Default 1.
        feature: A callable from a batch of observations to a batch of
            arrays to grid instead of the observations (e.g. a position
            taken out of a larger observation). Default: the observations,
            flattened.

    Binary images such as MinAtar's, with the defaults, give every distinct
    board its own region (each pixel is its own coordinate, 0 or 1 falling
    in different cells), as a table's states are.
    """

    def __init__(self, cells: int = 4, low: Any = 0.0, high: Any = 1.0,
                 feature: Optional[Callable[[Any], Any]] = None) -> None:
        self.cells = _checks.count("cells", cells)
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        if not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError("low, high: expected finite bounds")
        if np.any(self.high <= self.low):
            raise ValueError(f"high: expected bounds above low, found low={low!r}, high={high!r}")
        if feature is not None and not callable(feature):
            raise ValueError(f"feature: expected a callable, found {type(feature).__name__}")
        self.feature = feature

    def __call__(self, observations: Any) -> np.ndarray:
        x = np.asarray(self.feature(observations) if self.feature is not None else observations, dtype=np.float64)
        if x.ndim == 0:
            raise ValueError("observations: expected a batch (first axis the observations), found one value")
        x = x.reshape(x.shape[0], -1)
        try:
            low, high = (np.broadcast_to(b.reshape(-1) if b.ndim else b, (x.shape[1],)) for b in (self.low, self.high))
        except ValueError:
            raise ValueError(
                f"low, high: {self.low.size} and {self.high.size} bounds for observations of {x.shape[1]} values"
            ) from None
        cell = np.clip(np.floor((x - low) / (high - low) * self.cells), 0, self.cells - 1).astype(np.uint64)
        h = np.full(x.shape[0], np.uint64(x.shape[1]), dtype=np.uint64)
        with np.errstate(over="ignore"):
            for d in range(x.shape[1]):
                h = _mix(h * _GOLDEN + cell[:, d] + np.uint64(1))
        return h.view(np.int64)

    def __repr__(self) -> str:
        return f"HashRegions(cells={self.cells}, low={self.low.tolist()}, high={self.high.tolist()})"


class Perturbation:
    """RTP's ``heads`` perturbed tasks over regions of observations.

    In head ``j`` a region is fixed with probability ``phi``, independently
    of every other region and head; a fixed region holds a value drawn
    uniformly in ``value_range``. Head ``j`` learns ``Q_j`` by Q-learning on
    the task with its fixed regions held: the target of a transition into a
    fixed region is ``r + gamma * held``, into any other ``r + gamma *
    max_a Q_j(s', a)``, and a transition from a fixed region teaches it
    nothing (its value there is the held one), as the library's perturbed
    tables learn.

    Args:
        heads: The number of perturbed heads ``k``, at least 1. Default 10.
        phi: The share of regions fixed in each head, in (0, 1). Default 0.1.
        value_range: ``(v_min, v_max)`` for the held values, or
            ``"observed"`` (default): the range of the unperturbed head's
            targets seen so far by :meth:`targets`, which each held value
            follows (a value is drawn once as a fraction of the range).
        regions: A callable from a batch of observations to one integer
            region per observation. Default :class:`HashRegions()`.
        seed: Seeds the draws. Default 0.
    """

    def __init__(self, heads: int = 10, phi: float = 0.1, value_range: Union[str, tuple[float, float]] = "observed",
                 regions: Optional[Callable[[Any], Any]] = None, seed: int = 0) -> None:
        self.heads = _checks.count("heads", heads)
        phi = _checks.number("phi", phi)
        if not 0.0 < phi < 1.0:
            raise ValueError(f"phi: expected a share of regions in (0, 1), found {phi!r}")
        self.phi = phi
        if isinstance(value_range, str):
            if value_range != "observed":
                raise ValueError(f'value_range: expected (v_min, v_max) or "observed", found {value_range!r}')
            self._range: Optional[tuple[float, float]] = None
            self._observed = True
        else:
            self._range = _checks.pair("value_range", value_range)
            self._observed = False
        if regions is not None and not callable(regions):
            raise ValueError(f"regions: expected a callable, found {type(regions).__name__}")
        self.regions = regions if regions is not None else HashRegions()
        self.seed = _checks.seed("seed", seed)
        self._salt = _mix(np.arange(1, self.heads + 1, dtype=np.uint64) * _GOLDEN + np.uint64(self.seed))

    @property
    def value_range(self) -> Optional[tuple[float, float]]:
        """``(v_min, v_max)`` the held values lie in: given, or observed so
        far (None before any target is seen)."""
        return self._range

    def region_of(self, observations: Any) -> np.ndarray:
        """The regions of a batch of observations (``int64``, one each).

        Args:
            observations: A batch (first axis the observations).
        """
        r = np.asarray(self.regions(observations))
        if r.dtype.kind not in "iu":
            raise ValueError(f"regions: expected integers, one region per observation, found dtype {r.dtype}")
        if r.ndim != 1:
            raise ValueError(f"regions: expected one region per observation (shape (n,)), found shape {r.shape}")
        return r.astype(np.int64, copy=False)

    def _draws(self, observations: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per observation and head: whether its region is fixed, and the
        held value's fraction of the range."""
        r = self.region_of(observations).view(np.uint64)
        with np.errstate(over="ignore"):
            x = _mix(r[:, None] ^ self._salt[None, :])
            return _uniform(x) < self.phi, _uniform(_mix(x + _GOLDEN))

    def fixed(self, observations: Any) -> np.ndarray:
        """``(n, heads)`` booleans: whether observation ``i``'s region is
        fixed in head ``j``.

        Args:
            observations: A batch of ``n`` observations.
        """
        return self._draws(observations)[0]

    def held(self, observations: Any) -> np.ndarray:
        """``(n, heads)`` held values, NaN where the region is not fixed
        (and everywhere while an observed range has seen no target).

        Args:
            observations: A batch of ``n`` observations.
        """
        fixed, fraction = self._draws(observations)
        if self._range is None:
            return np.full(fixed.shape, np.nan)
        lo, hi = self._range
        return np.where(fixed, lo + fraction * (hi - lo), np.nan)

    def targets(self, observations: Any, rewards: Any, next_observations: Any, next_q: Any, terminated: Any,
                gamma: float, next_mask: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Every head's TD targets for a batch of transitions.

        Args:
            observations: The batch's states ``s`` (``n`` of them).
            rewards: ``(n,)`` rewards.
            next_observations: The next states ``s'``.
            next_q: ``(n, heads + 1, actions)`` values of ``s'`` (the
                unperturbed head first), e.g. from a target network.
            terminated: ``(n,)`` booleans: ``s'`` ends the episode (no
                bootstrap; a time limit is not an end).
            gamma: The discount, in [0, 1].
            next_mask: Optional ``(n, actions)`` booleans: the actions
                allowed at ``s'`` (the max is over them), for a masked agent.

        Returns:
            ``(targets, learn)``, both ``(n, heads + 1)``: column 0 is the
            unperturbed head's ordinary target ``r + gamma * max_a
            Q_0(s', a)``, column ``j`` head ``j``'s, with ``r + gamma *
            held`` where ``s'`` is fixed in head ``j``; ``learn`` is False
            where ``s`` is fixed in head ``j`` (no update there) and True
            elsewhere (always in column 0).
        """
        q = np.asarray(next_q, dtype=np.float64)
        if q.ndim != 3 or q.shape[1] != self.heads + 1:
            raise ValueError(f"next_q: expected shape (n, {self.heads + 1}, actions), found {q.shape}")
        n = q.shape[0]
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        done = np.asarray(terminated).reshape(-1).astype(bool)
        if r.shape[0] != n or done.shape[0] != n:
            raise ValueError(f"rewards, terminated: expected {n} of each, found {r.shape[0]} and {done.shape[0]}")
        gamma = _checks.number("gamma", gamma)
        if next_mask is not None:
            mask = np.asarray(next_mask, dtype=bool)
            if mask.shape != (n, q.shape[2]):
                raise ValueError(f"next_mask: expected shape {(n, q.shape[2])}, found {mask.shape}")
            q = np.where(mask[:, None, :], q, -np.inf)
        best = q.max(axis=2)
        targets = r[:, None] + gamma * np.where(done[:, None], 0.0, best)
        if self._observed:
            lo, hi = float(targets[:, 0].min()), float(targets[:, 0].max())
            self._range = (lo, hi) if self._range is None else (min(self._range[0], lo), max(self._range[1], hi))
        held = self.held(next_observations)
        if held.shape[0] != n:
            raise ValueError(f"next_observations: expected {n} observations, found {held.shape[0]}")
        perturbed = np.where(np.isnan(held), targets[:, 1:], r[:, None] + gamma * np.where(done[:, None], 0.0, held))
        targets[:, 1:] = perturbed
        learn = np.ones((n, self.heads + 1), dtype=bool)
        learn[:, 1:] = ~self.fixed(observations)
        return targets, learn

    def __repr__(self) -> str:
        shown = '"observed"' if self._observed else repr(self._range)
        return f"Perturbation(heads={self.heads}, phi={self.phi}, value_range={shown}, regions={self.regions!r}, seed={self.seed})"
