"""Value iteration on an open grid-world map: `atx solve` against
scipy.sparse value iteration, each as a whole process, back to back.

The map is the benches' open map (`size` x `size` empty cells, the goal a
third of the way in, on both axes). The scipy solver is the textbook one a
user would write: the 164-action grid world as a sparse `(S * A) x S`
transition matrix, and synchronous sweeps `V <- max_a (R + gamma P V)`
until the largest change is below the tolerance (the same stopping rule
and tolerance as `atx solve`). Both report the average optimal value, which
must agree.

    python python/benchmarks/value_iteration.py [--size 100] [--repeat 5] [--tolerance 1e-10]

Needs numpy and scipy (e.g. `python -m venv /tmp/venv && /tmp/venv/bin/pip
install numpy scipy`) and a release build of `atx` (`ATX_BIN`, default
`target/release/atx`). `--scipy-only MAP` runs the scipy solve alone (what
the comparison times as a process).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import resource
import subprocess
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[2]

P_VALUES = [round(0.5 + i * 0.01, 6) for i in range(41)]
STEPS = [(-1, 0), (1, 0), (0, 1), (0, -1)]  # N, S, E, W (row 0 is north)
PERPENDICULAR = [(2, 3), (2, 3), (0, 1), (0, 1)]
GAMMA = 0.95


def open_map(size: int) -> str:
    goal = size // 3
    return "".join(
        "".join("G" if (r, c) == (goal, goal) else "." for c in range(size)) + "\n" for r in range(size)
    )


def scipy_solve(text: str, tolerance: float) -> tuple[float, int, float]:
    """Builds the MDP of a map of `.` and `G` and solves it: (average value,
    sweeps, seconds in the sweeps)."""
    import numpy as np
    import scipy.sparse as sp

    rows = [line for line in text.splitlines() if line]
    h, w = len(rows), len(rows[0])
    cells = [(r, c) for r in range(h) for c in range(w) if rows[r][c] != "#"]
    index = {cell: i for i, cell in enumerate(cells)}
    n, m = len(cells), 4 * len(P_VALUES)
    # Successor of each state under each outcome (N, S, E, W, STAY).
    succ = np.empty((n, 5), dtype=np.int64)
    for i, (r, c) in enumerate(cells):
        for o, (dr, dc) in enumerate(STEPS):
            succ[i, o] = index.get((r + dr, c + dc), i)
        succ[i, 4] = i
    # Outcome probabilities of each action: t[a, o].
    t = np.zeros((m, 5))
    reward = np.zeros(m)
    for d in range(4):
        for k, p in enumerate(P_VALUES):
            a = d * len(P_VALUES) + k
            t[a, d] = p
            for side in PERPENDICULAR[d]:
                t[a, side] = (p - 0.5) / 8
            t[a, 4] = (9 - 10 * p) / 8
            reward[a] = -p * p
    goal = np.array([rows[r][c] == "G" for r, c in cells])
    # Rows (s, a) of P, five entries each (duplicates are summed by scipy).
    row_ids = np.repeat(np.arange(n * m), 5)
    cols = np.repeat(succ[:, None, :], m, axis=1).reshape(-1)
    probs = np.tile(t.reshape(-1), n)
    R = np.tile(reward, n).reshape(n, m)
    # The goal is absorbing with reward 0.5.
    goal_rows = np.repeat(goal, m * 5)
    cols = np.where(goal_rows, np.repeat(np.arange(n), m * 5), cols)
    probs = np.where(goal_rows, 0.2, probs)
    R[goal] = 0.5
    P = sp.csr_matrix((probs, (row_ids, cols)), shape=(n * m, n))
    P.sum_duplicates()
    R = R.reshape(-1)
    v = np.zeros(n)
    sweeps = 0
    t0 = time.perf_counter()
    while True:
        q = R + GAMMA * (P @ v)
        new = q.reshape(n, m).max(axis=1)
        sweeps += 1
        change = np.abs(new - v).max()
        v = new
        if change < tolerance:
            break
    return float(v.mean()), sweeps, time.perf_counter() - t0


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd: list[str]) -> tuple[float, float, str]:
    c0, t0 = children_cpu(), time.perf_counter()
    out = subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True).stdout
    return time.perf_counter() - t0, children_cpu() - c0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tolerance", type=float, default=1e-10)
    ap.add_argument("--scipy-only", metavar="MAP")
    args = ap.parse_args()
    if args.scipy_only:
        text = pathlib.Path(args.scipy_only).read_text()
        avg, sweeps, seconds = scipy_solve(text, args.tolerance)
        print(f"average {avg:.10f} sweeps {sweeps} solve {seconds:.3f} s")
        return
    atx = os.environ.get("ATX_BIN", str(REPO / "target" / "release" / "atx"))
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / f"open{args.size}.txt"
        path.write_text(open_map(args.size))
        print(f"{args.size}x{args.size} open map, tolerance {args.tolerance:g}, {args.repeat} alternating repetitions")
        ratios = []
        for _ in range(args.repeat):
            aw, ac, out = timed([atx, "solve", str(path), "--tolerance", str(args.tolerance)])
            atx_avg = float(re.search(r"average optimal state value: (\S+)", out).group(1))
            atx_sweeps = int(re.search(r"value iteration: (\d+) sweeps", out).group(1))
            sw, sc, out = timed([sys.executable, __file__, "--scipy-only", str(path), "--tolerance", str(args.tolerance)])
            found = re.search(r"average (\S+) sweeps (\d+) solve (\S+) s", out)
            sp_avg, sp_sweeps, sp_solve = float(found.group(1)), int(found.group(2)), float(found.group(3))
            if abs(sp_avg - atx_avg) > 1e-4:
                raise SystemExit(f"the solvers disagree: atx {atx_avg}, scipy {sp_avg}")
            ratios.append(sw / aw)
            print(
                f"  atx solve: {aw:6.3f} s wall {ac:6.3f} s CPU ({atx_sweeps} Gauss-Seidel sweeps) | "
                f"scipy: {sw:6.3f} s wall {sc:6.3f} s CPU (sweeps alone {sp_solve:.3f} s, {sp_sweeps} sweeps) | "
                f"scipy / atx = {sw / aw:5.1f}x wall"
            )
        print(f"scipy / atx wall: {min(ratios):.1f}x - {max(ratios):.1f}x")


if __name__ == "__main__":
    main()
