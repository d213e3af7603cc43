"""Shared fixtures: the repository, the shipped maps and the `atx` binary."""

from __future__ import annotations

import contextlib
import os
import pathlib
import re
import subprocess
import warnings

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(scope="session")
def atx() -> pathlib.Path:
    """The release `atx` binary (ATX_BIN, else target/release/atx, built if missing)."""
    path = pathlib.Path(os.environ.get("ATX_BIN", REPO / "target" / "release" / "atx"))
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "atx"], cwd=REPO, check=True)
    return path


def load_example(file: str, name: str):
    """A script of python/examples imported as a module named ``name``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, REPO / "python" / "examples" / file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_atx(atx: pathlib.Path, *args: str) -> str:
    out = subprocess.run([str(atx), "-q", *args], cwd=REPO, check=True, capture_output=True, text=True)
    return out.stdout


@contextlib.contextmanager
def expected_warnings(*patterns: str):
    """Runs a block that is expected to raise TransferWarnings: each of
    ``patterns`` (a regular expression) must match one of them, and every
    warning raised must match one of the patterns, so that an expected
    warning is asserted rather than printed, and an unexpected one fails.
    Yields the list of caught warnings."""
    import action_transfer as at

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught
    messages = [str(w.message) for w in caught]
    for w in caught:
        assert issubclass(w.category, at.TransferWarning), f"{w.category.__name__}: {w.message}"
    for pattern in patterns:
        assert any(re.search(pattern, m) for m in messages), f"no warning matched {pattern!r}: {messages}"
    for m in messages:
        assert any(re.search(p, m) for p in patterns), f"unexpected warning: {m}"
