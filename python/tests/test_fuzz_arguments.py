"""A seeded fuzz of the Python-facing conversion: random values of every
kind (wrong types, NaN, infinities, huge and negative integers, numpy
scalars) for random keyword arguments of ``learn`` and ``transfer``, on a
built-in world and on a Python environment. Every call either runs or
raises ``ValueError`` / ``TypeError`` (a bad argument, named first); never
another exception, a crash of the interpreter, or a hang (a callback bounds
every run that is accepted)."""

import inspect
import math
import os
import random
import warnings

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at

from test_callback import Corridor

VALUES = [
    None, True, False, 0, 1, 2, -1, 7, 2**31, 2**63, 2**64, 2**70, -(2**63),
    0.0, 0.05, 0.5, 0.99, 1.0, 1.5, -0.1, 1e-300, 1e25, 1e308,
    math.nan, math.inf, -math.inf,
    "1", "", "rtp", "exact", [], [1, 2], (1.0,), (0.0, 1.0), (1.0, 0.0), (math.nan, 1.0),
    np.int64(3), np.int8(-1), np.float32(0.25), np.float64(math.nan), np.bool_(True), object(),
]

# Calls per function and environment; AT_FUZZ_TRIALS=100000 (with
# AT_FUZZ_SEED) for a long run.
TRIALS = int(os.environ.get("AT_FUZZ_TRIALS", "400"))
SEED = int(os.environ.get("AT_FUZZ_SEED", "20261217"))

# Arguments not fuzzed: the environment itself, and the two that bound and
# watch the run.
FIXED = {"env", "callback", "progress_bar"}


def stop_soon(stats):
    return stats["steps"] < 3_000


def keywords(function):
    return [n for n in inspect.signature(function).parameters if n not in FIXED]


def allowed(error):
    if isinstance(error, (ValueError, TypeError)):
        return True
    # transfer stopped by the callback.
    return isinstance(error, RuntimeError) and str(error).startswith("callback:")


def fuzz(call, names, rng, trials):
    for _ in range(trials):
        chosen = rng.sample(names, rng.choice([1, 2]))
        mutation = {n: rng.choice(VALUES) for n in chosen}
        # Runs this short learn little, and may say so: a warning is allowed
        # only as a TransferWarning with a message, and is not printed.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                call(**mutation)
            except Exception as error:  # noqa: BLE001 - the point is to see which
                assert allowed(error), f"{mutation!r} raised {type(error).__name__}: {error}"
        for w in caught:
            assert issubclass(w.category, at.TransferWarning) and str(w.message), (mutation, w)


@pytest.mark.parametrize("builtin", [True, False])
def test_random_arguments_run_or_are_refused_by_name(builtin):
    rng = random.Random(SEED + builtin)
    if builtin:
        env = gym.make("action_transfer/GridWorld-v0")
        base_learn = {"episodes": 40, "checkpoint_every": 20}
        base_transfer = {"episodes": 40}
    else:
        env = gym.wrappers.TimeLimit(Corridor(), 50)
        base_learn = {"episodes": 20, "checkpoint_every": 10, "eval_episodes": 2}
        base_transfer = {"episodes": 20}

    def learn(**mutation):
        kwargs = {**base_learn, **mutation}
        if "total_timesteps" in mutation and "episodes" not in mutation:
            del kwargs["episodes"]  # a step budget instead of the base's episodes
        return at.learn(env, callback=stop_soon, **kwargs)

    def transfer(**mutation):
        return at.transfer(env, callback=stop_soon, **{**base_transfer, **mutation})

    fuzz(learn, keywords(at.learn), rng, TRIALS)
    fuzz(transfer, keywords(at.transfer), rng, TRIALS)
