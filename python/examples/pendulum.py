"""Action transfer and RTP on Gymnasium's Pendulum-v1, an environment
nobody here wrote.

The torque in [-2, 2] is discretised into 41 levels (steps of 0.1) by
``action_transfer.DiscretizedActions``. Tasks differ in gravity ``g``: the
primary task is Gymnasium's default (g = 10), the auxiliary task another
gravity (``--aux-g``, 4 by default). The script

1. learns the auxiliary task (annealed Q-learning over one tiling of
   ``--aux-tiles`` tiles per dimension, the Rust learner stepping the Python
   environment), once plainly (the regular set) and once with RTP's
   perturbed tables inside the run (the RTP set; the learner's own
   experience is the same in both runs, as the library draws the
   perturbations from a stream of their own);
2. learns the primary task ``--runs`` times with each of: the full set (F),
   the regular set (T), the RTP set (R), and a random subset of R's size
   (X, a fresh subset per run);
3. scores each greedy policy every ``--checkpoint-every`` episodes by its
   mean return over 10 evaluation episodes (the same 10 start states for
   every set), and writes the curves (best-so-far, mean and standard error
   over the runs), a table of final values, the sets, and a plot.

    python python/examples/pendulum.py --out docs/pendulum
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time

import gymnasium as gym
import numpy as np

import action_transfer as at


def make(g: float) -> gym.Env:
    """Pendulum-v1 (200-step episodes) with gravity ``g`` and 41 torque levels."""
    return at.DiscretizedActions(gym.make("Pendulum-v1", g=g), levels=41)


def summary(x: np.ndarray) -> tuple[float, float]:
    """Mean and standard error over axis 0."""
    n = x.shape[0]
    return float(x.mean(axis=0)), float(x.std(axis=0, ddof=1) / math.sqrt(n)) if n > 1 else 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=500, help="primary episodes per run")
    ap.add_argument("--checkpoint-every", type=int, default=25)
    ap.add_argument("--aux-g", type=float, default=4.0, help="gravity of the auxiliary task")
    ap.add_argument("--primary-g", type=float, default=10.0)
    ap.add_argument("--aux-episodes", type=int, default=5000)
    ap.add_argument("--aux-tiles", type=int, default=4, help="tiles per dimension of the auxiliary solver's one tiling")
    ap.add_argument("--initial-q", type=float, default=-300.0,
                    help="initial Q of both learners (returns lie in [-1630, 0]; 0 is optimistic and learned far slower)")
    ap.add_argument("--alpha", type=float, default=0.3)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--phi", type=float, default=0.1)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="results/pendulum")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    started = time.time()

    # 1. The auxiliary task: one run gives both sets (the regular set is the
    # RTP run's unperturbed table, so both come from the same experience).
    aux = make(args.aux_g)
    common = dict(episodes=args.aux_episodes, seed=args.seed, gamma=0.99, initial_q=args.initial_q,
                  tiles_per_dim=args.aux_tiles)
    regular = at.transfer(aux, method="regular", **common)
    rtp = at.transfer(aux, method="rtp", phi=args.phi, trials=args.trials, **common)
    for name, s in (("regular", regular), ("rtp", rtp)):
        with open(os.path.join(args.out, f"{name}.json"), "w") as f:
            f.write(s.to_json())
    print(f"auxiliary g={args.aux_g}: regular keeps {len(regular)} of 41 torques, RTP {len(rtp)}", flush=True)

    # 2. The primary task, every set.
    primary = make(args.primary_g)
    evaluation = make(args.primary_g)
    learner = dict(
        episodes=args.episodes,
        checkpoint_every=args.checkpoint_every,
        gamma=0.99,
        initial_q=args.initial_q,
        epsilon=args.epsilon,
        alpha=args.alpha,
        eval_env=evaluation,
        eval_episodes=10,
    )
    space = at.action_space_of(primary)
    curves: dict[str, np.ndarray] = {}
    sizes: dict[str, int] = {}
    episodes = None
    steps = 0
    for name, s in (("F", None), ("T", regular), ("R", rtp)):
        t0 = time.time()
        c = at.learn(primary, s, runs=args.runs, seed=args.seed, **learner)
        curves[name], episodes, sizes[name] = c.best, c.episodes, c.set_size
        steps += c.steps
        print(f"{name}: {c.set_size} actions, final {c.best_mean[-1]:.1f} +- {c.std_error[-1]:.1f} ({time.time() - t0:.0f} s)", flush=True)
    t0 = time.time()
    random_runs = []
    for i in range(args.runs):
        subset = at.ActionSet.random_subset(space, len(rtp), args.seed * 1000 + i)
        c = at.learn(primary, subset, runs=1, seed=args.seed * 1000 + i, **learner)
        random_runs.append(c.best[0])
        steps += c.steps
    curves["X"], sizes["X"] = np.array(random_runs), len(rtp)
    print(f"X: {len(rtp)} random actions, final {summary(curves['X'][:, -1])[0]:.1f} ({time.time() - t0:.0f} s)", flush=True)
    wall = time.time() - started

    # 3. Outputs.
    names = {"F": "full set", "T": "regular transfer", "R": "RTP", "X": "random subset of R's size"}
    with open(os.path.join(args.out, "curves.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode"] + [f"{k}_{m}" for k in curves for m in ("mean", "std_error")])
        for j, e in enumerate(episodes):
            row = [int(e)]
            for k in curves:
                row += list(summary(curves[k][:, j]))
            w.writerow(row)
    table = [
        "| set | actions | final best return (mean ± s.e.) | at episode "
        f"{int(episodes[len(episodes) // 2])} |",
        "|---|---|---|---|",
    ]
    for k in curves:
        m, se = summary(curves[k][:, -1])
        mid, mid_se = summary(curves[k][:, len(episodes) // 2])
        table.append(f"| {k} ({names[k]}) | {sizes[k]} | {m:.1f} ± {se:.1f} | {mid:.1f} ± {mid_se:.1f} |")
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(
            {
                "args": vars(args),
                "sizes": sizes,
                "regular_torques": [p for p in regular.params],
                "rtp_torques": [p for p in rtp.params],
                "final": {k: dict(zip(("mean", "std_error"), summary(curves[k][:, -1]))) for k in curves},
                "primary_steps": steps,
                "wall_seconds": round(wall, 1),
                "python": sys.version.split()[0],
                "gymnasium": gym.__version__,
                "machine": platform.machine(),
            },
            f,
            indent=2,
        )
    report = [
        "# Action transfer on Pendulum-v1",
        "",
        f"Made by `python python/examples/pendulum.py --out {args.out}` "
        f"({args.runs} runs, {args.episodes} primary episodes, auxiliary g = {args.aux_g} for "
        f"{args.aux_episodes} episodes with {args.aux_tiles} tiles per dimension, primary g = {args.primary_g}; "
        f"Q0 = {args.initial_q}, alpha = {args.alpha}, epsilon = {args.epsilon}; {wall:.0f} s wall).",
        "",
        "Curves: best-so-far mean return of the greedy policy over 10 evaluation episodes "
        "(the same start states for every set), mean ± standard error over the runs.",
        "",
        f"Regular transfer keeps torques {', '.join(f'{p:+.1f}' for p in regular.params)}.",
        "",
        f"RTP keeps {len(rtp)} torques: {', '.join(f'{p:+.1f}' for p in rtp.params)}.",
        "",
        *table,
        "",
    ]
    with open(os.path.join(args.out, "REPORT.md"), "w") as f:
        f.write("\n".join(report))
    print("\n".join(table))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return 0
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, colour in zip(curves, ("black", "tab:red", "tab:blue", "tab:gray")):
        m = curves[k].mean(axis=0)
        se = curves[k].std(axis=0, ddof=1) / math.sqrt(curves[k].shape[0]) if curves[k].shape[0] > 1 else 0 * m
        ax.plot(episodes, m, color=colour, label=f"{k}: {names[k]} ({sizes[k]} actions)")
        ax.fill_between(episodes, m - se, m + se, color=colour, alpha=0.15)
    ax.set_xlabel("episodes")
    ax.set_ylabel("best greedy return so far")
    ax.set_title(f"Pendulum-v1 (g = {args.primary_g}), sets from g = {args.aux_g}; {args.runs} runs")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "pendulum.png"), dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
