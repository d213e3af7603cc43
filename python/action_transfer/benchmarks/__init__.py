"""Benchmark studies: action transfer on MiniGrid and on MiniHack with the
full NetHack keyboard, each a command that writes its results directory.

    python -m action_transfer.benchmarks minigrid --out docs/benchmarks/minigrid
    python -m action_transfer.benchmarks minihack --out docs/benchmarks/minihack
    python -m action_transfer.benchmarks minigrid --quick --out /tmp/quick

The benchmarks' packages are an optional extra of the package
(``pip install "action-transfer[benchmarks]"``): minigrid, minihack and nle,
with matplotlib for the picture. See ``_study`` for the protocol every
study follows.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, Optional, Sequence

from ._study import Study, Task, run

__all__ = ["STUDIES", "Study", "Task", "main", "run"]


def _minigrid(quick: bool) -> list[tuple[str, Study]]:
    from . import minigrid

    return [("", minigrid.study(quick))]


def _minihack(quick: bool) -> list[tuple[str, Study]]:
    from . import minihack

    return [("navigation", minihack.navigation(quick)), ("skills", minihack.skills(quick))]


#: The known benchmarks: name -> a function of ``quick`` giving its studies,
#: each with the subdirectory of the results directory it is written to.
STUDIES: dict[str, Callable[[bool], list[tuple[str, Study]]]] = {"minigrid": _minigrid, "minihack": _minihack}


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m action_transfer.benchmarks NAME [--quick] [--out DIR]
    [--jobs N]``: runs the study NAME into DIR (default
    ``benchmarks/NAME``, or ``benchmarks/NAME-quick`` with ``--quick``).
    Returns the exit status: 0, or 2 for bad arguments (one line on
    stderr)."""
    parser = argparse.ArgumentParser(prog="python -m action_transfer.benchmarks",
                                     description="Run a benchmark study of action transfer.")
    parser.add_argument("study", help=f"the study: {', '.join(STUDIES)}")
    parser.add_argument("--quick", action="store_true", help="a small form that runs in about a minute")
    parser.add_argument("--out", help="the results directory (a rerun resumes it)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    args = parser.parse_args(argv)
    if args.study not in STUDIES:
        print(f"python -m action_transfer.benchmarks: unknown study {args.study!r}; the known ones are "
              f"{', '.join(STUDIES)}", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"python -m action_transfer.benchmarks: --jobs: must be at least 1, found {args.jobs}", file=sys.stderr)
        return 2
    out = args.out or f"benchmarks/{args.study}{'-quick' if args.quick else ''}"
    try:
        studies = STUDIES[args.study](args.quick)
    except ImportError as e:
        print(f"python -m action_transfer.benchmarks: {e}", file=sys.stderr)
        return 2
    for sub, study in studies:
        directory = os.path.join(out, sub) if sub else out
        run(study, directory, jobs=args.jobs)
        print(f"{study.name}: results in {os.path.join(directory, 'REPORT.md')}")
    return 0
