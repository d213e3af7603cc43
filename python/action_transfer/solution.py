"""What an auxiliary run learned: :class:`AuxiliarySolution`."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np

from . import _core

__all__ = ["AuxiliarySolution"]

#: The ``format`` of a saved solution's metadata.
FORMAT = "action-transfer auxiliary solution"
#: The version of that format this package writes and reads.
VERSION = 1


class AuxiliarySolution:
    """An auxiliary task solved by Q-learning, as :func:`solve_auxiliary`
    returns it: the learned values and their greedy policy, the regular set
    and RTP's (learned in the same run), and how the run went.

    Attributes:
        regular: The learned greedy policy's action set (regular transfer).
        rtp: RTP's set (None when the run had no RTP).
        diagnostics: How the run went: ``episodes``, ``steps``,
            ``terminated`` (episodes that reached a terminal state),
            ``terminates`` (whether the task can terminate at all),
            ``curve`` (blocks of episodes), ``coverage`` (at the states the
            set is taken over: ``points``, ``untried_greedy``,
            ``rarely_visited``, ``untried_only``) and ``warnings`` (about
            :attr:`set`).
        actions: The action each column of :attr:`q` belongs to (indices
            into the environment's action space; all of them, in order).
        layout: How :attr:`q` is laid out: ``{"kind": "table", "n_states"}``,
            ``{"kind": "tiles", "tilings", "tile_width", "low", "high",
            "units", "counts"}`` for tile coding over a ``Box``, or
            ``{"kind": "features", "n_features", "active"}`` for a feature
            hook.
        observation: How an observation reaches the values: ``{"kind":
            "discrete", ...}``, ``{"kind": "box", "shape", "clip"?}``
            (flattened, and clipped into ``clip = [low, high]`` when
            ``bounds`` was given), or ``{"kind": "features", "n_features",
            "active", "input"}`` (the hook's indices; ``input`` is the form
            of what the hook is given).

    Args:
        values: The learned values (the compiled core's ``Values``).
        regular: The regular set.
        rtp: RTP's set, or None.
        diagnostics: The run's diagnostics, with the warnings about the set.
        observation: How an observation reaches the values (as above).
        features: The feature hook ``f`` of ``features=(f, n, k)`` when the
            values are over features (else None).

    :func:`solve_auxiliary` and :meth:`load` make solutions; the
    constructor is not meant to be called otherwise.
    """

    def __init__(
        self,
        values: _core.Values,
        regular: _core.ActionSet,
        rtp: Optional[_core.ActionSet],
        diagnostics: dict[str, Any],
        observation: dict[str, Any],
        features: Optional[Callable[[Any], Any]] = None,
    ) -> None:
        self._values = values
        self._features = features
        self.regular = regular
        self.rtp = rtp
        self.diagnostics = diagnostics
        self.observation = observation
        self.actions = np.asarray(values.actions, dtype=np.int64)
        self.layout: dict[str, Any] = json.loads(values.layout())

    @property
    def set(self) -> _core.ActionSet:
        """RTP's set when the run had RTP, else the regular set: what
        ``transfer`` with the same arguments returns."""
        return self.rtp if self.rtp is not None else self.regular

    @property
    def warnings(self) -> list[str]:
        """The run's warnings about :attr:`set` (also issued as
        ``TransferWarning`` when the run ended)."""
        return list(self.diagnostics.get("warnings", []))

    @property
    def q(self) -> np.ndarray:
        """The learned values (``float32``, a read-only copy), shaped by the
        representation: ``(n_states, n_actions)`` for a table, ``(tilings,
        counts[0], ..., counts[d-1], n_actions)`` for tile coding over a
        ``Box`` of ``d`` dimensions, where ``Q(x, a)`` is the sum over the
        tilings ``t`` of ``q[t, tile_t(x)..., a]``, and ``(n_features,
        n_actions)`` for a feature hook, where ``Q(x, a)`` is the sum of
        ``q[i, a]`` over the indices ``i`` the hook gives for ``x``. Column
        ``j`` is action ``actions[j]``."""
        flat = np.frombuffer(self._values.q_bytes(), dtype="<f4")
        k = len(self.actions)
        if self.layout["kind"] == "table":
            q = flat.reshape(self.layout["n_states"], k)
        elif self.layout["kind"] == "features":
            q = flat.reshape(self.layout["n_features"], k)
        else:
            counts = self.layout["counts"]
            d = len(counts)
            # Stored tiling-major, then the last dimension down to the first.
            q = flat.reshape((self.layout["tilings"], *reversed(counts), k))
            q = q.transpose((0, *range(d, 0, -1), d + 1))
        q = np.array(q, dtype=np.float32)
        q.flags.writeable = False
        return q

    @property
    def curve(self) -> dict[str, np.ndarray]:
        """The auxiliary learning curve, in about 100 blocks of episodes:
        ``episode`` (the last episode of each block, counted from 1),
        ``mean_return`` (undiscounted), ``mean_steps`` and ``terminated``
        (the fraction of the block's episodes that reached a terminal
        state)."""
        blocks = self.diagnostics.get("curve", [])
        keys = ("episode", "mean_return", "mean_steps", "terminated")
        return {
            k: np.asarray([b[k] for b in blocks], dtype=np.int64 if k == "episode" else np.float64) for k in keys
        }

    def _point(self, obs: Any) -> Any:
        """``obs`` as the values read it."""
        form = self.observation
        if form["kind"] == "features":
            if self._features is None:
                raise ValueError(
                    "features: these values are over the features of a hook, which a saved file cannot hold; "
                    "give it again: AuxiliarySolution.load(path, features=f)"
                )
            inner = form["input"]
            if "clip" in inner:
                a = np.asarray(obs)
                low, high = (np.asarray(b).reshape(inner["shape"]) for b in inner["clip"])
                obs = np.clip(a, low, high).astype(a.dtype)
            indices = self._features(obs)
            return indices.tolist() if hasattr(indices, "tolist") else indices
        if form["kind"] == "discrete":
            try:
                return int(obs) - form.get("start", 0)
            except (TypeError, ValueError):
                raise ValueError(f"obs: expected a state (an integer), found {obs!r}") from None
        x = np.asarray(obs, dtype=np.float64)
        if "shape" in form and list(x.shape) != form["shape"]:
            raise ValueError(f"obs: expected an observation of shape {tuple(form['shape'])}, found shape {x.shape}")
        x = x.reshape(-1)
        if "clip" in form:
            x = np.clip(x, form["clip"][0], form["clip"][1])
        return x.tolist()

    def q_values(self, obs: Any) -> np.ndarray:
        """``Q(obs, a)`` for every action (``float32``, in the order of
        :attr:`actions`), computed as the learner computes it.

        Args:
            obs: One observation of the environment (a state, or an array of
                the ``Box``'s shape).
        """
        return np.asarray(self._values.row(self._point(obs)), dtype=np.float32)

    def greedy(self, obs: Any) -> int:
        """The greedy action at one observation (an index into the
        environment's action space; ties go to the lowest), as the learner
        acted on it and as the regular set was taken.

        Args:
            obs: One observation of the environment.
        """
        return int(self._values.greedy(self._point(obs)))

    def _batched(self, obs: Any) -> bool:
        form = self.observation.get("input", self.observation)
        if form["kind"] not in ("discrete", "box"):
            return False
        a = np.asarray(obs)
        if form["kind"] == "discrete":
            return a.ndim == 1
        return a.ndim == len(form.get("shape", [0])) + 1

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The greedy action, in Stable-Baselines3's convention: returns
        ``(action, None)``, ``action`` an integer array of shape ``()`` for
        one observation or ``(n,)`` for a batch of ``n`` (as a vector
        environment gives them).

        Args:
            observation: One observation, or a batch of them.
            state: Ignored (the policy has no state).
            episode_start: Ignored.
            deterministic: Ignored (the policy is greedy).
        """
        if self._batched(observation):
            return np.asarray([self.greedy(o) for o in np.asarray(observation)], dtype=np.int64), None
        return np.asarray(self.greedy(observation), dtype=np.int64), None

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Writes the solution to ``path`` (a numpy ``.npz`` file: the values
        as ``q``, everything else as JSON in ``meta``), atomically: a
        complete file or none.

        Args:
            path: The file to write (replaced if it exists).
        """
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "package": _core.__version__,
            "layout": self._values.layout(),
            "actions": self.actions.tolist(),
            "observation": self.observation,
            "regular": self.regular.to_json(),
            "rtp": None if self.rtp is None else self.rtp.to_json(),
            "space_groups": list(self.regular.space.groups),
            "space_actions": [list(a) for a in self.regular.space.actions],
            "diagnostics": self.diagnostics,
        }
        q = np.frombuffer(self._values.q_bytes(), dtype="<f4")
        path = Path(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, q=q, meta=np.asarray(json.dumps(meta)))
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise

    @classmethod
    def load(
        cls, path: Union[str, os.PathLike], features: Optional[Callable[[Any], Any]] = None
    ) -> "AuxiliarySolution":
        """Reads a solution written by :meth:`save`. Its greedy policy,
        values, sets and diagnostics equal the saved ones exactly.

        Args:
            path: A file written by :meth:`save`.
            features: For values over a feature hook, the hook ``f`` again
                (a file holds no code); without it ``q`` and the sets load,
                and ``greedy``, ``q_values`` and ``predict`` raise
                ``ValueError`` saying so. Ignored otherwise.

        Raises:
            ValueError: the file is not a saved solution, or is damaged (the
                message names the file and what is wrong).
            OSError: the file cannot be read.
        """
        try:
            with np.load(path, allow_pickle=False) as doc:
                meta = json.loads(str(doc["meta"]))
                q = np.asarray(doc["q"])
        except (ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: not a saved auxiliary solution ({e})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a saved auxiliary solution (no {FORMAT!r} format)")
        if meta.get("version") != VERSION:
            raise ValueError(f"{path}: format version {meta.get('version')!r}; this package reads {VERSION}")
        try:
            if q.dtype != np.dtype("<f4") or q.ndim != 1:
                raise ValueError(f"q: expected a flat float32 array, found {q.dtype} of shape {q.shape}")
            groups = meta["space_groups"]
            space = _core.ActionSpace(groups, [(a[0], groups.index(a[1]), a[2]) for a in meta["space_actions"]])
            values = _core.Values.from_parts(meta["layout"], meta["actions"], q.tobytes())
            regular = _core.ActionSet.from_json(meta["regular"], space)
            rtp = None if meta["rtp"] is None else _core.ActionSet.from_json(meta["rtp"], space)
            observation = meta["observation"]
            hook = features if observation.get("kind") == "features" else None
            return cls(values, regular, rtp, meta["diagnostics"], observation, features=hook)
        except (KeyError, TypeError, IndexError, ValueError) as e:
            raise ValueError(f"{path}: damaged auxiliary solution ({e})") from None

    def __repr__(self) -> str:
        rtp = "none" if self.rtp is None else f"{len(self.rtp)} actions"
        return (
            f"AuxiliarySolution({self.layout['kind']}, {len(self.actions)} actions, "
            f"regular {len(self.regular)} actions, rtp {rtp}, {self.diagnostics.get('episodes')} episodes)"
        )
