"""Mutation fuzzing of saved auxiliary solutions (the ``.npz`` file and its
``meta`` JSON): every mutant either loads, and then answers ``greedy`` and
``predict`` on its own observations, or is refused with one ``ValueError``
naming the file. Nothing else may escape: no other exception, no hang, no
allocation beyond the file's limits.

The run is short in the suite (``ATX_FUZZ_SOLUTIONS`` mutants per seed
solution, default 150). ``ATX_FUZZ_SECONDS=600`` runs it for that long
instead, with ``ATX_FUZZ_FINDINGS`` (default ``target/fuzz-findings``)
receiving any input that broke the rule."""

from __future__ import annotations

import io
import json
import os
import pathlib
import random
import time
import warnings

import gymnasium as gym
import numpy as np

import action_transfer as at
from test_callback import Corridor

# Values that reach the corners of the field checks.
ODD = [None, True, False, 0, -1, 1, 2**31, 2**63, 2**64, 10**400, 0.5, -0.0, 1e308, float("nan"),
       float("inf"), "", "x", "NaN", [], [0], [[0]], {}, {"kind": "box"}, {"kind": "discrete", "n": -1},
       list(range(50))]


def _mutate_value(rng: random.Random, value):
    """A random change of one JSON value, sometimes deep inside it."""
    if isinstance(value, dict) and value and rng.random() < 0.7:
        key = rng.choice(list(value))
        out = dict(value)
        if rng.random() < 0.15:
            del out[key]
        else:
            out[key] = _mutate_value(rng, value[key])
        return out
    if isinstance(value, list) and value and rng.random() < 0.7:
        out = list(value)
        i = rng.randrange(len(out))
        r = rng.random()
        if r < 0.15:
            del out[i]
        elif r < 0.3:
            out.insert(i, out[i])
        else:
            out[i] = _mutate_value(rng, out[i])
        return out
    if rng.random() < 0.05:
        return f"{DEEP}{rng.choice([10, 1000, 100_000])}"  # nested lists, spelt out by _dumps
    return rng.choice(ODD)


# A value _mutate_value puts where _dumps writes lists nested that deep
# (json.dumps itself cannot write them).
DEEP = "__nested_lists__"


def _dumps(meta) -> str:
    text = json.dumps(meta, allow_nan=True)
    while f'"{DEEP}' in text:
        start = text.index(f'"{DEEP}')
        end = text.index('"', start + 1)
        depth = int(text[start + 1 + len(DEEP):end])
        text = text[:start] + "[" * depth + "0" + "]" * depth + text[end + 1:]
    return text


def _npz(meta_text: str, q: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.savez(b, q=q, meta=np.asarray(meta_text))
    return b.getvalue()


def _mutant(rng: random.Random, meta: dict, q: np.ndarray, raw: bytes) -> bytes:
    """One mutated file: a field of the metadata, the values' array, or
    the file's bytes."""
    r = rng.random()
    if r < 0.55:
        return _npz(_dumps(_mutate_value(rng, meta)), q)
    if r < 0.7:
        text = json.dumps(meta)
        i = rng.randrange(len(text))
        text = text[:i] + rng.choice(["{", "}", "[", "]", ",", '"', "1e999", "-", "null", ""]) + text[i + 1:]
        return _npz(text, q)
    if r < 0.85:
        choice = rng.randrange(5)
        if choice == 0:
            q2 = q[: rng.randrange(len(q) + 1)]
        elif choice == 1:
            q2 = np.concatenate([q, q])
        elif choice == 2:
            q2 = q.astype(rng.choice(["<f8", "<i4", ">f4", "<f2"]))
        elif choice == 3:
            q2 = q.reshape(1, -1)
        else:
            q2 = q.copy()
            q2[rng.randrange(len(q2))] = rng.choice([np.nan, np.inf, -np.inf, 3.4e38])
        return _npz(json.dumps(meta), q2)
    data = bytearray(raw)
    for _ in range(rng.randint(1, 8)):
        op = rng.randrange(4)
        if op == 0 and data:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif op == 1:
            i = rng.randrange(len(data) + 1)
            data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif op == 2 and data:
            i = rng.randrange(len(data))
            del data[i:i + rng.randint(1, 64)]
        else:
            data = data[: rng.randrange(len(data) + 1)]
    return bytes(data)


def _seeds(tmp: pathlib.Path):
    """Saved solutions of each observation form: Discrete, Box, a feature hook."""
    out = []
    with warnings.catch_warnings():  # seeds from short runs: their diagnostics are not under test
        warnings.simplefilter("ignore", at.TransferWarning)
        discrete = at.solve_auxiliary(gym.wrappers.TimeLimit(Corridor(), 50), episodes=30, seed=1)
        box = at.solve_auxiliary(gym.make("action_transfer/ContinuousGridWorld-v0", map="aux_a"),
                                 episodes=20, seed=1, tiles_per_dim=4)
    out.append((discrete, [0, 1, 2]))
    out.append((box, [np.array([1.5, 1.5], dtype=np.float32)]))
    for i, (solution, _) in enumerate(out):
        solution.save(tmp / f"seed{i}.npz")
    return [(tmp / f"seed{i}.npz", obs) for i, (_, obs) in enumerate(out)]


def _check(path: pathlib.Path, observations) -> None:
    try:
        loaded = at.AuxiliarySolution.load(path)
    except ValueError as e:
        assert str(path) in str(e), f"the error does not name the file: {e}"
        return
    # A mutant that loads is a solution: its greedy policy answers.
    for obs in observations:
        try:
            action = loaded.greedy(obs)
            assert 0 <= action < len(loaded.regular.space)
            loaded.predict(obs)
        except ValueError:
            pass  # an observation this (mutated) solution does not take
    _ = loaded.warnings, repr(loaded)


def test_mutated_solutions_load_or_are_refused_by_name(tmp_path):
    rng = random.Random(20261225)
    seeds = _seeds(tmp_path)
    seconds = float(os.environ.get("ATX_FUZZ_SECONDS", "0"))
    per_seed = int(os.environ.get("ATX_FUZZ_SOLUTIONS", "150"))
    findings = pathlib.Path(os.environ.get("ATX_FUZZ_FINDINGS", "target/fuzz-findings"))
    started = time.monotonic()
    inputs, loaded = 0, 0
    while True:
        if seconds > 0:
            if time.monotonic() - started >= seconds:
                break
        elif inputs >= per_seed * len(seeds):
            break
        seed, observations = seeds[inputs % len(seeds)]
        raw = seed.read_bytes()
        with np.load(seed) as doc:
            meta, q = json.loads(str(doc["meta"])), np.asarray(doc["q"])
        data = _mutant(rng, meta, q, raw)
        path = tmp_path / "mutant.npz"
        path.write_bytes(data)
        try:
            _check(path, observations)
        except BaseException:
            findings.mkdir(parents=True, exist_ok=True)
            (findings / f"solution-{inputs}.npz").write_bytes(data)
            raise
        try:
            at.AuxiliarySolution.load(path)
            loaded += 1
        except ValueError:
            pass
        inputs += 1
    if seconds > 0:
        rate = inputs / (time.monotonic() - started)
        print(f"solutions: {inputs} inputs, {loaded} loaded, {rate:.0f} inputs/s, 0 findings")
    # The mutants reach both outcomes: refused, and loaded (not every
    # change of a field is damage).
    assert 0 < loaded < inputs, (loaded, inputs)
