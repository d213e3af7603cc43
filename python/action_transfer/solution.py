"""What an auxiliary run learned: :class:`AuxiliarySolution`."""

from __future__ import annotations

import io
import json
import math
import os
import struct
import zipfile
import zlib
from typing import Any, Callable, NamedTuple, NoReturn, Optional, Union

import numpy as np

from . import _core

__all__ = ["AuxiliarySolution"]

#: The ``format`` of a saved solution's metadata.
FORMAT = "action-transfer auxiliary solution"
#: The version of that format this package writes and reads.
VERSION = 1
#: The members of a saved solution's ``.npz``.
_MEMBERS = ("meta.npy", "q.npy")
#: Most bytes of an ``.npy`` header (numpy's own default limit).
_NPY_HEADER = 10_000
#: Most bytes of the zip's central directory: two entries take about 200.
_DIRECTORY = 4096
#: The keys of the metadata, and of the parts of the diagnostics.
_META_KEYS = ("format", "version", "package", "layout", "actions", "observation", "regular", "rtp",
              "space_groups", "space_actions", "diagnostics")
_BLOCK_KEYS = ("episode", "mean_return", "mean_steps", "terminated")
_COVERAGE_KEYS = ("points", "untried_greedy", "rarely_visited", "untried_only")
_COLLAPSE_KEYS = ("window", "first_return", "best_return", "best_episodes", "last_return", "last_episodes")
_ROLLOUTS_KEYS = ("episodes", "terminated", "max_steps", "mean_return", "mean_steps")
_TIES_KEYS = ("points", "tied", "spread", "step_size", "tie_only")


