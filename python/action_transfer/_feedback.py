"""Budgets and feedback for long runs: the progress bar and the callback.

The Rust core calls one hook, about every 0.1 s while a run goes, with a
dict of statistics (``steps``, ``episodes``, ``elapsed``, ``run``); the hook
updates the progress bar, calls the user's callback, and answers whether to
go on (``False`` only when the callback returned ``False``).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Optional

import numpy as np

from . import _checks


def budget(episodes: Any, total_timesteps: Any, default: Optional[int]) -> tuple[int, Optional[int]]:
    """``(episodes, total_timesteps)`` checked: at most one of them given;
    with neither, ``default`` episodes, or a ``ValueError`` when there is no
    default (a Python environment, whose episode length is unknown)."""
    if episodes is not None and total_timesteps is not None:
        raise ValueError(
            "episodes, total_timesteps: give one budget, not both "
            f"(found episodes={episodes!r} and total_timesteps={total_timesteps!r})"
        )
    if total_timesteps is not None:
        return 1, _checks.count("total_timesteps", total_timesteps)
    if episodes is not None:
        return _checks.count("episodes", episodes), None
    if default is None:
        raise ValueError(
            "episodes, total_timesteps: give one for a Python environment "
            "(episodes=N episodes, or total_timesteps=N environment steps)"
        )
    return default, None


class _Line:
    """A plain progress line on stderr, rewritten with a carriage return."""

    def __init__(self, total: int, unit: str, desc: str) -> None:
        self.total, self.unit, self.desc = total, unit, desc
        self.width = 0

    def show(self, done: int, elapsed: float, steps: int) -> None:
        fraction = min(done / self.total, 1.0) if self.total else 0.0
        filled = int(fraction * 20)
        rate = steps / elapsed if elapsed > 0 else 0.0
        text = (
            f"{self.desc}: {fraction:4.0%}|{'#' * filled}{' ' * (20 - filled)}| "
            f"{done}/{self.total} {self.unit} [{elapsed:.1f}s, {rate:,.0f} steps/s]"
        )
        pad = " " * max(self.width - len(text), 0)
        self.width = len(text)
        sys.stderr.write("\r" + text + pad)
        sys.stderr.flush()

    def close(self) -> None:
        sys.stderr.write("\n")
        sys.stderr.flush()


class _Tqdm:
    """The same line drawn by tqdm, when it is installed."""

    def __init__(self, tqdm: Any, total: int, unit: str, desc: str) -> None:
        self.bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True)

    def show(self, done: int, elapsed: float, steps: int) -> None:
        self.bar.update(max(min(done, self.bar.total) - self.bar.n, 0))

    def close(self) -> None:
        self.bar.close()


class Feedback:
    """The hook given to the core (``hook``), and the bar's last update
    (``close``), for one call of ``transfer`` or ``learn``.

    The bar counts steps against ``runs * total_timesteps`` when the budget
    is in steps, else episodes against ``runs * episodes``.
    """

    def __init__(
        self,
        progress_bar: Any,
        callback: Optional[Callable[[dict[str, Any]], Any]],
        episodes: int,
        total_timesteps: Optional[int],
        runs: int,
        desc: str,
    ) -> None:
        _checks.flag("progress_bar", progress_bar)
        if callback is not None and not callable(callback):
            raise ValueError(f"callback: expected a callable or None, found {callback!r}")
        self.callback = callback
        self.in_steps = total_timesteps is not None
        self.bar: Any = None
        if progress_bar:
            total = runs * (total_timesteps if total_timesteps is not None else episodes)
            unit = "steps" if self.in_steps else "episodes"
            try:
                from tqdm import tqdm
            except ImportError:
                self.bar = _Line(total, unit, desc)
            else:
                self.bar = _Tqdm(tqdm, total, unit, desc)
        self.start = time.perf_counter()
        self.steps = 0

    @property
    def hook(self) -> Optional[Callable[[dict[str, Any]], bool]]:
        """What the core calls, or None when there is nothing to report to
        (then the run is exactly the one without feedback)."""
        if self.bar is None and self.callback is None:
            return None
        return self._hook

    def _show(self, steps: int, episodes: int) -> None:
        if self.bar is not None:
            self.steps = steps
            done = steps if self.in_steps else episodes
            self.bar.show(done, time.perf_counter() - self.start, steps)

    def _hook(self, stats: dict[str, Any]) -> bool:
        self._show(stats["steps"], stats["episodes"])
        if self.callback is None:
            return True
        answer = self.callback(stats)
        # Stable-Baselines3's convention: False stops, None or True go on.
        return not (answer is False or (isinstance(answer, np.bool_) and not answer))

    def close(self, steps: Optional[int] = None, episodes: Optional[int] = None) -> None:
        """Draws the bar's last state (with the run's totals, when known: the
        steps, or the episodes, it counts) and ends its line."""
        if self.bar is None:
            return
        if (steps if self.in_steps else episodes) is not None:
            self._show(self.steps if steps is None else steps, 0 if episodes is None else episodes)
        self.bar.close()
