"""Shared fixtures: the repository, the shipped maps and the `atx` binary."""

from __future__ import annotations

import os
import pathlib
import subprocess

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


def run_atx(atx: pathlib.Path, *args: str) -> str:
    out = subprocess.run([str(atx), "-q", *args], cwd=REPO, check=True, capture_output=True, text=True)
    return out.stdout