class _ValuesPolicy:
    """The greedy policy of learned values (the compiled core's ``Values``)
    and how an observation reaches them, shared by :class:`AuxiliarySolution`
    and ``LearnedAgent``: a subclass binds them with :meth:`_bind`."""

    _values: _core.Values
    _features: Optional[Callable[[Any], Any]]
    observation: dict[str, Any]
    actions: np.ndarray
    layout: dict[str, Any]

    def _bind(self, values: _core.Values, features: Optional[Callable[[Any], Any]],
              observation: dict[str, Any]) -> None:
        """Holds ``values``, the feature hook ``features`` (or None) and
        the observation form, with what the values give: ``actions`` (the
        column of each action) and ``layout``."""
        self._values = values
        self._features = features
        self.observation = observation
        self.actions = np.asarray(values.actions, dtype=np.int64)
        self.layout = json.loads(values.layout())

    def _meta(self) -> tuple[dict[str, Any], Callable[[dict[str, Any]], Any], str, str]:
        """What a saved file holds besides the values: the metadata, the
        check the loader applies to it, the object's name in messages and
        the fields that may hold what is not JSON data."""
        raise NotImplementedError

    @classmethod
    def _from_bytes(cls, data: bytes, name: str, features: Optional[Callable[[Any], Any]]) -> Any:
        """The object a saved file's bytes ``data`` hold (``name`` names
        them in messages)."""
        raise NotImplementedError

    def _bytes(self) -> bytes:
        """The saved file's bytes: the values and the metadata, checked as
        the loader reads them."""
        meta, check, name, free = self._meta()
        try:
            check(meta)
            text = json.dumps(meta, allow_nan=False)
        except _Bad as e:
            raise ValueError(f"{e.field or name}: {e.message}") from None
        except (ValueError, TypeError, RecursionError) as e:
            raise ValueError(f"{free}: not JSON data ({e})") from None
        return _npz(self._values, text)

    def _write(self, path: Union[str, os.PathLike]) -> None:
        """Writes the saved file to ``path``, atomically, with the library's
        writer of saved values."""
        _core.write_solution_file(os.fsdecode(os.fspath(path)), self._bytes())

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickles as the saved file's bytes (and the feature hook, which
        pickle must be able to take: a module-level function, say)."""
        return _unpickle, (type(self), self._bytes(), self._features)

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

    def _point(self, obs: Any) -> Any:
        """``obs`` as the values read it."""
        form = self.observation
        if form["kind"] == "features":
            if self._features is None:
                raise ValueError(
                    "features: these values are over the features of a hook, which a saved file cannot hold; "
                    f"give it again: {type(self).__name__}.load(path, features=f)"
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

    def greedy(self, obs: Any) -> int:
        """The greedy action at one observation (an index into the
        environment's action space; ties go to the lowest), as the learner
        acted on it (and, for an auxiliary solution, as the regular set was
        taken).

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


class AuxiliarySolution(_ValuesPolicy):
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
            ``rarely_visited``, ``untried_only``), ``terminated_return``
            (the mean return of the episodes that terminated, or None),
            ``collapse`` (None, or where the run collapsed: ``window``,
            ``first_return``, ``best_return``, ``best_episodes``,
            ``last_return``, ``last_episodes``), ``rollouts`` (the greedy
            policy rolled out after learning: ``episodes``, ``terminated``,
            ``max_steps``, ``mean_return``, ``mean_steps``), ``ties`` (at
            the same states: ``points``, ``tied``, ``spread``,
            ``step_size``, ``tie_only``: the actions the ties alone put in
            the set) and ``warnings`` (about :attr:`set`).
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
        bad = values.non_finite()
        if bad:
            # The library refuses a run whose values are not finite where
            # its sets are taken; these are elsewhere, but as meaningless.
            raise ValueError(
                f"learner: the auxiliary run diverged: {bad} of its learned values are not finite (NaN or "
                "infinite); lower the step size (alpha) or the initial value, or give the "
                "features distinct indices (an index given k times at an observation takes k steps at once)"
            )
        self._bind(values, features, observation)
        self.regular = regular
        self.rtp = rtp
        self.diagnostics = diagnostics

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

    def q_values(self, obs: Any) -> np.ndarray:
        """``Q(obs, a)`` for every action (``float32``, in the order of
        :attr:`actions`), computed as the learner computes it: shape
        ``(k,)`` for one observation, ``(n, k)`` for a batch of ``n`` (so
        ``transfer_from(solution.q_values, states)`` reads it as any value
        function).

        Args:
            obs: One observation of the environment (a state, or an array of
                the ``Box``'s shape), or a batch of them.
        """
        if self._batched(obs):
            return np.stack([self.q_values(o) for o in np.asarray(obs)]).reshape(-1, len(self.actions))
        return np.asarray(self._values.row(self._point(obs)), dtype=np.float32)

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Writes the solution to ``path`` (a numpy ``.npz`` file: the values
        as ``q``, everything else as JSON in ``meta``) with the library's
        atomic writer, the one ``atx`` writes its outputs with: a complete
        file or none. A symbolic link is followed (the file it points to is
        replaced); a path that exists and is not a regular file (a device, a
        FIFO, a directory) is refused and left as it is. A new file gets
        ``0666`` less the umask, a replaced one keeps its mode. What
        :meth:`load` would refuse is not written: metadata changed into
        another shape (``diagnostics``, ``observation``) or a file over the
        limit of 1 GiB for a saved solution.

        Args:
            path: The file to write (replaced if it exists).

        Raises:
            ValueError: ``path`` is not a regular file, the solution's
                metadata is not of the shape :meth:`load` reads (the message
                names the field), or the file would be over the limit.
            OSError: the file cannot be written.
        """
        self._write(path)

    def _meta(self) -> tuple[dict[str, Any], Callable[[dict[str, Any]], Any], str, str]:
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
        return meta, lambda m: _Meta(m).check(), "solution", "diagnostics, observation"

    @classmethod
    def load(
        cls, path: Union[str, os.PathLike], features: Optional[Callable[[Any], Any]] = None
    ) -> "AuxiliarySolution":
        """Reads a solution written by :meth:`save`. Its greedy policy,
        values, sets and diagnostics equal the saved ones exactly.

        The file is read as the library reads every input (only a regular
        file, a symbolic link followed to one, at most 1 GiB), and checked
        before anything is allocated from it: the zip holds exactly the two
        members :meth:`save` writes, each member's size is checked before it
        is decompressed and read no further than that size, and the values'
        header must give the number of values the layout holds. Every field
        of the metadata is checked (its type, range, and agreement with the
        others: the actions in the action space, the layout with the values
        and the observation form).

        Args:
            path: A file written by :meth:`save`.
            features: For values over a feature hook, the hook ``f`` again
                (a file holds no code); without it ``q`` and the sets load,
                and ``greedy``, ``q_values`` and ``predict`` raise
                ``ValueError`` saying so. Ignored otherwise.

        Raises:
            ValueError: the file is not a saved solution, or is damaged (the
                message names the file and the field: ``sol.npz:
                meta.actions: action 999 is not in the space of 164
                actions``), or is not a regular file, or is over the limit.
            OSError: the file cannot be read (``FileNotFoundError`` for a
                missing one).
        """
        if features is not None and not callable(features):
            raise ValueError(f"features: expected the feature hook (a function), found {features!r}")
        name = os.fsdecode(os.fspath(path))
        return cls._from_bytes(_core.read_solution_file(name), name, features)

    @classmethod
    def _from_bytes(cls, data: bytes, name: str, features: Optional[Callable[[Any], Any]]) -> "AuxiliarySolution":
        meta, parts, q, offset = _read_npz(data, name)
        del data
        try:
            values = _core.Values.from_parts(meta["layout"], parts.actions, q, offset)
        except ValueError as e:
            raise ValueError(f"{name}: damaged auxiliary solution ({e})") from None
        del q
        observation = meta["observation"]
        hook = features if observation["kind"] == "features" else None
        return cls(values, parts.regular, parts.rtp, meta["diagnostics"], observation, features=hook)

    def __repr__(self) -> str:
        rtp = "none" if self.rtp is None else f"{len(self.rtp)} actions"
        return (
            f"AuxiliarySolution({self.layout['kind']}, {len(self.actions)} actions, "
            f"regular {len(self.regular)} actions, rtp {rtp}, {self.diagnostics.get('episodes')} episodes)"
        )


class _Bad(Exception):
    """A field of a solution's metadata that is not of the shape
    :meth:`AuxiliarySolution.load` reads: its path in the metadata
    (``diagnostics.curve[3].mean_return``) and what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _shown(value: Any) -> str:
    """``value`` for a message, briefly: a container by its type and size,
    a scalar by its (shortened) repr."""
    if isinstance(value, dict):
        return f"an object of {len(value)} keys"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    if isinstance(value, str) and len(value) > 40:
        return repr(value[:40]) + "..."
    return repr(value)


def _fail(field: str, message: str) -> NoReturn:
    raise _Bad(field, message)


def _integer(value: Any, field: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        _fail(field, f"expected an integer, found {_shown(value)}")
    if value < low:
        _fail(field, f"expected an integer of at least {low}, found {value}")
    return value


def _number(value: Any, field: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(field, f"expected a number, found {_shown(value)}")
    if not math.isfinite(value) or not low <= value <= high:
        where = "a finite number" if math.isinf(low) and math.isinf(high) else f"a number in [{low}, {high}]"
        _fail(field, f"expected {where}, found {value}")
    return float(value)


def _string(value: Any, field: str) -> str:
    if not isinstance(value, str):
        _fail(field, f"expected a string, found {_shown(value)}")
    return value


def _list(value: Any, field: str) -> list[Any]:
    if not isinstance(value, list):
        _fail(field, f"expected a list, found {_shown(value)}")
    return value


def _object(value: Any, field: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict[str, Any]:
    """``value``, a dict with string keys: the ``required`` ones, and no
    others than ``optional``."""
    if not isinstance(value, dict):
        _fail(field, f"expected an object, found {_shown(value)}")
    for key in required:
        if key not in value:
            _fail(field, f"no {key!r} key")
    for key in value:
        if key not in required and key not in optional:
            _fail(field, f"unknown key {_shown(key)}")
    return value


def _key(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


class _Parts:
    """What the metadata builds: the action space, the sets, the actions."""

    def __init__(self, space: _core.ActionSpace, actions: list[int], regular: _core.ActionSet,
                 rtp: Optional[_core.ActionSet]) -> None:
        self.space = space
        self.actions = actions
        self.regular = regular
        self.rtp = rtp


class _Meta:
    """The checks of a solution's metadata, every field: the one reader of
    :meth:`AuxiliarySolution.load`, and what :meth:`AuxiliarySolution.save`
    holds a solution to before writing it, so that it never writes what
    ``load`` refuses. A failed check raises :class:`_Bad`."""

    def __init__(self, meta: Any) -> None:
        self.meta = meta

    def check(self) -> _Parts:
        """Every field checked (but ``format`` and ``version``, which the
        reader checks first)."""
        meta = _object(self.meta, "", _META_KEYS)
        _string(meta["package"], "package")
        space = self._space(meta["space_groups"], meta["space_actions"])
        n = len(space)
        actions = self._actions(meta["actions"], n)
        self._values_form(meta["layout"], meta["observation"], len(actions))
        regular = self._set(meta["regular"], "regular", space)
        rtp = None if meta["rtp"] is None else self._set(meta["rtp"], "rtp", space)
        self._diagnostics(meta["diagnostics"], n)
        return _Parts(space, actions, regular, rtp)

    @staticmethod
    def _values_form(layout: Any, observation: Any, k: int) -> None:
        """The ``layout`` of values over ``k`` actions (checked as the core
        checks it) and the ``observation`` form, which must fit it."""
        text = _string(layout, "layout")
        try:
            _core.Values.size_of(text, k)
        except ValueError as e:
            _fail("layout", str(e).removeprefix("layout: "))
        _Meta._observation(observation, json.loads(text))

    @staticmethod
    def _space(groups: Any, actions: Any) -> _core.ActionSpace:
        groups = _list(groups, "space_groups")
        if not groups:
            _fail("space_groups", "no groups")
        index: dict[str, int] = {}
        for i, g in enumerate(groups):
            index.setdefault(_string(g, f"space_groups[{i}]"), i)
        parts = []
        for i, a in enumerate(_list(actions, "space_actions")):
            field = f"space_actions[{i}]"
            if not isinstance(a, list) or len(a) != 3:
                _fail(field, f"expected [label, group, parameter], found {_shown(a)}")
            label, group, param = a
            _string(label, f"{field}[0]")
            if _string(group, f"{field}[1]") not in index:
                _fail(f"{field}[1]", f"group {_shown(group)} is not one of space_groups")
            if param is not None:
                _number(param, f"{field}[2]")
            parts.append((label, index[group], param))
        try:
            return _core.ActionSpace(groups, parts)
        except ValueError as e:
            _fail("space_actions", str(e).removeprefix("actions: "))

    @staticmethod
    def _actions(value: Any, n: int) -> list[int]:
        actions = _list(value, "actions")
        if not actions:
            _fail("actions", "a solution has at least one action")
        seen = set()
        for a in actions:
            if isinstance(a, bool) or not isinstance(a, int):
                _fail("actions", f"expected action indices (integers), found {_shown(a)}")
            if not 0 <= a < n:
                _fail("actions", f"action {a} is not in the space of {n} actions")
            if a in seen:
                _fail("actions", f"action {a} appears twice")
            seen.add(a)
        return actions

    @staticmethod
    def _observation(value: Any, layout: dict[str, Any]) -> None:
        field = "observation"
        kind = value.get("kind") if isinstance(value, dict) else None
        if kind == "discrete":
            _Meta._discrete(value, field)
            if layout["kind"] != "table" or layout["n_states"] != value["n"]:
                _fail(f"{field}.n", f"{value['n']} states, but the values are laid out as {_layout(layout)}")
        elif kind == "box":
            dims = _Meta._box(value, field)
            if layout["kind"] != "tiles" or len(layout["low"]) != dims:
                _fail(f"{field}.shape", f"{dims} numbers, but the values are laid out as {_layout(layout)}")
        elif kind == "features":
            _object(value, field, ("kind", "n_features", "active", "input"))
            for key in ("n_features", "active"):
                _integer(value[key], f"{field}.{key}", 1)
                if layout["kind"] != "features" or layout[key] != value[key]:
                    _fail(f"{field}.{key}", f"{value[key]}, but the values are laid out as {_layout(layout)}")
            inner = value["input"]
            inner_kind = inner.get("kind") if isinstance(inner, dict) else None
            if inner_kind == "discrete":
                _Meta._discrete(inner, f"{field}.input")
            elif inner_kind == "box":
                _Meta._box(inner, f"{field}.input")
            elif inner_kind == "other":
                _object(inner, f"{field}.input", ("kind",))
            else:
                _fail(f"{field}.input", f"expected a discrete, box or other form, found {_shown(inner)}")
        else:
            _fail(field, f"expected a discrete, box or features form, found {_shown(value)}")

    @staticmethod
    def _discrete(value: dict[str, Any], field: str) -> None:
        _object(value, field, ("kind", "start", "n"))
        _integer(value["start"], f"{field}.start", -(2**63))
        _integer(value["n"], f"{field}.n", 1)

    @staticmethod
    def _box(value: dict[str, Any], field: str) -> int:
        """The number of numbers of a ``box`` form."""
        _object(value, field, ("kind", "shape"), ("clip",))
        dims = 1
        for i, d in enumerate(_list(value["shape"], f"{field}.shape")):
            dims *= _integer(d, f"{field}.shape[{i}]", 1)
        if "clip" in value:
            clip = _list(value["clip"], f"{field}.clip")
            if len(clip) != 2:
                _fail(f"{field}.clip", f"expected [low, high], found {_shown(clip)}")
            low, high = (_list(b, f"{field}.clip[{j}]") for j, b in enumerate(clip))
            for j, bound in enumerate((low, high)):
                if len(bound) != dims:
                    _fail(f"{field}.clip[{j}]", f"expected {dims} numbers, found {len(bound)}")
                for i, x in enumerate(bound):
                    _number(x, f"{field}.clip[{j}][{i}]")
            for i, (lo, hi) in enumerate(zip(low, high)):
                if lo > hi:
                    _fail(f"{field}.clip", f"dimension {i} has low {lo} above high {hi}")
        return dims

    @staticmethod
    def _set(value: Any, field: str, space: _core.ActionSpace) -> _core.ActionSet:
        try:
            return _core.ActionSet.from_json(_string(value, field), space)
        except ValueError as e:
            _fail(field, str(e).removeprefix("text: "))

    @staticmethod
    def _diagnostics(value: Any, n: int) -> None:
        """The diagnostics: an object whose keys that this package reads are
        of their shapes (others, which a later library may add, are kept as
        they are)."""
        field = "diagnostics"
        if not isinstance(value, dict):
            _fail(field, f"expected an object, found {_shown(value)}")
        d = value
        for key in ("episodes", "steps", "terminated"):
            if key in d:
                _integer(d[key], f"{field}.{key}")
        if "terminated" in d and "episodes" in d and d["terminated"] > d["episodes"]:
            _fail(f"{field}.terminated", f"{d['terminated']} of {d['episodes']} episodes")
        if "terminates" in d and not isinstance(d["terminates"], bool):
            _fail(f"{field}.terminates", f"expected true or false, found {_shown(d['terminates'])}")
        last = 0
        for i, block in enumerate(_list(d.get("curve", []), f"{field}.curve")):
            at = f"{field}.curve[{i}]"
            _object(block, at, _BLOCK_KEYS)
            episode = _integer(block["episode"], f"{at}.episode", last + 1)
            last = episode
            _number(block["mean_return"], f"{at}.mean_return")
            _number(block["mean_steps"], f"{at}.mean_steps", 0.0)
            _number(block["terminated"], f"{at}.terminated", 0.0, 1.0)
        if "coverage" in d:
            at = f"{field}.coverage"
            c = _object(d["coverage"], at, _COVERAGE_KEYS)
            points = _integer(c["points"], f"{at}.points")
            for key in ("untried_greedy", "rarely_visited"):
                if _integer(c[key], f"{at}.{key}") > points:
                    _fail(f"{at}.{key}", f"{c[key]} of {points} points")
            seen = set()
            for a in _list(c["untried_only"], f"{at}.untried_only"):
                if isinstance(a, bool) or not isinstance(a, int) or not 0 <= a < n or a in seen:
                    _fail(f"{at}.untried_only", f"expected distinct actions of the space of {n}, found {_shown(a)}")
                seen.add(a)
        if d.get("terminated_return") is not None:
            _number(d["terminated_return"], f"{field}.terminated_return")
        # The parts below are checked key by key, each key optional.
        if d.get("collapse") is not None:
            at = f"{field}.collapse"
            c = _object(d["collapse"], at, (), _COLLAPSE_KEYS)
            if "window" in c:
                _integer(c["window"], f"{at}.window", 2)
            for key in ("first_return", "best_return", "last_return"):
                if key in c:
                    _number(c[key], f"{at}.{key}")
            for key in ("best_episodes", "last_episodes"):
                if key not in c:
                    continue
                span = _list(c[key], f"{at}.{key}")
                if len(span) != 2:
                    _fail(f"{at}.{key}", f"expected [first, last] episodes, found {_shown(span)}")
                _integer(span[1], f"{at}.{key}[1]", _integer(span[0], f"{at}.{key}[0]", 1))
        for key, keys in (("rollouts", _ROLLOUTS_KEYS), ("ties", _TIES_KEYS)):
            if key in d:
                at = f"{field}.{key}"
                part = _object(d[key], at, (), keys)
                for name in (k for k in keys if k in part):
                    if name == "tie_only":
                        for i, a in enumerate(_list(part[name], f"{at}.{name}")):
                            if _integer(a, f"{at}.{name}[{i}]") >= n:
                                _fail(f"{at}.{name}[{i}]", f"action {a} of {n}")
                    elif name in ("episodes", "terminated", "max_steps", "points", "tied"):
                        _integer(part[name], f"{at}.{name}")
                    else:
                        _number(part[name], f"{at}.{name}", -math.inf if name == "mean_return" else 0.0)
                total, counted = keys[:2]
                if total in part and counted in part and part[counted] > part[total]:
                    _fail(f"{at}.{counted}", f"{part[counted]} of {part[total]} {total}")
        for i, w in enumerate(_list(d.get("warnings", []), f"{field}.warnings")):
            _string(w, f"{field}.warnings[{i}]")


def _unpickle(cls: Any, data: bytes, features: Optional[Callable[[Any], Any]]) -> Any:
    """A pickled solution or agent, from its saved file's bytes."""
    return cls._from_bytes(data, f"pickled {cls.__name__}", features)


def _npz(values: _core.Values, text: str) -> bytes:
    """The ``.npz`` of saved values: ``values`` as ``q`` (flat
    little-endian ``float32``) and the metadata ``text`` (JSON) as
    ``meta``, as :func:`_read_npz` reads them."""
    q = np.frombuffer(values.q_bytes(), dtype="<f4")
    buffer = io.BytesIO()
    np.savez(buffer, q=q, meta=np.asarray(text))
    return buffer.getvalue()


class _Kind(NamedTuple):
    """A kind of saved values that :func:`_read_npz` reads: its ``format``
    and ``version``, its names in messages (``auxiliary solution``, and
    ``solution`` for short), and the
    check of its metadata (every field but ``format`` and ``version``),
    which raises :class:`_Bad` and gives what the metadata builds (with
    the ``actions`` of the values' columns)."""

    format: str
    version: int
    noun: str
    short: str
    check: Callable[[dict[str, Any]], Any]


def _layout(layout: dict[str, Any]) -> str:
    """A layout, for a message: ``a table of 6 states``."""
    if layout["kind"] == "table":
        return f"a table of {layout['n_states']} states"
    if layout["kind"] == "features":
        return f"{layout['n_features']} features, {layout['active']} active"
    return f"tiles over {len(layout['low'])} numbers"


def _finite(text: str) -> float:
    """A JSON number, refused if it is out of the range of a float."""
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"the number {text[:40]} is out of range")
    return x


def _constant(text: str) -> NoReturn:
    raise ValueError(f"{text} is not a JSON number")


def _directory(data: bytes) -> tuple[int, int]:
    """The number of entries and the size of the zip's central directory,
    found where :mod:`zipfile` finds them (the end record, at the end or
    before a comment of at most 64 KiB, and the zip64 end record before
    it), so that they are checked before :mod:`zipfile` reads the
    directory."""
    end = len(data) - 22
    if not (end >= 0 and data[end:end + 4] == b"PK\x05\x06" and data[-2:] == b"\x00\x00"):
        end = data.rfind(b"PK\x05\x06", max(len(data) - (1 << 16) - 22, 0))
        if end < 0 or len(data) - end < 22:
            raise ValueError("not a zip file")
    entries, size = struct.unpack("<10xHL6x", data[end:end + 22])
    locator = end - 20
    if locator >= 0 and data[locator:locator + 4] == b"PK\x06\x07":
        record = locator - 56
        if record >= 0 and data[record:record + 4] == b"PK\x06\x06":
            entries, size = struct.unpack("<32xQQ8x", data[record:record + 56])
    return entries, size


def _npy_header(member: Any, size: int, what: str) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """The shape, order and dtype of an ``.npy`` member of ``size`` bytes
    (read from its stream, at most :data:`_NPY_HEADER` bytes of header), and
    the bytes of data the member holds after them."""
    magic = member.read(8)
    if len(magic) != 8 or magic[:6] != b"\x93NUMPY" or magic[6] not in (1, 2):
        raise ValueError(f"{what}: not a numpy array of format 1 or 2")
    width = 2 if magic[6] == 1 else 4
    length = int.from_bytes(member.read(width), "little")
    if length > _NPY_HEADER:
        raise ValueError(f"{what}: a header of {length} bytes, over numpy's limit of {_NPY_HEADER}")
    header = member.read(length)
    if len(header) != length:
        raise ValueError(f"{what}: the header is cut short")
    fp = io.BytesIO(magic + length.to_bytes(width, "little") + header)
    version = np.lib.format.read_magic(fp)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = read(fp)
    return shape, fortran, dtype, size - (8 + width + length)


def _read_exactly(member: Any, n: int, what: str) -> bytes:
    """``n`` bytes of a member's stream, read no further than ``n + 1``."""
    data = member.read(n + 1)
    if len(data) != n:
        raise ValueError(f"{what}: {len(data)} bytes of data where the header gives {n}")
    return data


def _read_npz(data: bytes, name: str, kind: Optional[_Kind] = None) -> tuple[dict[str, Any], Any, bytes, int]:
    """The metadata (parsed JSON, every field checked), what it builds, the
    values' member and where in it the values begin, of the saved solution
    ``name`` held in ``data``, every
    size checked before it is read: the zip's directory, each member's
    declared size against the limit for a saved solution (a member is read
    no further than that size), the metadata's header against its member's
    size, and the values' header against the number of values the layout
    holds. Any failure is one ``ValueError`` naming the file. ``kind`` is
    what is read: a saved auxiliary solution by default."""
    kind = _SOLUTION if kind is None else kind
    ours = False
    try:
        entries, size = _directory(data)
        if entries != len(_MEMBERS) or size > _DIRECTORY:
            raise ValueError(f"a zip of {entries} entries ({size} bytes of directory); a saved {kind.short} has "
                             f"{len(_MEMBERS)}, {' and '.join(_MEMBERS)}")
        with zipfile.ZipFile(io.BytesIO(data)) as npz:
            infos = npz.infolist()
            if sorted(i.filename for i in infos) != list(_MEMBERS):
                raise ValueError(f"members {sorted(i.filename for i in infos)}, not {' and '.join(_MEMBERS)}")
            for info in infos:
                if info.flag_bits & 1:
                    raise ValueError(f"{info.filename}: encrypted")
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise ValueError(f"{info.filename}: compressed with method {info.compress_type}")
            if sum(i.file_size for i in infos) > _core.SOLUTION_LIMIT:
                raise ValueError(f"{sum(i.file_size for i in infos)} bytes when decompressed, over the limit of "
                                 f"{_core.SOLUTION_LIMIT} bytes for a saved {kind.short}")
            info = npz.getinfo("meta.npy")
            with npz.open(info) as member:
                shape, _, dtype, left = _npy_header(member, info.file_size, "meta")
                if shape != () or dtype.kind != "U" or dtype.byteorder not in ("<", "=") or left != dtype.itemsize:
                    raise ValueError(f"meta: expected one string, found {dtype} of shape {shape} in {left} bytes")
                text = _read_exactly(member, left, "meta").decode("utf-32-le").rstrip("\x00")
            try:
                meta = json.loads(text, parse_float=_finite, parse_constant=_constant)
            except RecursionError:
                raise ValueError(f"meta: nested too deeply to be a {kind.short}'s metadata") from None
            except ValueError as e:
                raise ValueError(f"meta: not JSON ({e})") from None
            del text
            if not isinstance(meta, dict) or meta.get("format") != kind.format:
                raise ValueError(f"no {kind.format!r} format")
            version = meta.get("version")
            if isinstance(version, bool) or version != kind.version:
                raise _Version(version)
            ours = True
            parts = kind.check(meta)
            k = len(parts.actions)
            wanted = _core.Values.size_of(meta["layout"], k)
            info = npz.getinfo("q.npy")
            with npz.open(info) as member:
                q_shape, fortran, dtype, left = _npy_header(member, info.file_size, "q")
            if dtype != np.dtype("<f4") or len(q_shape) != 1 or fortran:
                raise _Damaged(f"q: expected a flat float32 array, found {dtype} of shape {q_shape}")
            if q_shape != (wanted,) or left != 4 * wanted:
                raise _Damaged(f"q: expected {wanted // k} x {k} float32 values ({4 * wanted} bytes) for the "
                               f"layout, found shape {q_shape} in {left} bytes")
            # The member whole, header and values, in one read (one copy).
            with npz.open(info) as member:
                q = _read_exactly(member, info.file_size, "q")
            offset = info.file_size - left
    except _Version as e:
        raise ValueError(f"{name}: format version {e.version!r}; this package reads {kind.version}") from None
    except _Bad as e:
        raise ValueError(f"{name}: meta{'.' + e.field if e.field else ''}: {e.message}") from None
    except _Damaged as e:
        raise ValueError(f"{name}: damaged {kind.noun} ({e})") from None
    except RecursionError:
        raise ValueError(f"{name}: not a saved {kind.noun} (nested too deeply)") from None
    except (ValueError, zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, struct.error,
            NotImplementedError, RuntimeError, OverflowError, KeyError, IndexError, TypeError, SyntaxError) as e:
        what = f"damaged {kind.noun}" if ours else f"not a saved {kind.noun}"
        raise ValueError(f"{name}: {what} ({e})") from None
    return meta, parts, q, offset


#: What :meth:`AuxiliarySolution.load` reads.
_SOLUTION = _Kind(FORMAT, VERSION, "auxiliary solution", "solution", lambda meta: _Meta(meta).check())


class _Damaged(Exception):
    """A saved solution whose values do not fit its metadata."""


class _Version(Exception):
    """A saved solution of another format version."""

    def __init__(self, version: Any) -> None:
        super().__init__(version)
        self.version = version
